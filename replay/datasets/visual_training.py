"""Training a visual classifier from labelled images or log frames, as ``tortoise visual train`` does.

:func:`fit_visual` samples training data from patch sets (balanced per class and mode), estimates
the class prior, and fits a :class:`classifiers.visual.VisualClassifier` with the settings of a
preset (:mod:`replay.datasets.presets`) or the command line. :func:`fit_visual_balanced` adds the
class-balanced decision: it holds out part of the training images, fits on the rest, chooses
per-class offsets of the fused log-probabilities on the held-out part
(:func:`replay.evaluation.visual_images.choose_class_offsets`: the balanced pixel accuracy), then
fits on all the training images and folds the offsets into the prior. Nothing of the images a
caller evaluates on is seen.

``settings`` keys: modes (tuple), samples_per_class, kernel, C, patch_kernel, patch_C, pixel_rule,
prior ("uniform"/"train"), prior_weight, neighbour_weight, feature_params (from
:func:`feature_params_from`), and for images patch_px and predict_px (the cells decided:
:mod:`replay.datasets.visual_tiles`).
"""

from __future__ import annotations

import numpy as np

from classifiers.visual import PIXEL_MODES, VisualClassifier
from replay.datasets.splits import split_items
from replay.datasets.visual_tiles import predict_patches
from replay.evaluation.visual_images import ImageScores, balanced_pixel_accuracy, choose_class_offsets

__all__ = ["parse_ints", "feature_params_from", "training_prior", "fit_visual", "fit_visual_balanced",
           "balanced_progress_steps"]


def parse_ints(text, option) -> tuple[int, ...]:
    """Positive integers from 'a,b,c'; ValueError naming ``option`` otherwise."""
    try:
        values = tuple(int(v) for v in str(text).split(",") if v.strip())
    except ValueError:
        raise ValueError(f"{option}: expected comma-separated integers; got {text!r}") from None
    if not values or min(values) < 1:
        raise ValueError(f"{option}: expected positive integers; got {text!r}")
    return values


def feature_params_from(texture_scales, texture_windows, intensity_windows, patch_lbp_radii, patch_context_px,
                        modes) -> dict:
    """The VisualClassifier feature_params of the command's text options, checked."""
    lbp = str(patch_lbp_radii).strip().lower()
    params = {"texture_scales_px": parse_ints(texture_scales, "--texture-scales"),
              "texture_windows_px": parse_ints(texture_windows, "--texture-windows"),
              "intensity_window_px": parse_ints(intensity_windows, "--intensity-windows"),
              "lbp_radii_px": () if lbp in ("", "none") else parse_ints(patch_lbp_radii, "--patch-lbp-radii"),
              "context_px": int(patch_context_px)}
    if params["context_px"] < 0:
        raise ValueError(f"--patch-context-px must be >= 0 (0 = no context); got {patch_context_px}")
    if (params["lbp_radii_px"] or params["context_px"]) and "patch_texture" not in modes:
        raise ValueError("--patch-lbp-radii and --patch-context-px shape the patch_texture mode; add patch_texture to --modes")
    if len(params["texture_windows_px"]) != len(params["texture_scales_px"]):
        raise ValueError(f"--texture-windows needs one size per --texture-scales; got {texture_windows!r} "
                         f"for scales {texture_scales!r}")
    return params


def training_prior(patch_counts, weight: float = 1.0) -> np.ndarray:
    """Class prior from labelled-patch counts: add-one frequencies (no class at 0) raised to
    ``weight`` (1: plain naive Bayes) and normalised."""
    counts = np.asarray(patch_counts, dtype=np.float64)
    prior = (counts + 1.0) / (counts.sum() + counts.size)
    prior = prior ** float(weight)
    return prior / prior.sum()


def _staged(patch_sets, progress):
    """patch_sets (a callable) whose two traversals advance ``progress`` with a stage name and
    the labelled patches (the patch modes' candidate samples) seen so far in that pass."""
    if progress is None:
        return patch_sets
    passes = iter(("train: counting labels", "train: features and samples"))

    def gen():
        progress.set_description(next(passes, "train: images"))
        n_labelled = 0
        for ps in patch_sets():
            yield ps
            if ps.patch_label is not None:
                n_labelled += int(np.count_nonzero(ps.patch_label >= 0))
            progress.set_postfix_str(f"{n_labelled} labelled patches", refresh=False)
            progress.update(1)

    return gen


