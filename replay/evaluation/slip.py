"""Slip-risk reports: a Table III-style table and a Fig. 13-style plot of fitted slip curves.

Inputs are a fitted :class:`agent.slip.SlipPredictor` and the samples it was fitted to
(:class:`replay.datasets.slip.SlipSamples`); outputs are text, plain dicts for ``--json`` and PNG.
"""

from __future__ import annotations

import math

import numpy as np

from replay.evaluation.metrics import save_figure_png

__all__ = ["threshold_table", "terrain_report", "plot_slip_risk", "online_learning_curve", "plot_learning_curve"]


def _fmt(v, digits=2):
    return "inf" if not math.isfinite(v) else f"{v:.{digits}f}"


def terrain_report(predictor, samples, terrain: str) -> dict:
    """One terrain's thresholds, curve parameters and sample summary as plain numbers."""
    th = predictor.thresholds(terrain)
    x, t = samples.of(terrain)
    return {"terrain": terrain, "n_samples": int(x.size), **th.to_dict(),
            "curve": predictor.curve(terrain).curve_params(),
            "samples": {"slope_deg": [float(x.min()), float(x.max())], "slip": [float(t.min()), float(t.max())]}}


def threshold_table(predictor, samples) -> str:
    """Table III: terrain, MAE, risk, slip range, slope range (boundaries shifted by the MAE)."""
    lines = [f"{'terrain':<12}{'MAE':>6}  {'n':>5}  {'risk':<8}{'slip ratio':<22}slope angle (deg)"]
    for terrain in predictor.terrains_:
        th = predictor.thresholds(terrain)
        (s1, s2), (p1, p2) = th.slip, th.slope_deg
        hi_seen = th.slope_range_deg[1]
        n = int(samples.of(terrain)[0].size)
        low_slope = f"theta < {_fmt(p1, 1)}" if math.isfinite(p1) else f"all seen (<= {hi_seen:.1f})"
        med_slope = (f"{_fmt(p1, 1)} <= theta < {_fmt(p2, 1)}" if math.isfinite(p2)
                     else (f"{_fmt(p1, 1)} <= theta" if math.isfinite(p1) else "not reached"))
        high_slope = f"{_fmt(p2, 1)} <= theta" if math.isfinite(p2) else "not reached"
        rows = [("low", f"s < {s1:.2f}", low_slope),
                ("medium", f"{s1:.2f} <= s < {s2:.2f}", med_slope),
                ("high", f"{s2:.2f} <= s", high_slope)]
        for k, (risk, slip_text, slope_text) in enumerate(rows):
            head = f"{terrain:<12}{th.mae_deg:>6.2f}  {n:>5}  " if k == 0 else " " * 27
            lines.append(f"{head}{risk:<8}{slip_text:<22}{slope_text:<26}".rstrip())
    return "\n".join(lines)


