"""The self-supervised paper's whole experiment on a simulated series of traverses (Sec. III-IV).

For every data set (log) of the series:

- the vibration supervisor is trained on the logs of the *other days* (the paper trains it on
  the data sets not being tested);
- the agent replays the log self-supervised at the nominal threshold (0.95) and, on the sweep
  data sets, at every threshold of the sweep (Figs. 8-10);
- a visual classifier is trained by hand on labelled frames from the start of the same traverse,
  and another on the previous data set (Table I's three columns); the slip paper's superpixel
  GBDT is trained by hand on the same frames (two more columns, unless ``superpixel`` is off);
- every classifier is scored on the same test frames: evenly spaced labelled frames after the
  hand-trained classifier's training frames. The self-supervised classifier is scored twice:
  as it stands after the traverse (its final model applied to the test frames, as Table I does)
  and online (its belief when it saw each test frame). The superpixel GBDT is scored on the patches
  of the same-traverse SVM's run (:mod:`replay.runs.superpixel`), so every column has the same
  patches and truth.

Stages run through :class:`replay.study.parallel.Runner` (in this process, on a local Dask
cluster, or on an existing one); results are gathered in task order, so the report's
``metrics.json`` is byte-identical however the study was scheduled.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from replay.reports.evaluate_runs import evenly_spaced, leading_count, test_frame_indices
from replay.sim.presets import same_series_request, series_request
from replay.study.parallel import Runner, Task

__all__ = ["StudySettings", "run_study", "test_frame_indices", "hand_training_frames"]

NOMINAL = 0.95


@dataclass(frozen=True)
class StudySettings:
    """Everything that determines a study's results (written to ``OUT/study.json``)."""

    preset: str = "wingaersheek"
    seed: int = 0
    length_scale: float = 1.0
    image_size: tuple = (640, 480)
    thresholds: tuple = (0.75, 0.9, 0.95, 0.975, 0.995)
    sweep_datasets: tuple | None = None  # None: the series' third data set, as in the paper's Fig. 8
    datasets: tuple | None = None  # None: every data set of the series; else these, in series order
    manual_fraction: float = 0.3
    manual_frames: int = 10
    n_test_frames: int = 20
    simulate: dict = field(default_factory=dict)  # extra simulator keyword arguments (e.g. camera)
    superpixel: bool = True  # the superpixel GBDT columns (the slip paper's classifier)
    # its top view: x_min, x_max, y_min, y_max (m, levelled body frame) and m per pixel. The
    # region covers the ground the camera sees with range (0.5-13.5 m ahead, +-7 m: 99 % of the
    # Wingaersheek series' test patches), not the slip paper's 0.8 m^2 slope ROI, so the GBDT is
    # scored on the patches the SVMs are; 5 cm per pixel keeps it at 260 x 280 pixels
    superpixel_roi_m: tuple = (0.5, 13.5, -7.0, 7.0)
    superpixel_resolution_m_px: float = 0.05

    def __post_init__(self):
        if not 0.0 < self.manual_fraction < 1.0:
            raise ValueError(f"manual_fraction must be between 0 and 1; got {self.manual_fraction}")
        if self.manual_frames < 1:
            raise ValueError(f"manual_frames must be >= 1; got {self.manual_frames}")
        if not 8 <= self.n_test_frames <= 25:
            raise ValueError(f"n_test_frames must be in 8..25 (the paper's range); got {self.n_test_frames}")
        if NOMINAL not in self.thresholds:
            raise ValueError(f"thresholds must include the nominal {NOMINAL}; got {list(self.thresholds)}")
        if any(not 0.0 < t < 1.0 for t in self.thresholds):
            raise ValueError(f"thresholds must be in (0, 1); got {list(self.thresholds)}")
        roi = tuple(self.superpixel_roi_m)
        if len(roi) != 4 or not (roi[0] < roi[1] and roi[2] < roi[3]):
            raise ValueError(f"superpixel_roi_m must be (x_min, x_max, y_min, y_max) with min < max; got {list(roi)}")
        if not self.superpixel_resolution_m_px > 0:
            raise ValueError(f"superpixel_resolution_m_px must be > 0; got {self.superpixel_resolution_m_px}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["image_size"] = list(self.image_size)
        d["thresholds"] = list(self.thresholds)
        d["sweep_datasets"] = None if self.sweep_datasets is None else list(self.sweep_datasets)
        d["datasets"] = None if self.datasets is None else list(self.datasets)
        d["superpixel_roi_m"] = list(self.superpixel_roi_m)
        return d


def hand_training_frames(labelled: list[int], n_frames: int, fraction: float | None) -> list[int]:
    """Evenly spaced frames among the first ``fraction`` of the labelled ones (all of them if None):
    the same start that :func:`test_frame_indices` skips, so no test frame is a training frame."""
    pool = labelled if fraction is None else labelled[:leading_count(len(labelled), fraction)]
    return evenly_spaced(pool, n_frames)


# -- tasks (module-level functions, so that Dask can ship them to workers) ---------------------

def _simulate(out_logs: str, preset: str, seed: int, length_scale: float, image_size, extra: dict, log: str,
              replace: bool) -> str:
    from replay.sim import simulate_preset

    return str(simulate_preset(preset, out_logs, seed=seed, length_scale=length_scale, image_size=tuple(image_size),
                               overwrite=replace, progress=False, logs=(log,), **extra)[0])


def _supervisor(logs, out, seed):
    from replay.study.training import train_supervisor

    return train_supervisor(logs, out, seed=seed)


def _hand(log, frames, out, seed):
    from replay.study.training import train_visual_by_hand

    return train_visual_by_hand(log, frames, out, seed=seed)


def _hand_superpixel(log, frames, out, seed, roi_m, resolution_m_px):
    from replay.study.training import train_superpixel_by_hand

    return train_superpixel_by_hand(log, frames, out, seed=seed, roi_m=roi_m, resolution_m_px=resolution_m_px)


def _superpixel_run(model, patches_run, out) -> dict:
    """The fixed superpixel GBDT ``model`` on the frames and patches of the run ``patches_run``."""
    from replay.runs.superpixel import write_superpixel_run

    write_superpixel_run(model, patches_run, out, overwrite=True)
    return {"run": str(out)}


def _replay(log_path, out, *, threshold=None, supervisor=None, visual_model=None, frames=None, images=False,
            seed=0) -> dict:
    """One replay of a log: learning from ``supervisor``, or applying the fixed ``visual_model`` to
    ``frames`` only (None: every frame)."""
    from agent.config import AgentConfig
    from classifiers.vibration import VibrationClassifier
    from classifiers.visual import VisualClassifier
    from replay.log.reader import TraverseLog
    from replay.runs.runner import ReplaySettings, replay_log

    log = TraverseLog.open(log_path)
    learning = visual_model is None
    config = AgentConfig(seed=seed) if threshold is None else AgentConfig(seed=seed, supervisor_threshold=threshold)
    settings = ReplaySettings(log=str(log_path), vibration_model=None if supervisor is None else str(supervisor),
                              config=config, visual_model=None if visual_model is None else str(visual_model),
                              learning=learning, images=images,
                              frames=None if frames is None else sorted({int(f) for f in frames}))
    sup = VibrationClassifier.load(supervisor) if supervisor is not None else None
    vis = VisualClassifier.load(visual_model) if visual_model is not None else None
    replay_log(log, sup, settings, out, visual_model=vis, overwrite=True)
    return {"run": str(out)}


# -- the study ---------------------------------------------------------------------------------

def _plan_names(settings: StudySettings):
    from replay.sim.presets import PRESETS

    if settings.preset not in PRESETS:
        raise ValueError(f"unknown preset {settings.preset!r}; expected one of {', '.join(PRESETS)}")
    series = PRESETS[settings.preset]
    names = [s[0] for s in series]
    days = {s[0]: s[3] for s in series}
    if settings.datasets is not None:
        unknown = [d for d in settings.datasets if d not in names]
        if unknown:
            raise ValueError(f"data set(s) {unknown} not in the {settings.preset} series ({', '.join(names)})")
        names = [n for n in names if n in settings.datasets]
        if len({days[n] for n in names}) < 2:
            raise ValueError("the data sets must span at least two days (each supervisor is trained on other days)")
    sweep = settings.sweep_datasets
    if sweep is None:
        sweep = (names[min(2, len(names) - 1)],) if len(settings.thresholds) > 1 else ()
    unknown = [s for s in sweep if s not in names]
    if unknown:
        raise ValueError(f"sweep data set(s) {unknown} not in the {settings.preset} series ({', '.join(names)})")
    return names, days, tuple(sweep)


def run_study(out, settings: StudySettings, runner: Runner, *, overwrite: bool = False, progress: bool = True,
              figures: bool = True) -> dict:
    """Run the study into ``out`` (logs/, models/, runs/, report/, study.json); return the report's metrics.

    ``figures=False`` writes the report's numbers without its pictures (same metrics.json).
    """
    from replay.reports.evaluate_runs import RunRole
    from replay.reports.report import write_report
    from replay.study.training import labelled_frames

    # absolute: the tasks' paths must mean the same folder in every worker (a Dask worker elsewhere
    # has its own working directory), and study.json's paths are then relative to OUT
    out = Path(out).absolute()
    names, days, sweep = _plan_names(settings)
    out.mkdir(parents=True, exist_ok=True)
    logs_dir, models, runs = out / "logs", out / "models", out / "runs"
    models.mkdir(exist_ok=True)
    runs.mkdir(exist_ok=True)
    log_of = {n: str(logs_dir / n) for n in names}

    # 1. the series
    # a series written by exactly this request resumes (its complete logs kept); anything else is replaced
    request = series_request(settings.preset, settings.seed, settings.length_scale, settings.image_size,
                             dict(settings.simulate))
    replace = overwrite or not same_series_request(logs_dir, request)
    todo = [n for n in names if replace or not (logs_dir / n / "manifest.json").is_file()]
    runner.run([Task(f"simulate {n}", _simulate, (str(logs_dir), settings.preset, settings.seed, settings.length_scale,
                                                  list(settings.image_size), dict(settings.simulate), n, replace))
                for n in todo], "simulate series")
    labelled = {n: labelled_frames(log_of[n]) for n in names}
    tests = {n: test_frame_indices(labelled[n], settings.n_test_frames, settings.manual_fraction) for n in names}
    for n in names:
        if len(tests[n]) < 1:
            raise ValueError(f"{log_of[n]}: too few labelled frames for test frames; use a larger length scale")

    # 2. supervisors (one per left-out day) and hand-trained classifiers
    tasks, sup_of = [], {}
    for day in sorted(set(days.values())):
        others = [log_of[n] for n in names if days[n] != day]
        path = models / f"supervisor_without_day{day}.model"
        tasks.append(Task(f"supervisor without day {day}", _supervisor, (others, str(path), settings.seed)))
        for n in names:
            if days[n] == day:
                sup_of[n] = path
    hand_same, hand_prior, sp_same, sp_prior = {}, {}, {}, {}
    sp_args = (settings.seed, list(settings.superpixel_roi_m), settings.superpixel_resolution_m_px)
    for i, n in enumerate(names):
        hand_same[n] = models / f"hand_{n}.model"
        frames = hand_training_frames(labelled[n], settings.manual_frames, settings.manual_fraction)
        tasks.append(Task(f"hand-trained on {n}", _hand, (log_of[n], frames, str(hand_same[n]), settings.seed)))
        if settings.superpixel:  # the same frames
            sp_same[n] = models / f"superpixel_{n}.npz"
            tasks.append(Task(f"superpixel GBDT on {n}", _hand_superpixel, (log_of[n], frames, str(sp_same[n]))
                              + sp_args))
        if i > 0:
            prev = names[i - 1]
            hand_prior[n] = models / f"hand_{prev}_for_{n}.model"
            frames = hand_training_frames(labelled[prev], settings.manual_frames, None)
            tasks.append(Task(f"hand-trained on {prev}", _hand, (log_of[prev], frames, str(hand_prior[n]),
                                                                settings.seed)))
            if settings.superpixel:
                sp_prior[n] = models / f"superpixel_{prev}_for_{n}.npz"
                tasks.append(Task(f"superpixel GBDT on {prev}", _hand_superpixel,
                                  (log_of[prev], frames, str(sp_prior[n])) + sp_args))
    training = runner.run(tasks, "train classifiers")

    # 3. online self-supervised replays
    tasks, online = [], {}
    for n in names:
        for thr in settings.thresholds if n in sweep else (NOMINAL,):
            path = runs / n / f"online_{thr:g}"
            online[(n, thr)] = path
            tasks.append(Task(f"{n} online {thr:g}", _replay, (log_of[n], str(path)),
                              {"threshold": thr, "supervisor": str(sup_of[n]), "seed": settings.seed,
                               "images": thr == NOMINAL}))  # class and risk maps for the belief pictures
    runner.run(tasks, "self-supervised replays")

    # 4. fixed classifiers on the test frames: self-supervised after the traverse, hand-trained
    tasks, roles, run_paths = [], [], []
    for n in names:
        if (n, NOMINAL) in online:
            run_paths.append(str(online[(n, NOMINAL)]))
            roles.append(RunRole(n, "self-supervised, online", None))
        for thr in settings.thresholds if n in sweep else (NOMINAL,):
            model = online[(n, thr)] / "visual_model.npz"
            if model.is_file():
                path = runs / n / f"after_traverse_{thr:g}"
                tasks.append(Task(f"{n} after traverse {thr:g}", _replay, (log_of[n], str(path)),
                                  {"visual_model": str(model), "frames": tests[n], "images": True,
                                   "seed": settings.seed}))
            else:
                # the traverse ended without a visual model (the supervisor never labelled patches of two
                # classes confidently): after the traverse the rover has what it had online, no prediction
                path = online[(n, thr)]
            run_paths.append(str(path))
            roles.append(RunRole(n, "self-supervised", thr))
        for column, models_of in (("hand-trained, same traverse", hand_same),
                                  ("hand-trained, prior data set", hand_prior)):
            if n not in models_of:
                continue
            path = runs / n / ("hand_same" if models_of is hand_same else "hand_prior")
            run_paths.append(str(path))
            roles.append(RunRole(n, column, None))
            tasks.append(Task(f"{n} {column}", _replay, (log_of[n], str(path)),
                              {"visual_model": str(models_of[n]), "frames": tests[n], "images": True,
                               "seed": settings.seed}))
    runner.run(tasks, "fixed classifiers on test frames")

    # 4b. the superpixel GBDT on the same test frames and patches (those of the same-traverse SVM's run)
    tasks = []
    for n in names:
        for column, models_of, sub in (("superpixel GBDT, same traverse", sp_same, "superpixel_same"),
                                       ("superpixel GBDT, prior data set", sp_prior, "superpixel_prior")):
            if n not in models_of:
                continue
            path = runs / n / sub
            run_paths.append(str(path))
            roles.append(RunRole(n, column, None))
            tasks.append(Task(f"{n} {column}", _superpixel_run, (str(models_of[n]), str(runs / n / "hand_same"),
                                                                  str(path))))
    runner.run(tasks, "superpixel GBDT on test frames")

    # 5. the report
    study = {"format": "tortoise-study", "format_version": 1, "settings": settings.to_dict(),
             "datasets": names, "sweep_datasets": list(sweep), "test_frames": tests,
             "training": [_relative(t, out) for t in training]}
    (out / "study.json").write_text(json.dumps(study, indent=1, sort_keys=True) + "\n")
    notes = [
        f"Simulated '{settings.preset}' series (seed {settings.seed}, length scale {settings.length_scale:g}, "
        f"{settings.image_size[0]}x{settings.image_size[1]} images). The supervisor of each data set is trained on the "
        "other days' logs. 'self-supervised': the final model of the self-supervised replay applied to the test "
        "frames; 'self-supervised, online': the agent's belief when it saw each test frame. Hand-trained classifiers: "
        f"{settings.manual_frames} labelled frames from the first {settings.manual_fraction:.0%} of the same traverse, "
        "or from the whole previous data set.",
    ]
    if settings.superpixel:
        roi = settings.superpixel_roi_m
        notes.append(
            "'superpixel GBDT': the slip paper's classifier (top view, SLIC superpixels, mean a*/b* and GLCM energy and "
            "contrast, gradient-boosted trees; docs/superpixel.md) trained by hand on the same frames as the SVM of "
            f"its column, with a top view of {roi[0]:g}-{roi[1]:g} m ahead and {roi[2]:g} to {roi[3]:g} m across at "
            f"{100 * settings.superpixel_resolution_m_px:g} cm per pixel; scored on the same-traverse SVM's patches "
            "(its superpixel probabilities averaged over each patch's pixels; a patch outside its top view is "
            "unclassified). It has no per-mode curves.")
    return write_report(run_paths, out / "report", roles=roles, n_test_frames=settings.n_test_frames,
                        skip_fraction=settings.manual_fraction, overwrite=True, notes=notes,
                        subsets=light_subsets(names, days),
                        title=f"Tortoise study: {settings.preset} series", progress=progress,
                        extra={"study": study}, test_frames_of=tests, figures=figures)


OTHER_DAY = "previous data set from another day (changed light)"
SAME_DAY = "previous data set from the same day"


def light_subsets(names, days) -> dict:
    """The data sets whose previous data set (what the 'prior data set' column trains on) was
    recorded on another day, under other light, and those whose previous one was recorded the same
    day: the paper finds the prior-data-set classifier "particularly degraded for the first data
    set of each day" (Sec. IV). Empty groups are left out."""
    other = [n for p, n in zip(names, names[1:]) if days[p] != days[n]]
    same = [n for p, n in zip(names, names[1:]) if days[p] == days[n]]
    return {k: v for k, v in ((OTHER_DAY, other), (SAME_DAY, same)) if v}


def _relative(x, root: Path):
    if isinstance(x, dict):
        return {k: _relative(v, root) for k, v in x.items()}
    if isinstance(x, list):
        return [_relative(v, root) for v in x]
    if isinstance(x, str) and os.path.isabs(x):
        try:
            return os.path.relpath(x, root)
        except ValueError:
            return x
    return x
