"""``tortoise replay``: drive a traverse log through the self-supervised agent.

::

    tortoise replay LOG --vibration-model vib.model --out runs/LOG [--images] [--checkpoint-every 50]
    tortoise replay LOG --vibration-model vib.model --out runs/LOG --resume runs/LOG.partial/checkpoints/frame_000100.npz
    tortoise replay LOG --visual-model manual.model --no-learning --out runs/LOG-manual

The run folder's files are described in ``docs/replay.md``; the loop and its settings in
``docs/agent.md``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

NAME = "replay"
HELP = "replay a traverse log through the self-supervised agent and write its predictions"
DESCRIPTION = (
    "Replay LOG's sensor events through the online agent (pose tracking, vibration supervisor, patch memory, "
    "capped training sets, online retraining, naive-Bayes fusion) and write per-frame patch predictions, the "
    "tracked trajectory and a summary into --out (docs/replay.md). With --visual-model and --no-learning, a fixed "
    "hand-trained classifier is applied through the same pipeline and format."
)


def add_arguments(parser):
    parser.add_argument("log", type=Path, nargs="?", help="traverse log folder")
    parser.add_argument("--vibration-model", type=Path, help="trained vibration classifier (the supervisor); "
                        "train it on other logs than LOG, as in the paper")
    parser.add_argument("--out", type=Path, help="run folder to write (built in OUT.partial, renamed when done)")
    parser.add_argument("--config", type=Path, help="settings file (JSON or YAML; any AgentConfig fields, "
                        "or a run's settings.json to repeat it); see --print-config")
    parser.add_argument("--threshold", type=float, help="supervisor confidence threshold (default 0.95)")
    parser.add_argument("--cap", type=int, help="training samples per class and mode (default 400)")
    parser.add_argument("--modes", help="visual modes, comma-separated (default colour,texture,geometry)")
    parser.add_argument("--seed", type=int, help="seed of every random choice (default 0)")
    parser.add_argument("--images", action="store_true", help="also write images/NNNNNN.png class maps "
                        "(class index in the log's terrain order, 255 = no prediction)")
    parser.add_argument("--visual-model", type=Path, help="a fixed visual classifier to apply (with --no-learning)")
    parser.add_argument("--no-learning", action="store_true", help="do not learn: apply --visual-model only")
    parser.add_argument("--patches-from", type=Path, metavar="RUN",
                        help="with --no-learning and a superpixel GBDT --visual-model ('tortoise visual train "
                             "--method superpixel-gbdt'): score it on the patches of RUN, a --no-learning run of the "
                             "same LOG (its frames, cells and truth; the GBDT's superpixel probabilities are averaged "
                             "per cell), so 'tortoise report' compares the two on the same patches")
    parser.add_argument("--frames", help="with --no-learning: only these frames, e.g. 0,4,10-20,30-90:5 "
                        "(inclusive ranges, optional step; default all)")
    parser.add_argument("--checkpoint-every", type=int, default=0, metavar="N",
                        help="write a checkpoint every N frames into OUT/checkpoints (0: none)")
    parser.add_argument("--resume", type=Path, metavar="FILE", help="continue from a checkpoint of the same log and "
                        "settings (e.g. OUT.partial/checkpoints/frame_000100.npz); the outputs equal an "
                        "uninterrupted replay's")
    parser.add_argument("--overwrite", action="store_true", help="replace OUT (and a left-over OUT.partial)")
    parser.add_argument("--print-config", action="store_true", help="print every setting with its default and "
                        "description (a config file template) and exit")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")


def _config(args):
    from agent.config import AgentConfig, load_config

    config = AgentConfig()
    if args.config is not None:
        path = Path(args.config)
        data = None
        if path.suffix.lower() == ".json" and path.is_file():
            try:
                data = json.loads(path.read_text())
            except json.JSONDecodeError:
                data = None
        if isinstance(data, dict) and data.get("format") == "tortoise-run":
            config = AgentConfig.from_dict(data["config"], where=str(path))
        else:
            config = load_config(path)
    changes = {"supervisor_threshold": args.threshold, "samples_per_class": args.cap, "seed": args.seed,
               "modes": None if args.modes is None else tuple(m.strip() for m in args.modes.split(",") if m.strip())}
    return config.replace(**changes)


def _load_visual(path):
    from classifiers.persistence import model_kind
    from classifiers.visual import VisualClassifier

    if model_kind(path) == "SuperpixelGBDT":
        raise ValueError(f"{path}: a superpixel GBDT classifies a top view, not the agent's cells: give "
                         "--patches-from RUN (a --no-learning run of the same log) to score it on RUN's patches")
    return VisualClassifier.load(path)


def _superpixel_run(args) -> int:
    """A fixed superpixel GBDT on the patches of another run of the same log."""
    from replay.runs.files import log_fingerprint
    from replay.runs.folder import RunFolder
    from replay.runs.superpixel import write_superpixel_run

    if not args.no_learning or args.visual_model is None:
        raise ValueError("--patches-from needs --no-learning and --visual-model (a superpixel GBDT model)")
    for name in ("frames", "resume", "config", "threshold", "cap", "modes", "seed"):
        if getattr(args, name) is not None:
            raise ValueError(f"--{name.replace('_', '-')} does not apply with --patches-from (the frames, cells "
                             "and settings are those of RUN)")
    if args.checkpoint_every:
        raise ValueError("--checkpoint-every does not apply with --patches-from")
    src = RunFolder(args.patches_from)
    fp = log_fingerprint(args.log)
    if src.settings.get("log_fingerprint") != fp:
        raise ValueError(f"{args.patches_from}: replayed another log than {args.log} (log_fingerprint "
                         f"{src.settings.get('log_fingerprint')!r}, expected {fp!r})")
    summary = write_superpixel_run(args.visual_model, args.patches_from, args.out, overwrite=args.overwrite,
                                   images=bool(args.images))
    if args.json:
        print(json.dumps(summary, indent=1))
        return 0
    print(f"wrote {args.out}: {summary['frames']} frames of {args.patches_from}, {summary['patches_predicted']} of "
          f"{summary['patches']} patches predicted (the rest lie outside the GBDT's top view)")
    return 0


def run(args) -> int:
    if args.print_config:
        from agent.config import describe_config

        print(describe_config(_config(args)), end="")
        return 0
    if args.log is None or args.out is None:
        raise ValueError("give LOG and --out (and --vibration-model, or --visual-model with --no-learning)")
    from classifiers.vibration import VibrationClassifier
    from replay.log.reader import TraverseLog
    from replay.runs.runner import ReplaySettings, replay_log

    learning = not args.no_learning
    if learning and args.vibration_model is None:
        raise ValueError("--vibration-model is needed to learn (or apply a fixed --visual-model with --no-learning)")
    if not learning and args.visual_model is None:
        raise ValueError("--no-learning needs --visual-model (the classifier to apply)")
    if learning and args.visual_model is not None:
        raise ValueError("--visual-model is applied with --no-learning only (the learning agent trains its own)")
    if args.patches_from is not None:
        return _superpixel_run(args)
    config = _config(args)
    log = TraverseLog.open(args.log)
    frames = None
    if args.frames is not None:
        from replay.datasets.splits import parse_frames

        if learning:
            raise ValueError("--frames applies to --no-learning replays (learning needs every frame)")
        frames = parse_frames(args.frames, [r.index for r in log.frames])
    supervisor = VibrationClassifier.load(args.vibration_model) if learning else None
    visual = _load_visual(args.visual_model) if args.visual_model is not None else None
    settings = ReplaySettings(log=str(args.log), vibration_model=None if supervisor is None else str(args.vibration_model),
                              config=config, visual_model=None if visual is None else str(args.visual_model),
                              learning=learning, images=bool(args.images), frames=frames)
    summary = replay_log(log, supervisor, settings, args.out, visual_model=visual, overwrite=args.overwrite,
                         checkpoint_every=args.checkpoint_every, resume=args.resume, progress=True)
    if args.json:
        print(json.dumps({k: v for k, v in summary.items() if k != "series"}, indent=1))
        return 0
    print(f"wrote {args.out}: {summary['frames']} frames, {summary['frames_with_model']} with a visual model "
          f"(first at frame {summary['first_model_frame']}), {summary['retrains']} retrains", file=sys.stdout)
    lab = ", ".join(f"{c} {n}" for c, n in summary["labelled_patches"].items())
    print(f"  labelled patches: {lab}; unconfident {summary['unconfident_patches']}")
    if "labelling_accuracy" in summary:
        a = summary["labelling_accuracy"]
        print(f"  labels right (ground truth under the wheel): {a['correct']} of {a['accepted_patches_with_truth']}")
    if "pose_error" in summary:
        e = summary["pose_error"]
        print(f"  pose error: xy rms {e['xy_rms_m']:.3f} m, max {e['xy_max_m']:.3f} m, yaw rms {e['yaw_rms_deg']:.2f} deg")
    return 0
