"""Named, validated settings for ``tortoise vibration train`` and ``tortoise visual train``.

A preset is a complete set of training options, chosen with the validation protocol its
``validated`` text names (``docs/vibration.md``, ``docs/visual.md``); an option given on the
command line overrides the preset's value. ``auto`` (the plain command) picks the preset for
the data it sees: the sample rate of the vibration signal, or whether the images are
grayscale and have depth.

Keys are the command's option names with ``_`` for ``-`` (``window_s`` is ``--window-s``).
"""

from __future__ import annotations

__all__ = [
    "VIBRATION_PRESETS",
    "VISUAL_PRESETS",
    "AUDIO_MIN_FS_HZ",
    "vibration_preset",
    "visual_preset",
    "preset_help",
]

AUDIO_MIN_FS_HZ = 1000.0

_VIBRATION_COMMON = {
    "nperseg": None, "noverlap": None, "kernel": "poly", "degree": 2, "band_hz": (0.0, 12000.0),
    "normalize": "none", "companions": "ignore", "C_grid": (0.1, 1.0, 10.0), "coef0_grid": (0.1, 1.0, 10.0),
    "search_folds": 3, "search_max_windows": 3000, "threshold": 0.95,
}

VIBRATION_PRESETS = {
    "contact-mic-44k": {
        "summary": "the paper's settings for a contact microphone at 44.1 kHz: 1 s windows without overlap, "
                   "557 log-PSD bins up to 12 kHz, poly-2 SVM",
        "validated": "the paper (Sec. II.B); on simulated logs in docs/vibration.md",
        "options": {**_VIBRATION_COMMON, "window_s": 1.0, "hop_s": None},
    },
    "imu-100hz": {
        "summary": "a ~100 Hz IMU (6 axes): 5 s windows every 1 s, all bins up to Nyquist, poly-2 SVM "
                   "(BorealTC: 0.93 of new runs' windows right, 90 % interval 0.90-0.97)",
        "validated": "BorealTC, repeated run-grouped CV (docs/vibration.md)",
        "options": {**_VIBRATION_COMMON, "window_s": 5.0, "hop_s": 1.0},
    },
    "imu-100hz-wheel-currents": {
        "summary": "imu-100hz plus the per-window means of companion files (BorealTC pro_NN.csv: wheel "
                   "currents and velocities) as features (BorealTC: 0.922 against 0.931 without; not the default)",
        "validated": "BorealTC, repeated run-grouped CV (docs/vibration.md)",
        "options": {**_VIBRATION_COMMON, "window_s": 5.0, "hop_s": 1.0, "companions": "features"},
    },
}

VISUAL_PRESETS = {
    "paper": {
        "summary": "the paper's settings: colour, texture (Haar scales 2, 4, 8 px, windows 7, 9, 11 px) and "
                   "geometry where they apply (texture and intensity on grayscale images), 400 samples per "
                   "class, poly-2 SVMs, uniform prior",
        "validated": "the paper (Sec. II.C); simulated logs in docs/visual.md",
        "options": {"modes": None, "patch_px": 32, "tile_shifts": 1, "samples_per_class": 400, "kernel": "poly", "C": 1.0,
                    "patch_kernel": "poly", "patch_C": 1.0, "pixel_rule": "patch", "prior": "uniform",
                    "prior_weight": 1.0, "texture_scales": "2,4,8", "texture_windows": "7,9,11",
                    "intensity_windows": "15", "patch_lbp_radii": "none", "patch_context_px": 0,
                    "neighbour_weight": 0.0},
    },
    "gray-no-depth": {
        "summary": "grayscale images without depth (e.g. NAVCAM): one RBF SVM per 32 px tile on Haar (scales "
                   "2-16 px, windows 14-176 px) and intensity statistics, LBP histograms (radii 1, 2, 3) and "
                   "the same over a 128 px context, 2000 samples per class, training-frequency prior; classes decided "
                   "per 16 px cell from the 4 half-tile-shifted tile grids",
        "validated": "AI4Mars, validation inside the training images (docs/visual.md)",
        "options": {"modes": "patch_texture", "patch_px": 32, "tile_shifts": 2, "samples_per_class": 2000, "kernel": "poly",
                    "C": 1.0, "patch_kernel": "rbf", "patch_C": 1.0, "pixel_rule": "patch", "prior": "train",
                    "prior_weight": 1.0, "texture_scales": "2,4,8,16", "texture_windows": "14,36,88,176",
                    "intensity_windows": "15", "patch_lbp_radii": "1,2,3", "patch_context_px": 128,
                    "neighbour_weight": 0.0},
    },
}


def vibration_preset(name: str, fs_hz: float, has_companions: bool = False) -> tuple[str, dict]:
    """(preset name, options) for ``name`` ("auto": contact-mic-44k at audio rates, >= 1 kHz,
    else imu-100hz; companions stay off: they did not help on BorealTC, docs/vibration.md)."""
    if name == "auto":
        name = "contact-mic-44k" if fs_hz >= AUDIO_MIN_FS_HZ else "imu-100hz"
    if name not in VIBRATION_PRESETS:
        raise ValueError(f"--preset must be one of auto, {', '.join(VIBRATION_PRESETS)}; got {name!r}")
    return name, dict(VIBRATION_PRESETS[name]["options"])


def visual_preset(name: str, grayscale: bool, has_depth: bool) -> tuple[str, dict]:
    """(preset name, options) for ``name`` ("auto": gray-no-depth for grayscale images without
    depth, the paper's settings otherwise: nothing else has been validated on real colour data)."""
    if name == "auto":
        name = "gray-no-depth" if grayscale and not has_depth else "paper"
    if name not in VISUAL_PRESETS:
        raise ValueError(f"--preset must be one of auto, {', '.join(VISUAL_PRESETS)}; got {name!r}")
    return name, dict(VISUAL_PRESETS[name]["options"])


def preset_help(presets: dict, auto: str) -> str:
    """The --preset help text: 'auto' and every preset with its one-line summary."""
    parts = [f"auto: {auto}"] + [f"{n}: {p['summary']}" for n, p in presets.items()]
    text = "settings to start from (options given override them). " + "; ".join(parts)
    return text.replace("%", "%%")  # argparse formats help strings with %
