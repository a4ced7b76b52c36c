"""The report's "Slip risk" section: the slip and risk the agent predicted for the ground ahead,
against the slip it measured when it drove over that ground (the slip paper's evaluation, per
terrain, per data set and pooled).

The numbers are :func:`replay.evaluation.slip.risk_against_measured` applied to what a run folder
holds (:func:`replay.evaluation.slip.run_slip_from_folder`: the per-patch slip columns of every
frame, the body track at encoder rate, the measured samples), so they are those of the in-memory
evaluation of the same replay (``tortoise slip evaluate``) without running the agent again. Runs
without slip (written before ``slip_samples.csv`` existed, or replayed with ``--no-learning``)
are left out; with none, the section says so.
"""

from __future__ import annotations

import inspect
import os
from pathlib import Path

import numpy as np

from replay.evaluation.metrics import save_figure_png
from replay.evaluation.slip import risk_against_measured, run_slip_from_folder
from replay.reports.figures import terrain_colours

__all__ = ["slip_runs", "slip_metrics", "pool_results", "sample_points", "plot_slip_scatter",
           "plot_risk_confusion", "section_figures", "belief_risk_map", "section_rows", "SECTION_HEADER",
           "MIN_RANGE_M", "COMMON_SLIP"]

MIN_RANGE_M = float(inspect.signature(risk_against_measured).parameters["min_range_m"].default)
"""A cell's prediction counts when it was made at least this far ahead (seen, not yet reached):
``risk_against_measured``'s default, as ``tortoise slip evaluate`` uses it."""
COMMON_SLIP = (0.3, 0.6)
"""The paper's common slip thresholds: the measured slip's risk class (low / medium / high)."""
RISK_NAMES = ("low", "medium", "high")
_RISK_COLOURS = ((0.2, 0.7, 0.2), (1.0, 0.75, 0.0), (0.85, 0.1, 0.1))


def slip_runs(main: dict, column_order=None) -> dict:
    """{data set: (column, run, slip input)} for every data set with a self-supervised (learning)
    run that has slip columns and samples; ``main`` is the report's {data set: {column: (run, role)}}.
    Of several, the one that measured the most samples, then replayed the most frames (a study's
    online replay rather than a learning agent that saw only the test frames), then the first in
    ``column_order`` (then by name)."""
    out = {}
    for dataset in sorted(main):
        cols = main[dataset]
        order = sorted(cols, key=lambda c: (list(column_order).index(c) if column_order and c in column_order
                                            else len(column_order or ()), c))
        best = None
        for column in order:
            run = cols[column][0]
            if not run.settings.get("learning", True):
                continue
            data = run_slip_from_folder(run)
            size = None if data is None else (len(data["samples"]), len(data["frames"]))
            if size is not None and (best is None or size > best[0]):
                best = (size, (column, run, data))
        if best is not None:
            out[dataset] = best[1]
    return out


def _weighted(values_weights):
    pairs = [(v, w) for v, w in values_weights if v is not None and w > 0]
    if not pairs:
        return None
    return float(sum(v * w for v, w in pairs) / sum(w for _, w in pairs))


