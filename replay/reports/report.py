"""``tortoise report``: the self-supervised paper's evaluation (Figs. 6-10, Table I) from run folders.

Given run folders of one or several data sets (each the replay of one log: self-supervised at
one or more supervisor thresholds, and hand-trained classifiers applied with ``--no-learning``),
it writes into one folder:

- ``index.html``: a page that opens offline (figures beside it, no scripts, nothing remote);
- ``metrics.json``: every number of the page;
- ``table1.md``: Table I as Markdown;
- ``figures/``: the PNGs (ROC per terrain per data set and column, per mode, pooled; threshold
  sweeps; accuracy against distance driven; belief pictures of test frames; top-down maps).

Columns come from the runs' settings, or from ``roles`` (what a study knows: "self-supervised",
"hand-trained (same traverse)", "hand-trained (prior data set)").
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from classifiers.atomic_files import atomic_dir
from replay.evaluation.patch_roc import patch_roc
from replay.evaluation.table1 import table1, table1_markdown, table1_rows
from replay.reports import figures as fig
from replay.reports import slip_section
from replay.reports.evaluate_runs import (RunRole, adaptation_curve, describe_run, pooled_patches, run_scores,
                                          test_frames)
from replay.reports.html import Page
from replay.reports.jsonable import json_ready
from replay.runs.folder import RunFolder

__all__ = ["write_report", "NOMINAL_THRESHOLD"]

NOMINAL_THRESHOLD = 0.95
# columns whose per-mode ROC curves are not drawn, to keep the page readable (their numbers are in metrics.json)
_NO_PER_MODE_FIGURES = ("self-supervised, online", "hand-trained, prior data set")


def _slug(column: str) -> str:
    """A column name as part of a figure's file name."""
    return column.replace(" ", "_").replace("(", "").replace(")", "")


def _open_runs(paths, roles):
    runs = []
    for i, p in enumerate(paths):
        run = RunFolder(p)
        role = roles[i] if roles is not None else describe_run(run)
        runs.append((run, role))
    classes = runs[0][0].classes if runs else []
    for run, _ in runs:
        if run.classes != classes:
            raise ValueError(f"{run.path}: classes {run.classes} differ from {runs[0][0].path}'s {classes}")
    return runs, classes


def _main_runs(runs) -> dict:
    """{dataset: {column: run}}: per data set one run per column (self-supervised at the nominal
    threshold, or the only threshold present)."""
    table: dict = {}
    logs: dict = {}  # data set -> (log fingerprint, the first run that replayed it)
    for run, role in runs:
        fingerprint = run.settings.get("log_fingerprint")
        first = logs.setdefault(role.dataset, (fingerprint, run))
        if fingerprint != first[0]:
            raise ValueError(f"{run.path}: replayed another log than {first[1].path} (log_fingerprint {fingerprint} "
                             f"vs {first[0]}) though both logs are named {role.dataset!r}; report them separately")
        cols = table.setdefault(role.dataset, {})
        if role.column == "self-supervised":
            prev = cols.get(role.column)
            if prev is None or (abs(role.threshold - NOMINAL_THRESHOLD) <
                                abs(prev[1].threshold - NOMINAL_THRESHOLD)):
                cols[role.column] = (run, role)
        elif role.column in cols:
            raise ValueError(f"{run.path}: data set {role.dataset} has two runs for column {role.column!r}")
        else:
            cols[role.column] = (run, role)
    return table


def _frames_for(dataset_runs: dict, n_test_frames: int, skip_fraction: float, given=None) -> list[int]:
    ref = dataset_runs.get("self-supervised", next(iter(dataset_runs.values())))[0]
    frames = [int(f) for f in given] if given is not None else test_frames(ref, n_test_frames, skip_fraction)
    for run, _ in dataset_runs.values():
        have = {int(r["frame"]) for r in run.frames()}
        missing = [f for f in frames if f not in have]
        if missing:
            raise ValueError(f"{run.path}: lacks test frame {missing[0]} of {ref.path}; runs of one data set must "
                             "replay the same log")
    return frames


_REPORT_ENTRIES = {"index.html", "metrics.json", "table1.md", "figures"}


