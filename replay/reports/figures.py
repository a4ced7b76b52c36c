"""The report's figures, drawn like the self-supervised paper's: axes with units, one colour per
terrain (the paper's Fig. 5: sand blue, rock red, beach grass green), legends.

Every function writes one PNG atomically and returns its path; equal inputs give equal files
(no software stamp in the PNG).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from replay.evaluation.metrics import save_figure_png

__all__ = ["terrain_colours", "plot_roc", "plot_threshold_sweep", "plot_adaptation", "plot_belief",
           "plot_traverse_map", "plot_table1"]

_NAMED = {"sand": "#1f5fbf", "rock": "#c0392b", "grass": "#2e8b3a", "beach_grass": "#2e8b3a",
          "soil": "#8c6d46", "bedrock": "#7f7f7f", "big_rock": "#4b2e83"}
# fixed margins instead of tight_layout, which took a third of a report's time
_MARGINS = dict(left=0.13, right=0.97, bottom=0.12, top=0.92)
_OTHERS = ["#ff7f0e", "#17becf", "#bcbd22", "#e377c2", "#8c564b", "#9467bd"]


def terrain_colours(names) -> dict[str, str]:
    """A fixed colour per terrain name (the paper's for sand, rock and grass), the same in every figure."""
    out, k = {}, 0
    for n in names:
        if n in _NAMED:
            out[n] = _NAMED[n]
        else:
            out[n] = _OTHERS[k % len(_OTHERS)]
            k += 1
    return out


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fp_limit(curves) -> float:
    """The paper magnifies %FP 10x: show 0-10 % unless some curve ends further out."""
    top = max([float(c.fp_pct[-1]) for c in curves] + [0.0])
    return 10.0 if top <= 10.0 else float(min(100.0, 10 * np.ceil(top / 10)))


def plot_roc(curves: dict, terrain_names, path, title: str) -> Path:
    """One data set's ROC curves (one per terrain) as the unclassified threshold varies."""
    plt = _plt()
    colours = terrain_colours(terrain_names)
    fig, ax = plt.subplots(figsize=(5.0, 4.2), dpi=110)
    fig.subplots_adjust(**_MARGINS)
    for name, c in curves.items():
        ax.plot(c.fp_pct, c.tp_pct, color=colours[name], lw=1.6, drawstyle="steps-post",
                label=f"{name} (n = {c.n_positive}; end {c.end_tp_pct:.0f} % TP at {c.end_fp_pct:.1f} % FP)")
    ax.set_xlim(0, _fp_limit(curves.values()))
    ax.set_ylim(0, 100)
    ax.set_xlabel("false positives (% of patches of other terrains)")
    ax.set_ylabel("true positives (% of patches of the terrain)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=7)
    return save_figure_png(plt, fig, path, tight=False)


def plot_threshold_sweep(curves_by_threshold: dict, terrain: str, path, title: str) -> Path:
    """One terrain's ROC for each supervisor threshold (Figs. 8-10)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.0, 4.2), dpi=110)
    fig.subplots_adjust(**_MARGINS)
    cmap = plt.get_cmap("viridis")
    items = sorted(curves_by_threshold.items())
    for i, (thr, c) in enumerate(items):
        if c is None:
            ax.plot([], [], color=cmap(i / max(1, len(items) - 1)), label=f"threshold {thr:g}: no prediction")
            continue
        ax.plot(c.fp_pct, c.tp_pct, color=cmap(i / max(1, len(items) - 1)), lw=1.5, drawstyle="steps-post",
                label=f"threshold {thr:g} (end {c.end_tp_pct:.0f} % TP, {c.end_fp_pct:.1f} % FP)")
    present = [c for _, c in items if c is not None]
    ax.set_xlim(0, _fp_limit(present) if present else 10.0)
    ax.set_ylim(0, 100)
    ax.set_xlabel("false positives (% of patches of other terrains)")
    ax.set_ylabel(f"true positives (% of {terrain} patches)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=7)
    return save_figure_png(plt, fig, path, tight=False)


def plot_adaptation(series: dict, path, title: str) -> Path:
    """Accuracy on the frames ahead against distance driven; ``series`` maps a label to (distance_m, accuracy)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.6, 3.6), dpi=110)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.14, top=0.9)
    for label, (d, acc) in series.items():
        d, acc = np.asarray(d, float), np.asarray(acc, float)
        ax.plot(d, 100 * acc, marker=".", lw=1.2, label=label)
    ax.set_ylim(0, 100)
    ax.set_xlabel("distance driven (m)")
    ax.set_ylabel("patch accuracy on the frame (%)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    if series:
        ax.legend(fontsize=7, loc="lower right")
    return save_figure_png(plt, fig, path, tight=False)


def _class_rgb(class_map, terrain_names) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) float colours of a class-index map and the (H, W) mask of valid classes."""
    from matplotlib.colors import to_rgb

    colours = terrain_colours(terrain_names)
    table = np.array([to_rgb(colours[n]) for n in terrain_names] + [(0, 0, 0)])
    cm = np.asarray(class_map).astype(np.int64)
    valid = (cm >= 0) & (cm < len(terrain_names))
    return table[np.where(valid, cm, len(terrain_names))], valid


def _overlay(image_rgb, class_map, terrain_names, alpha=0.45) -> np.ndarray:
    img = np.asarray(image_rgb, dtype=np.float64) / 255.0
    rgb, valid = _class_rgb(class_map, terrain_names)
    out = img.copy()
    out[valid] = (1 - alpha) * img[valid] + alpha * rgb[valid]
    return out


def plot_belief(image_rgb, predicted_map, truth_map, terrain_names, path, title: str,
                risk_map=None) -> Path:
    """A test frame: the camera image with the predicted class per patch beside the truth.

    Maps hold class indices in ``terrain_names`` order, 255 (or any other value) where there is
    no prediction / no label. ``risk_map`` (0 low, 1 medium, 2 high, other: none) adds a third
    panel when given.
    """
    plt = _plt()
    from matplotlib.patches import Patch

    n = 3 if risk_map is not None else 2
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.6), dpi=100)
    axes[0].imshow(_overlay(image_rgb, predicted_map, terrain_names))
    axes[0].set_title("predicted (per patch)", fontsize=9)
    axes[1].imshow(_overlay(image_rgb, truth_map, terrain_names))
    axes[1].set_title("truth (label image)", fontsize=9)
    if risk_map is not None:
        rm = np.asarray(risk_map)
        img = np.asarray(image_rgb, dtype=np.float64) / 255.0
        colours = np.array([(0.2, 0.7, 0.2), (1.0, 0.75, 0.0), (0.85, 0.1, 0.1)])
        valid = (rm >= 0) & (rm <= 2)
        out = img.copy()
        out[valid] = 0.55 * img[valid] + 0.45 * colours[rm[valid].astype(int)]
        axes[2].imshow(out)
        axes[2].set_title("slip risk", fontsize=9)
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    colours = terrain_colours(terrain_names)
    handles = [Patch(color=colours[t], label=t) for t in terrain_names]
    if risk_map is not None:
        handles += [Patch(color=c, label=f"{r} risk") for c, r in
                    (((0.2, 0.7, 0.2), "low"), ((1.0, 0.75, 0.0), "medium"), ((0.85, 0.1, 0.1), "high"))]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(bottom=0.12)
    return save_figure_png(plt, fig, path, tight=False)


def plot_traverse_map(path_xy, patch_xy, predicted, truth, terrain_names, path, title: str,
                      true_path_xy=None, cell_m: float = 0.2) -> Path:
    """Top-down map: the rover's path and the patches it classified, by class and by correctness."""
    plt = _plt()
    from matplotlib.lines import Line2D

    colours = terrain_colours(terrain_names)
    pxy = np.asarray(patch_xy, float).reshape(-1, 2)
    pred = np.asarray(predicted, int)
    tru = np.asarray(truth, int)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), dpi=100)
    from matplotlib.colors import to_rgb

    grids = {}
    if pxy.size:
        lo = pxy.min(axis=0) - cell_m / 2
        ij = np.floor((pxy - lo) / cell_m).astype(int)
        shape = (ij[:, 1].max() + 1, ij[:, 0].max() + 1)
        extent = (lo[0], lo[0] + shape[1] * cell_m, lo[1], lo[1] + shape[0] * cell_m)
        class_rgb = np.array([to_rgb(colours[t]) for t in terrain_names] + [to_rgb("#bbbbbb")])
        verdict_rgb = np.array([to_rgb("#2e8b3a"), to_rgb("#c0392b"), to_rgb("#bbbbbb")])
        ok = (pred == tru) & (tru >= 0)
        verdict = np.where(tru < 0, 2, np.where(ok, 0, 1))
        for mode, rgb in (("class", class_rgb[np.where((pred >= 0) & (pred < len(terrain_names)), pred, -1)]),
                          ("correct", verdict_rgb[verdict])):
            img = np.ones(shape + (4,))
            img[..., 3] = 0.0
            img[ij[:, 1], ij[:, 0], :3] = rgb
            img[ij[:, 1], ij[:, 0], 3] = 1.0
            grids[mode] = img
    for ax, mode in zip(axes, ("class", "correct")):
        if mode in grids:
            ax.imshow(grids[mode], origin="lower", extent=extent, interpolation="nearest")
        xy = np.asarray(path_xy, float).reshape(-1, 2)
        ax.plot(xy[:, 0], xy[:, 1], color="black", lw=1.2)
        if true_path_xy is not None:
            t = np.asarray(true_path_xy, float).reshape(-1, 2)
            ax.plot(t[:, 0], t[:, 1], color="black", lw=0.8, ls="--")
        ax.set_aspect("equal")
        ax.set_xlabel("x (m, world)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y (m, world)")
    axes[0].set_title("predicted class of each 20 cm patch", fontsize=9)
    axes[1].set_title("correct (green) / wrong (red) / no truth (grey)", fontsize=9)
    handles = [Line2D([], [], color=colours[t], marker="s", ls="", label=t) for t in terrain_names]
    handles.append(Line2D([], [], color="black", lw=1.2, label="tracked path"))
    if true_path_xy is not None:
        handles.append(Line2D([], [], color="black", lw=0.8, ls="--", label="true path"))
    axes[0].legend(handles=handles, fontsize=7, loc="upper left", framealpha=0.9)
    fig.suptitle(title, fontsize=10)
    return save_figure_png(plt, fig, path)