def pool_results(results: list[dict]) -> dict:
    """Several :func:`risk_against_measured` entries (one terrain each) pooled into one: counts and
    confusions summed, accuracy from the summed confusion, means weighted by the samples behind
    them (so the pooled MAE is the MAE over all scored samples)."""
    if not results:  # nothing measured: zero counts
        from classifiers.slip_risk import RISK_CLASSES

        return {"n_samples": 0, "no_prediction": 0, "scored": 0, "accuracy": None,
                "confusion": np.zeros((3, 3), dtype=np.int64).tolist(), "classes": list(RISK_CLASSES),
                "mean_p_high_when_measured_high": None, "mean_p_high_otherwise": None,
                "slope_error_deg": None, "slip_error": None}
    c = np.sum([np.asarray(r["confusion"], dtype=np.int64) for r in results], axis=0)
    scored = int(c.sum())

    def err(key):
        mae = _weighted([(r[key]["mae"] if r[key] else None, r["scored"]) for r in results])
        bias = _weighted([(r[key]["bias"] if r[key] else None, r["scored"]) for r in results])
        return None if mae is None else {"mae": mae, "bias": bias}

    return {"n_samples": int(sum(r["n_samples"] for r in results)),
            "no_prediction": int(sum(r["no_prediction"] for r in results)), "scored": scored,
            "accuracy": float(np.trace(c) / scored) if scored else None, "confusion": c.tolist(),
            "classes": list(results[0]["classes"]),
            "mean_p_high_when_measured_high": _weighted(
                [(r["mean_p_high_when_measured_high"], int(np.sum(np.asarray(r["confusion"])[2]))) for r in results]),
            "mean_p_high_otherwise": _weighted(
                [(r["mean_p_high_otherwise"], int(np.sum(np.asarray(r["confusion"])[:2]))) for r in results]),
            "slope_error_deg": err("slope_error_deg"), "slip_error": err("slip_error")}


def slip_metrics(runs: dict, work=None, min_range_m: float = MIN_RANGE_M, common_slip=COMMON_SLIP) -> dict:
    """The section's numbers: per data set (``runs`` from :func:`slip_runs`) each terrain's
    :func:`risk_against_measured` and all terrains together, and the same pooled over data sets."""
    out = {"min_range_m": float(min_range_m), "common_slip": [float(s) for s in common_slip], "datasets": {},
           "pooled": None}
    by_terrain: dict = {}
    for dataset, (column, run, data) in sorted(runs.items()):
        terrains = risk_against_measured(data, cell_m=data["cell_m"], min_range_m=min_range_m,
                                         common_slip=common_slip)
        out["datasets"][dataset] = {"column": column,
                                    "run": os.path.relpath(run.path, work) if work is not None else str(run.path),
                                    "terrains": terrains, "all": pool_results(list(terrains.values()))}
        for terrain, r in terrains.items():
            by_terrain.setdefault(terrain, []).append(r)
    if by_terrain:
        pooled = {t: pool_results(rs) for t, rs in sorted(by_terrain.items())}
        out["pooled"] = {"terrains": pooled, "all": pool_results(list(pooled.values()))}
    return out


