"""``tortoise visual``: train, evaluate and apply the visual terrain classifier by hand.

This is the paper's "manually trained classifier": hand-labelled images (or a traverse log's
label images, depth and poses) train one SVM per mode; patches are classified by naive-Bayes
fusion of the modes. Settings come from a named preset (``--preset``; the plain command picks
the one validated for the data it sees) with any option overriding it. See ``docs/visual.md``.
This module only parses, calls library functions and prints: the training pipeline is
:mod:`replay.datasets.visual_training`, the scores :mod:`replay.evaluation.visual_images`, the
splits :mod:`replay.datasets.splits`, the baseline :mod:`replay.evaluation.baselines`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from replay.datasets.presets import VISUAL_PRESETS, preset_help, visual_preset
from replay.datasets.splits import parse_frames, split_items
from replay.commands import visual_superpixel

NAME = "visual"
HELP = "train, evaluate and apply the visual (colour/texture/geometry) terrain classifier"
DESCRIPTION = (
    "Manually trained visual classifier: `train` from labelled images or a traverse log, "
    "`evaluate` per-pixel and per-patch accuracy, per-class recall and ROC AUC on labelled images, "
    "`predict` class maps."
)


_SPLIT_DEFAULTS = {"split": "all", "split_fraction": 0.25, "split_seed": 0, "split_fold": 0, "split_order": "random",
                   "inner_split": "all", "inner_fraction": 0.25, "inner_seed": 1}


def _add_split(p):
    d = _SPLIT_DEFAULTS
    p.add_argument("--split", choices=("all", "train", "test"), default=d["split"],
                   help="use all images, or one side of a seeded split by image (same --split-* on train and evaluate)")
    p.add_argument("--split-fraction", type=float, default=d["split_fraction"],
                   help="fraction of images in the test side of --split")
    p.add_argument("--split-seed", type=int, default=d["split_seed"], help="seed of the split by image")
    p.add_argument("--split-fold", type=int, default=d["split_fold"],
                   help="which block of the permutation is the test side: fold F takes images F*n_test .. "
                        "(F+1)*n_test-1, so folds 0..1/fraction-1 are disjoint (cross-validation by image)")
    p.add_argument("--split-order", choices=("random", "name"), default=d["split_order"],
                   help="order cut into folds: a permutation seeded by --split-seed (random), or the sorted stems "
                        "themselves (name: each fold a contiguous run of names, e.g. of acquisition times)")
    p.add_argument("--inner-split", choices=("all", "train", "validation"), default=d["inner_split"],
                   help="split the --split side once more (for choosing settings by validation inside the training part)")
    p.add_argument("--inner-fraction", type=float, default=d["inner_fraction"], help="fraction of images in the validation side")
    p.add_argument("--inner-seed", type=int, default=d["inner_seed"], help="seed of the inner split")


def _refuse_split_with_log(args):
    """Splits are by image file; a log is split with --frames, so a split option there would be ignored."""
    given = ["--" + k.replace("_", "-") for k, d in _SPLIT_DEFAULTS.items() if getattr(args, k) != d]
    if given:
        raise ValueError(f"{', '.join(given)} apply to --images only; choose the frames of --log with --frames")


def _select(items, args):
    items = split_items(items, args.split, args.split_fraction, args.split_seed, fold=args.split_fold,
                        order=args.split_order)
    inner = {"all": "all", "train": "train", "validation": "test"}[args.inner_split]
    return split_items(items, inner, args.inner_fraction, args.inner_seed, option="--inner-fraction")


def _fraction(text: str) -> float:
    """An argparse type: a number from 0 to 1."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a fraction from 0 to 1; got {text!r}")
    return value


def _add_patch_rule(p, defaults_from_model: bool):
    d = None if defaults_from_model else 0.5
    suffix = " (default: the model's)" if defaults_from_model else ""
    p.add_argument("--min-labelled", type=_fraction, default=d,
                   help="a patch is labelled when at least this fraction of its pixels is" + suffix)
    p.add_argument("--min-purity", type=_fraction, default=d,
                   help="...and its majority class holds at least this fraction of them" + suffix)


_P = " (default: the preset's)"


