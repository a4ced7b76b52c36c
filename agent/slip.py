"""Slip in the agent: the slip it measures, the slope ahead, and per-terrain slip prediction.

Three pieces, each usable alone:

- :class:`SlipMeter` measures the slip ratio (slip paper eq. 11) from what the rover senses:
  ``s = 1 - v / (r omega)`` with ``v`` the tracked speed along the body x axis (the slope
  direction: eq. 11's ``dx/dt cos(theta) + dz/dt sin(theta)``), ``omega`` the mean wheel rate
  from the encoders, ``r`` the wheel radius and ``theta`` the pitch from the tilt sensor. A single
  reading is dominated by encoder quantisation and pose noise, so the meter averages over
  consecutive windows of ``window_s`` seconds: ``s = 1 - sum(v dt) / sum(r omega dt)`` (distance
  travelled over distance rolled), slope = mean pitch, and the terrain is the supervisor's label
  held for at least ``min_label_fraction`` of the window (else the window gives no sample).
- :func:`slope_ahead` cuts the region of interest in front of the rover from a frame's points
  (0.8 m^2 by default: 1.0 m long x 0.8 m wide, from 1.0 m ahead of the body origin, in the rover
  frame levelled by the tilt sensor's pitch and roll) and fits a RANSAC plane
  (:mod:`classifiers.slope`); its slope along the heading is what the rover will climb there.
- :class:`SlipPredictor` keeps one :class:`classifiers.slip_curve.SlipCurve` per terrain, refit
  online from the meter's samples (``update``), and predicts the slip (mean, std), the risk class
  with terrain-dependent thresholds (:mod:`classifiers.slip_risk`) and P(high) for a terrain or a
  terrain distribution at a slope.

Nothing here reads files; state is JSON-able values plus numpy arrays (``get_state``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agent.events import Tilt, WheelEncoders
from classifiers.slip_curve import SlipCurve
from classifiers.slip_risk import RISK_CLASSES, RiskThresholds, risk_class, risk_proba, terrain_thresholds
from classifiers.slope import PlaneFit, fit_plane_ransac, local_plane_slopes, thin_to_grid

__all__ = ["SlipSample", "SlipMeter", "SlipPrediction", "SlipPredictor", "slope_ahead", "level_points",
           "AgentSlip", "PatchSlip", "RISK_CODES", "DEFAULT_MAE_DEG", "UNKNOWN_RISK"]

DEFAULT_MAE_DEG = 1.0
"""Slope MAE used for a terrain whose MAE is not given: between the paper's 0.75 (sand) and 1.15 deg."""
UNKNOWN_RISK = "unknown"
_STATE_KIND = "tortoise.slip_predictor"
_STATE_VERSION = 1


# --------------------------------------------------------------------------------------------
# Measured slip
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SlipSample:
    """One measured (terrain, slope, slip) sample over ``[t_start_s, t_end_s]``."""

    t_start_s: float
    t_end_s: float
    terrain: str
    slope_deg: float
    slip: float
    distance_m: float
    """Distance travelled in the window (sum of v dt)."""


def _mean_rate(rates) -> float:
    """``float(np.mean(rates))`` of a few wheel rates, without numpy's call overhead (read at
    every encoder reading): numpy adds fewer than 8 values one after the other from 0.0, as
    here; from 8 on it sums pairwise, so those go to numpy."""
    if len(rates) >= 8 or not isinstance(rates, (tuple, list)):
        return float(np.mean(rates))
    total = 0.0
    for w in rates:
        total += float(w)
    return total / len(rates)