def _replaceable_report(overwrite: bool):
    """The ``replace`` check of :func:`~classifiers.atomic_files.atomic_dir` for OUT: refused
    without ``overwrite``, and with it only an earlier report is replaced (``--out`` pointed at a
    folder of other work is refused instead of deleted)."""

    def check(path: Path) -> None:
        if not overwrite:
            raise FileExistsError(f"{path}: already exists (use --overwrite to replace it)")
        if not path.is_dir():
            return  # atomic_dir refuses a file
        others = sorted(e.name for e in path.iterdir() if e.name not in _REPORT_ENTRIES)
        if others:
            raise FileExistsError(f"{path}: is not a report folder (holds {', '.join(others[:3])}"
                                  f"{'...' if len(others) > 3 else ''}); refusing to replace it: choose a new folder")

    return check


def _log_frame_images(run: RunFolder, frame: int):
    """(camera image, label image) of a frame from the replayed log, or None if the log is gone."""
    from replay.log.reader import TraverseLog

    try:
        log = TraverseLog.open(run.settings["log"])
        return np.asarray(log.frame(frame).colour_rgb), log.labels(frame)
    except (OSError, ValueError):
        return None


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def write_report(run_paths, out, *, roles: list[RunRole] | None = None, n_test_frames: int = 20,
                 skip_fraction: float = 0.3, belief_frames: int = 3, overwrite: bool = False,
                 title: str = "Tortoise evaluation report", notes: list[str] | None = None,
                 extra: dict | None = None, progress: bool = False, test_frames_of: dict | None = None,
                 figures: bool = True, subsets: dict | None = None) -> dict:
    """Evaluate the run folders and write the report into ``out``; return the metrics.

    ``test_frames_of`` ({data set: frame indices}) fixes the test frames, as a study that chose
    them before replaying does; otherwise they are picked from each data set's runs. With
    ``figures=False`` only the numbers are written (metrics.json, table1.md, a page without
    pictures): for large sweeps whose pictures nobody will look at.

    ``subsets`` ({name: [data set, ...]}) adds a Table I over each named group of data sets
    (e.g. those whose previous data set was recorded under other light), beside the table over
    all of them: ``metrics["table1_subsets"]``, a table each on the page and in ``table1.md``.
    """
    if not run_paths:
        raise ValueError("no run folders given")
    if roles is not None and len(roles) != len(run_paths):
        raise ValueError(f"roles must have one entry per run ({len(run_paths)}); got {len(roles)}")
    if not 8 <= n_test_frames <= 25:
        raise ValueError(f"n_test_frames must be in 8..25 (the paper's range); got {n_test_frames}")
    if belief_frames < 0:
        raise ValueError(f"--belief-frames must be >= 0 (0: no belief pictures); got {belief_frames}")
    if not 0.0 <= skip_fraction < 1.0:
        raise ValueError(f"--skip-fraction must be in [0, 1); got {skip_fraction}")
    out = Path(out)
    runs, classes = _open_runs(run_paths, roles)
    main = _main_runs(runs)
    subsets = _check_subsets(subsets, main)
    with atomic_dir(out, replace=_replaceable_report(overwrite)) as work:
        (work / "figures").mkdir()
        return _write(runs, classes, main, work, n_test_frames, skip_fraction, belief_frames, title, notes,
                      extra, progress, test_frames_of, figures, subsets)


def _check_subsets(subsets, main) -> dict:
    """The named groups of data sets, each non-empty and naming only data sets of the runs."""
    out = {}
    for name, datasets in (subsets or {}).items():
        datasets = [str(d) for d in datasets]
        if not datasets:
            raise ValueError(f"subset {name!r}: names no data set")
        unknown = sorted(set(datasets) - set(main))
        if unknown:
            raise ValueError(f"subset {name!r}: no runs of data set(s) {', '.join(unknown)}; "
                             f"expected some of {', '.join(sorted(main))}")
        out[str(name)] = sorted(set(datasets))
    return out


