"""Slip-risk reports: a Table III-style table and a Fig. 13-style plot of fitted slip curves.

Inputs are a fitted :class:`agent.slip.SlipPredictor` and the samples it was fitted to
(:class:`replay.datasets.slip.SlipSamples`); outputs are text, plain dicts for ``--json`` and PNG.
"""

from __future__ import annotations

import math

import numpy as np

from replay.evaluation.metrics import save_figure_png

__all__ = ["threshold_table", "terrain_report", "plot_slip_risk", "online_learning_curve", "plot_learning_curve",
           "run_agent_slip", "risk_against_measured", "run_slip_from_folder"]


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


def run_agent_slip(log, supervisor, config=None, prior=None, progress: bool = False) -> dict:
    """Run the learning :class:`agent.terrain_agent.TerrainAgent` over a log and keep what the
    slip evaluation needs: each frame's per-patch slip outputs, the tracked body path at every
    encoder reading, and the slip samples the agent measured. ``log`` is an open TraverseLog;
    ``prior`` (:class:`replay.datasets.slip.SlipSamples`, e.g. measured on earlier traverses)
    starts the curves, which the agent then keeps refitting online."""
    from agent.config import AgentConfig
    from agent.events import WheelEncoders
    from agent.terrain_agent import TerrainAgent

    agent = TerrainAgent(log.rover, log.camera, log.terrain_names, supervisor, config or AgentConfig())
    if prior is not None:
        agent.slip.predictor.fit(prior.terrain, prior.slope_deg, prior.slip)
    frames, track = [], []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(log.frames), desc="agent", unit="frame", leave=False)
    for event in log.events():
        pred = agent.observe(event)
        if isinstance(event, WheelEncoders):
            p = agent.pose.pose()
            track.append((event.t, p.x_m, p.y_m))
        if pred is None:
            continue
        if bar is not None:
            bar.update(1)
        s = pred.slip
        frames.append({"t_s": pred.t_s, "cells": np.array(pred.cells), "range_m": np.array(pred.range_m),
                       "risk": np.array(s.risk), "p_high": np.array(s.p_high), "mean": np.array(s.mean),
                       "slope_deg": np.array(s.slope_deg)})
    if bar is not None:
        bar.close()
    return {"agent": agent, "frames": frames, "track": np.array(track, dtype=np.float64).reshape(-1, 3),
            "samples": list(agent.slip.samples_)}


def _mean_abs_bias(errors):
    if not errors:
        return None
    e = np.asarray(errors, dtype=np.float64)
    return {"mae": float(np.mean(np.abs(e))), "bias": float(np.mean(e))}