class SlipMeter:
    """Windowed slip ratio (eq. 11) from tracked speed, tilt and wheel encoders.

    Call :meth:`add` at every encoder reading; it returns a :class:`SlipSample` when a window
    closes with a usable sample, else None. ``terrain`` is the supervisor's label for the ground
    under the wheel at that time (None or ``"unknown"`` when it is not confident).
    """

    def __init__(self, wheel_radius_m: float, window_s: float = 10.0, min_label_fraction: float = 0.8,
                 min_wheel_speed_m_s: float = 0.005):
        if not (wheel_radius_m > 0 and window_s > 0 and 0.5 <= min_label_fraction <= 1.0 and min_wheel_speed_m_s >= 0):
            raise ValueError(
                "SlipMeter: wheel_radius_m and window_s must be > 0, min_label_fraction in [0.5, 1], "
                f"min_wheel_speed_m_s >= 0; got {wheel_radius_m}, {window_s}, {min_label_fraction}, {min_wheel_speed_m_s}")
        self.wheel_radius_m = float(wheel_radius_m)
        self.window_s = float(window_s)
        self.min_label_fraction = float(min_label_fraction)
        self.min_wheel_speed_m_s = float(min_wheel_speed_m_s)
        self._reset_window(None)
        self._last_t = None
        self.n_dropped_ = {"label": 0, "stopped": 0, "range": 0}

    def _reset_window(self, t0):
        self._t0 = t0
        self._dist = 0.0
        self._rolled = 0.0
        self._pitch_dt = 0.0
        self._dt = 0.0
        self._label_dt: dict[str, float] = {}

    def add(self, t_s: float, speed_m_s: float, pitch_rad: float, wheel_rate_rad_s, terrain: str | None):
        """Accumulate one reading (held until the next one); return a sample when a window closes."""
        t = float(t_s)
        omega = _mean_rate(wheel_rate_rad_s)
        out = None
        if self._last_t is None:
            self._reset_window(t)
        else:
            dt = t - self._last_t
            if dt < 0:
                raise ValueError(f"SlipMeter.add: time went backwards ({self._last_t} -> {t})")
            v, p, w, lab = self._held
            self._dist += v * dt
            self._rolled += self.wheel_radius_m * w * dt
            self._pitch_dt += p * dt
            self._dt += dt
            key = lab if lab not in (None, "unknown") else None
            self._label_dt[key] = self._label_dt.get(key, 0.0) + dt
            if t - self._t0 >= self.window_s:
                out = self._close(t)
                self._reset_window(t)
        self._last_t = t
        self._held = (float(speed_m_s), float(pitch_rad), omega, terrain)
        return out

    def get_state(self) -> dict:
        """The open window and counters: JSON-able values (resumes exactly)."""
        return {"wheel_radius_m": self.wheel_radius_m, "window_s": self.window_s,
                "min_label_fraction": self.min_label_fraction, "min_wheel_speed_m_s": self.min_wheel_speed_m_s,
                "t0": self._t0, "dist": self._dist, "rolled": self._rolled, "pitch_dt": self._pitch_dt, "dt": self._dt,
                "label_names": [k for k in self._label_dt], "label_dt": [v for v in self._label_dt.values()],
                "last_t": self._last_t, "held": None if self._last_t is None else list(self._held),
                "n_dropped": dict(self.n_dropped_)}

    @classmethod
    def from_state(cls, state: dict) -> "SlipMeter":
        self = cls(state["wheel_radius_m"], state["window_s"], state["min_label_fraction"], state["min_wheel_speed_m_s"])
        self._t0 = state["t0"]
        self._dist, self._rolled = float(state["dist"]), float(state["rolled"])
        self._pitch_dt, self._dt = float(state["pitch_dt"]), float(state["dt"])
        self._label_dt = {(None if k is None else str(k)): float(v) for k, v in zip(state["label_names"], state["label_dt"])}
        self._last_t = state["last_t"]
        if state["held"] is not None:
            v, p, w, lab = state["held"]
            self._held = (float(v), float(p), float(w), None if lab is None else str(lab))
        self.n_dropped_ = {k: int(v) for k, v in state["n_dropped"].items()}
        return self

    def _close(self, t_end):
        if self._dt <= 0:
            return None
        label, held = max(self._label_dt.items(), key=lambda kv: (kv[1], kv[0] is not None, str(kv[0])))
        if label is None or held < self.min_label_fraction * self._dt:
            self.n_dropped_["label"] += 1
            return None
        if self._rolled < self.min_wheel_speed_m_s * self._dt:
            self.n_dropped_["stopped"] += 1
            return None
        slip = 1.0 - self._dist / self._rolled
        if not -1.0 <= slip <= 1.0:
            self.n_dropped_["range"] += 1
            return None
        return SlipSample(t_start_s=float(self._t0), t_end_s=float(t_end), terrain=str(label),
                          slope_deg=math.degrees(self._pitch_dt / self._dt), slip=float(slip), distance_m=float(self._dist))


# --------------------------------------------------------------------------------------------
# Slope ahead
# --------------------------------------------------------------------------------------------


