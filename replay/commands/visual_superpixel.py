"""The superpixel GBDT half of ``tortoise visual`` (``train --method superpixel-gbdt``; ``evaluate`` and
``predict`` with a superpixel model file). Not a subcommand of its own: :mod:`replay.commands.visual`
adds these options to ``train`` and hands a superpixel model here. Only parsing, library calls and
printing: the data are :mod:`replay.datasets.superpixel`, the choice by cross-validation and the
scores :mod:`replay.evaluation.superpixel`, the classifier :mod:`classifiers.superpixel_gbdt`.
See ``docs/superpixel.md``.
"""

from __future__ import annotations

import json
from pathlib import Path

METHODS = ("svm", "superpixel-gbdt")
# train options of the SVM method (default None = "the preset's"): refused with --method superpixel-gbdt
_SVM_ONLY = ("modes", "patch_px", "samples_per_class", "kernel", "C", "patch_kernel", "patch_C", "pixel_rule", "prior",
             "texture_scales", "texture_windows", "intensity_windows", "patch_lbp_radii", "patch_context_px",
             "neighbour_weight", "prior_weight")

__all__ = ["METHODS", "add_train_arguments", "refuse_gbdt_options", "is_superpixel_model", "train", "evaluate", "predict"]


def add_train_arguments(t) -> None:
    """``--method`` and the superpixel-gbdt options of ``tortoise visual train``."""
    t.add_argument("--method", choices=METHODS, default="svm",
                   help="svm: one SVM per mode, fused by naive Bayes (the self-supervised paper); superpixel-gbdt: "
                        "SLIC superpixels, L*a*b* + GLCM features, gradient-boosted trees (the slip paper; "
                        "docs/superpixel.md). Options below marked [gbdt] apply to it; lists of values are "
                        "candidates chosen by grouped cross-validation inside the training images")
    g = t.add_argument_group("superpixel-gbdt options")
    g.add_argument("--superpixel-modes", default=None,
                   help="[gbdt] features among lab,glcm,intensity (default: lab,glcm for colour images, "
                        "glcm,intensity for grayscale ones)")
    g.add_argument("--n-segments", default="200", help="[gbdt] SLIC superpixels per image (comma list: candidates)")
    g.add_argument("--compactness", type=float, default=10.0, help="[gbdt] SLIC compactness (L*a*b* units)")
    g.add_argument("--glcm-levels", type=int, default=32, help="[gbdt] gray levels of the co-occurrence matrix")
    g.add_argument("--glcm-distances", default="1",
                   help="[gbdt] co-occurrence distances in px, e.g. 1,2,4; candidates separated by '/': 1/1,2,4")
    g.add_argument("--max-iter", default="100", help="[gbdt] boosting iterations (comma list: candidates)")
    g.add_argument("--learning-rate", default="0.1", help="[gbdt] boosting learning rate (comma list: candidates)")
    g.add_argument("--max-leaf-nodes", type=int, default=31, help="[gbdt] leaves per tree")
    g.add_argument("--min-samples-leaf", type=int, default=20, help="[gbdt] samples per leaf at least")
    g.add_argument("--class-weight", choices=("none", "balanced"), default="none",
                   help="[gbdt] balanced: weight superpixels by inverse class frequency")
    g.add_argument("--cv-folds", type=int, default=6, help="[gbdt] folds of the grouped stratified cross-validation "
                                                           "that chooses among candidates (the paper's K = 6)")
    g.add_argument("--cv-criterion", choices=("accuracy", "balanced", "pixel"), default="accuracy",
                   help="[gbdt] what the cross-validation maximises: accuracy or balanced accuracy per superpixel, or "
                        "pixel accuracy (superpixels weighted by their pixels: compares --n-segments on the same pixels)")
    g.add_argument("--cv-max-samples", type=int, default=30000,
                   help="[gbdt] superpixels (seeded subsample) used by the cross-validation; 0: all")
    g.add_argument("--max-train-samples", type=int, default=0,
                   help="[gbdt] superpixels (seeded subsample) the final model is trained on; 0: all")
    g.add_argument("--roi-m", default="0.6,2.6,-1.0,1.0",
                   help="[gbdt] with --log: top-view region x_min,x_max,y_min,y_max in metres (levelled body frame)")
    g.add_argument("--top-view-res-m", type=float, default=0.01, help="[gbdt] with --log: top-view metres per pixel")
    g.add_argument("--plots", type=Path, default=None,
                   help="[gbdt] folder for the slip paper's Fig. 11 on the training side: cv_confusion.png "
                        "(normalised, out-of-fold) and learning_curve.png (costs two more cross-validations)")