def risk_against_measured(run: dict, cell_m: float = 0.2, min_range_m: float = 1.5,
                          common_slip=(0.3, 0.6)) -> dict:
    """Predicted risk of the ground the rover then drove over, against the slip it measured there.

    For every measured sample (window ``[t0, t1]``): the cells the tracked body origin crossed
    during the window; for each, the agent's latest prediction made before ``t0`` while the cell
    was at least ``min_range_m`` ahead (seen, not yet reached). The sample's predicted risk is the
    most frequent known class among those cells (ties: the higher risk), its P(high) their mean;
    its measured risk the class of the measured slip by the common thresholds (0.3, 0.6).
    Per terrain of the sample: count, accuracy and the 3x3 confusion (rows measured, columns
    predicted), samples with no prediction (no curve yet, or never seen ahead), and the MAE and
    bias of the predicted slope (mean over the cells) against the tilt-sensor slope measured there,
    and of the predicted mean slip against the measured slip.
    """
    from classifiers.slip_risk import RISK_CLASSES

    track = run["track"]
    frames = run["frames"]
    frame_t = np.array([f["t_s"] for f in frames])
    per = {}
    for s in run["samples"]:
        m = (track[:, 0] >= s.t_start_s) & (track[:, 0] <= s.t_end_s)
        cells = {tuple(c) for c in np.floor(track[m, 1:] / cell_m).astype(np.int64).tolist()}
        last = int(np.searchsorted(frame_t, s.t_start_s)) - 1
        found = {}
        for fi in range(last, -1, -1):
            if len(found) == len(cells):
                break
            f = frames[fi]
            keys = [tuple(c) for c in f["cells"].tolist()]
            for k, key in enumerate(keys):
                if key in cells and key not in found and f["range_m"][k] >= min_range_m and f["risk"][k] >= 0:
                    found[key] = (int(f["risk"][k]), float(f["p_high"][k]), float(f["slope_deg"][k]), float(f["mean"][k]))
        r = per.setdefault(s.terrain, {"n": 0, "no_prediction": 0, "confusion": np.zeros((3, 3), dtype=np.int64),
                                       "p_high_measured_high": [], "p_high_measured_other": [], "slope_err": [],
                                       "slip_err": []})
        r["n"] += 1
        measured = int(np.searchsorted(np.asarray(common_slip), s.slip, side="right"))
        if not found:
            r["no_prediction"] += 1
            continue
        votes = np.bincount([v[0] for v in found.values()], minlength=3)
        predicted = int(np.flatnonzero(votes == votes.max())[-1])
        r["confusion"][measured, predicted] += 1
        p_high = float(np.mean([v[1] for v in found.values()]))
        r["slope_err"].append(float(np.mean([v[2] for v in found.values()])) - s.slope_deg)
        r["slip_err"].append(float(np.mean([v[3] for v in found.values()])) - s.slip)
        (r["p_high_measured_high"] if measured == 2 else r["p_high_measured_other"]).append(p_high)
    out = {}
    for terrain, r in sorted(per.items()):
        c = r["confusion"]
        scored = int(c.sum())
        out[terrain] = {"n_samples": r["n"], "no_prediction": r["no_prediction"], "scored": scored,
                        "accuracy": float(np.trace(c) / scored) if scored else None,
                        "confusion": c.tolist(), "classes": list(RISK_CLASSES),
                        "mean_p_high_when_measured_high": float(np.mean(r["p_high_measured_high"])) if r["p_high_measured_high"] else None,
                        "mean_p_high_otherwise": float(np.mean(r["p_high_measured_other"])) if r["p_high_measured_other"] else None,
                        "slope_error_deg": _mean_abs_bias(r["slope_err"]), "slip_error": _mean_abs_bias(r["slip_err"])}
    return out


def run_slip_from_folder(run) -> dict | None:
    """:func:`risk_against_measured`'s input from a run folder (:class:`replay.runs.RunFolder`)
    instead of re-running the agent: every frame's per-patch slip columns (``frames/NNNNNN.npz``),
    the body track at every encoder reading (``track.csv``) and the measured samples
    (``slip_samples.csv``). Returns ``{"frames", "track", "samples", "cell_m"}`` (``cell_m`` the
    run's grid cell, for ``risk_against_measured(..., cell_m=...)``), or None when the run has no
    slip columns or was written before the track and samples were (older runs).

    The folder stores slip as float32: the counts and confusion equal those of the in-memory
    :func:`run_agent_slip` of the same log and settings exactly, errors and P(high) to float32
    precision."""
    samples = run.slip_samples()
    track = run.track()
    if samples is None or track is None:
        return None
    frames = []
    for row in run.frames():
        f = run.frame(int(row["frame"]))
        if "slip_risk" not in f:
            return None
        frames.append({"t_s": float(row["t_s"]), "cells": np.stack([f["cell_i"], f["cell_j"]], axis=1),
                       "range_m": f["range_m"], "risk": f["slip_risk"].astype(np.int64),
                       "p_high": f["slip_p_high"].astype(np.float64), "mean": f["slip_mean"].astype(np.float64),
                       "slope_deg": f["slope_deg"].astype(np.float64)})
    xy = np.stack([np.asarray(track[c], dtype=np.float64).reshape(-1) for c in ("t_s", "x_m", "y_m")], axis=1)
    return {"frames": frames, "track": xy.reshape(-1, 3), "samples": samples,
            "cell_m": float(run.settings.get("config", {}).get("cell_m", 0.2))}
