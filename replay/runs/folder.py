"""Reading a run folder written by ``tortoise replay`` (format in ``docs/replay.md``).

::

    run = RunFolder("runs/day2_a")
    run.settings["config"]["supervisor_threshold"]       # what it was run with
    for row in run.frames():                             # frames.csv rows as dicts
        f = run.frame(row["frame"])                      # {"patch_id": ..., "proba": (P, K), "truth": ...}
    run.summary["labelled_patches"], run.trajectory()["x_m"]

Plain files underneath: ``np.load(path, allow_pickle=False)`` and any CSV reader give the same.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from replay.runs.runner import RUN_FORMAT, RUN_FORMAT_VERSION

__all__ = ["RunFolder"]


def _number(text: str):
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def _read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return [{k: _number(v) for k, v in row.items()} for row in csv.DictReader(f)]


class RunFolder:
    """A finished run folder; ValueError (one line) if ``path`` is not one."""

    def __init__(self, path):
        self.path = Path(path)
        s = self.path / "settings.json"
        if not s.is_file():
            raise ValueError(f"{self.path}: not a run folder (no settings.json)")
        self.settings = json.loads(s.read_text())
        if self.settings.get("format") != RUN_FORMAT or self.settings.get("format_version") != RUN_FORMAT_VERSION:
            raise ValueError(f"{s}: format must be {RUN_FORMAT!r} version {RUN_FORMAT_VERSION}; got "
                             f"{self.settings.get('format')!r} version {self.settings.get('format_version')!r}")
        if not (self.path / "summary.json").is_file():
            raise ValueError(f"{self.path}: incomplete run folder (no summary.json)")
        self.summary = json.loads((self.path / "summary.json").read_text())
        self.classes = list(self.summary["classes"])
        self._frames = None

    def frames(self) -> list[dict]:
        """``frames.csv`` rows: frame, t_s, file, image, n_patches, has_model, retrained, has_labels."""
        if self._frames is None:
            self._frames = _read_csv(self.path / "frames.csv")
        return list(self._frames)

    def frame(self, index: int) -> dict:
        """{column: array} of frame ``index``'s patch table (``frames/NNNNNN.npz``)."""
        p = self.path / "frames" / f"{int(index):06d}.npz"
        if not p.is_file():
            raise ValueError(f"{p}: no such frame in the run")
        with np.load(p, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}

    def image(self, index: int) -> np.ndarray | None:
        """The (H, W) uint8 class map of frame ``index`` (255: no prediction), if written."""
        import cv2

        p = self.path / "images" / f"{int(index):06d}.png"
        return cv2.imread(str(p), cv2.IMREAD_UNCHANGED) if p.is_file() else None

    def risk_map(self, index: int) -> np.ndarray | None:
        """The (H, W) uint8 slip-risk map of frame ``index`` (0 low, 1 medium, 2 high, 255 none), if
        written (``risk/NNNNNN.png``: runs replayed with ``--images``)."""
        import cv2

        p = self.path / "risk" / f"{int(index):06d}.png"
        return cv2.imread(str(p), cv2.IMREAD_UNCHANGED) if p.is_file() else None

    def _columns(self, name: str) -> dict | None:
        p = self.path / name
        if not p.is_file():
            return None
        rows = _read_csv(p)
        with open(p, newline="") as f:
            header = next(csv.reader(f))
        return {k: np.array([r[k] for r in rows]) for k in header}

    def trajectory(self) -> dict:
        """The tracked pose at every frame: {column: (n,) array} (``trajectory.csv``)."""
        return self._columns("trajectory.csv")

    def true_trajectory(self) -> dict | None:
        """The log's ground-truth pose at every frame, or None when the log had none."""
        return self._columns("true_trajectory.csv")

    def labels(self) -> dict:
        """Every patch verdict of the supervisor (``labels.csv``) as columns."""
        return self._columns("labels.csv")

    def slip_samples(self) -> list | None:
        """The slip samples the agent measured (``slip_samples.csv``) as :class:`agent.slip.SlipSample`
        objects in the order measured; None for a run written before the file existed."""
        from agent.slip import SlipSample

        p = self.path / "slip_samples.csv"
        if not p.is_file():
            return None
        out = []
        with open(p, newline="") as f:
            for line, row in enumerate(csv.DictReader(f), start=2):
                try:
                    out.append(SlipSample(**{k: (v if k == "terrain" else float(v)) for k, v in row.items()}))
                except (TypeError, ValueError):
                    raise ValueError(f"{p}: line {line}: expected the columns of agent.slip.SlipSample with numbers "
                                     f"(terrain a name); got {dict(row)}") from None
        return out

    def track(self) -> dict | None:
        """The tracked body origin at every wheel-encoder reading (``track.csv``: t_s, x_m, y_m) as
        columns; None for a run written before the file existed."""
        return self._columns("track.csv")