def level_points(points_body, pitch_rad: float, roll_rad: float) -> np.ndarray:
    """Body-frame points (..., 3) in the levelled rover frame: x along the heading, z along gravity.

    Rotates by the body's roll and pitch (pitch positive nose up, as the tilt sensor reports),
    keeping the heading: ``R = Ry(-pitch) Rx(roll)``, the attitude part of ``agent.rover.rotation_rpy``.
    """
    from agent.rover import rotation_rpy

    R = rotation_rpy(float(roll_rad), float(pitch_rad), 0.0)
    p = np.asarray(points_body, dtype=np.float64)
    return p @ R.T


def slope_ahead(depth_m, camera, pitch_rad: float, roll_rad: float, ahead_m: float = 1.0, width_m: float = 0.8,
                area_m2: float = 0.8, threshold_m: float = 0.06, cell_m: float = 0.04, n_iter: int = 200,
                seed: int = 0, min_points: int = 50) -> PlaneFit | None:
    """RANSAC slope of the region of interest ahead of the rover from one frame's z-depth.

    The ROI is ``area_m2 / width_m`` long (1.0 m by default) and ``width_m`` wide, starting
    ``ahead_m`` in front of the body origin along the heading, centred on it, in the levelled
    rover frame. ``camera`` is an :class:`agent.rover.CameraModel`. The ROI's points are thinned
    to one per ``cell_m`` grid cell (:func:`classifiers.slope.thin_to_grid`: the plane covering the
    most ground wins, not the nearest) and fitted with inlier distance ``threshold_m`` (range
    noise plus the ground's own roughness; measured choices in ``docs/slip.md``). Returns the plane
    fit (slope in ``slope_deg``) or None when fewer than ``min_points`` cells fall in the ROI or agree.
    """
    if not (width_m > 0 and area_m2 > 0):
        raise ValueError(f"width_m and area_m2 must be positive; got {width_m}, {area_m2}")
    pc = camera.points_camera(depth_m).reshape(-1, 3)
    pc = pc[np.all(np.isfinite(pc), axis=1) & (pc[:, 2] > 0)]
    T = np.asarray(camera.T_body_camera)
    pb = pc @ T[:3, :3].T + T[:3, 3]
    pl = level_points(pb, pitch_rad, roll_rad)
    length = area_m2 / width_m
    roi = (pl[:, 0] >= ahead_m) & (pl[:, 0] <= ahead_m + length) & (np.abs(pl[:, 1]) <= width_m / 2)
    pts = thin_to_grid(pl[roi], cell_m)
    if pts.shape[0] < min_points:
        return None
    return fit_plane_ransac(pts, threshold_m=threshold_m, n_iter=n_iter, seed=seed, min_inliers=min_points)


# --------------------------------------------------------------------------------------------
# Per-terrain prediction
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SlipPrediction:
    """Predicted slip for n queries: mean and std of the slip ratio, risk, class probabilities.

    ``risk`` holds "low" / "medium" / "high" (the most probable terrain with a curve: Table III's
    slope rule, or its mean slip against the shifted slip thresholds where that is higher, which
    happens only beyond the slopes its curve has seen) or "unknown" (no curve yet, or NaN
    slope); ``proba`` (n, 3) is P(low, medium,
    high) mixed over the terrain distribution; ``p_high`` its last column; ``terrain`` the
    terrain whose thresholds gave ``risk``.
    """

    mean: np.ndarray
    std: np.ndarray
    risk: np.ndarray
    p_high: np.ndarray
    proba: np.ndarray
    terrain: np.ndarray


def _check_curve_params(params):
    allowed = set(SlipCurve(**{}).get_params())
    bad = set(params) - allowed
    if bad:
        raise ValueError(f"SlipPredictor curve_params: unknown parameter(s) {sorted(bad)}; expected some of {sorted(allowed)}")
    return dict(params)


