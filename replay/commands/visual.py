"""``tortoise visual``: train, evaluate and apply the visual terrain classifier by hand.

This is the paper's "manually trained classifier": hand-labelled images (or a traverse log's
label images, depth and poses) train one SVM per mode; patches are classified by naive-Bayes
fusion of the modes. See ``docs/visual.md``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

NAME = "visual"
HELP = "train, evaluate and apply the visual (colour/texture/geometry) terrain classifier"
DESCRIPTION = (
    "Manually trained visual classifier: `train` from labelled images or a traverse log, "
    "`evaluate` per-patch accuracy and ROC AUC on labelled images, `predict` class maps."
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


def _add_patch_rule(p, defaults_from_model: bool):
    d = None if defaults_from_model else 0.5
    suffix = " (default: the model's)" if defaults_from_model else ""
    p.add_argument("--min-labelled", type=float, default=d,
                   help="a patch is labelled when at least this fraction of its pixels is" + suffix)
    p.add_argument("--min-purity", type=float, default=d,
                   help="...and its majority class holds at least this fraction of them" + suffix)


def add_arguments(parser):
    sub = parser.add_subparsers(dest="visual_command", metavar="ACTION", required=True)
    t = sub.add_parser("train", formatter_class=argparse.ArgumentDefaultsHelpFormatter, help="train a visual classifier from labelled images or a traverse log")
    t.add_argument("--images", type=Path, help="folder of images (colour or grayscale)")
    t.add_argument("--labels", type=Path, help="folder of label images (same stems; value i = i-th class)")
    t.add_argument("--log", type=Path, help="traverse log folder instead of --images/--labels")
    t.add_argument("--frames", help="frames of --log to train on: 'all' or indices and inclusive ranges like 0,4,10-20,30-90:5 (default all labelled)")
    t.add_argument("--classes", help="comma-separated class names (index order); default: the log's terrain names")
    t.add_argument("--ignore", type=int, default=255, help="label value meaning unlabelled")
    t.add_argument("--modes", default=None,
                   help="comma-separated modes among colour,texture,geometry,intensity,patch_texture (default: colour,texture,geometry "
                        "for colour images; texture,intensity for grayscale images without depth)")
    t.add_argument("--patch-px", type=int, default=32, help="side of the square tiles used as patches when there is no depth")
    t.add_argument("--cell-m", type=float, default=0.2, help="side of the ground cells used as patches with depth (m)")
    t.add_argument("--samples-per-class", type=int, default=400, help="training samples per class and mode")
    t.add_argument("--kernel", choices=("poly", "linear"), default="poly",
                   help="SVM kernel of the pixel modes (poly = degree 2; both compile to per-pixel algebra)")
    t.add_argument("--C", type=float, default=1.0, help="SVM soft-margin penalty of the pixel modes")
    t.add_argument("--patch-kernel", choices=("poly", "linear", "rbf"), default="poly",
                   help="SVM kernel of the patch modes (geometry, patch_texture)")
    t.add_argument("--patch-C", type=float, default=1.0, help="SVM soft-margin penalty of the patch modes")
    t.add_argument("--pixel-rule", choices=("patch", "pixel"), default="patch",
                   help="sample training pixels from labelled patches of their own class (patch) or any labelled pixel")
    t.add_argument("--prior", choices=("uniform", "train"), default="uniform",
                   help="class prior of the naive-Bayes fusion: uniform (the paper) or the training patches' class frequencies")
    t.add_argument("--texture-scales", default="2,4,8", help="Haar scales (px, even)")
    t.add_argument("--texture-windows", default="7,9,11",
                   help="averaging windows (px) of the Haar magnitudes, one per scale")
    t.add_argument("--intensity-windows", default="15",
                   help="windows (px) of the intensity mode's local mean and standard deviation")
    t.add_argument("--patch-lbp-radii", default="none",
                   help="patch_texture: add uniform local-binary-pattern histograms per patch at these radii "
                        "(px, 8 R points each; 1,2,3 on AI4Mars) or none")
    t.add_argument("--patch-context-px", type=int, default=0,
                   help="patch_texture: add the same statistics and LBP histograms over a square of this side "
                        "(px) centred on every pixel of the patch, i.e. its surroundings (128 on AI4Mars); 0: none")
    t.add_argument("--neighbour-weight", type=float, default=0.0,
                   help="spatial smoothing: each patch's summed log-likelihood gains this weight times the mean "
                        "of those of the patches touching it, before the prior; 0: independent patches (the paper)")
    t.add_argument("--prior-weight", type=float, default=1.0,
                   help="exponent of the --prior train class frequencies (1 = plain naive Bayes; >1 leans harder on "
                        "the frequent classes: higher accuracy, lower balanced accuracy)")
    t.add_argument("--seed", type=int, default=0, help="seed of sampling and of LIBSVM's probability CV")
    t.add_argument("--out", type=Path, required=True, help="model file to write")
    _add_patch_rule(t, defaults_from_model=False)
    _add_split(t)

    e = sub.add_parser("evaluate", formatter_class=argparse.ArgumentDefaultsHelpFormatter, help="per-patch accuracy, balanced accuracy and ROC AUC on labelled images")
    e.add_argument("--model", type=Path, required=True, help="model file written by `tortoise visual train`")
    e.add_argument("--images", type=Path, help="folder of images")
    e.add_argument("--labels", type=Path, help="folder of label images (same stems)")
    e.add_argument("--log", type=Path, help="traverse log instead of --images/--labels (patches = ground cells)")
    e.add_argument("--frames", help="frames of --log: 'all' or indices and inclusive ranges like 0,4,10-20,30-90:5 (default all labelled)")
    e.add_argument("--cell-m", type=float, default=None, help="ground cell side for --log (default: the model's)")
    e.add_argument("--ignore", type=int, default=255, help="label value meaning unlabelled")
    e.add_argument("--patch-px", type=int, default=None, help="tile side in px (default: the model's)")
    e.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    e.add_argument("--plots", type=Path, help="folder for ROC and confusion PNGs")
    _add_patch_rule(e, defaults_from_model=True)
    _add_split(e)

    p = sub.add_parser("predict", formatter_class=argparse.ArgumentDefaultsHelpFormatter, help="write per-image class maps (STEM.png) and probabilities (STEM.npy)")
    p.add_argument("--model", type=Path, required=True, help="model file written by `tortoise visual train`")
    p.add_argument("--images", type=Path, required=True, help="folder of images")
    p.add_argument("--patch-px", type=int, default=None, help="tile side in px (default: the model's)")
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


def haar_patch_statistics(gray, patch_index, n_patches, levels=3):
    """Baseline features per tile: mean and std of intensity and of |detail| of a 3-level
    ``pywt.wavedec2`` Haar decomposition of each tile (tiles must be square, 2**levels | side)."""
    import pywt

    # every tile's bounding box in one pass over the pixels (not one search of the image per tile)
    height, width = patch_index.shape
    flat = patch_index.reshape(-1)
    inside = flat >= 0
    ys, xs = np.divmod(np.flatnonzero(inside), width)
    tiles = flat[inside]
    y0, x0 = np.full(n_patches, height), np.full(n_patches, width)
    y1, x1 = np.full(n_patches, -1), np.full(n_patches, -1)
    np.minimum.at(y0, tiles, ys)
    np.minimum.at(x0, tiles, xs)
    np.maximum.at(y1, tiles, ys)
    np.maximum.at(x1, tiles, xs)
    feats = np.zeros((n_patches, 2 + 6 * levels))
    for p in range(n_patches):
        tile = gray[y0[p]:y1[p] + 1, x0[p]:x1[p] + 1]
        coeffs = pywt.wavedec2(tile, "haar", level=levels)
        row = [tile.mean(), tile.std()]
        for detail in coeffs[1:]:
            for c in detail:
                row += [np.abs(c).mean(), np.abs(c).std()]
        feats[p] = row
    return feats


def _baseline(args) -> int:
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    from classifiers.texture import gray_intensity
    from replay.datasets import visual as vd
    from replay.evaluation.metrics import classification_metrics

    classes = [c.strip() for c in args.classes.split(",") if c.strip()]
    all_items = vd.find_images(args.images, args.labels)
    data = {}
    for part in ("train", "test"):
        X, y = [], []
        for it in tqdm(split_items(all_items, part, args.split_fraction, args.split_seed), desc=part, disable=None,
                       file=sys.stderr, leave=False):
            ps = vd.image_patches(it, len(classes), args.patch_px, args.ignore, args.min_labelled, args.min_purity)
            f = haar_patch_statistics(gray_intensity(ps.image_rgb), ps.patch_index, ps.n_patches)
            ok = ps.patch_label >= 0
            X.append(f[ok])
            y.append(ps.patch_label[ok])
        data[part] = (np.concatenate(X), np.concatenate(y))
    X, y = data["train"]
    rng = np.random.default_rng(args.seed)
    if y.size > args.max_train_patches:
        keep = np.sort(rng.choice(y.size, args.max_train_patches, replace=False))
        X, y = X[keep], y[keep]
    scaler = StandardScaler().fit(X)
    svc = SVC(kernel="rbf", C=1.0, gamma="scale", decision_function_shape="ovr").fit(scaler.transform(X), y)
    Xt, yt = data["test"]
    scores = svc.decision_function(scaler.transform(Xt))
    if scores.ndim == 1:
        scores = np.column_stack([-scores, scores])
    full = np.full((yt.size, len(classes)), -1e9)
    full[:, svc.classes_] = scores
    proba = np.exp(full - full.max(axis=1, keepdims=True))
    proba /= proba.sum(axis=1, keepdims=True)  # softmax of the OvR scores: same argmax and per-class ranking
    m = classification_metrics(yt, proba, classes, predicted_idx=svc.predict(scaler.transform(Xt)))
    result = {"n_train_patches": int(y.size), "n_patches": int(yt.size), "classes": classes,
              "patch_accuracy": m["accuracy"], "balanced_accuracy": m["balanced_accuracy"], "roc_auc": m["roc_auc"]}
    if args.json:
        print(json.dumps(result, sort_keys=True))
    else:
        print(f"baseline (Haar statistics + RBF SVC) on {yt.size} test patches, trained on {y.size}")
        print(f"patch accuracy     {m['accuracy']:.4f}")
        print(f"balanced accuracy  {m['balanced_accuracy']:.4f}")
        for c in classes:
            auc = m["roc_auc"][c]
            print(f"ROC AUC {c:12s} {'-' if auc is None else f'{auc:.4f}'}")
    return 0


def split_items(items, split: str, fraction: float, seed: int, option: str = "--split-fraction", fold: int = 0,
                order: str = "random"):
    """A seeded split by image: a permutation of the stems (sorted), or with ``order="name"`` the
    sorted stems themselves; with n_test = round(fraction * n), fold F's test side is positions
    F*n_test .. (F+1)*n_test-1 of that order (fold 0: the first)."""
    if split == "all":
        return items
    if not 0 < fraction < 1:
        raise ValueError(f"{option} must be in (0, 1); got {fraction}")
    if order not in ("random", "name"):
        raise ValueError(f"--split-order must be 'random' or 'name'; got {order!r}")
    order = np.random.default_rng(seed).permutation(len(items)) if order == "random" else np.arange(len(items))
    n_test = int(round(fraction * len(items)))
    if fold < 0 or (fold + 1) * n_test > len(items):
        raise ValueError(f"--split-fold {fold}: with {option} {fraction} of {len(items)} images there are folds "
                         f"0..{max(len(items) // max(n_test, 1) - 1, 0)}")
    test = set(order[fold * n_test:(fold + 1) * n_test].tolist())
    return [it for i, it in enumerate(items) if (i in test) == (split == "test")]


_FRAME_RANGE = re.compile(r"^(\d+)(?:-(\d+)(?::(\d+))?)?$")


def _parse_frames(text, available):
    """Frame indices from 'all' or a list like 0,4,10-20,30-90:5 (ranges inclusive, optional step)."""
    if text is None or text == "all":
        return list(available)
    chosen = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        m = _FRAME_RANGE.match(part)
        if m is None or (m.group(3) is not None and int(m.group(3)) < 1):
            raise ValueError(f"--frames: {part!r} is not an index, a range A-B or a range with a step A-B:S")
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) is not None else a
        if b < a:
            raise ValueError(f"--frames: range {part!r} ends before it starts")
        chosen.extend(range(a, b + 1, int(m.group(3) or 1)))
    chosen = list(dict.fromkeys(chosen))
    missing = sorted(set(chosen) - set(available))
    if missing:
        raise ValueError(f"--frames: frame(s) {missing[:5]} are not labelled frames of the log")
    return chosen


def _train(args) -> int:
    from classifiers.geometry import ray_planes
    from classifiers.visual import VisualClassifier
    from replay.datasets import visual as vd

    if (args.log is None) == (args.images is None):
        raise ValueError("give either --images and --labels, or --log")
    if args.log is not None:
        _refuse_split_with_log(args)
        from replay.log.reader import TraverseLog

        log = TraverseLog.open(args.log)
        classes = [c.strip() for c in args.classes.split(",")] if args.classes else list(log.terrain_names)
        if classes != list(log.terrain_names):
            raise ValueError(f"--classes {classes} differ from the log's terrain names {list(log.terrain_names)}")
        labelled = [r.index for r in log.frames if r.labels]
        frames = _parse_frames(args.frames, labelled)
        if not frames:
            raise ValueError(f"{args.log}: no labelled frames to train on")
        modes = tuple((args.modes or "colour,texture,geometry").split(","))

        rays = ray_planes(log.camera.rays_camera())  # the same for every frame

        def patch_sets():
            for i in tqdm(frames, desc="frames", disable=None, file=sys.stderr, leave=False):
                yield vd.log_frame_patches(log, i, args.cell_m, args.min_labelled, args.min_purity, rays_camera=rays)

        source = {"log": str(args.log), "frames": frames}
    else:
        if args.labels is None or args.classes is None:
            raise ValueError("--images needs --labels and --classes")
        classes = [c.strip() for c in args.classes.split(",") if c.strip()]
        items = _select(vd.find_images(args.images, args.labels), args)
        if not items:
            raise ValueError(f"{args.images}: no images in the '{args.split}' split")
        first, gray = vd.read_image(items[0].image_path)
        modes = tuple((args.modes or ("texture,intensity" if gray else "colour,texture")).split(","))
        if "geometry" in modes:
            raise ValueError("geometry mode needs depth: train from a traverse log (--log) or drop geometry from --modes")

        def patch_sets():
            for it in tqdm(items, desc="images", disable=None, file=sys.stderr, leave=False):
                yield vd.image_patches(it, len(classes), args.patch_px, args.ignore, args.min_labelled, args.min_purity)

        source = {"images": str(args.images), "labels": str(args.labels), "n_images": len(items), "split": args.split,
                  "split_fraction": args.split_fraction, "split_seed": args.split_seed, "split_fold": args.split_fold,
                  "split_order": args.split_order, "inner_split": args.inner_split,
                  "inner_fraction": args.inner_fraction, "inner_seed": args.inner_seed}
    feature_params = {"texture_scales_px": _ints(args.texture_scales, "--texture-scales"),
                      "texture_windows_px": _ints(args.texture_windows, "--texture-windows"),
                      "intensity_window_px": _ints(args.intensity_windows, "--intensity-windows"),
                      "lbp_radii_px": (() if args.patch_lbp_radii.strip().lower() in ("", "none")
                                       else _ints(args.patch_lbp_radii, "--patch-lbp-radii")),
                      "context_px": args.patch_context_px}
    if args.patch_context_px < 0:
        raise ValueError(f"--patch-context-px must be >= 0 (0 = no context); got {args.patch_context_px}")
    if not (np.isfinite(args.neighbour_weight) and args.neighbour_weight >= 0):
        raise ValueError(f"--neighbour-weight must be a finite number >= 0; got {args.neighbour_weight}")
    if (feature_params["lbp_radii_px"] or args.patch_context_px) and "patch_texture" not in modes:
        raise ValueError("--patch-lbp-radii and --patch-context-px shape the patch_texture mode; add patch_texture to --modes")
    if len(feature_params["texture_windows_px"]) != len(feature_params["texture_scales_px"]):
        raise ValueError(f"--texture-windows needs one size per --texture-scales; got {args.texture_windows!r} "
                         f"for scales {args.texture_scales!r}")
    samples, counts = vd.sample_training_data(patch_sets, len(classes), modes, args.samples_per_class, args.seed,
                                              feature_params=feature_params, pixel_rule=args.pixel_rule,
                                              return_patch_counts=True)
    prior = None
    if args.prior == "train":
        prior = (counts + 1.0) / (counts.sum() + len(classes))  # add-one: no class has prior 0
        prior = prior**args.prior_weight
        prior /= prior.sum()
    from classifiers.visual import PIXEL_MODES

    kernel = {m: (args.kernel if m in PIXEL_MODES else args.patch_kernel) for m in modes}
    C = {m: (args.C if m in PIXEL_MODES else args.patch_C) for m in modes}
    model = VisualClassifier(classes, modes=modes, kernel=kernel, C=C, class_prior=prior,
                             feature_params=feature_params, neighbour_weight=args.neighbour_weight,
                             random_state=args.seed)
    model.fit(samples)
    model.training_info_ = {
        "source": source, "patch_px": args.patch_px, "cell_m": args.cell_m, "min_labelled": args.min_labelled,
        "min_purity": args.min_purity, "ignore": args.ignore, "samples_per_class": args.samples_per_class,
        "pixel_rule": args.pixel_rule, "prior": args.prior,
        "prior_weight": args.prior_weight, "neighbour_weight": args.neighbour_weight,
        "feature_params": {k: (list(v) if isinstance(v, tuple) else v) for k, v in feature_params.items()},
    }
    model.save(args.out)
    counts = ", ".join(f"{m}: {sum(c.values())}" for m, c in model.n_samples_.items())
    print(f"trained modes {', '.join(model.trained_modes_)} on {counts} samples; wrote {args.out}")
    return 0


def _ints(text, option):
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"{option}: expected comma-separated integers; got {text!r}") from None
    if not values or min(values) < 1:
        raise ValueError(f"{option}: expected positive integers; got {text!r}")
    return values


def _evaluate(args) -> int:
    from classifiers.geometry import ray_planes
    from replay.datasets import visual as vd
    from classifiers.visual import VisualClassifier
    from replay.evaluation.metrics import classification_metrics, save_confusion_png, save_roc_png

    model = VisualClassifier.load(args.model)
    info = model.training_info_
    classes = list(model.classes_)
    patch_px = args.patch_px or info.get("patch_px", 32)
    min_lab = args.min_labelled if args.min_labelled is not None else info.get("min_labelled", 0.5)
    min_pur = args.min_purity if args.min_purity is not None else info.get("min_purity", 0.5)
    if (args.log is None) == (args.images is None) or (args.images is not None and args.labels is None):
        raise ValueError("give either --images and --labels, or --log")
    if args.log is not None:
        _refuse_split_with_log(args)
        from replay.log.reader import TraverseLog

        log = TraverseLog.open(args.log)
        if list(log.terrain_names) != classes:
            raise ValueError(f"{args.log}: terrain names {list(log.terrain_names)} differ from the model's classes {classes}")
        frames = _parse_frames(args.frames, [r.index for r in log.frames if r.labels])
        cell_m = args.cell_m or info.get("cell_m", 0.2)
        rays = ray_planes(log.camera.rays_camera())  # the same for every frame
        sources = [(f"frame {i}", lambda i=i: vd.log_frame_patches(log, i, cell_m, min_lab, min_pur, rays_camera=rays))
                   for i in frames]
        n_items = len(frames)
    else:
        items = _select(vd.find_images(args.images, args.labels), args)
        if not items:
            raise ValueError(f"{args.images}: no images in the '{args.split}' split")
        sources = [(str(it.image_path), lambda it=it: vd.image_patches(it, len(classes), patch_px, args.ignore, min_lab, min_pur))
                   for it in items]
        n_items = len(items)
    y_true, fused, per_mode = [], [], {m: [] for m in model.trained_modes_}
    for name, load in tqdm(sources, desc="images", disable=None, file=sys.stderr, leave=False):
        ps = load()
        if "colour" in model.trained_modes_ and ps.grayscale:
            raise ValueError(f"{name}: grayscale image, but the model uses the colour mode")
        proba, modes = model.predict_image(ps.image_rgb, ps.patch_index, ps.n_patches, return_modes=True,
                                           geometry_features=ps.geometry_features)
        ok = (ps.patch_label >= 0) & np.isfinite(proba).all(axis=1)
        y_true.append(ps.patch_label[ok])
        fused.append(proba[ok])
        for m in per_mode:
            per_mode[m].append(modes[m][ok] if m in modes else np.full((int(ok.sum()), len(classes)), np.nan))
    y = np.concatenate(y_true)
    if y.size == 0:
        raise ValueError("no labelled patches to evaluate (check --labels, --min-labelled, --min-purity)")
    P = np.concatenate(fused)
    metrics = classification_metrics(y, P, classes)
    mode_auc, mode_acc = {}, {}
    for m, v in per_mode.items():
        pm = np.concatenate(v)
        seen = np.isfinite(pm).all(axis=1)  # geometry is missing for cells with too few points
        if seen.any():
            mode_auc[m] = classification_metrics(y[seen], pm[seen], classes)["roc_auc"]
            mode_acc[m] = float((pm[seen].argmax(axis=1) == y[seen]).mean())
    result = {
        "model": str(args.model), "n_images": n_items, "n_patches": int(y.size), "patch_px": patch_px,
        "classes": classes, "patch_accuracy": metrics["accuracy"], "balanced_accuracy": metrics["balanced_accuracy"],
        "roc_auc": metrics["roc_auc"], "confusion": metrics["confusion"],
        "class_counts": {c: int((y == i).sum()) for i, c in enumerate(classes)},
        "modes": list(model.trained_modes_), "mode_patch_accuracy": mode_acc, "mode_roc_auc": mode_auc,
    }
    if args.plots:
        args.plots.mkdir(parents=True, exist_ok=True)
        save_roc_png(y, P, classes, args.plots / "roc_fused.png", title="Visual classifier, fused (per patch)")
        save_confusion_png(metrics["confusion"], classes, args.plots / "confusion_fused.png")
        for m, v in per_mode.items():
            pm = np.concatenate(v)
            seen = np.isfinite(pm).all(axis=1)
            if seen.any():
                save_roc_png(y[seen], pm[seen], classes, args.plots / f"roc_{m}.png", title=f"Visual classifier, {m} mode")
        result["plots"] = str(args.plots)
    if args.json:
        print(json.dumps(result, sort_keys=True))
        return 0
    what = "ground cells" if args.log is not None else f"{patch_px} px tiles"
    print(f"{result['n_patches']} labelled patches in {n_items} images ({what}), modes {', '.join(result['modes'])}")
    print(f"patch accuracy     {result['patch_accuracy']:.4f}")
    print(f"balanced accuracy  {result['balanced_accuracy']:.4f}")
    for c in classes:
        auc = result["roc_auc"][c]
        per = "  ".join(f"{m} {mode_auc[m][c]:.3f}" if mode_auc[m][c] is not None else f"{m} -" for m in mode_auc)
        print(f"ROC AUC {c:12s} {'-' if auc is None else f'{auc:.4f}'}   ({per}; n={result['class_counts'][c]})")
    return 0


def _predict(args) -> int:
    import cv2

    from classifiers.persistence import atomic_path
    from classifiers.visual import VisualClassifier
    from replay.datasets import visual as vd

    if Path(args.out).resolve() == Path(args.images).resolve():
        raise ValueError(f"--out {args.out} is the --images folder: predictions would replace the images; choose another folder")
    model = VisualClassifier.load(args.model)
    patch_px = args.patch_px or model.training_info_.get("patch_px", 32)
    items = vd.find_images(args.images, None, require_labels=False)
    args.out.mkdir(parents=True, exist_ok=True)
    for it in tqdm(items, desc="images", disable=None, file=sys.stderr, leave=False):
        ps = vd.image_patches(it, len(model.classes_), patch_px)
        if "colour" in model.trained_modes_ and ps.grayscale:
            raise ValueError(f"{it.image_path}: grayscale image, but the model uses the colour mode")
        proba = model.predict_image(ps.image_rgb, ps.patch_index, ps.n_patches)
        ok = np.isfinite(proba).all(axis=1)
        patch_class = np.where(ok, np.nan_to_num(proba).argmax(axis=1), 255).astype(np.uint8)
        idx = ps.patch_index
        class_map = np.where(idx >= 0, patch_class[np.maximum(idx, 0)], 255).astype(np.uint8)
        pixel_proba = np.where((idx >= 0)[..., None], proba[np.maximum(idx, 0)], np.nan).astype(np.float32)
        with atomic_path(args.out / f"{it.stem}.png") as tmp:
            if not cv2.imwrite(str(tmp), class_map):
                raise OSError(f"{args.out / (it.stem + '.png')}: could not write")
        with atomic_path(args.out / f"{it.stem}.npy") as tmp:
            with open(tmp, "wb") as f:
                np.save(f, pixel_proba)
    print(f"wrote {len(items)} class maps (STEM.png, 255 = no prediction) and probabilities (STEM.npy, H x W x "
          f"{len(model.classes_)}: {', '.join(model.classes_)}) to {args.out}")
    return 0


def run(args) -> int:
    return {"train": _train, "evaluate": _evaluate, "predict": _predict, "baseline": _baseline}[args.visual_command](args)
