"""Benchmark: corrupted traverse logs through every command that reads logs, counting failures.

Not a speed benchmark: it counts how the commands behave on seeded corrupted copies of a small
log (:mod:`replay.log.corrupt`). Each variant runs through ``log check``, ``log info``,
``vibration evaluate`` and ``visual evaluate --log`` in this process (``replay.cli.main``), and
each run is sorted into one outcome:

- ``traceback``: an exception escaped the command (anything but the one-line error);
- ``silent``: the command exited 0 on a log that ``docs/log-format.md`` forbids, in a part of the
  log the command reads (``log info`` reads no samples or images, so a corrupt image is not a
  silent acceptance there);
- ``noise``: a refusal that printed more than the one ``tortoise: error: ...`` line, or any
  warning;
- ``hang``: no answer within the time limit;
- ``false_refusal``: a legal change refused;
- ``refused`` / ``accepted``: the right answers.

Every fourth variant is of a stereo-pair log (left/right PNGs, a baseline, matcher parameters),
run through the three commands that do not need a visual model trained on depth frames.
``tortoise bench fuzz`` runs 330 variants (about 1240 runs; ``--quick``: 40); the goal is zero
tracebacks, silent acceptances, noise and hangs.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import signal
import tempfile
import threading
import time
import warnings
from collections import Counter
from pathlib import Path

from replay.log.corrupt import PARTS, corrupt, write_base_log

NAME = "fuzz"
DESCRIPTION = "seeded corrupted logs through log check/info, vibration evaluate, visual evaluate --log: failure counts"

_ALL = set(PARTS)
_OPEN = {"manifest", "structure", "frames_table"}  # what opening a log reads
COMMANDS = {
    "log check": (["log", "check", "{log}"], _ALL),
    "log info": (["log", "info", "{log}"], _OPEN | {"ground_truth_rows"}),
    "vibration evaluate": (["vibration", "evaluate", "{log}", "--model", "{vibration_model}"],
                           _OPEN | {"flac_samples", "ground_truth_rows"}),
    "visual evaluate": (["visual", "evaluate", "--log", "{log}", "--model", "{visual_model}"],
                        _OPEN | {"colour", "depth", "labels", "ground_truth_rows"}),
}
OUTCOMES = ("traceback", "silent", "noise", "hang", "false_refusal", "refused", "accepted")


class _Timeout(BaseException):
    pass


def prepare(workdir) -> dict:
    """Write the base log and train the two models the evaluate commands need; return the paths."""
    from replay.cli import main

    workdir = Path(workdir)
    base = write_base_log(workdir / "base")
    paths = {"base": base, "stereo_base": write_base_log(workdir / "stereo_base", stereo=True),
             "vibration_model": workdir / "vibration.model", "visual_model": workdir / "visual.model"}
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        for argv in (["vibration", "train", str(base), "--out", str(paths["vibration_model"]), "--window-s", "0.5",
                      "--search-folds", "2", "--C-grid", "1", "--coef0-grid", "1"],
                     ["visual", "train", "--log", str(base), "--out", str(paths["visual_model"]),
                      "--samples-per-class", "60", "--min-labelled", "0.3"]):
            if main(argv) != 0:
                raise RuntimeError(f"fuzz: preparing the base failed: {' '.join(argv)}")
    return paths


def run_command(argv: list[str], timeout_s: float = 60.0) -> dict:
    """Run ``tortoise ARGV`` in this process; return rc, stdout, stderr, warnings, exception."""
    from replay.cli import main

    out, err = io.StringIO(), io.StringIO()
    result = {"rc": None, "exception": None}
    use_alarm = threading.current_thread() is threading.main_thread() and hasattr(signal, "SIGALRM")
    if use_alarm:
        def on_alarm(signum, frame):
            raise _Timeout()

        previous = signal.signal(signal.SIGALRM, on_alarm)
        signal.setitimer(signal.ITIMER_REAL, timeout_s)
    c_err = stack_fd = None
    try:
        c_err = tempfile.TemporaryFile()  # what C code writes to file descriptor 2 counts too
        stack_fd = os.dup(2)
        os.dup2(c_err.fileno(), 2)
        with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stdout(out), \
                contextlib.redirect_stderr(err):
            warnings.simplefilter("always")
            try:
                result["rc"] = main(argv)
            except _Timeout:
                result["exception"] = "hang"
            except SystemExit as exc:
                result["rc"] = exc.code if isinstance(exc.code, int) else 1
            except BaseException as exc:  # noqa: BLE001 -- the point is to count them
                result["exception"] = f"{type(exc).__name__}: {str(exc)[:200]}"
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
        if stack_fd is not None:
            os.dup2(stack_fd, 2)
            os.close(stack_fd)
    c_err.seek(0)
    c_text = c_err.read().decode("utf-8", "replace")
    c_err.close()
    result.update(stdout=out.getvalue(), stderr=c_text + err.getvalue(),
                  warnings=[f"{w.category.__name__}: {w.message}" for w in caught])
    return result


def classify(corruption, reads: set, result: dict) -> str:
    """The outcome of one run (see the module docstring)."""
    if result["exception"] == "hang":
        return "hang"
    if result["exception"] is not None:
        return "traceback"
    if result["warnings"]:
        return "noise"
    if result["rc"] == 0:
        if corruption.forbidden and corruption.part in reads:
            return "silent"
        return "accepted"
    lines = [line for line in result["stderr"].splitlines() if line.strip()]
    if len(lines) != 1 or not lines[0].startswith("tortoise: error: ") or result["stdout"].strip():
        return "noise"
    if corruption.forbidden is False:
        return "false_refusal"
    return "refused"


def fuzz(n_variants: int, seed: int = 0, commands=None, workdir=None, progress=None) -> dict:
    """Run ``n_variants`` seeded corruptions through ``commands``; return counts and examples."""
    commands = list(commands or COMMANDS)
    with contextlib.ExitStack() as stack:
        if workdir is None:
            workdir = stack.enter_context(tempfile.TemporaryDirectory(prefix="tortoise-fuzz-"))
        workdir = Path(workdir)
        paths = prepare(workdir)
        counts = Counter()
        by_command = {c: Counter() for c in commands}
        examples = {k: [] for k in OUTCOMES[:5]}
        kinds = Counter()
        t0 = time.perf_counter()
        for i in range(n_variants):
            variant_seed = seed * 1_000_003 + i
            stereo = i % 4 == 3  # every fourth variant is of a stereo-pair log (not for visual evaluate:
            # the visual model is trained on depth frames, and SGBM on 32x24 pairs gives no ground)
            for command in commands:
                if stereo and command == "visual evaluate":
                    continue
                log = workdir / f"v{i}"
                if log.exists():
                    shutil.rmtree(log)
                for stray in workdir.glob(f"v{i}.*"):
                    stray.unlink()
                shutil.copytree(paths["stereo_base" if stereo else "base"], log, symlinks=True)
                corruption = corrupt(log, variant_seed)
                template, reads = COMMANDS[command]
                argv = [a.format(log=log, **{k: str(v) for k, v in paths.items()}) for a in template]
                result = run_command(argv)
                outcome = classify(corruption, reads, result)
                counts[outcome] += 1
                by_command[command][outcome] += 1
                if outcome in examples and len(examples[outcome]) < 10:
                    detail = result["exception"] or (result["stderr"].strip() + " " + "; ".join(result["warnings"]))[:300]
                    examples[outcome].append(f"seed {variant_seed} {command}: {corruption} -> {detail}")
            kinds[corruption.kind] += 1
            kinds["stereo logs"] += stereo
            shutil.rmtree(workdir / f"v{i}", ignore_errors=True)
            if progress is not None:
                progress(i + 1, n_variants)
        return {
            "variants": n_variants, "runs": sum(counts.values()), "seconds": time.perf_counter() - t0,
            **{o: counts[o] for o in OUTCOMES},
            "by_command": {c: dict(v) for c, v in by_command.items()},
            "by_kind": dict(sorted(kinds.items())),
            "examples": {k: v for k, v in examples.items() if v},
        }


def run(quick: bool, seed: int) -> dict:
    import sys

    from tqdm import tqdm

    n = 40 if quick else 330
    bar = tqdm(total=n, desc="fuzz variants", disable=None, file=sys.stderr)
    try:
        return fuzz(n, seed=seed, progress=lambda i, total: bar.update(1))
    finally:
        bar.close()
