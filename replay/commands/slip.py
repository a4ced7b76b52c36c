"""``tortoise slip``: fit per-terrain slip-vs-slope curves and their risk thresholds; extract samples.

``slip fit CSV`` fits one curve per terrain (Gaussian basis, slip paper eqs. 4-7) and prints the
Table III thresholds shifted by each terrain's slope MAE (eqs. 8-10); ``slip extract LOG`` writes
the (terrain, slope, slip) samples the rover measured on a traverse log, for ``slip fit``.
See ``docs/slip.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

NAME = "slip"
HELP = "fit slip-vs-slope curves and terrain-dependent slip-risk thresholds; extract measured slip from a log"
DESCRIPTION = (
    "Terrain-dependent slip risk (the slip paper): per-terrain slip-vs-slope curves on Gaussian basis "
    "functions with M and sigma chosen by cross-validation, the common thresholds s = 0.3 / 0.6 moved "
    "down each curve by the slope-estimation MAE (Table III), and the samples a rover measured on a log."
)


def _mae(text: str):
    """'terrain=deg' or a bare 'deg' (every terrain)."""
    name, sep, value = text.rpartition("=")
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected terrain=degrees or degrees; got {text!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"MAE must be a finite number of degrees >= 0; got {text!r}")
    if sep and not name.strip():
        raise argparse.ArgumentTypeError(f"expected terrain=degrees; got {text!r}")
    return (name.strip() if sep else None, v)


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number; got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number; got {text!r}")
    return v


def add_arguments(parser):
    from agent.slip import DEFAULT_MAE_DEG

    sub = parser.add_subparsers(dest="slip_command", metavar="ACTION", required=True)
    fmt = {"formatter_class": argparse.ArgumentDefaultsHelpFormatter}

    p = sub.add_parser("fit", **fmt, help="fit per-terrain curves to a slip CSV and print Table III",
                       description="Fit one slip-vs-slope curve per terrain of CSV (columns terrain, slope_deg, slip; "
                       "others ignored) and print each terrain's risk thresholds shifted by its slope MAE.")
    p.add_argument("csv", metavar="CSV", help="samples: columns terrain, slope_deg (degrees, uphill positive), slip (ratio in [-1, 1])")
    p.add_argument("--mae", type=_mae, action="append", default=[], metavar="TERRAIN=DEG",
                   help=f"slope-estimation MAE of a terrain in degrees (repeatable), or a bare DEG for every terrain; "
                   f"terrains not named get {DEFAULT_MAE_DEG:g}")
    p.add_argument("--min-samples", type=int, default=10, help="fewest samples a terrain needs for a curve (fewer: skipped, with a note)")
    p.add_argument("--folds", type=int, default=5, help="cross-validation folds of the M x sigma grid search")
    p.add_argument("--seed", type=int, default=0, help="seed of the cross-validation folds")
    p.add_argument("--json", action="store_true", help="print one JSON object (thresholds and curve parameters per terrain)")
    p.add_argument("--plot", metavar="FILE.png", help="also draw the curves, uncertainty bands and risk bands (Fig. 13)")

    p = sub.add_parser("extract", **fmt, help="write the (terrain, slope, slip) samples measured on a log",
                       description="Replay a log's sensors through the pose tracker and the slip meter (eq. 11 over "
                       "windows; slope from the tilt sensor) and write one CSV row per window.")
    p.add_argument("log", metavar="LOG", help="traverse log folder")
    p.add_argument("--out", required=True, metavar="CSV", help="CSV to write (t_start_s,t_end_s,terrain,slope_deg,slip,distance_m)")
    p.add_argument("--vibration-model", metavar="MODEL",
                   help="label the terrain with this vibration supervisor (tortoise vibration train); default: the log's ground truth")
    p.add_argument("--threshold", type=float, default=None, help="supervisor confidence gate; None: the model's")
    p.add_argument("--window-s", type=_positive, default=10.0, help="seconds of driving per slip sample (10 s: 0.3 m at 3 cm/s)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")

    p = sub.add_parser("slope", **fmt, help="slope ahead in every frame of a log, and its MAE per terrain",
                       description="RANSAC plane of the region of interest ahead of the rover in every stereo frame "
                       "(rover frame levelled by the tilt sensor); with ground truth, the MAE per terrain against the "
                       "heightmap plane of the same region (the --mae of 'slip fit').")
    p.add_argument("log", metavar="LOG", help="traverse log folder")
    p.add_argument("--ahead-m", type=_positive, default=1.0, help="start of the region, ahead of the body origin (m)")
    p.add_argument("--width-m", type=_positive, default=0.8, help="width of the region (m)")
    p.add_argument("--area-m2", type=_positive, default=0.8, help="area of the region (m^2); its length is area / width")
    p.add_argument("--threshold-m", type=_positive, default=0.06, help="RANSAC inlier distance (m)")
    p.add_argument("--cell-m", type=_positive, default=0.04, help="points thinned to one per cell of this size (m)")
    p.add_argument("--seed", type=int, default=0, help="RANSAC seed (frame i uses seed + i)")
    p.add_argument("--out", metavar="CSV", help="also write one row per frame (index,t_s,slope_deg,n_inliers,truth_slope_deg,terrain)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")

    p = sub.add_parser("simulate", **fmt, help="samples of the simulator's slip laws, their true thresholds, the online curve's error",
                       description="Draw (terrain, slope, slip) samples from the simulator's per-terrain slip laws at slopes "
                       "uniform in [0, --max-slope-deg] (a test bed that climbs set slopes), write them as a CSV for "
                       "'slip fit', and print the laws' true shifted thresholds; --learning-curve streams the samples into "
                       "online curves and plots their error against the number of samples.")
    p.add_argument("--out", required=True, metavar="CSV", help="CSV to write (terrain,slope_deg,slip)")
    p.add_argument("--terrains", default="sand,rock,grass", help="comma-separated simulator terrains")
    p.add_argument("--n", type=int, default=300, help="samples per terrain")
    p.add_argument("--max-slope-deg", type=_positive, default=22.0, help="largest slope drawn (deg)")
    p.add_argument("--seed", type=int, default=0, help="seed of the samples (and of the curves' folds)")
    p.add_argument("--mae", type=_mae, action="append", default=[], metavar="TERRAIN=DEG",
                   help=f"slope MAE per terrain for the thresholds (as in 'slip fit'); terrains not named get {DEFAULT_MAE_DEG:g}")
    p.add_argument("--learning-curve", metavar="FILE.png", help="also stream the samples into online curves and plot their error")
    p.add_argument("--window", type=int, default=1000, help="online curves keep this many newest samples (the agent's default)")
    p.add_argument("--json", action="store_true", help="print one JSON object")

    p = sub.add_parser("evaluate", **fmt, help="run the learning agent on a log: predicted slip risk against the slip measured later",
                       description="Run the self-supervised agent over LOG (it measures its slip, refits the curves online "
                       "and predicts the risk of every patch ahead); for every slip sample it measured, compare the risk it "
                       "had predicted for that ground (seen at least --min-range-m ahead) with the measured slip's class "
                       "(common thresholds 0.3 / 0.6): accuracy and confusion per terrain, and the curves it ended with.")
    p.add_argument("log", metavar="LOG", help="traverse log folder")
    p.add_argument("--vibration-model", required=True, metavar="MODEL", help="the supervisor (tortoise vibration train)")
    p.add_argument("--threshold", type=float, default=None, help="supervisor confidence gate; None: the agent's default")
    p.add_argument("--min-range-m", type=_positive, default=1.5, help="a prediction counts if made while the patch was this far ahead")
    p.add_argument("--prior", metavar="CSV", help="slip samples from earlier traverses (slip extract) to start the curves from")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _evaluate(args) -> int:
    from agent.config import AgentConfig
    from classifiers.vibration import VibrationClassifier
    from replay.evaluation.slip import risk_against_measured, run_agent_slip
    from replay.log.reader import TraverseLog

    log = TraverseLog.open(args.log)
    model = VibrationClassifier.load(args.vibration_model)
    config = AgentConfig() if args.threshold is None else AgentConfig(supervisor_threshold=args.threshold)
    prior = None
    if args.prior:
        from replay.datasets.slip import read_slip_csv

        prior = read_slip_csv(args.prior)
    run = run_agent_slip(log, model, config, prior=prior, progress=sys.stderr.isatty())
    scores = risk_against_measured(run, cell_m=config.cell_m, min_range_m=args.min_range_m)
    pred = run["agent"].slip.predictor
    curves = {t: {**pred.thresholds(t).to_dict(), "curve": pred.curve(t).curve_params()} for t in pred.terrains_}
    counts = {}
    for s in run["samples"]:
        counts[s.terrain] = counts.get(s.terrain, 0) + 1
    result = {"log": str(args.log), "prior": args.prior, "frames": len(run["frames"]), "measured_samples": dict(sorted(counts.items())),
              "windows_dropped": dict(run["agent"].slip.meter.n_dropped_),
              "risk": scores, "curves": curves}
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{len(run['frames'])} frames, {len(run['samples'])} slip samples measured ({', '.join(f'{k} {v}' for k, v in sorted(counts.items()))}); "
          f"windows dropped: {result['windows_dropped']}")
    for terrain, r in scores.items():
        acc = "n/a" if r["accuracy"] is None else f"{100 * r['accuracy']:.1f} %"
        print(f"  {terrain}: {r['scored']} scored ({r['no_prediction']} without a prediction), accuracy {acc}")
        print("    confusion (rows measured low/medium/high, columns predicted): " + str(r["confusion"]))
    for t, c in curves.items():
        print(f"  curve {t}: n = {c['curve']['n_samples']}, thresholds {c['low_medium']['slope_deg']} / {c['medium_high']['slope_deg']} deg")
    return 0


def _mae_dict(pairs, terrains, where):
    from agent.slip import DEFAULT_MAE_DEG

    mae, default = {}, DEFAULT_MAE_DEG
    for name, value in pairs:
        if name is None:
            default = value
        elif name not in terrains:
            raise ValueError(f"--mae {name}={value:g}: terrain {name!r} is not in {where} (terrains: {', '.join(terrains)})")
        else:
            mae[name] = value
    return {t: mae.get(t, default) for t in terrains}


def _simulate(args) -> int:
    from classifiers.slip_risk import terrain_thresholds
    from replay.datasets.slip import LawCurve, simulate_slip_samples, write_samples_csv
    from replay.evaluation.slip import online_learning_curve, plot_learning_curve

    terrains = [t.strip() for t in args.terrains.split(",") if t.strip()]
    samples = simulate_slip_samples(terrains, args.n, args.max_slope_deg, args.seed)
    mae = _mae_dict(args.mae, terrains, "--terrains")
    n = write_samples_csv(args.out, samples)
    truth = {t: LawCurve(t, 0.0, args.max_slope_deg) for t in terrains}
    result = {"out": str(args.out), "n_rows": n, "seed": args.seed,
              "truth": {t: terrain_thresholds(truth[t], mae[t]).to_dict() for t in terrains}}
    if args.learning_curve:
        schedule = sorted({int(round(v)) for v in np.geomspace(10, args.n, 12)})
        curves = online_learning_curve(samples, truth, mae, schedule,
                                       {"window": args.window, "random_state": args.seed})
        plot_learning_curve(curves, args.learning_curve)
        result["learning_curve"] = curves
        result["plot"] = str(args.learning_curve)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{n} samples ({args.n} per terrain, slopes 0 to {args.max_slope_deg:g} deg, seed {args.seed}) -> {args.out}")
    print("true thresholds of the simulator's laws (slope_deg / slip at low|medium and medium|high):")
    for t in terrains:
        d = result["truth"][t]
        fmt_b = lambda b: ("not reached" if b["slope_deg"] is None else f"{b['slope_deg']:.2f} deg / {b['slip']:.3f}")  # noqa: E731
        print(f"  {t:<8} MAE {d['mae_deg']:.2f}: {fmt_b(d['low_medium'])}, {fmt_b(d['medium_high'])}")
    if args.learning_curve:
        print(f"online curves (window {args.window}): n, RMSE, threshold errors (deg) -> {args.learning_curve}")
        for t, r in result["learning_curve"].items():
            cells = [f"{k}: {e:.3f} ({a:.2f}, {b:.2f})" for k, e, (a, b) in zip(r["n"], r["rmse"], r["threshold_error_deg"])]
            print(f"  {t:<8} " + "; ".join(cells))
    return 0


def _slope(args) -> int:
    from replay.datasets.slip import measure_log_slope_ahead, write_rows_csv

    rows, summary = measure_log_slope_ahead(args.log, ahead_m=args.ahead_m, width_m=args.width_m, area_m2=args.area_m2,
                                            threshold_m=args.threshold_m, cell_m=args.cell_m, seed=args.seed,
                                            progress=sys.stderr.isatty())
    if args.out:
        write_rows_csv(args.out, rows, ("index", "t_s", "slope_deg", "n_inliers", "truth_slope_deg", "terrain"))
        summary["out"] = str(args.out)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"{summary['n_fitted']} of {summary['n_frames']} frames with a slope ahead ({args.area_m2:g} m^2 from "
          f"{args.ahead_m:g} m ahead) in {args.log}")
    if summary["mae_deg"]:
        print("  MAE against the heightmap: " + ", ".join(f"{k} {v:.2f} deg (n = {summary['n'][k]})"
                                                       for k, v in summary["mae_deg"].items()))
        print("  for slip fit: " + " ".join(f"--mae {k}={v:.2f}" for k, v in summary["mae_deg"].items()))
    else:
        print("  no ground truth: no MAE")
    if args.out:
        print(f"  per frame: {args.out}")
    return 0


def _fit(args) -> int:
    from agent.slip import SlipPredictor
    from replay.datasets.slip import read_slip_csv
    from replay.evaluation.slip import plot_slip_risk, terrain_report, threshold_table

    if args.min_samples < 3 or args.folds < 2:
        raise ValueError(f"--min-samples must be >= 3 and --folds >= 2; got {args.min_samples}, {args.folds}")
    samples = read_slip_csv(args.csv)
    terrains = samples.terrains
    mae = _mae_dict(args.mae, terrains, args.csv)
    counts = {t: int(samples.of(t)[0].size) for t in terrains}
    skipped = {t: n for t, n in counts.items() if n < args.min_samples}
    keep = [t for t in terrains if t not in skipped]
    if not keep:
        raise ValueError(f"{args.csv}: no terrain has --min-samples {args.min_samples} samples ({counts})")
    for t, n in skipped.items():
        print(f"note: terrain {t!r} has {n} sample(s) (< --min-samples {args.min_samples}); no curve", file=sys.stderr)
    m = ~np.isin(samples.terrain, list(skipped))
    predictor = SlipPredictor(mae_deg=mae, curve_params={"window": None, "min_samples": args.min_samples,
                                                         "cv_folds": args.folds, "random_state": args.seed})
    predictor.fit(samples.terrain[m], samples.slope_deg[m], samples.slip[m])
    reports = [terrain_report(predictor, samples, t) for t in predictor.terrains_]
    if args.plot:
        plot_slip_risk(predictor, samples, args.plot)
    if args.json:
        print(json.dumps({"csv": str(args.csv), "terrains": reports, "skipped": skipped,
                          **({"plot": str(args.plot)} if args.plot else {})}))
        return 0
    print(threshold_table(predictor, samples))
    for r in reports:
        c = r["curve"]
        print(f"{r['terrain']}: M = {c['n_basis']}, sigma = {c['sigma_deg']:g} deg, noise std {c['noise_std']:.3f}, "
              f"slopes {c['slope_range_deg'][0]:.1f} to {c['slope_range_deg'][1]:.1f} deg")
    if args.plot:
        print(f"plot: {args.plot}")
    return 0


def _extract(args) -> int:
    from classifiers.vibration import VibrationClassifier
    from replay.datasets.slip import measure_log_slip, write_slip_csv

    model = VibrationClassifier.load(args.vibration_model) if args.vibration_model else None
    samples, info = measure_log_slip(args.log, vibration_model=model, window_s=args.window_s, threshold=args.threshold,
                                     progress=sys.stderr.isatty())
    if not samples:
        raise ValueError(f"{args.log}: no usable slip sample (windows dropped: {info['n_dropped']}); "
                         "try a shorter --window-s or a lower --threshold")
    n = write_slip_csv(args.out, samples)
    info["out"] = str(args.out)
    by_terrain = {}
    for s in samples:
        by_terrain[s.terrain] = by_terrain.get(s.terrain, 0) + 1
    info["per_terrain"] = dict(sorted(by_terrain.items()))
    if args.json:
        print(json.dumps(info))
        return 0
    print(f"{n} slip samples from {args.log} ({args.window_s:g} s windows; terrain from the {info['terrain_source']}) -> {args.out}")
    print("  per terrain: " + ", ".join(f"{k} {v}" for k, v in info["per_terrain"].items()))
    dropped = info["n_dropped"]
    print(f"  windows dropped: {dropped['label']} without one confident terrain, {dropped['stopped']} stopped, "
          f"{dropped['range']} slip outside [-1, 1]")
    return 0


def run(args) -> int:
    return {"fit": _fit, "extract": _extract, "slope": _slope, "simulate": _simulate, "evaluate": _evaluate}[args.slip_command](args)
