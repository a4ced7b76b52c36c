"""Table I of the self-supervised paper: %TP and %TP/(%TP+%FP) over data sets and terrains.

Each (data set, terrain present in its test frames) pair gives one value of each metric, read at
the end point of its ROC curve (no patch left unclassified). The table reports their mean, the
mean's 95 % confidence interval and the standard deviation. The paper does not say how its
interval was computed; we use Student's t with n - 1 degrees of freedom (the normal
approximation is too narrow for the 10-20 pairs of a study), clipped to the metric's range,
and say so in the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from replay.evaluation.patch_roc import patch_roc, roc_end_point

__all__ = ["MetricSummary", "summarise", "end_points", "table1", "table1_rows", "table1_markdown"]


@dataclass(frozen=True)
class MetricSummary:
    """Mean, its 95 % confidence interval (Student t), sample standard deviation and count."""

    mean: float | None
    ci_low: float | None
    ci_high: float | None
    std: float | None
    n: int

    def to_dict(self) -> dict:
        return {"mean": self.mean, "ci95": [self.ci_low, self.ci_high], "std": self.std, "n": self.n}


def summarise(values, confidence: float = 0.95, bounds: tuple[float, float] | None = None) -> MetricSummary:
    """Summary of the finite values (None and NaN are left out and not counted).

    ``bounds`` clips the interval to the metric's possible range (0-100 % for %TP, 0-1 for the
    ratio), which a t interval over a few widely spread values can leave.
    """
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    v = v[np.isfinite(v)]
    n = int(v.size)
    if n == 0:
        return MetricSummary(None, None, None, None, 0)
    mean = float(v.mean())
    if n == 1:
        return MetricSummary(mean, None, None, None, 1)
    std = float(v.std(ddof=1))
    half = float(stats.t.ppf(0.5 + confidence / 2, n - 1)) * std / math.sqrt(n)
    lo, hi = mean - half, mean + half
    if bounds is not None:
        lo, hi = max(lo, bounds[0]), min(hi, bounds[1])
    return MetricSummary(mean, lo, hi, std, n)


def end_points(datasets: dict, terrain_names) -> list[dict]:
    """One row per (data set, terrain): ``datasets`` maps a name to (truth, proba) of its test patches."""
    rows = []
    for name, (truth, proba) in datasets.items():
        for terrain, curve in patch_roc(truth, proba, terrain_names).items():
            rows.append({"dataset": name, "terrain": terrain, **roc_end_point(curve)})
    return rows


def table1(classifiers: dict, terrain_names) -> dict:
    """Table I for several classifiers: ``classifiers`` maps a column name to ``{dataset: (truth, proba)}``.

    Returns ``{column: {"tp_pct": MetricSummary dict, "precision_ratio": ..., "rows": [...]}}``.
    """
    out = {}
    for column, datasets in classifiers.items():
        rows = end_points(datasets, terrain_names)
        out[column] = {
            "tp_pct": summarise((r["tp_pct"] for r in rows), bounds=(0.0, 100.0)).to_dict(),
            "precision_ratio": summarise((r["precision_ratio"] for r in rows), bounds=(0.0, 1.0)).to_dict(),
            "never_predicted": sum(r["precision_ratio"] is None for r in rows),
            "rows": rows,
        }
    return out


def _fmt(x, pct: bool) -> str:
    if x is None:
        return "-"
    return f"{x:.1f}%" if pct else f"{x:.2f}"


_ROWS = (("Mean % true pos. [95 % conf. int.]", "tp_pct", "mean"),
         ("St. dev. of % true pos.", "tp_pct", "std"),
         ("Mean %TP/(%TP+%FP) [95 % conf. int.]", "precision_ratio", "mean"),
         ("St. dev. of %TP/(%TP+%FP)", "precision_ratio", "std"),
         ("(data set, terrain) pairs", "tp_pct", "n"))


def table1_rows(table: dict) -> list[list[str]]:
    """Table I as text cells in the paper's layout: one row per statistic (label first, then one
    cell per classifier column), the last row the number of (data set, terrain) pairs."""
    rows = []
    for label, key, what in _ROWS:
        pct = key == "tp_pct"
        cells = [label]
        for s in (table[c][key] for c in table):
            if what == "mean":
                lo, hi = s["ci95"]
                ci = f" [{_fmt(lo, pct)} - {_fmt(hi, pct)}]" if lo is not None else ""
                cells.append(f"{_fmt(s['mean'], pct)}{ci}")
            elif what == "std":
                cells.append(_fmt(s["std"], pct))
            else:
                cells.append(str(s["n"]))
        rows.append(cells)
    return rows


def table1_markdown(table: dict) -> str:
    """Table I as Markdown, in the paper's layout (columns: classifiers; rows: the four statistics)."""
    cols = list(table)
    lines = ["| | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(cells) + " |" for cells in table1_rows(table)[:4]]
    n = ", ".join(f"{c}: {table[c]['tp_pct']['n']}" for c in cols)
    lines.append("")
    lines.append(f"Pairs of (data set, terrain) per column: {n}. Intervals: Student t, n - 1 degrees of freedom, clipped to the metric's range.")
    return "\n".join(lines) + "\n"