def sample_points(data: dict, min_range_m: float = MIN_RANGE_M, common_slip=COMMON_SLIP) -> list[dict]:
    """Per measured sample what :func:`risk_against_measured` made of it alone (the figures' points):
    terrain, measured slip and slope, and when scored the predicted class, mean slip, slope, P(high)."""
    points = []
    for s in data["samples"]:
        r = risk_against_measured({**data, "samples": [s]}, cell_m=data["cell_m"], min_range_m=min_range_m,
                                  common_slip=common_slip)[s.terrain]
        p = {"terrain": s.terrain, "slip": float(s.slip), "slope_deg": float(s.slope_deg), "scored": bool(r["scored"])}
        if r["scored"]:
            measured, predicted = np.argwhere(np.asarray(r["confusion"]) > 0)[0]
            p.update({"measured_risk": int(measured), "predicted_risk": int(predicted),
                      "predicted_slip": float(s.slip + r["slip_error"]["bias"]),
                      "predicted_slope_deg": float(s.slope_deg + r["slope_error_deg"]["bias"]),
                      "p_high": r["mean_p_high_when_measured_high"] if measured == 2 else r["mean_p_high_otherwise"]})
        points.append(p)
    return points


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_slip_scatter(points: list[dict], terrain_names, path, title: str, common_slip=COMMON_SLIP) -> Path:
    """Predicted mean slip against measured slip (left) and predicted slope against the tilt-sensor
    slope (right), one colour per terrain, the common thresholds dotted, the diagonal dashed."""
    plt = _plt()
    colours = terrain_colours(terrain_names)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.2), dpi=110)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.13, top=0.88, wspace=0.25)
    scored = [p for p in points if p["scored"]]
    for terrain in terrain_names:
        mine = [p for p in scored if p["terrain"] == terrain]
        if not mine:
            continue
        a.scatter([p["slip"] for p in mine], [p["predicted_slip"] for p in mine], s=18, color=colours[terrain],
                  label=f"{terrain} (n = {len(mine)})")
        b.scatter([p["slope_deg"] for p in mine], [p["predicted_slope_deg"] for p in mine], s=18,
                  color=colours[terrain], label=f"{terrain} (n = {len(mine)})")
    slips = [v for p in scored for v in (p["slip"], p["predicted_slip"])]
    lo, hi = min([-0.1] + slips) - 0.05, max([1.0] + slips) + 0.05
    a.plot([lo, hi], [lo, hi], color="0.4", ls="--", lw=1, label="predicted = measured")
    for s, colour, name in zip(common_slip, ("green", "red"), ("low / medium", "medium / high")):
        a.axvline(s, color=colour, ls=":", lw=1)
        a.axhline(s, color=colour, ls=":", lw=1, label=f"s = {s:g} ({name})")
    a.set_xlim(lo, hi)
    a.set_ylim(lo, hi)
    a.set_xlabel("measured slip ratio (over the sample's window)")
    a.set_ylabel("predicted mean slip ratio (cells crossed)")
    a.set_title("slip", fontsize=9)
    slopes = [v for p in scored for v in (p["slope_deg"], p["predicted_slope_deg"])]
    lo, hi = (min(slopes) - 1, max(slopes) + 1) if slopes else (-10, 10)
    b.plot([lo, hi], [lo, hi], color="0.4", ls="--", lw=1, label="predicted = measured")
    b.set_xlim(lo, hi)
    b.set_ylim(lo, hi)
    b.set_xlabel("measured slope (deg, tilt sensor over the window)")
    b.set_ylabel("predicted slope ahead (deg, cells crossed)")
    b.set_title("slope", fontsize=9)
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(title, fontsize=10)
    return save_figure_png(plt, fig, path, tight=False)


def plot_risk_confusion(confusions: dict, path, title: str) -> Path:
    """One 3x3 heat map per entry of ``confusions`` ({label: counts, rows measured, columns
    predicted}), the count written in every cell."""
    plt = _plt()
    n = len(confusions)
    fig, axes = plt.subplots(1, n, figsize=(3.3 * n + 0.8, 3.4), dpi=110, squeeze=False)
    fig.subplots_adjust(left=0.1, right=0.9, bottom=0.2, top=0.8, wspace=0.45)
    top = max([int(np.max(c)) for c in confusions.values()] + [1])
    image = None
    for ax, (label, c) in zip(axes[0], confusions.items()):
        c = np.asarray(c, dtype=np.int64)
        image = ax.imshow(c, cmap="Blues", vmin=0, vmax=top)
        for i in range(3):
            for j in range(3):
                ax.text(j, i, str(int(c[i, j])), ha="center", va="center", fontsize=9,
                        color="white" if c[i, j] > 0.6 * top else "black")
        ax.set_xticks(range(3), RISK_NAMES, fontsize=8)
        ax.set_yticks(range(3), RISK_NAMES, fontsize=8)
        ax.set_xlabel("predicted risk (seen ahead)", fontsize=8)
        ax.set_ylabel("measured risk (slip 0.3 / 0.6)", fontsize=8)
        acc = f"{100 * np.trace(c) / c.sum():.0f} % right" if c.sum() else "no scored sample"
        ax.set_title(f"{label} (n = {int(c.sum())}, {acc})", fontsize=8)
    cax = fig.add_axes([0.92, 0.2, 0.015, 0.6])
    fig.colorbar(image, cax=cax).set_label("samples", fontsize=8)
    fig.suptitle(title, fontsize=10)
    return save_figure_png(plt, fig, path, tight=False)