def plot_slip_risk(predictor, samples, path, title: str | None = None):
    """Fig. 13: per terrain, the samples, the curve with a 2-std band and the shaded risk bands."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    terrains = predictor.terrains_
    fig, axes = plt.subplots(1, len(terrains), figsize=(4.2 * len(terrains), 3.6), dpi=120, squeeze=False)
    for ax, terrain in zip(axes[0], terrains):
        x, t = samples.of(terrain)
        th = predictor.thresholds(terrain)
        lo, hi = th.slope_range_deg
        pad = 0.05 * (hi - lo) + 0.5
        grid = np.linspace(lo - pad, hi + pad, 400)
        mean, std = predictor.curve(terrain).predict(grid, return_std=True)
        p1, p2 = th.slope_deg
        left, right = grid[0], grid[-1]
        edges = [left, min(max(p1, left), right), min(max(p2, left), right), right]
        for (a, b), colour in zip(zip(edges[:-1], edges[1:]), ("#8fd18f", "#f3e07a", "#f28b82")):
            if b > a:
                ax.axvspan(a, b, color=colour, alpha=0.35, lw=0)
        ax.scatter(x, t, s=6, color="k", alpha=0.6, label="samples")
        ax.plot(grid, mean, color="tab:blue", lw=1.6, label="curve")
        ax.fill_between(grid, mean - 2 * std, mean + 2 * std, color="tab:blue", alpha=0.2, lw=0, label="mean +- 2 std")
        for s, phi, colour in zip(th.common_slip, th.common_slope_deg, ("green", "red")):
            ax.axhline(s, color=colour, ls=":", lw=1.0)
            if math.isfinite(phi):
                ax.axvline(phi, color=colour, ls=":", lw=1.0)
        ax.set_xlim(left, right)
        ax.set_ylim(min(-0.05, float(np.min(t)) - 0.05), max(1.0, float(np.max(t)) + 0.05))
        ax.set_xlabel("slope (deg)")
        ax.set_ylabel("slip ratio")
        ax.set_title(f"{terrain} (MAE {th.mae_deg:.2f} deg, n = {x.size})")
    axes[0][0].legend(loc="upper left", fontsize=7)
    if title:
        fig.suptitle(title)
    return save_figure_png(plt, fig, path)


def online_learning_curve(samples, truth: dict, mae_deg: dict, schedule, curve_params=None) -> dict:
    """Stream samples in order into one online curve per terrain; after n samples of a terrain
    (for n in ``schedule``) score its mean against the truth and its shifted thresholds.

    ``truth`` maps terrain -> a curve with ``predict`` and ``slope_range_deg_`` (e.g.
    :class:`replay.datasets.slip.LawCurve`). Returns per terrain: ``n``, ``rmse`` (mean curve
    against the truth on a 0.1-degree grid over the truth's range), ``threshold_error_deg``
    (|phi'_fitted - phi'_true| of the two boundaries; NaN while a boundary is not reached).
    """
    from classifiers.slip_curve import SlipCurve
    from classifiers.slip_risk import terrain_thresholds

    schedule = sorted(set(int(n) for n in schedule))
    out = {}
    for terrain in sorted(truth):
        x, t = samples.of(terrain)
        law = truth[terrain]
        lo, hi = law.slope_range_deg_
        grid = np.arange(lo, hi + 1e-9, 0.1)
        true_mean = law.predict(grid)
        true_th = terrain_thresholds(law, mae_deg.get(terrain, 0.0))
        curve = SlipCurve(**(curve_params or {}))
        rows = {"n": [], "rmse": [], "threshold_error_deg": []}
        done = 0
        for n in schedule:
            if n > x.size:
                break
            curve.update(x[done:n], t[done:n])
            done = n
            if not curve.is_fitted:
                continue
            th = terrain_thresholds(curve, mae_deg.get(terrain, 0.0))
            rows["n"].append(n)
            rows["rmse"].append(float(np.sqrt(np.mean((curve.predict(grid) - true_mean) ** 2))))
            rows["threshold_error_deg"].append([float(abs(a - b)) if math.isfinite(a) and math.isfinite(b) else math.nan
                                                for a, b in zip(th.slope_deg, true_th.slope_deg)])
        out[terrain] = rows
    return out


def plot_learning_curve(result: dict, path):
    """Two panels against the number of samples: curve RMSE, and threshold error (degrees)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(9.5, 3.6), dpi=120)
    for terrain, r in result.items():
        (line,) = a.plot(r["n"], r["rmse"], marker="o", ms=3, label=terrain)
        err = np.array(r["threshold_error_deg"], dtype=float).reshape(-1, 2)
        b.plot(r["n"], err[:, 0], marker="o", ms=3, color=line.get_color(), label=f"{terrain} low/medium")
        b.plot(r["n"], err[:, 1], marker="s", ms=3, ls="--", color=line.get_color(), label=f"{terrain} medium/high")
    for ax in (a, b):
        ax.set_xscale("log")
        ax.set_xlabel("samples learned (per terrain)")
        ax.grid(alpha=0.3)
    a.set_ylabel("RMSE of the mean curve vs the law")
    b.set_ylabel("|threshold slope - true| (deg)")
    b.axhline(0.5, color="0.4", ls=":", lw=1)
    a.legend(fontsize=7)
    b.legend(fontsize=6, ncol=2)
    return save_figure_png(plt, fig, path)