def _write(runs, classes, main, work, n_test_frames, skip_fraction, belief_frames, title, notes, extra,
           progress, test_frames_of, figures, subsets) -> dict:
    from tqdm import tqdm

    def draw(plot, *args, **kwargs):
        return plot(*args, **kwargs) if figures else None

    figdir = work / "figures"
    page = Page(title, work)
    metrics: dict = {"classes": classes, "n_test_frames": n_test_frames, "skip_fraction": skip_fraction,
                     "datasets": {}, "threshold_sweep": {}, "nominal_threshold": NOMINAL_THRESHOLD}
    order = ["self-supervised", "self-supervised, online", "hand-trained, same traverse", "hand-trained, prior data set",
             "superpixel GBDT, same traverse", "superpixel GBDT, prior data set"]
    columns = sorted({c for cols in main.values() for c in cols},
                     key=lambda c: (order.index(c) if c in order else len(order), c))
    table_inputs = {c: {} for c in columns}
    pooled = {c: ([], []) for c in columns}
    sections = []
    bar = tqdm(total=sum(len(cols) for cols in main.values()), desc="report", unit="run", disable=not progress)
    for dataset in sorted(main):
        cols = main[dataset]
        frames = _frames_for(cols, n_test_frames, skip_fraction, (test_frames_of or {}).get(dataset))
        dm = {"test_frames": frames, "columns": {}}
        figs = []
        for column in columns:
            if column not in cols:
                continue
            run, role = cols[column]
            scores = run_scores(run, frames)
            truth, proba = pooled_patches(run, frames)
            table_inputs[column][dataset] = (truth, proba)
            pooled[column][0].append(truth)
            pooled[column][1].append(proba)
            dm["columns"][column] = {"run": os.path.relpath(run.path, work), "threshold": role.threshold,
                                     "learning": bool(run.settings.get("learning", True)),
                                     "summary": {k: run.summary.get(k) for k in ("frames", "frames_with_model",
                                                                                 "retrains", "labelled_patches",
                                                                                 "pose_error")
                                                 if k in run.summary},
                                     "modes": scores["modes"]}
            if "pose_error" in dm["columns"][column]["summary"]:
                dm["columns"][column]["summary"]["pose_error"] = {
                    k: v for k, v in run.summary["pose_error"].items() if k != "series_xy_m"}
            slug = f"{dataset}_{_slug(column)}"
            curves = scores["modes"]["fused"]["curves"]
            figs.append((draw(fig.plot_roc, curves, classes, figdir / f"roc_{slug}.png",
                                      f"{dataset}: {column}, fused"), f"{dataset}, {column}: ROC per terrain (fused)"))
            for mode, ms in scores["modes"].items():
                if mode == "fused" or not ms["curves"] or column in _NO_PER_MODE_FIGURES:
                    continue
                figs.append((draw(fig.plot_roc, ms["curves"], classes, figdir / f"roc_{slug}_{mode}.png",
                                          f"{dataset}: {column}, {mode} alone"),
                             f"{dataset}, {column}: ROC per terrain, {mode} mode alone"))
            bar.update(1)
        sections.append((dataset, dm, figs))
        metrics["datasets"][dataset] = dm

    # Table I and pooled ROC
    t1 = table1({c: v for c, v in table_inputs.items() if v}, classes)
    metrics["table1"] = t1
    table_md = table1_markdown(t1)
    sub_tables = {}
    for name, datasets in subsets.items():
        inputs = {c: {d: v for d, v in table_inputs[c].items() if d in datasets} for c in table_inputs}
        sub_tables[name] = table1({c: v for c, v in inputs.items() if v}, classes)
        table_md += f"\n## {name}\n\nData sets: {', '.join(datasets)}.\n\n{table1_markdown(sub_tables[name])}"
    if subsets:
        metrics["table1_subsets"] = {name: {"datasets": subsets[name], "table": sub_tables[name]} for name in subsets}
    pooled_figs = []
    metrics["pooled"] = {}
    for column in columns:
        ys, ps = pooled[column]
        if not ys:
            continue
        curves = patch_roc(np.concatenate(ys), np.concatenate(ps), classes)
        metrics["pooled"][column] = {t: c for t, c in curves.items()}
        slug = _slug(column)
        pooled_figs.append((draw(fig.plot_roc, curves, classes, figdir / f"roc_pooled_{slug}.png",
                                         f"all data sets: {column}"), f"all data sets pooled: {column}"))
    pooled_figs.append((draw(fig.plot_table1, t1, figdir / "table1.png"), "Table I: means with 95 % intervals"))

    # threshold sweep (Figs. 8-10)
    sweep_figs = []
    by_dataset: dict = {}
    for run, role in runs:
        if role.column == "self-supervised":
            by_dataset.setdefault(role.dataset, {})[role.threshold] = run
    for dataset, thr_runs in sorted(by_dataset.items()):
        if len(thr_runs) < 2:
            continue
        frames = metrics["datasets"][dataset]["test_frames"]
        per_thr = {}
        for thr, run in sorted(thr_runs.items()):
            truth, proba = pooled_patches(run, frames)
            per_thr[thr] = {"curves": patch_roc(truth, proba, classes)}
            if run.settings.get("learning", True):  # a fixed classifier's run did not label or retrain
                per_thr[thr]["summary"] = {"labelled_patches": run.summary.get("labelled_patches"),
                                           "retrains": run.summary.get("retrains")}
        metrics["threshold_sweep"][dataset] = per_thr
        for terrain in classes:
            curves = {thr: v["curves"].get(terrain) for thr, v in per_thr.items()}
            if all(c is None for c in curves.values()):
                continue
            sweep_figs.append((draw(fig.plot_threshold_sweep, curves, terrain, figdir / f"sweep_{dataset}_{terrain}.png",
                                                        f"{dataset}: {terrain}, by supervisor threshold"),
                               f"{dataset}: {terrain} ROC for each supervisor threshold"))

    # slip: predicted slip and risk against the slip measured later (replay/reports/slip_section.py)
    slip_of = slip_section.slip_runs(main, order)
    metrics["slip"] = slip_section.slip_metrics(slip_of, work)
    slip_figs = slip_section.section_figures(slip_of, metrics["slip"], classes, figdir) if figures else []

    # online adaptation and pictures
    adapt_figs, belief_figs, map_figs = [], [], []
    metrics["adaptation"] = {}
    for dataset, dm, _ in sections:
        series = {}
        for column, (run, _) in main[dataset].items():
            d, acc = adaptation_curve(run)
            series[column] = (d, acc)
            metrics["adaptation"].setdefault(dataset, {})[column] = {"distance_m": d, "accuracy": acc}
        adapt_figs.append((draw(fig.plot_adaptation, series, figdir / f"adaptation_{dataset}.png",
                                               f"{dataset}: accuracy on each labelled frame"),
                           f"{dataset}: patch accuracy on each labelled frame against distance driven"))
        if "self-supervised" not in main[dataset] or not figures:
            continue
        run = main[dataset]["self-supervised"][0]
        frames = dm["test_frames"]
        for f in [frames[i] for i in np.unique(np.linspace(0, len(frames) - 1, min(belief_frames, len(frames))).astype(int))] if belief_frames else []:
            pred_map = run.image(f)
            imgs = _log_frame_images(run, f) if pred_map is not None else None
            if imgs is None or imgs[1] is None:
                continue
            risk_map, whose = slip_section.belief_risk_map(run, slip_of.get(dataset, (None, None))[1], f)
            belief_figs.append((draw(fig.plot_belief, imgs[0], pred_map, imgs[1], classes,
                                                figdir / f"belief_{dataset}_{f:06d}.png",
                                                f"{dataset}, frame {f}: self-supervised", risk_map=risk_map),
                                f"{dataset}, frame {f}: predicted class per patch (left) and truth (right)" if risk_map
                                is None else f"{dataset}, frame {f}: predicted class per patch (left), truth (middle) "
                                f"and predicted slip risk per patch (right; from {whose})"))
        xy, pred, truth = _map_patches(run)
        tr = run.trajectory()
        tt = run.true_trajectory()
        map_figs.append((draw(fig.plot_traverse_map, 
            np.c_[tr["x_m"], tr["y_m"]], xy, pred, truth, classes, figdir / f"map_{dataset}.png",
            f"{dataset}: self-supervised, last belief per patch",
            true_path_xy=None if tt is None else np.c_[tt["x_m"], tt["y_m"]]),
            f"{dataset}: top-down map of the traverse (tracked path solid, true path dashed)"))
    bar.close()
    if extra:
        metrics.update(extra)

    # the page
    page.paragraph(f"{len(runs)} runs over {len(main)} data sets; terrains: {', '.join(classes)}. "
                   f"Test frames per data set: up to {n_test_frames} evenly spaced labelled frames after the first "
                   f"{skip_fraction:.0%} of them (where hand-trained classifiers take their training frames). A patch's "
                   "truth is the majority label of its pixels; a patch is 'unclassified' below the confidence threshold "
                   "that traces each ROC curve.")
    for n in notes or []:
        page.paragraph(n, note=True)
    page.heading("Table I")
    page.table(table1_rows(t1), [""] + list(t1))
    page.paragraph("The paper (Brooks & Iagnemma, Table I, real data): self-supervised 65.0 % [43.5 - 86.5], "
                   "manual 76.6 % [60.7 - 92.5], manual on the prior data set 55.2 % [35.3 - 75.1]; "
                   "%TP/(%TP+%FP) 0.87, 0.91 and 0.68. Intervals here: Student t.", note=True)
    for name, sub in sub_tables.items():
        page.heading(f"Table I: {name}", level=3)
        page.paragraph(f"The same statistics over the data sets {', '.join(subsets[name])} only.")
        page.table(table1_rows(sub), [""] + list(sub))
    page.figures(pooled_figs)
    page.heading("Per data set")
    for dataset, dm, figs in sections:
        page.heading(dataset, level=3)
        rows = []
        for column, cm in dm["columns"].items():
            fused = cm["modes"]["fused"]
            per_mode = ", ".join(f"{m} {_pct(v['accuracy'])}" for m, v in cm["modes"].items() if m != "fused")
            rows.append([column, fused["patches"], _pct(fused["accuracy"]), _pct(fused["coverage"]), per_mode or "-"])
        page.table(rows, ["column", "test patches", "accuracy (fused)", "predicted", "each mode alone"])
        page.figures(figs)
    if sweep_figs:
        page.heading("Supervisor threshold sweep")
        page.paragraph("Self-supervised runs of the same data set with different vibration-confidence thresholds "
                       "(the paper's Figs. 8-10).")
        page.figures(sweep_figs)
    page.heading("Online adaptation")
    page.figures(adapt_figs)
    page.heading("Slip risk")
    if metrics["slip"]["datasets"]:
        page.paragraph("For every slip sample the rover measured (eq. 11 over a window), the risk it had predicted for "
                       "the cells its body then crossed: each cell's latest prediction made while it was at least "
                       f"{slip_section.MIN_RANGE_M:g} m ahead, the most frequent class among them, against the measured "
                       "slip's class by the common thresholds 0.3 / 0.6; predicted slope and mean slip against the "
                       "tilt-sensor slope and the measured slip (MAE, bias in brackets). Samples of a terrain with no "
                       "curve yet, or whose cells were never seen ahead with a visual model, are not scored.")
        page.table(slip_section.section_rows(metrics["slip"]), slip_section.SECTION_HEADER)
        page.figures(slip_figs)
    else:
        page.paragraph("No self-supervised run here has measured slip samples (runs replayed before slip_samples.csv "
                       "existed, or without learning).", note=True)
    if belief_figs or map_figs:
        page.heading("Seeing the belief")
        page.figures(belief_figs + map_figs)
    extra_sections = (extra or {}).get("report_sections", [])
    for sec in extra_sections:
        page.heading(sec["title"])
        for p in sec.get("paragraphs", []):
            page.paragraph(p)
        if sec.get("table"):
            page.table(sec["table"]["rows"], sec["table"]["header"])
        if sec.get("figures"):
            page.figures([(work / f, c) for f, c in sec["figures"]])

    clean = json_ready(metrics)
    (work / "metrics.json").write_text(json.dumps(clean, indent=1, sort_keys=True) + "\n")
    (work / "table1.md").write_text(f"# Table I\n\n{table_md}")
    (work / "index.html").write_text(page.render())
    return clean


def _map_patches(run: RunFolder):
    """The last belief about every patch the run saw: world x/y, predicted class, truth (-1 none)."""
    last: dict = {}
    for r in run.frames():
        t = run.frame(int(r["frame"]))
        ok = np.isfinite(t["proba"]).all(axis=1)
        pred = np.where(ok, np.nan_to_num(t["proba"]).argmax(axis=1), -1)
        truth = t["truth"] if "truth" in t else np.full(pred.shape, -1)
        for pid, x, y, p, tr in zip(t["patch_id"], t["x_m"], t["y_m"], pred, truth):
            if p >= 0:
                last[int(pid)] = (float(x), float(y), int(p), int(tr))
    if not last:
        return np.zeros((0, 2)), np.zeros(0, int), np.zeros(0, int)
    v = np.array([last[k] for k in sorted(last)])
    return v[:, :2], v[:, 2].astype(int), v[:, 3].astype(int)