def add_arguments(parser):
    sub = parser.add_subparsers(dest="visual_command", metavar="ACTION", required=True)
    t = sub.add_parser("train", formatter_class=argparse.ArgumentDefaultsHelpFormatter, help="train a visual classifier from labelled images or a traverse log",
                       description="Train from labelled images or a traverse log. Settings: --preset (the plain command "
                                   "picks the validated one for the data: gray-no-depth for grayscale images without "
                                   "depth, paper otherwise), each option below overriding the preset's value.")
    t.add_argument("--images", type=Path, help="folder of images (colour or grayscale)")
    t.add_argument("--labels", type=Path, help="folder of label images (same stems; value i = i-th class)")
    t.add_argument("--log", type=Path, help="traverse log folder instead of --images/--labels")
    t.add_argument("--frames", help="frames of --log to train on: 'all' or indices and inclusive ranges like 0,4,10-20,30-90:5 (default all labelled)")
    t.add_argument("--classes", help="comma-separated class names (index order); default: the log's terrain names")
    t.add_argument("--ignore", type=int, default=255, help="label value meaning unlabelled")
    t.add_argument("--preset", default="auto", choices=("auto",) + tuple(VISUAL_PRESETS), metavar="NAME",
                   help=preset_help(VISUAL_PRESETS, "gray-no-depth for grayscale images without depth, else paper"))
    t.add_argument("--decision", choices=("accuracy", "balanced"), default="accuracy",
                   help="accuracy: the naive-Bayes decision with the preset's prior; balanced: per-class offsets of the "
                        "fused log-probabilities chosen on a validation part of the training images (--validation-fraction) "
                        "to maximise the balanced pixel accuracy (rare classes found; fits twice)")
    t.add_argument("--validation-fraction", type=float, default=0.25,
                   help="--decision balanced: fraction of the training images held out to choose the class offsets")
    t.add_argument("--modes", default=None,
                   help="comma-separated modes among colour,texture,geometry,intensity,patch_texture (paper preset: "
                        "colour,texture,geometry from a log, colour,texture for colour images, texture,intensity for "
                        "grayscale images)" + _P)
    t.add_argument("--patch-px", type=int, default=None, help="side of the square tiles used as patches when there is no depth" + _P)
    t.add_argument("--tile-shifts", type=int, default=None,
                   help="images: classify on N x N tile grids shifted by multiples of --patch-px / N and decide each "
                        "--patch-px / N cell by the geometric mean of the probabilities of the tiles covering it "
                        "(N must divide --patch-px; 1: one grid, each pixel its tile's class)" + _P)
    t.add_argument("--cell-m", type=float, default=0.2, help="side of the ground cells used as patches with depth (m)")
    t.add_argument("--samples-per-class", type=int, default=None, help="training samples per class and mode" + _P)
    t.add_argument("--kernel", choices=("poly", "linear"), default=None,
                   help="SVM kernel of the pixel modes (poly = degree 2; both compile to per-pixel algebra)" + _P)
    t.add_argument("--C", type=float, default=None, help="SVM soft-margin penalty of the pixel modes" + _P)
    t.add_argument("--patch-kernel", choices=("poly", "linear", "rbf"), default=None,
                   help="SVM kernel of the patch modes (geometry, patch_texture)" + _P)
    t.add_argument("--patch-C", type=float, default=None, help="SVM soft-margin penalty of the patch modes" + _P)
    t.add_argument("--pixel-rule", choices=("patch", "pixel"), default=None,
                   help="sample training pixels from labelled patches of their own class (patch) or any labelled pixel" + _P)
    t.add_argument("--prior", choices=("uniform", "train"), default=None,
                   help="class prior of the naive-Bayes fusion: uniform (the paper) or the training patches' class frequencies" + _P)
    t.add_argument("--texture-scales", default=None, help="Haar scales (px, even)" + _P)
    t.add_argument("--texture-windows", default=None,
                   help="averaging windows (px) of the Haar magnitudes, one per scale" + _P)
    t.add_argument("--intensity-windows", default=None,
                   help="windows (px) of the intensity mode's local mean and standard deviation" + _P)
    t.add_argument("--patch-lbp-radii", default=None,
                   help="patch_texture: add uniform local-binary-pattern histograms per patch at these radii "
                        "(px, 8 R points each) or none" + _P)
    t.add_argument("--patch-context-px", type=int, default=None,
                   help="patch_texture: add the same statistics and LBP histograms over a square of this side "
                        "(px) centred on every pixel of the patch, i.e. its surroundings; 0: none" + _P)
    t.add_argument("--neighbour-weight", type=float, default=None,
                   help="spatial smoothing: each patch's summed log-likelihood gains this weight times the mean "
                        "of those of the patches touching it, before the prior; 0: independent patches (the paper)" + _P)
    t.add_argument("--prior-weight", type=float, default=None,
                   help="exponent of the --prior train class frequencies (1 = plain naive Bayes; >1 leans harder on "
                        "the frequent classes: higher accuracy, lower balanced accuracy)" + _P)
    t.add_argument("--seed", type=int, default=0, help="seed of sampling and of LIBSVM's probability CV")
    t.add_argument("--out", type=Path, required=True, help="model file to write")
    _add_patch_rule(t, defaults_from_model=False)
    _add_split(t)
    visual_superpixel.add_train_arguments(t)  # --method and the superpixel-gbdt options

    e = sub.add_parser("evaluate", formatter_class=argparse.ArgumentDefaultsHelpFormatter, help="per-pixel and per-patch accuracy, per-class recall and ROC AUC on labelled images")
    e.add_argument("--model", type=Path, required=True, help="model file written by `tortoise visual train`")
    e.add_argument("--images", type=Path, help="folder of images")
    e.add_argument("--labels", type=Path, help="folder of label images (same stems)")
    e.add_argument("--log", type=Path, help="traverse log instead of --images/--labels (patches = ground cells)")
    e.add_argument("--frames", help="frames of --log: 'all' or indices and inclusive ranges like 0,4,10-20,30-90:5 (default all labelled)")
    e.add_argument("--cell-m", type=float, default=None, help="ground cell side for --log (default: the model's)")
    e.add_argument("--ignore", type=int, default=255, help="label value meaning unlabelled")
    e.add_argument("--patch-px", type=int, default=None, help="tile side in px (default: the model's)")
    e.add_argument("--tile-shifts", type=int, default=None,
                   help="N x N shifted tile grids, cells of --patch-px / N decided (default: the model's; older models: 1)")
    e.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    e.add_argument("--plots", type=Path, help="folder for ROC and confusion PNGs")
    _add_patch_rule(e, defaults_from_model=True)
    _add_split(e)

    p = sub.add_parser("predict", formatter_class=argparse.ArgumentDefaultsHelpFormatter, help="write per-image class maps (STEM.png) and probabilities (STEM.npy)")
    p.add_argument("--model", type=Path, required=True, help="model file written by `tortoise visual train`")
    p.add_argument("--images", type=Path, required=True, help="folder of images")
    p.add_argument("--patch-px", type=int, default=None, help="tile side in px (default: the model's)")
    p.add_argument("--tile-shifts", type=int, default=None,
                   help="N x N shifted tile grids, cells of --patch-px / N decided (default: the model's; older models: 1)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    _baseline_args(sub)


def _baseline_args(sub):
    b = sub.add_parser("baseline", formatter_class=argparse.ArgumentDefaultsHelpFormatter, help="reference: Haar statistics per patch + RBF SVC (scikit-learn), train and test on one split")
    b.add_argument("--images", type=Path, required=True, help="folder of images")
    b.add_argument("--labels", type=Path, required=True, help="folder of label images (same stems)")
    b.add_argument("--classes", required=True, help="comma-separated class names (index order)")
    b.add_argument("--ignore", type=int, default=255, help="label value meaning unlabelled")
    b.add_argument("--patch-px", type=int, default=32, help="tile side in px")
    b.add_argument("--max-train-patches", type=int, default=8000, help="training patches (random subset, seeded)")
    b.add_argument("--seed", type=int, default=0, help="seed of the training subset")
    b.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    _add_patch_rule(b, defaults_from_model=False)
    b.add_argument("--split-fraction", type=float, default=0.25, help="fraction of images in the test side")
    b.add_argument("--split-seed", type=int, default=0, help="seed of the split by image")


def _bar(total, desc):
    return tqdm(total=total, desc=desc, unit=" images", disable=None, file=sys.stderr, leave=False)


def _baseline(args) -> int:
    from replay.datasets import visual as vd
    from replay.evaluation.baselines import haar_svc_baseline

    classes = [c.strip() for c in args.classes.split(",") if c.strip()]
    all_items = vd.find_images(args.images, args.labels)
    sides = {part: split_items(all_items, part, args.split_fraction, args.split_seed) for part in ("train", "test")}

    def patch_sets(part):
        for it in tqdm(sides[part], desc=part, disable=None, file=sys.stderr, leave=False):
            yield vd.image_patches(it, len(classes), args.patch_px, args.ignore, args.min_labelled, args.min_purity)

    result = haar_svc_baseline(patch_sets("train"), patch_sets("test"), classes, args.max_train_patches, args.seed)
    if args.json:
        print(json.dumps(result, sort_keys=True))
    else:
        print(f"baseline (Haar statistics + RBF SVC) on {result['n_patches']} test patches, trained on {result['n_train_patches']}")
        print(f"patch accuracy     {result['patch_accuracy']:.4f}")
        print(f"balanced accuracy  {result['balanced_accuracy']:.4f}")
        for c in classes:
            auc, rec = result["roc_auc"][c], result["patch_recall"][c]
            print(f"{c:12s} recall {'-' if rec is None else f'{rec:.4f}'}   ROC AUC {'-' if auc is None else f'{auc:.4f}'}")
    return 0


def _resolve_settings(args, grayscale: bool, has_depth: bool, default_modes: str) -> tuple[str, dict]:
    """Preset options, overridden by the options given; modes for the data when the preset leaves them open."""
    from replay.datasets.visual_training import feature_params_from

    name, opts = visual_preset(args.preset, grayscale, has_depth)
    for key in opts:
        value = getattr(args, key)
        if value is not None:
            opts[key] = value
    modes = tuple(m.strip() for m in (opts["modes"] or default_modes).split(",") if m.strip())
    if "patch_texture" not in modes:  # the preset's patch_texture options do not apply to other modes
        opts["patch_lbp_radii"] = "none" if args.patch_lbp_radii is None else args.patch_lbp_radii
        opts["patch_context_px"] = 0 if args.patch_context_px is None else args.patch_context_px
    if not (np.isfinite(opts["neighbour_weight"]) and opts["neighbour_weight"] >= 0):
        raise ValueError(f"--neighbour-weight must be a finite number >= 0; got {opts['neighbour_weight']}")
    settings = dict(opts, modes=modes, feature_params=feature_params_from(
        opts["texture_scales"], opts["texture_windows"], opts["intensity_windows"], opts["patch_lbp_radii"],
        opts["patch_context_px"], modes))
    return name, settings


def _train(args) -> int:
    from replay.datasets import visual as vd
    from replay.datasets.visual_tiles import cell_px
    from replay.datasets.visual_training import balanced_progress_steps, fit_visual, fit_visual_balanced

    if args.method == "superpixel-gbdt":
        return visual_superpixel.train(args, _select)
    visual_superpixel.refuse_gbdt_options(args)
    if (args.log is None) == (args.images is None):
        raise ValueError("give either --images and --labels, or --log")
    if args.log is not None:
        _refuse_split_with_log(args)
        if args.decision == "balanced":
            raise ValueError("--decision balanced chooses its offsets on held-out images; it applies to --images only")
        if args.tile_shifts not in (None, 1):
            raise ValueError("--tile-shifts shifts image tiles; a log's patches are ground cells (use --images)")
        from classifiers.geometry import ray_planes
        from replay.log.reader import TraverseLog

        log = TraverseLog.open(args.log)
        classes = [c.strip() for c in args.classes.split(",")] if args.classes else list(log.terrain_names)
        if classes != list(log.terrain_names):
            raise ValueError(f"--classes {classes} differ from the log's terrain names {list(log.terrain_names)}")
        frames = parse_frames(args.frames, [r.index for r in log.frames if r.labels])
        if not frames:
            raise ValueError(f"{args.log}: no labelled frames to train on")
        preset, settings = _resolve_settings(args, grayscale=False, has_depth=True, default_modes="colour,texture,geometry")
        rays = ray_planes(log.camera.rays_camera())  # the same for every frame

        def patch_sets():
            for i in frames:
                yield vd.log_frame_patches(log, i, args.cell_m, args.min_labelled, args.min_purity, rays_camera=rays)

        source = {"log": str(args.log), "frames": frames}
        n_items = len(frames)
    else:
        if args.labels is None or args.classes is None:
            raise ValueError("--images needs --labels and --classes")
        classes = [c.strip() for c in args.classes.split(",") if c.strip()]
        items = _select(vd.find_images(args.images, args.labels), args)
        if not items:
            raise ValueError(f"{args.images}: no images in the '{args.split}' split")
        _, gray = vd.read_image(items[0].image_path)
        preset, settings = _resolve_settings(args, grayscale=gray, has_depth=False,
                                             default_modes="texture,intensity" if gray else "colour,texture")
        if "geometry" in settings["modes"]:
            raise ValueError("geometry mode needs depth: train from a traverse log (--log) or drop geometry from --modes")
        patch_px = settings["patch_px"]
        settings["predict_px"] = cell_px(patch_px, settings["tile_shifts"])

        def load(it, px=patch_px):
            return vd.image_patches(it, len(classes), px, args.ignore, args.min_labelled, args.min_purity)

        def patch_sets():
            return (load(it) for it in items)

        source = {"images": str(args.images), "labels": str(args.labels), "n_images": len(items), "split": args.split,
                  "split_fraction": args.split_fraction, "split_seed": args.split_seed, "split_fold": args.split_fold,
                  "split_order": args.split_order, "inner_split": args.inner_split,
                  "inner_fraction": args.inner_fraction, "inner_seed": args.inner_seed}
        n_items = len(items)
    decision = None
    if args.decision == "balanced":
        with _bar(balanced_progress_steps(n_items, args.validation_fraction), "train") as bar:
            model, decision = fit_visual_balanced(classes, items, load, settings, args.seed, args.validation_fraction,
                                                  progress=bar, load_cells=lambda it: load(it, settings["predict_px"]))
    else:
        with _bar(2 * n_items + 1, "train") as bar:
            model = fit_visual(classes, patch_sets, settings, args.seed, progress=bar)
    model.training_info_ = {
        "source": source, "preset": preset, "decision": args.decision, "decision_info": decision,
        "patch_px": settings["patch_px"], "tile_shifts": settings["tile_shifts"] or 1,
        "cell_m": args.cell_m, "min_labelled": args.min_labelled,
        "min_purity": args.min_purity, "ignore": args.ignore, "samples_per_class": settings["samples_per_class"],
        "pixel_rule": settings["pixel_rule"], "prior": settings["prior"],
        "prior_weight": settings["prior_weight"], "neighbour_weight": settings["neighbour_weight"],
        "feature_params": {k: (list(v) if isinstance(v, tuple) else v) for k, v in settings["feature_params"].items()},
    }
    model.save(args.out)
    counts = ", ".join(f"{m}: {sum(c.values())}" for m, c in model.n_samples_.items())
    print(f"trained modes {', '.join(model.trained_modes_)} on {counts} samples; wrote {args.out}")
    print(f"preset {preset} (prior {settings['prior']}, decision {args.decision})")
    if decision is not None:
        v = decision["validation_balanced_pixel_accuracy"]
        offs = ", ".join(f"{c} {o:+.2f}" for c, o in zip(classes, decision["offsets"]))
        print(f"balanced decision: log-prior offsets {offs}; validation balanced pixel accuracy "
              f"{v['plain']:.4f} -> {v['balanced']:.4f} ({decision['n_validation']} of {n_items} images held out)")
    return 0


def _print_scores(result, what, n_items):
    classes = result["classes"]
    print(f"{result['n_patches']} labelled patches in {n_items} images ({what}), modes {', '.join(result['modes'])}")
    print(f"pixel accuracy     {result['pixel_accuracy']:.4f}   (of the {result['pixel_coverage']:.1%} of "
          f"{result['n_labelled_pixels']} labelled pixels with a prediction)")
    print(f"pixel balanced acc {result['pixel_balanced_accuracy']:.4f}")
    print(f"patch accuracy     {result['patch_accuracy']:.4f}")
    print(f"balanced accuracy  {result['balanced_accuracy']:.4f}   (per patch)")
    mode_auc = result["mode_roc_auc"]
    for c in classes:
        auc, pr, rr = result["roc_auc"][c], result["pixel_recall"][c], result["patch_recall"][c]
        per = "  ".join(f"{m} {mode_auc[m][c]:.3f}" if mode_auc[m][c] is not None else f"{m} -" for m in mode_auc)
        print(f"{c:12s} recall pixels {'-' if pr is None else f'{pr:.4f}'}  patches {'-' if rr is None else f'{rr:.4f}'}"
              f"   ROC AUC {'-' if auc is None else f'{auc:.4f}'} ({per}; n={result['class_counts'][c]})")


def _tile_sizes(args, info) -> tuple[int, int]:
    """(tile px, decided cell px) of evaluate/predict: the options given, else the model's (a model
    from before --tile-shifts: one grid, the tile itself)."""
    from replay.datasets.visual_tiles import cell_px

    patch_px = args.patch_px or info.get("patch_px", 32)
    shifts = args.tile_shifts or info.get("tile_shifts", 1)
    return patch_px, cell_px(patch_px, shifts)


def _evaluate(args) -> int:
    from classifiers.visual import VisualClassifier
    from replay.datasets import visual as vd
    from replay.datasets.visual_tiles import predict_patches
    from replay.evaluation.visual_images import evaluate_images

    if visual_superpixel.is_superpixel_model(args.model):
        return visual_superpixel.evaluate(args, _select)
    model = VisualClassifier.load(args.model)
    info = model.training_info_
    classes = list(model.classes_)
    patch_px, predict_px = _tile_sizes(args, info)
    min_lab = args.min_labelled if args.min_labelled is not None else info.get("min_labelled", 0.5)
    min_pur = args.min_purity if args.min_purity is not None else info.get("min_purity", 0.5)
    if (args.log is None) == (args.images is None) or (args.images is not None and args.labels is None):
        raise ValueError("give either --images and --labels, or --log")
    if args.log is not None:
        _refuse_split_with_log(args)
        from classifiers.geometry import ray_planes
        from replay.log.reader import TraverseLog

        log = TraverseLog.open(args.log)
        if list(log.terrain_names) != classes:
            raise ValueError(f"{args.log}: terrain names {list(log.terrain_names)} differ from the model's classes {classes}")
        frames = parse_frames(args.frames, [r.index for r in log.frames if r.labels])
        cell_m = args.cell_m or info.get("cell_m", 0.2)
        rays = ray_planes(log.camera.rays_camera())  # the same for every frame
        sources = [(f"frame {i}", lambda i=i: vd.log_frame_patches(log, i, cell_m, min_lab, min_pur, rays_camera=rays))
                   for i in frames]
    else:
        items = _select(vd.find_images(args.images, args.labels), args)
        if not items:
            raise ValueError(f"{args.images}: no images in the '{args.split}' split")
        sources = [(str(it.image_path), lambda it=it: vd.image_patches(it, len(classes), predict_px, args.ignore, min_lab, min_pur))
                   for it in items]
    with _bar(len(sources), "evaluate") as bar:
        result, scores = evaluate_images(model, sources, progress=bar, return_scores=True,
                                         predict=lambda ps: predict_patches(model, ps, patch_px, predict_px, True))
    result.update({"model": str(args.model), "patch_px": patch_px, "cell_px": predict_px})
    if args.plots:
        from replay.evaluation.metrics import save_confusion_png, save_roc_png

        args.plots.mkdir(parents=True, exist_ok=True)
        y, fused, per_mode = scores.patch_arrays()
        save_roc_png(y, fused, classes, args.plots / "roc_fused.png", title="Visual classifier, fused (per patch)")
        save_confusion_png(result["confusion"], classes, args.plots / "confusion_fused.png")
        for m, pm in per_mode.items():
            seen = np.isfinite(pm).all(axis=1)
            if seen.any():
                save_roc_png(y[seen], pm[seen], classes, args.plots / f"roc_{m}.png", title=f"Visual classifier, {m} mode")
        result["plots"] = str(args.plots)
    if args.json:
        print(json.dumps(result, sort_keys=True))
        return 0
    what = f"{patch_px} px tiles" if predict_px == patch_px else f"{predict_px} px cells of shifted {patch_px} px tiles"
    _print_scores(result, "ground cells" if args.log is not None else what, len(sources))
    return 0


def _predict(args) -> int:
    from classifiers.visual import VisualClassifier
    from replay.datasets import visual as vd
    from replay.datasets.visual_predictions import write_prediction_maps

    if visual_superpixel.is_superpixel_model(args.model):
        return visual_superpixel.predict(args)
    if Path(args.out).resolve() == Path(args.images).resolve():
        raise ValueError(f"--out {args.out} is the --images folder: predictions would replace the images; choose another folder")
    model = VisualClassifier.load(args.model)
    patch_px, predict_px = _tile_sizes(args, model.training_info_)
    items = vd.find_images(args.images, None, require_labels=False)
    with _bar(len(items), "predict") as bar:
        n = write_prediction_maps(model, items, patch_px, args.out, progress=bar, predict_px=predict_px)
    print(f"wrote {n} class maps (STEM.png, 255 = no prediction) and probabilities (STEM.npy, H x W x "
          f"{len(model.classes_)}: {', '.join(model.classes_)}) to {args.out}")
    return 0


def run(args) -> int:
    return {"train": _train, "evaluate": _evaluate, "predict": _predict, "baseline": _baseline}[args.visual_command](args)