class SlipPredictor:
    """Per-terrain slip-vs-slope curves, refit online, with terrain-dependent slip risk.

    Parameters
    ----------
    mae_deg : float or dict
        Slope-estimation MAE ``tau`` per terrain (eq. 10), or one value for all; terrains not
        in the dict get :data:`DEFAULT_MAE_DEG`.
    curve_params : dict
        Parameters of every :class:`SlipCurve` (default: ``window=1000`` newest samples per
        terrain, ``min_samples=10``).
    """

    def __init__(self, mae_deg=DEFAULT_MAE_DEG, curve_params=None):
        self.mae_deg = mae_deg
        self.curve_params = curve_params

    def _curve_kwargs(self) -> dict:
        kw = {"window": 1000, "min_samples": 10}
        kw.update(_check_curve_params(self.curve_params or {}))
        return kw

    def mae_for(self, terrain: str) -> float:
        if isinstance(self.mae_deg, dict):
            return float(self.mae_deg.get(terrain, DEFAULT_MAE_DEG))
        return float(self.mae_deg)

    @property
    def curves_(self) -> dict[str, SlipCurve]:
        if not hasattr(self, "_curves"):
            self._curves: dict[str, SlipCurve] = {}
            self._thresholds: dict[str, RiskThresholds] = {}
        return self._curves

    @property
    def terrains_(self) -> list[str]:
        """Terrains with a curve that predicts (enough samples), sorted."""
        return sorted(t for t, c in self.curves_.items() if c.is_fitted)

    def curve(self, terrain: str) -> SlipCurve:
        return self.curves_[terrain]

    # -- learning --------------------------------------------------------------------------
    def update(self, terrain: str, slope_deg: float, slip: float) -> "SlipPredictor":
        """Learn one measured sample of ``terrain`` (a refit of that terrain's curve)."""
        terrain = str(terrain)
        curves = self.curves_
        if terrain not in curves:
            curves[terrain] = SlipCurve(**self._curve_kwargs())
        curves[terrain].learn_one(slope_deg, slip)
        self._thresholds.pop(terrain, None)
        return self

    learn_one = update

    def fit(self, terrain, slope_deg, slip) -> "SlipPredictor":
        """Fit every terrain's curve in batch from arrays of samples (replaces what was learnt)."""
        terrain = np.asarray(terrain).astype(str)
        x = np.asarray(slope_deg, dtype=np.float64)
        t = np.asarray(slip, dtype=np.float64)
        if not (terrain.shape == x.shape == t.shape):
            raise ValueError(f"terrain, slope_deg and slip must have the same length; got {terrain.size}, {x.size}, {t.size}")
        self._curves, self._thresholds = {}, {}
        kw = self._curve_kwargs()
        for name in sorted(set(terrain.tolist())):
            m = terrain == name
            self._curves[name] = SlipCurve(**kw).fit(x[m], t[m])
        return self

    # -- thresholds and prediction ---------------------------------------------------------------
    def thresholds(self, terrain: str) -> RiskThresholds:
        """The terrain's shifted thresholds (Table III row group); recomputed after each update."""
        curves = self.curves_
        if terrain not in self._thresholds:
            self._thresholds[terrain] = terrain_thresholds(curves[terrain], self.mae_for(terrain))
        return self._thresholds[terrain]

    def predict(self, terrain, slope_deg, classes=None) -> SlipPrediction:
        """Slip and risk at ``slope_deg`` (n,) for a terrain name, or a terrain distribution.

        ``terrain``: a name (all queries), or an (n, k) array of terrain probabilities over
        ``classes`` (k names). Mixture: ``mean = sum p_k m_k``, ``var = sum p_k (s_k^2 + m_k^2) -
        mean^2``, class probabilities ``sum p_k P_k(class)``, over the terrains that have a curve
        (renormalised); the risk class is the most probable such terrain's Table III class.
        """
        x = np.atleast_1d(np.asarray(slope_deg, dtype=np.float64))
        n = x.shape[0]
        if isinstance(terrain, str):
            classes = [terrain]
            P = np.ones((n, 1))
        else:
            if classes is None:
                raise ValueError("SlipPredictor.predict: give classes= for a terrain probability array")
            classes = [str(c) for c in classes]
            P = np.asarray(terrain, dtype=np.float64).reshape(n, len(classes))
        fitted = set(self.terrains_)
        use = [k for k, c in enumerate(classes) if c in fitted]
        mean = np.full(n, np.nan)
        std = np.full(n, np.nan)
        proba = np.full((n, 3), np.nan)
        risk = np.full(n, UNKNOWN_RISK, dtype=object)
        which = np.full(n, "", dtype=object)
        if not use:
            return SlipPrediction(mean, std, risk, proba[:, 2].copy(), proba, which)
        Pu = np.nan_to_num(P[:, use], nan=0.0)
        tot = Pu.sum(axis=1, keepdims=True)
        ok = (tot[:, 0] > 0) & np.isfinite(x)
        W = np.divide(Pu, tot, out=np.zeros_like(Pu), where=tot > 0)
        m1 = np.zeros(n)
        m2 = np.zeros(n)
        pr = np.zeros((n, 3))
        best = np.argmax(W, axis=1)
        cls_best = np.full(n, -1)
        for j, k in enumerate(use):
            name = classes[k]
            mk, sk = self.curves_[name].predict(np.where(ok, x, 0.0), return_std=True)
            th = self.thresholds(name)
            m1 += W[:, j] * mk
            m2 += W[:, j] * (sk**2 + mk**2)
            pr += W[:, j, None] * risk_proba(mk, sk, th)
            sel = best == j
            # Table III's slope rule, or the slip rule where the curve is extended beyond the
            # slopes seen (the two agree inside them on a rising curve): the higher risk wins
            by_slip = np.searchsorted(np.asarray(th.slip), mk[sel], side="right")
            cls_best[sel] = np.where(np.isfinite(x[sel]), np.maximum(risk_class(x[sel], th), by_slip), -1)
            which[sel & ok] = name
        mean[ok] = m1[ok]
        std[ok] = np.sqrt(np.maximum(m2[ok] - m1[ok] ** 2, 0.0))
        proba[ok] = pr[ok]
        good = ok & (cls_best >= 0)
        risk[good] = np.asarray(RISK_CLASSES, dtype=object)[cls_best[good]]
        return SlipPrediction(mean, std, risk, proba[:, 2].copy(), proba, which)

    # -- persistence ---------------------------------------------------------------------------
    def get_state(self) -> dict:
        """Parameters and every curve's state: JSON-able values plus numpy arrays."""
        mae = {str(k): float(v) for k, v in self.mae_deg.items()} if isinstance(self.mae_deg, dict) else float(self.mae_deg)
        return {"kind": _STATE_KIND, "version": _STATE_VERSION, "mae_deg": mae,
                "curve_params": _check_curve_params(self.curve_params or {}),
                "curves": {name: c.get_state() for name, c in sorted(self.curves_.items())}}

    @classmethod
    def from_state(cls, state: dict) -> "SlipPredictor":
        if state.get("kind") != _STATE_KIND or state.get("version") != _STATE_VERSION:
            raise ValueError(f"not a {_STATE_KIND} state of version {_STATE_VERSION}; got kind "
                             f"{state.get('kind')!r}, version {state.get('version')!r}")
        self = cls(mae_deg=state["mae_deg"], curve_params=dict(state["curve_params"]) or None)
        curves = self.curves_
        for name, s in state["curves"].items():
            curves[str(name)] = SlipCurve.from_state(s)
        return self


