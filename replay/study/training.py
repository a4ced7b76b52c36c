"""Training the study's classifiers from traverse logs, as a researcher would by hand.

- the vibration supervisor from the ground-truth terrain under the wheel of some logs (the paper
  trains it on the data sets not being tested);
- a visual classifier "trained by hand" on the label images of chosen frames of a log (the
  paper's manually trained baseline), with the paper's settings;
- the slip paper's superpixel GBDT trained by hand on the same frames (through the top view).
"""

from __future__ import annotations

__all__ = ["train_supervisor", "train_visual_by_hand", "train_superpixel_by_hand", "labelled_frames"]


def train_supervisor(log_paths, out, seed: int = 0) -> dict:
    """Train the vibration classifier (the default preset for the logs' sensor) and save it to ``out``."""
    from replay.datasets.presets import vibration_preset
    from replay.datasets.vibration import classifier_for_sources, sources_from_paths, window_table

    sources = sources_from_paths([str(p) for p in log_paths])
    preset, options = vibration_preset("auto", sources[0].fs_hz)
    options["channels"] = None
    clf = classifier_for_sources(sources, options, seed=seed)
    table = window_table(clf, sources, straddle="drop", use_companions=False)
    table = table.subset(table.labelled)
    if table.y.size == 0:
        raise ValueError(f"{', '.join(map(str, log_paths))}: no labelled vibration window to train on")
    clf.fit(table.X, table.y, groups=table.groups)
    clf.save(out)
    return {"model": str(out), "logs": [str(p) for p in log_paths], "preset": preset, "windows": int(table.y.size),
            "classes": [str(c) for c in clf.classes_]}


def labelled_frames(log_path) -> list[int]:
    from replay.log.reader import TraverseLog

    return [r.index for r in TraverseLog.open(log_path).frames if r.labels]


def train_visual_by_hand(log_path, frames, out, seed: int = 0, preset: str = "paper") -> dict:
    """Train a visual classifier on the label images of ``frames`` of a log (cells placed with the
    log's true pose, as a human labelling images would) and save it to ``out``."""
    from classifiers.geometry import ray_planes
    from replay.datasets import visual as vd
    from replay.datasets.presets import visual_preset
    from replay.datasets.visual_training import feature_params_from, fit_visual
    from replay.log.reader import TraverseLog

    log = TraverseLog.open(log_path)
    frames = [int(f) for f in frames]
    if not frames:
        raise ValueError(f"{log_path}: no frames to train the hand-trained classifier on")
    name, opts = visual_preset(preset, False, True)
    modes = tuple(m.strip() for m in (opts["modes"] or "colour,texture,geometry").split(",") if m.strip())
    settings = dict(opts, modes=modes, feature_params=feature_params_from(
        opts["texture_scales"], opts["texture_windows"], opts["intensity_windows"],
        opts["patch_lbp_radii"] if "patch_texture" in modes else "none",
        opts["patch_context_px"] if "patch_texture" in modes else 0, modes))
    rays = ray_planes(log.camera.rays_camera())

    def patch_sets():
        for i in frames:
            yield vd.log_frame_patches(log, i, rays_camera=rays)

    model = fit_visual(list(log.terrain_names), patch_sets, settings, seed=seed)
    model.training_info_ = {"source": {"log": str(log_path), "frames": frames}, "preset": name}
    model.save(out)
    return {"model": str(out), "log": str(log_path), "frames": frames, "preset": name}


def train_superpixel_by_hand(log_path, frames, out, seed: int = 0, roi_m=None, resolution_m_px: float | None = None) -> dict:
    """Train the slip paper's superpixel GBDT (its default settings: ``lab,glcm`` features for
    colour frames, 200 SLIC superpixels, 100 boosting iterations; no choice by cross-validation)
    on the label images of ``frames`` of a log, through the top view of ``roi_m`` at
    ``resolution_m_px`` (defaults: :mod:`replay.datasets.superpixel`'s), and save it to ``out``."""
    import numpy as np

    from classifiers.colour import is_grayscale
    from classifiers.superpixel_gbdt import SuperpixelGBDT
    from classifiers.superpixels import default_modes
    from replay.datasets import superpixel as sd
    from replay.log.reader import TraverseLog

    log = TraverseLog.open(log_path)
    frames = [int(f) for f in frames]
    if not frames:
        raise ValueError(f"{log_path}: no frames to train the superpixel GBDT on")
    roi = tuple(float(v) for v in (sd.DEFAULT_ROI_M if roi_m is None else roi_m))
    res = float(sd.DEFAULT_RESOLUTION_M_PX if resolution_m_px is None else resolution_m_px)
    names = [str(c) for c in log.terrain_names]
    colour = not is_grayscale(np.asarray(log.frame(frames[0]).colour_rgb))
    model = SuperpixelGBDT(classes=names, modes=default_modes(colour), random_state=seed)
    samples = sd.log_samples(model, log, frames, len(names), roi, res, progress=False)
    model.fit(samples.X, samples.y)
    model.training_info_ = {"source": {"log": str(log_path), "frames": frames, "roi_m": list(roi),
                                       "resolution_m_px": res},
                            "superpixels": samples.class_counts(len(names)), "seed": seed}
    model.save(out)
    return {"model": str(out), "log": str(log_path), "frames": frames, "method": "superpixel-gbdt",
            "superpixels": int(samples.y.size)}