def fit_visual(classes, patch_sets, settings: dict, seed: int = 0, progress=None,
               class_offsets=None) -> VisualClassifier:
    """Sample, estimate the prior and fit. ``patch_sets`` is a callable returning a fresh
    iterator of ImagePatches (traversed twice); ``progress`` a tqdm bar (advanced once per image
    and pass, then once for the SVM fit: 2 n_images + 1 steps); ``class_offsets`` (k,) multiply the prior by
    ``exp(offsets)`` (the balanced decision)."""
    from replay.datasets import visual as vd

    k = len(classes)
    modes = tuple(settings["modes"])
    samples, counts = vd.sample_training_data(_staged(patch_sets, progress), k, modes,
                                              settings["samples_per_class"], seed,
                                              feature_params=settings["feature_params"],
                                              pixel_rule=settings["pixel_rule"], return_patch_counts=True)
    prior = training_prior(counts, settings["prior_weight"]) if settings["prior"] == "train" else None
    if class_offsets is not None:
        base = np.full(k, 1.0 / k) if prior is None else prior
        prior = base * np.exp(np.asarray(class_offsets, dtype=np.float64) - np.max(class_offsets))
        prior = prior / prior.sum()
    kernel = {m: (settings["kernel"] if m in PIXEL_MODES else settings["patch_kernel"]) for m in modes}
    C = {m: (settings["C"] if m in PIXEL_MODES else settings["patch_C"]) for m in modes}
    model = VisualClassifier(classes, modes=modes, kernel=kernel, C=C, class_prior=prior,
                             feature_params=settings["feature_params"], neighbour_weight=settings["neighbour_weight"],
                             random_state=seed)
    if progress is not None:
        n = sum(len(y) for _, y in samples.values())
        progress.set_description(f"train: fitting SVMs ({', '.join(samples)})")
        progress.set_postfix_str(f"{n} samples", refresh=False)
        progress.refresh()
    model.fit(samples)
    if progress is not None:
        progress.update(1)
    return model


def balanced_progress_steps(n_images: int, validation_fraction: float = 0.25) -> int:
    """Steps of :func:`fit_visual_balanced`'s progress bar for ``n_images`` training images."""
    n_val = int(round(validation_fraction * n_images))
    return 2 * (n_images - n_val) + 1 + n_val + 2 * n_images + 1


def fit_visual_balanced(classes, items, load, settings: dict, seed: int = 0, validation_fraction: float = 0.25,
                        progress=None, load_cells=None) -> tuple[VisualClassifier, dict]:
    """The class-balanced decision (see the module docstring). ``items`` are labelled images,
    ``load(item)`` gives an item's ImagePatches (tiles of ``settings["patch_px"]``),
    ``load_cells(item)`` its ``settings["predict_px"]`` cells when those are finer (the
    validation images are scored as ``predict`` will classify: :mod:`replay.datasets.visual_tiles`). Returns the model fitted on all ``items`` with
    the offsets folded into its prior, and a dict: ``offsets``, ``validation`` (the held-out
    scores with and without the offsets), ``n_fit`` / ``n_validation`` images."""
    fit_items = split_items(items, "train", validation_fraction, seed + 1, option="validation_fraction")
    val_items = split_items(items, "test", validation_fraction, seed + 1, option="validation_fraction")
    if not fit_items or not val_items:
        raise ValueError(f"--decision balanced needs images on both sides of a {validation_fraction} validation split; "
                         f"got {len(items)} image(s)")
    inner = fit_visual(classes, lambda: (load(it) for it in fit_items), settings, seed, progress)
    scores = ImageScores(classes)
    if progress is not None:
        progress.set_description("train: validation images (class offsets)")
    patch_px = settings.get("patch_px")
    predict_px = settings.get("predict_px") or patch_px
    for it in val_items:
        ps = (load_cells or load)(it) if predict_px != patch_px else load(it)
        scores.add(ps, predict_patches(inner, ps, patch_px, predict_px))
        if progress is not None:
            progress.update(1)
    log_p, counts = scores.validation_arrays()
    offsets = choose_class_offsets(log_p, counts)
    info = {"offsets": offsets.tolist(), "n_fit": len(fit_items), "n_validation": len(val_items),
            "validation_balanced_pixel_accuracy": {
                "plain": balanced_pixel_accuracy(log_p, counts, np.zeros(len(classes))),
                "balanced": balanced_pixel_accuracy(log_p, counts, offsets)}}
    model = fit_visual(classes, lambda: (load(it) for it in items), settings, seed, progress, class_offsets=offsets)
    return model, info