# --------------------------------------------------------------------------------------------
# In the agent loop
# --------------------------------------------------------------------------------------------


RISK_CODES = {"low": 0, "medium": 1, "high": 2, UNKNOWN_RISK: -1}
"""Integer codes of the risk classes in arrays and files (-1: unknown)."""


@dataclass(frozen=True, eq=False)
class PatchSlip:
    """Slip predicted for each of a frame's P patches (arrays (P,), read-only).

    ``slope_deg`` along the rover's heading of the plane through the patch's neighbourhood
    (:func:`classifiers.slope.local_plane_slopes`, NaN where too little ground was seen);
    ``mean``/``std`` the predicted slip ratio (mixed over the patch's terrain probabilities);
    ``risk`` codes of :data:`RISK_CODES`; ``p_high`` P(high risk); ``proba`` (P, 3).
    """

    slope_deg: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    risk: np.ndarray
    p_high: np.ndarray
    proba: np.ndarray

    def risk_names(self) -> np.ndarray:
        names = np.array(RISK_CLASSES + (UNKNOWN_RISK,), dtype=object)
        return names[np.where(self.risk >= 0, self.risk, 3)]


def _frozen(a, dtype=None):
    out = np.array(a, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


class AgentSlip:
    """The agent's slip loop: measure slip while driving, refit the curves, predict for patches ahead.

    The :class:`agent.terrain_agent.TerrainAgent` calls :meth:`observe` for every pose event
    (after its pose tracker), :meth:`set_label` with each supervisor window it attributes to the
    ground under the wheel, and :meth:`predict_patch_centroids` for every frame (the centroids perception computes). Samples measured with a
    confident label refit that terrain's curve (``learning``); ``samples_`` keeps them all.
    """

    def __init__(self, wheel_radius_m: float, threshold: float, learning: bool = True,
                 meter: SlipMeter | None = None, predictor: SlipPredictor | None = None, neighbourhood_cells: int = 2):
        self.threshold = float(threshold)
        self.learning = bool(learning)
        self.meter = SlipMeter(wheel_radius_m) if meter is None else meter
        self.predictor = SlipPredictor() if predictor is None else predictor
        self.neighbourhood_cells = int(neighbourhood_cells)
        self._pitch = None
        self._label = None
        self.samples_: list[SlipSample] = []

    def set_label(self, proba, classes) -> None:
        """The supervisor's latest window under the wheel: its class if confident, else none."""
        k = int(np.argmax(proba))
        self._label = str(classes[k]) if float(proba[k]) >= self.threshold else None

    def observe(self, event, speed_m_s) -> SlipSample | None:
        """A tilt or wheel-encoder event with the tracked speed along the body x axis after it
        (``PoseTracker.speed_m_s()``); a sample when one is measured."""
        if isinstance(event, Tilt):
            self._pitch = float(event.pitch_rad)
            return None
        if not isinstance(event, WheelEncoders) or self._pitch is None:
            return None
        sample = self.meter.add(event.t, speed_m_s, self._pitch, event.omega_rad_s, self._label)
        if sample is not None:
            self.samples_.append(sample)
            if self.learning:
                self.predictor.update(sample.terrain, sample.slope_deg, sample.slip)
        return sample

    def predict_patch_centroids(self, cells, centroids_m, T_world_body, proba, classes) -> PatchSlip:
        """Slope, slip and risk of every patch from the patches' cells (P, 2) and mean world
        points ``centroids_m`` (P, 3) (:func:`agent.perception.patch_centroids`), the body pose
        (its heading is the slope's direction) and ``proba`` (P, K) terrain probabilities."""
        T = np.asarray(T_world_body, dtype=np.float64)
        P = int(np.asarray(cells).shape[0])
        heading = math.atan2(T[1, 0], T[0, 0])
        slope = local_plane_slopes(cells, centroids_m, heading, self.neighbourhood_cells) if P else np.zeros(0)
        pr = self.predictor.predict(np.nan_to_num(np.asarray(proba, dtype=np.float64), nan=0.0), slope, classes=classes) \
            if P else None
        if pr is None:
            empty = np.zeros(0)
            return PatchSlip(_frozen(empty), _frozen(empty), _frozen(empty), _frozen(np.zeros(0, np.int8)),
                             _frozen(empty), _frozen(np.zeros((0, 3))))
        risk = np.array([RISK_CODES[r] for r in pr.risk], dtype=np.int8)
        return PatchSlip(_frozen(slope), _frozen(pr.mean), _frozen(pr.std), _frozen(risk), _frozen(pr.p_high),
                         _frozen(pr.proba))

    # -- state ---------------------------------------------------------------------------------
    def get_state(self) -> dict:
        m = self.meter
        return {
            "threshold": self.threshold, "learning": self.learning, "neighbourhood_cells": self.neighbourhood_cells,
            "pitch": self._pitch, "label": self._label, "predictor": self.predictor.get_state(),
            "meter": m.get_state(),
            "samples": np.array([[s.t_start_s, s.t_end_s, s.slope_deg, s.slip, s.distance_m] for s in self.samples_],
                                dtype=np.float64).reshape(-1, 5),
            "sample_terrains": [s.terrain for s in self.samples_],
        }

    @classmethod
    def from_state(cls, state: dict) -> "AgentSlip":
        self = cls(1.0, state["threshold"], state["learning"], meter=SlipMeter.from_state(state["meter"]),
                   predictor=SlipPredictor.from_state(state["predictor"]),
                   neighbourhood_cells=int(state["neighbourhood_cells"]))
        self._pitch = None if state["pitch"] is None else float(state["pitch"])
        self._label = None if state["label"] is None else str(state["label"])
        self.samples_ = [SlipSample(float(r[0]), float(r[1]), str(t), float(r[2]), float(r[3]), float(r[4]))
                         for r, t in zip(np.asarray(state["samples"]).reshape(-1, 5), state["sample_terrains"])]
        return self