def plot_table1(table: dict, path, title: str = "Table I: mean % true positive with 95 % interval") -> Path:
    """Bar chart of Table I's mean %TP and %TP/(%TP+%FP) per classifier, with the intervals."""
    plt = _plt()
    cols = list(table)
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), dpi=110)
    for ax, key, scale, label in ((axes[0], "tp_pct", 1.0, "mean % true positive"),
                                  (axes[1], "precision_ratio", 1.0, "mean %TP / (%TP + %FP)")):
        means = [table[c][key]["mean"] for c in cols]
        lo = [table[c][key]["ci95"][0] for c in cols]
        hi = [table[c][key]["ci95"][1] for c in cols]
        x = np.arange(len(cols))
        m = np.array([np.nan if v is None else v for v in means], float)
        err = np.array([[0 if (a is None or v is None) else v - a for a, v in zip(lo, means)],
                        [0 if (b is None or v is None) else b - v for b, v in zip(hi, means)]], float)
        ax.bar(x, np.nan_to_num(m), yerr=err, capsize=4, color=["#4c72b0", "#55a868", "#c44e52", "#8172b2"][:len(cols)])
        ax.set_xticks(x, [c.replace(" ", "\n", 1) for c in cols], fontsize=7)
        ax.set_ylabel(label)
        ax.set_ylim(0, 100 if key == "tp_pct" else 1.0)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(title, fontsize=10)
    return save_figure_png(plt, fig, path)