def is_superpixel_model(path) -> bool:
    from classifiers.superpixel_gbdt import is_model_file

    return is_model_file(path)


def _list(text, cast, option):
    try:
        values = [cast(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{option}: expected comma-separated numbers; got {text!r}") from None
    if not values:
        raise ValueError(f"{option}: expected at least one value; got {text!r}")
    return values


def _distances(text):
    out = []
    for part in str(text).split("/"):
        d = tuple(_list(part, int, "--glcm-distances"))
        if min(d) < 1:
            raise ValueError(f"--glcm-distances: distances must be positive integers (px); got {text!r}")
        out.append(d)
    return out


def _roi(text):
    roi = _list(text, float, "--roi-m")
    if len(roi) != 4:
        raise ValueError(f"--roi-m: expected x_min,x_max,y_min,y_max; got {text!r}")
    return tuple(roi)


def refuse_gbdt_options(args) -> None:
    """With ``--method svm``, a [gbdt] option given (not at its default) would be ignored: refuse it."""
    defaults = {"superpixel_modes": None, "n_segments": "200", "compactness": 10.0, "glcm_levels": 32,
                "glcm_distances": "1", "max_iter": "100", "learning_rate": "0.1", "max_leaf_nodes": 31,
                "min_samples_leaf": 20, "class_weight": "none", "cv_folds": 6, "cv_criterion": "accuracy",
                "cv_max_samples": 30000, "max_train_samples": 0, "roi_m": "0.6,2.6,-1.0,1.0",
                "top_view_res_m": 0.01, "plots": None}
    given = ["--" + k.replace("_", "-") for k, d in defaults.items() if getattr(args, k, d) != d]
    if given:
        raise ValueError(f"{', '.join(given)} apply to --method superpixel-gbdt; the SVM method (the default) ignores them")


def _refuse_svm_options(args):
    given = ["--" + k.replace("_", "-") for k in _SVM_ONLY if getattr(args, k, None) is not None]
    if getattr(args, "preset", "auto") != "auto":
        given.append("--preset")
    if getattr(args, "decision", "accuracy") != "accuracy":
        given.append("--decision")
    if given:
        raise ValueError(f"{', '.join(given)} set the SVM method; with --method superpixel-gbdt use the [gbdt] options")


def train(args, select) -> int:
    """``tortoise visual train --method superpixel-gbdt``; ``select(items, args)`` applies the --split options."""
    import numpy as np

    from classifiers.superpixel_gbdt import SuperpixelGBDT
    from classifiers.superpixels import check_modes, default_modes
    from replay.datasets import superpixel as sd
    from replay.datasets.splits import parse_frames
    from replay.evaluation import superpixel as se

    _refuse_svm_options(args)
    if (args.log is None) == (args.images is None):
        raise ValueError("give either --images and --labels, or --log")
    n_segments = _list(args.n_segments, int, "--n-segments")
    distances = _distances(args.glcm_distances)
    max_iter = _list(args.max_iter, int, "--max-iter")
    rates = _list(args.learning_rate, float, "--learning-rate")
    roi = _roi(args.roi_m)
    if args.log is not None:
        from replay.log.reader import TraverseLog

        log = TraverseLog.open(args.log)
        classes = [c.strip() for c in args.classes.split(",")] if args.classes else list(log.terrain_names)
        if classes != list(log.terrain_names):
            raise ValueError(f"--classes {classes} differ from the log's terrain names {list(log.terrain_names)}")
        frames = parse_frames(args.frames, [r.index for r in log.frames if r.labels])
        if not frames:
            raise ValueError(f"{args.log}: no labelled frames to train on")
        colour = not sd.is_grayscale(np.asarray(log.frame(frames[0]).colour_rgb))

        def make_samples(m):
            return sd.log_samples(m, log, frames, len(classes), roi, args.top_view_res_m)

        source = {"log": str(args.log), "frames": frames, "roi_m": list(roi), "resolution_m_px": args.top_view_res_m}
    else:
        if args.labels is None or args.classes is None:
            raise ValueError("--images needs --labels and --classes")
        classes = [c.strip() for c in args.classes.split(",") if c.strip()]
        items = select(sd.find_images(args.images, args.labels), args)
        if not items:
            raise ValueError(f"{args.images}: no images in the '{args.split}' split")
        _, gray = sd.read_image(items[0].image_path)
        colour = not gray

        def make_samples(m):
            return sd.image_samples(m, items, len(classes), args.ignore)

        source = {"images": str(args.images), "labels": str(args.labels), "n_images": len(items)}
        source.update({k: getattr(args, k) for k in ("split", "split_fraction", "split_seed", "split_fold", "split_order",
                                                     "inner_split", "inner_fraction", "inner_seed")})
    modes = check_modes(args.superpixel_modes) if args.superpixel_modes else default_modes(colour)
    if "lab" in modes and not colour:
        raise ValueError("--superpixel-modes lab needs colour images; the training images are grayscale "
                         "(use glcm,intensity)")
    model = SuperpixelGBDT(classes=classes, modes=modes, n_segments=n_segments[0], compactness=args.compactness,
                           glcm_levels=args.glcm_levels, glcm_distances_px=distances[0], learning_rate=rates[0],
                           max_iter=max_iter[0], max_leaf_nodes=args.max_leaf_nodes,
                           min_samples_leaf=args.min_samples_leaf,
                           class_weight=None if args.class_weight == "none" else "balanced", random_state=args.seed)
    grid = {k: v for k, v in (("n_segments", n_segments), ("glcm_distances_px", distances), ("learning_rate", rates),
                              ("max_iter", max_iter)) if len(v) > 1}
    fitted, report = se.choose_and_fit(model, make_samples, grid, n_splits=args.cv_folds, seed=args.seed,
                                       max_cv_samples=args.cv_max_samples or None,
                                       max_train_samples=args.max_train_samples or None, criterion=args.cv_criterion)
    if args.plots is not None:
        samples = make_samples(fitted)
        rng = np.random.default_rng(args.seed)
        rows = np.arange(samples.y.size)
        if args.cv_max_samples and rows.size > args.cv_max_samples:
            rows = np.sort(rng.choice(rows.size, size=args.cv_max_samples, replace=False))
        X, y, g = samples.X[rows], samples.y[rows], samples.groups[rows]
        cv = se.cross_validate(fitted, X, y, groups=g, n_splits=args.cv_folds, seed=args.seed)
        curve = se.learning_curve(fitted, X, y, groups=g, n_splits=args.cv_folds, seed=args.seed)
        args.plots.mkdir(parents=True, exist_ok=True)
        se.save_normalised_confusion_png(cv["confusion_normalised"], classes, args.plots / "cv_confusion.png",
                                         title=f"Superpixel GBDT, {cv['n_splits']}-fold CV by image (rows: true)")
        se.save_learning_curve_png(curve, args.plots / "learning_curve.png")
        report["fig11"] = {"cv_accuracy": cv["accuracy"], "cv_balanced_accuracy": cv["balanced_accuracy"],
                           "cv_confusion_normalised": np.round(cv["confusion_normalised"], 4).tolist(),
                           "learning_curve": curve, "n_samples": int(y.size)}
    fitted.training_info_ = {"source": source, "selection": report, "ignore": args.ignore, "seed": args.seed}
    fitted.save(args.out)
    chosen = ", ".join(f"{k} {v}" for k, v in report["chosen"].items()) or "as given"
    print(f"trained superpixel GBDT ({', '.join(fitted.modes_)}; {fitted.n_iter_} iterations, settings {chosen}) on "
          f"{report['n_train_samples']} superpixels of {report['n_images']} images; wrote {args.out}")
    for c in report["candidates"]:
        pix = (f", pixel {c['cv_pixel_accuracy_mean']:.4f} (std {c['cv_pixel_accuracy_std']:.4f})"
               if "cv_pixel_accuracy_mean" in c else "")
        print(f"  CV {c['params']}: accuracy {c['cv_accuracy_mean']:.4f} (std {c['cv_accuracy_std']:.4f}), "
              f"balanced {c['cv_balanced_accuracy_mean']:.4f} (std {c['cv_balanced_accuracy_std']:.4f}){pix}")
    if "fig11" in report:
        print(f"  Fig. 11 on the training side: CV accuracy {report['fig11']['cv_accuracy']:.4f}; plots in {args.plots}")
    return 0


def _flat(result: dict, classes) -> dict:
    """The SVM evaluate's key names where they mean the same (pixel_*, patch_*), plus superpixel_*."""
    out = {"classes": list(classes)}
    for level, prefix in (("pixel", "pixel_"), ("superpixel", "superpixel_"), ("patch", "patch_")):
        r = result.get(level)
        if r is None:
            continue
        out[f"{prefix}accuracy"] = r["accuracy"]
        out[f"{prefix}balanced_accuracy"] = r["balanced_accuracy"]
        out[f"{prefix}recall"] = r["recall"]
        out[f"{prefix}confusion"] = r["confusion"]
        out[f"n_{level}s"] = r["n"]
        out[f"{prefix}class_counts"] = r["class_counts"]
    out["balanced_accuracy"] = out.get("patch_balanced_accuracy")  # per patch, as the SVM's
    out["n_patches"] = out.get("n_patchs")
    out.pop("n_patchs", None)
    out["roc_auc"] = result.get("patch_roc_auc")
    for k in ("n_images", "n_frames", "patch_px", "cell_m", "roi_m", "resolution_m_px"):
        if k in result:
            out[k] = result[k]
    return out


def evaluate(args, select) -> int:
    """``tortoise visual evaluate`` with a superpixel GBDT model file."""
    from classifiers.superpixel_gbdt import SuperpixelGBDT
    from replay.datasets import superpixel as sd
    from replay.evaluation import superpixel as se

    model = SuperpixelGBDT.load(args.model)
    info = model.training_info_
    classes = list(model.classes_)
    min_lab = args.min_labelled if args.min_labelled is not None else 0.5
    min_pur = args.min_purity if args.min_purity is not None else 0.5
    if (args.log is None) == (args.images is None) or (args.images is not None and args.labels is None):
        raise ValueError("give either --images and --labels, or --log")
    if args.log is not None:
        from replay.datasets.splits import parse_frames
        from replay.log.reader import TraverseLog

        log = TraverseLog.open(args.log)
        frames = parse_frames(args.frames, [r.index for r in log.frames if r.labels])
        src = info.get("source", {})
        roi = tuple(src.get("roi_m", sd.DEFAULT_ROI_M))
        res = float(src.get("resolution_m_px", sd.DEFAULT_RESOLUTION_M_PX))
        result = se.evaluate_log(model, log, frames, roi, res, args.cell_m or 0.2)
        what = f"{args.cell_m or 0.2} m top-view ground cells"
        n_items = result["n_frames"]
    else:
        items = select(sd.find_images(args.images, args.labels), args)
        if not items:
            raise ValueError(f"{args.images}: no images in the '{args.split}' split")
        patch_px = args.patch_px or 32
        result = se.evaluate_images(model, items, args.ignore, patch_px, min_lab, min_pur)
        what = f"{patch_px} px tiles"
        n_items = len(items)
    flat = _flat(result, classes)
    flat["model"] = str(args.model)
    flat["method"] = "superpixel-gbdt"
    if args.plots and "patch_y" in result:
        from replay.evaluation.metrics import save_roc_png

        args.plots.mkdir(parents=True, exist_ok=True)
        save_roc_png(result["patch_y"], result["patch_proba"], classes, args.plots / "roc_superpixel_gbdt.png",
                     title="Superpixel GBDT (per patch)")
        import numpy as np

        conf = np.asarray(result["superpixel"]["confusion"], float)
        rows = conf.sum(axis=1, keepdims=True)
        se.save_normalised_confusion_png(np.divide(conf, rows, out=np.full_like(conf, np.nan), where=rows > 0), classes,
                                         args.plots / "confusion_superpixel_gbdt.png",
                                         title="Superpixel GBDT, test superpixels (rows: true)")
        flat["plots"] = str(args.plots)
    if args.json:
        print(json.dumps(flat, sort_keys=True))
        return 0
    print(f"superpixel GBDT on {n_items} images: {flat['n_pixels']} labelled pixels, {flat.get('n_superpixels', 0)} "
          f"labelled superpixels, {flat['n_patches']} labelled patches ({what})")
    for level in ("pixel", "superpixel", "patch"):
        if f"{level}_accuracy" in flat:
            print(f"{level:10s} accuracy {flat[f'{level}_accuracy']:.4f}   balanced accuracy "
                  f"{flat[f'{level}_balanced_accuracy']:.4f}")
    for c in classes:
        rec = "  ".join(f"{lv} {'-' if flat[f'{lv}_recall'][c] is None else format(flat[f'{lv}_recall'][c], '.4f')}"
                        for lv in ("pixel", "superpixel", "patch") if f"{lv}_recall" in flat)
        auc = (flat["roc_auc"] or {}).get(c)
        print(f"{c:12s} recall {rec}   patch ROC AUC {'-' if auc is None else f'{auc:.4f}'}")
    return 0


def predict(args) -> int:
    """``tortoise visual predict`` with a superpixel GBDT model file: the same STEM.png / STEM.npy."""
    from classifiers.superpixel_gbdt import SuperpixelGBDT
    from replay.datasets import superpixel as sd

    if Path(args.out).resolve() == Path(args.images).resolve():
        raise ValueError(f"--out {args.out} is the --images folder: predictions would replace the images; choose another folder")
    model = SuperpixelGBDT.load(args.model)
    items = sd.find_images(args.images, None, require_labels=False)
    n = sd.write_image_predictions(model, items, args.out)
    print(f"wrote {n} class maps (STEM.png, 255 = no prediction) and probabilities (STEM.npy, H x W x "
          f"{len(model.classes_)}: {', '.join(model.classes_)}) to {args.out}")
    return 0