def belief_risk_map(run, slip_run, frame: int):
    """(risk map, whose) for a belief picture of ``run``'s ``frame``: the run's own risk map when it
    holds a known risk, else that of the data set's slip run (the learning replay of the same log,
    e.g. a study's online run), else (None, None)."""
    own = run.risk_map(frame)
    if own is not None and (own <= 2).any():
        return own, "this run"
    if slip_run is not None and slip_run.path != run.path:
        other = slip_run.risk_map(frame)
        if other is not None and (other <= 2).any():
            return other, f"the online replay ({slip_run.path.name})"
    return None, None


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def _err(e, unit="") -> str:
    return "-" if not e else f"{e['mae']:.3g}{unit} ({e['bias']:+.3g}{unit})"


def section_rows(metrics: dict) -> list[list]:
    """The page's table: one row per data set and terrain, then the pooled rows."""
    rows = []

    def row(dataset, terrain, r):
        c = r["confusion"]
        p = r["mean_p_high_when_measured_high"]
        rows.append([dataset, terrain, r["n_samples"], r["scored"], _pct(r["accuracy"]),
                     " / ".join(",".join(str(v) for v in line) for line in c),
                     "-" if p is None else f"{p:.2f}", _err(r["slope_error_deg"], " deg"), _err(r["slip_error"])])

    for dataset, d in metrics["datasets"].items():
        for terrain, r in d["terrains"].items():
            row(dataset, terrain, r)
        row(dataset, "all terrains", d["all"])
    if metrics["pooled"] and len(metrics["datasets"]) > 1:
        for terrain, r in metrics["pooled"]["terrains"].items():
            row("pooled", terrain, r)
        row("pooled", "all terrains", metrics["pooled"]["all"])
    return rows


SECTION_HEADER = ["data set", "terrain", "samples measured", "scored", "risk right",
                  "confusion (rows measured low / medium / high; columns predicted)", "mean P(high) when measured high",
                  "slope MAE (bias)", "slip MAE (bias)"]


def section_figures(runs: dict, metrics: dict, terrain_names, figdir, min_range_m: float = MIN_RANGE_M,
                    common_slip=COMMON_SLIP) -> list[tuple]:
    """(path, caption) of the section's figures: per data set (``runs`` from :func:`slip_runs`,
    ``metrics`` from :func:`slip_metrics`) and pooled, the slip / slope scatter (when a sample was
    scored) and the risk confusion per terrain and for all terrains."""
    figdir = Path(figdir)
    out, pooled_points = [], []
    for dataset, (column, run, data) in sorted(runs.items()):
        points = sample_points(data, min_range_m, common_slip)
        pooled_points += points
        d = metrics["datasets"][dataset]
        if any(p["scored"] for p in points):
            out.append((plot_slip_scatter(points, terrain_names, figdir / f"slip_scatter_{dataset}.png",
                                          f"{dataset} ({column}): predicted against measured", common_slip),
                        f"{dataset}: predicted mean slip and slope of the cells the rover then crossed, against "
                        "the slip and slope it measured there, per terrain"))
        confusions = {t: r["confusion"] for t, r in d["terrains"].items()}
        confusions["all terrains"] = d["all"]["confusion"]
        out.append((plot_risk_confusion(confusions, figdir / f"slip_confusion_{dataset}.png",
                                        f"{dataset} ({column}): slip risk predicted against measured"),
                    f"{dataset}: risk predicted at least {min_range_m:g} m ahead against the measured slip's class"))
    if len(runs) > 1 and metrics["pooled"]:
        if any(p["scored"] for p in pooled_points):
            out.append((plot_slip_scatter(pooled_points, terrain_names, figdir / "slip_scatter_pooled.png",
                                          "all data sets: predicted against measured", common_slip),
                        "all data sets pooled: predicted against measured slip and slope"))
        confusions = {t: r["confusion"] for t, r in metrics["pooled"]["terrains"].items()}
        confusions["all terrains"] = metrics["pooled"]["all"]["confusion"]
        out.append((plot_risk_confusion(confusions, figdir / "slip_confusion_pooled.png",
                                        "all data sets: slip risk predicted against measured"),
                    "all data sets pooled: slip risk predicted against measured"))
    return out
