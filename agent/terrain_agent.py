"""The self-supervised terrain agent: sensor events in, per-patch terrain predictions out.

Section II.D of the self-supervised paper, online. For every event, in time order:

- tilt, wheel encoders, heading rate, position fix -> :class:`agent.pose.PoseTracker` (the
  agent never reads ground truth: every position below is the *tracked* one);
- vibration chunk -> whole windows of the supervisor (:class:`classifiers.vibration.VibrationClassifier`,
  its own window length) -> class probabilities, each window attributed to the patch under the
  contact point of the wheel carrying the vibration sensor (``RoverGeometry.vibration_wheel``)
  at the window's mid time. When the windows move on to another patch, the windows recorded on
  the previous one are pooled (:func:`pool_windows`); if the top class's pooled probability clears
  ``supervisor_threshold`` the patch's remembered observations (:class:`memory.PatchMemory`)
  become training samples of that class (:class:`memory.TrainingBuffer`, capped per class and
  mode, oldest forgotten);
- stereo frame -> ground patches through the tracked pose (:mod:`agent.perception`) ->
  colour / texture pixel features and geometry patch features -> stored in the memory; the
  visual classifier is retrained if new labelled patches arrived (at most once per frame,
  ``retrain_every_frames``); every patch in view is classified (naive-Bayes fusion of the
  modes) and a :class:`FramePrediction` returned.

Before the first training there is no visual model, and a frame's prediction says so
(``has_model`` False, NaN probabilities): nothing is guessed. With a fixed ``visual_model`` and
``learning=False`` the same pipeline applies a hand-trained classifier (the baselines of
Table I), without the supervisor.

A live rover feeds the same object (``docs/agent.md``)::

    agent = TerrainAgent(rover, camera, ["sand", "rock", "grass"], supervisor, AgentConfig())
    agent.warm_up()                         # every class count's kernels, before driving
    for event in rover_events():            # agent.events dataclasses, in time order
        pred = agent.observe(event)
        if pred is not None and pred.has_model:
            plan_around(pred.x_m, pred.y_m, pred.proba)
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from agent.config import AgentConfig
from agent.events import HeadingRate, PositionFix, StereoFrame, Tilt, VibrationChunk, WheelEncoders
from agent.perception import T_world_camera, camera_ray_planes, frame_patches
from agent.pose import PoseTracker
from agent.rover import CameraModel, RoverGeometry
from agent.slip import AgentSlip, PatchSlip
from agent.wheel_track import WheelTrack
from classifiers.visual import PIXEL_MODES, VisualClassifier, patch_texture_features, pixel_features
from memory.buffers import TrainingBuffer
from memory.patch_memory import PatchMemory, cell_keys, cells_from_keys

__all__ = ["TerrainAgent", "FramePrediction", "PatchLabel", "AGENT_STATE_VERSION", "pool_windows"]

AGENT_STATE_VERSION = 1
_POSE_EVENTS = (Tilt, WheelEncoders, HeadingRate, PositionFix)


_LOG_FLOOR = np.log(1e-7)  # LIBSVM's smallest probability


def pool_windows(prob_sum, log_sum, n: int, rule: str = "mean", windows_per_look: float = 4.0) -> np.ndarray:
    """A crossed patch's class probabilities from its ``n`` vibration windows.

    ``prob_sum`` and ``log_sum`` (K,) are the sums over the windows of their probabilities and of
    their log-probabilities (floored at 1e-7). ``"mean"``: the mean probability (the paper's
    reading). ``"evidence"``: a log-linear opinion pool, the normalised geometric mean of the
    windows' probabilities raised to the number of independent looks ``max(1, n /
    windows_per_look)``: the windows of one patch hear the same ground and share its look-alike
    stretches, so ``n`` of them count as ``n / windows_per_look`` looks, not ``n``, and never as
    less than one (a patch crossed by one window gets that window's probability). With the mean,
    a patch clears 0.95 only when nearly every window does on its own, so patches whose windows
    agree at 0.8-0.9 (most of them on some days) never teach the camera. Evidence pooling labels
    more patches but did not make a better camera classifier on the simulated series, so the
    mean stays the default (docs/agent.md, Quality).
    """
    if rule == "mean":
        return np.asarray(prob_sum, dtype=np.float64) / n
    z = np.asarray(log_sum, dtype=np.float64) / n * max(1.0, n / float(windows_per_look))
    p = np.exp(z - z.max())
    return p / p.sum()


def _frozen(a, dtype=None) -> np.ndarray:
    out = np.array(a, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class FramePrediction:
    """The agent's answer to one stereo frame (arrays read-only; P patches, K classes).

    ``patch_id`` (P,) int64 (:func:`memory.patch_memory.cell_keys` of ``cells`` (P, 2), world
    cells (i, j) of side ``cell_m``); ``x_m``, ``y_m`` (P,) cell centres in the world frame;
    ``range_m`` (P,) horizontal distance from the camera; ``proba`` (P, K) fused class
    probabilities in ``classes`` order, NaN rows where no mode saw the patch and everywhere when
    ``has_model`` is False; ``mode_proba`` {mode: (P, K)} each mode alone; ``patch_index`` (H, W)
    each pixel's patch (-1 none); ``T_world_body`` the tracked pose used.
    """

    t_s: float
    frame_index: int
    classes: tuple
    has_model: bool
    patch_id: np.ndarray
    cells: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    range_m: np.ndarray
    proba: np.ndarray
    mode_proba: dict
    patch_index: np.ndarray
    T_world_body: np.ndarray
    retrained: bool = False
    slip: PatchSlip | None = None  # per patch: slope ahead, predicted slip (mean, std), risk, P(high) (agent/slip.py)

    @property
    def n_patches(self) -> int:
        return int(self.patch_id.shape[0])

    def predicted_class(self) -> np.ndarray:
        """(P,) int64 index of the most probable class, -1 where there is no prediction."""
        ok = np.isfinite(self.proba).all(axis=1)
        best = np.nan_to_num(self.proba).argmax(axis=1) if self.proba.shape[0] else np.zeros(0, np.int64)
        return np.where(ok, best, -1).astype(np.int64)


@dataclass(frozen=True, eq=False)
class PatchLabel:
    """The supervisor's verdict on one patch the wheel crossed.

    ``proba`` (K,) the patch's vibration probabilities pooled over its ``n_windows`` windows
    (:func:`pool_windows`; classes in the agent's order; 0 for classes the supervisor does not
    know); ``class_index`` their
    argmax; ``accepted`` whether ``confidence`` cleared the threshold and the patch had
    remembered observations, i.e. whether it became training data (``n_samples`` per mode).
    """

    t_s: float
    patch_id: int
    cell: tuple
    n_windows: int
    proba: np.ndarray
    class_index: int
    confidence: float
    remembered: bool
    accepted: bool
    n_samples: dict


class TerrainAgent:
    """The online loop of the self-supervised terrain classifier (see the module docstring).

    Parameters
    ----------
    rover, camera : RoverGeometry, CameraModel
        Geometry (a log's manifest gives both).
    terrain_names : sequence of str
        The classes, in the order of the outputs (a log's ``terrain_names``).
    supervisor : VibrationClassifier or None
        The trained vibration classifier; its classes must be among ``terrain_names``. Needed
        when ``learning`` is True.
    config : AgentConfig
    visual_model : VisualClassifier or None
        A fixed visual classifier to apply from the first frame (classes = ``terrain_names``).
    learning : bool
        False: never train (apply ``visual_model`` only).
    """

    def __init__(self, rover: RoverGeometry, camera: CameraModel, terrain_names, supervisor=None,
                 config: AgentConfig | None = None, visual_model: VisualClassifier | None = None,
                 learning: bool = True):
        self.rover = rover
        self.camera = camera
        self.classes = tuple(str(c) for c in terrain_names)
        if len(self.classes) < 2 or len(set(self.classes)) != len(self.classes):
            raise ValueError(f"terrain_names must be at least two distinct names; got {list(self.classes)}")
        self.config = AgentConfig() if config is None else config
        self.learning = bool(learning)
        self.supervisor = supervisor
        if self.learning and supervisor is None:
            raise ValueError("a learning agent needs a supervisor (a trained VibrationClassifier)")
        if supervisor is not None:
            unknown = [str(c) for c in supervisor.classes_ if str(c) not in self.classes]
            if unknown:
                raise ValueError(f"the vibration model's classes {[str(c) for c in supervisor.classes_]} are not all "
                                 f"among the terrain names {list(self.classes)} (unknown: {', '.join(unknown)})")
            self._sup_cols = np.array([self.classes.index(str(c)) for c in supervisor.classes_], dtype=np.int64)
        if visual_model is not None and [str(c) for c in visual_model.classes_] != list(self.classes):
            raise ValueError(f"the visual model's classes {[str(c) for c in visual_model.classes_]} differ from the "
                             f"terrain names {list(self.classes)} (same names in the same order are needed)")
        if not self.learning and visual_model is None:
            raise ValueError("learning=False needs a visual_model to apply")
        c = self.config
        seeds = np.random.SeedSequence(c.seed).spawn(2)
        self.pose = PoseTracker(rover, c.pose_config())
        self.memory = PatchMemory(c.cell_m, c.pixels_per_observation, c.range_step_m, c.max_observations_per_patch,
                                  c.forget_behind_m, seed=int(seeds[0].generate_state(1)[0]))
        self.buffer = TrainingBuffer(len(self.classes), c.modes, c.samples_per_class)
        self.model = visual_model
        self._rng = np.random.default_rng(seeds[1])
        self._rays = camera_ray_planes(camera)
        self._wheel_xy = WheelTrack(lambda pose: self.pose.contact_of_pose(pose), maxlen=256)  # the vibration wheel's contact point
        self._vib = np.zeros((0, 0), dtype=np.float32)  # samples not yet in a whole window
        self._vib_t0 = None  # time of the first pending sample
        self._windows = deque()  # (t_mid_s, (K,) probabilities) classified, not yet attributed
        self._cells = {}  # patch id -> [sum of window probabilities (K,), n_windows, t_last, sum of their logs (K,)]
        self._labels: list[PatchLabel] = []
        self.n_frames = 0
        self.n_retrains = 0
        self.retrain_cpu_s = 0.0  # timings (CPU s) are not part of the state: they are not results
        self.stage_cpu_s: dict[str, float] = {}
        self._new_patches = 0
        self._frames_since_training = 0
        self.n_windows = 0
        self.n_labelled = np.zeros(len(self.classes), dtype=np.int64)  # accepted patches per class
        self.n_rejected = 0
        # measured slip -> per-terrain slip-vs-slope curves refit online -> slip risk of the patches ahead
        self.slip = AgentSlip(rover.wheel_radius_m, self.config.supervisor_threshold, learning=self.learning)

    # -- the loop ----------------------------------------------------------------------------

    def observe(self, event) -> FramePrediction | None:
        """Take one sensor event (time order); a :class:`FramePrediction` for a stereo frame,
        else None."""
        if isinstance(event, _POSE_EVENTS):
            self.pose.observe(event)
            self.slip.observe(event, self.pose.speed_m_s() if isinstance(event, WheelEncoders) else None)
            if isinstance(event, (WheelEncoders, PositionFix)):
                self._wheel_xy.append_pose(event.t, self.pose.pose_tuple())
                while self._windows and self._windows[0][0] <= event.t:  # the pose now covers them
                    self._window(*self._windows.popleft())
            return None
        if isinstance(event, VibrationChunk):
            if self.learning:
                self._vibration(event)
            return None
        if isinstance(event, StereoFrame):
            return self._frame(event)
        raise TypeError(f"TerrainAgent.observe: not a sensor event: {type(event).__name__}")

    def pop_labels(self) -> list[PatchLabel]:
        """The patch verdicts made since the last call (the run recorder reads these)."""
        out, self._labels = self._labels, []
        return out

    def warm_up(self, seed: int = 0) -> dict:
        """Prepare, before the first event, the compiled code a traverse may need later.

        The visual classifier's kernels are specialised by the number of classes a model was
        trained on, so a traverse whose third terrain first gets labelled after an hour would
        compile (or load from numba's cache) the three-class kernels then: seconds of stall,
        longer than a frame period, and, when compiling, tens of MB the compiler keeps. This
        runs a throwaway agent with the same settings over two synthetic frames (random colours,
        ``seed``), training it with 2, 3, ..., K classes and classifying the frames each time.
        This agent's state, outputs and random numbers are untouched: a warmed-up agent gives
        the same bytes as one that is not.

        Returns ``{"cpu_s": ..., "classes_per_mode": {k: {mode: classes its SVM was trained
        on}}}`` for k = 2..K (empty for a non-learning agent: a fixed model has one class count,
        compiled on the first frame).
        """
        if not self.learning:
            return {"cpu_s": 0.0, "classes_per_mode": {}}
        t0 = time.process_time()
        rng = np.random.default_rng(seed)
        scratch = TerrainAgent(self.rover, self.camera, self.classes, self.supervisor, self.config)
        T = np.array(scratch.pose.T_world_body())
        frames = _synthetic_frames(self.camera, T, rng)
        c = self.config
        rows = {}
        for frame in frames:  # training rows: every mode's features of both frames
            fp = frame_patches(frame.depth_m, self.camera, T, c.cell_m, scratch._rays, c.jump_m, c.outlier_rows)
            pix, patch = scratch._features(frame.colour_rgb, fp)
            for m, X in [(m, f.reshape(-1, f.shape[-1])) for m, f in pix.items()] + list(patch.items()):
                rows.setdefault(m, []).append(X[np.isfinite(X).all(axis=1)])
        rows = {m: np.concatenate(Xs) for m, Xs in rows.items()}
        per_class = max(2 * c.min_samples_per_class, 20)
        trained = {}
        for k in range(2, len(self.classes) + 1):
            scratch.buffer = TrainingBuffer(len(self.classes), c.modes, c.samples_per_class)
            for mode, X in rows.items():  # the agent's modes (``_features`` gives no others)
                if X.shape[0]:
                    for y in range(k):  # each class its own offset: separable, so every SVM trains
                        pick = rng.integers(0, X.shape[0], per_class)
                        scratch.buffer.learn_many(mode, X[pick] + y + rng.normal(0.0, 0.1, (per_class, X.shape[1])), y)
            scratch._retrain()
            trained[k] = {m: int(len(scratch.model.mode_classes_[m])) for m in scratch.model.trained_modes_}
            for frame in frames:
                scratch._frame(frame)
        return {"cpu_s": time.process_time() - t0, "classes_per_mode": trained}

    # -- vibration -> labels -----------------------------------------------------------------

    def _vibration(self, chunk: VibrationChunk) -> None:
        sup = self.supervisor
        if abs(chunk.fs_hz - sup.fs_hz) > 1e-6 * sup.fs_hz:
            raise ValueError(f"vibration at {chunk.fs_hz:g} Hz, but the vibration model was trained at {sup.fs_hz:g} Hz")
        if chunk.channels and tuple(chunk.channels) != tuple(sup.channels):
            raise ValueError(f"vibration channels {list(chunk.channels)} differ from the vibration model's {list(sup.channels)}")
        x = chunk.samples
        fs = float(chunk.fs_hz)
        if self._vib_t0 is None or self._vib.shape[0] == 0:
            self._vib, self._vib_t0 = x.copy(), float(chunk.t)
        else:
            expected = self._vib_t0 + self._vib.shape[0] / fs
            if abs(chunk.t - expected) > 0.5 / fs:  # a gap (or overlap): start the windows afresh
                self._vib, self._vib_t0 = x.copy(), float(chunk.t)
            else:
                self._vib = np.concatenate([self._vib, x])
        win, hop = sup.window_len, sup.hop_len
        if self._vib.shape[0] < win:
            return
        n_win = (self._vib.shape[0] - win) // hop + 1
        used = (n_win - 1) * hop + win
        X, starts = sup.window_features(self._vib[:used])
        proba = sup.predict_proba(X)
        t_mid = self._vib_t0 + (starts + win / 2.0) / fs
        consumed = n_win * hop
        self._vib = self._vib[consumed:].copy()
        self._vib_t0 = self._vib_t0 + consumed / fs
        for t, p in zip(t_mid, proba):
            full = np.zeros(len(self.classes))
            full[self._sup_cols] = p
            # attributed once the tracked pose reaches the window's mid time (not before: the
            # wheel's place then is known only then, whatever the chunking of the samples)
            self._windows.append((float(t), full))

    @property
    def vibration_next_t_s(self) -> float | None:
        """Time of the next vibration sample the agent expects (None before any vibration)."""
        if self._vib_t0 is None:
            return None
        return self._vib_t0 + self._vib.shape[0] / float(self.supervisor.fs_hz)

    def _wheel_at(self, t_s: float):
        """World (x, y) of the vibration wheel's contact point at ``t_s`` (interpolated in the
        tracked history; the nearest end outside it)."""
        if not self._wheel_xy:
            x, y, _ = self.pose.wheel_contact_world()
            return float(x), float(y)
        return self._wheel_xy.at(t_s)

    def _window(self, t_s: float, proba: np.ndarray) -> None:
        self.n_windows += 1
        x, y = self._wheel_at(t_s)
        cell = np.floor(np.array([[x, y]]) / self.config.cell_m).astype(np.int64)
        key = int(cell_keys(cell)[0])
        for other in [k for k in self._cells if k != key]:  # the wheel has moved on: decide
            self._decide(other)
        self.slip.set_label(proba, self.classes)  # the terrain under the wheel for the measured slip
        entry = self._cells.setdefault(key, [np.zeros(len(self.classes)), 0, t_s, np.zeros(len(self.classes))])
        entry[0] += proba
        entry[1] += 1
        entry[2] = t_s
        entry[3] += np.log(np.maximum(proba, 1e-300)).clip(_LOG_FLOOR)

    def _decide(self, key: int) -> None:
        total, n, t_last, log_total = self._cells.pop(key)
        mean = pool_windows(total, log_total, n, self.config.supervisor_pooling, self.config.supervisor_pooling_windows)
        c = int(np.argmax(mean))
        conf = float(mean[c])
        ok = n >= self.config.min_windows_per_patch and conf >= self.config.supervisor_threshold
        remembered = key in self.memory
        recall = self.memory.recall(key, forget=True) if ok and remembered else None
        added = {}
        if recall is not None:
            for mode in self.config.modes:
                if mode in recall.pixel_features:
                    X = recall.pixel_features[mode]
                elif mode in recall.patch_features:
                    X = recall.patch_features[mode]
                else:
                    continue
                X = X[np.isfinite(X).all(axis=1)]
                if X.shape[0] > self.config.samples_per_patch:
                    X = X[np.sort(self._rng.choice(X.shape[0], self.config.samples_per_patch, replace=False))]
                if X.shape[0]:
                    self.buffer.learn_many(mode, X, c)
                    added[mode] = int(X.shape[0])
        accepted = bool(added)
        if accepted:
            self.n_labelled[c] += 1
            self._new_patches += 1
        elif not ok:
            self.n_rejected += 1  # not confident (confident patches with nothing remembered are neither)
        cell = tuple(int(v) for v in cells_from_keys([key])[0])
        self._labels.append(PatchLabel(t_last, int(key), cell, int(n), _frozen(mean), c, conf, remembered,
                                       accepted, added))

    # -- frames ------------------------------------------------------------------------------

    def _feature_modes(self):
        if self.learning:
            return self.config.modes, None
        return self.model.trained_modes_, self.model.feature_params_

    def _features(self, image, fp) -> tuple[dict, dict]:
        """The frame's per-pixel features {mode: (H, W, d)} and per-patch features {mode: (n, d)}."""
        modes, feature_params = self._feature_modes()
        pix = pixel_features(image, [m for m in modes if m in PIXEL_MODES], feature_params)
        patch = {}
        if "geometry" in modes:
            patch["geometry"] = fp.geometry
        if "patch_texture" in modes:
            patch["patch_texture"] = patch_texture_features(image, fp.patch_index, fp.n_patches, feature_params, pix)
        return pix, patch

    def _frame(self, frame: StereoFrame) -> FramePrediction:
        c = self.config
        clock = time.process_time
        t0 = clock()
        T = np.array(self.pose.T_world_body())
        fp = frame_patches(frame.depth_m, self.camera, T, c.cell_m, self._rays, c.jump_m, c.outlier_rows, centroids=True)
        t1 = clock()
        pix, patch = self._features(frame.colour_rgb, fp)
        t2 = clock()
        retrained = False
        if self.learning:
            self.memory.store(frame.index, frame.t, fp.cells, fp.range_m, fp.patch_index, pix, patch,
                              eligible=fp.range_m <= c.max_store_range_m)
            pose = self.pose.pose()
            self.memory.forget_behind(pose.x_m, pose.y_m, pose.yaw_rad)
            self._frames_since_training += 1
            if (self._new_patches >= c.retrain_min_new_patches and self._frames_since_training >= c.retrain_every_frames):
                retrained = self._retrain()
        t3 = clock()
        self.n_frames += 1
        k = len(self.classes)
        n = fp.n_patches
        proba = np.full((n, k), np.nan)
        mode_proba = {}
        has_model = self.model is not None
        if has_model and n:
            proba, mode_proba = self.model.predict_proba_patches(fp.patch_index, n, pix, patch, return_modes=True)
        t4 = clock()
        slip = self.slip.predict_patch_centroids(fp.cells, fp.centroid_m, T, proba, self.classes)
        t5 = clock()
        for stage, dt in (("perception", t1 - t0), ("features", t2 - t1), ("memory_and_training", t3 - t2),
                          ("prediction", t4 - t3), ("slip", t5 - t4)):
            self.stage_cpu_s[stage] = self.stage_cpu_s.get(stage, 0.0) + dt
        return FramePrediction(
            t_s=float(frame.t), frame_index=int(frame.index), classes=self.classes, has_model=has_model,
            patch_id=_frozen(cell_keys(fp.cells)), cells=_frozen(fp.cells), x_m=_frozen(fp.centre_xy_m[:, 0]),
            y_m=_frozen(fp.centre_xy_m[:, 1]), range_m=_frozen(fp.range_m), proba=_frozen(proba),
            mode_proba={m: _frozen(v) for m, v in mode_proba.items()}, patch_index=_frozen(fp.patch_index),
            T_world_body=_frozen(T), retrained=retrained, slip=slip,
        )

    def _retrain(self) -> bool:
        samples = self.buffer.samples(min_per_class=self.config.min_samples_per_class)
        if not samples:
            return False
        c = self.config
        t0 = time.process_time()
        model = VisualClassifier(list(self.classes), modes=c.modes, kernel=c.visual_kernel, degree=c.visual_degree,
                                 C=c.visual_C, coef0=c.visual_coef0, random_state=c.seed)
        model.fit(samples)
        self.retrain_cpu_s += time.process_time() - t0
        self.model = model
        self.n_retrains += 1
        self._new_patches = 0
        self._frames_since_training = 0
        return True

    # -- state -------------------------------------------------------------------------------

    def get_state(self) -> dict:
        """The whole state (pose filter, memory, buffers, model, RNG, pending vibration) as a
        tree of JSON-able values and numpy arrays (:mod:`agent.checkpoint` writes it)."""
        return {
            "version": AGENT_STATE_VERSION,
            "classes": list(self.classes),
            "config": self.config.to_dict(),
            "learning": self.learning,
            "rover": self.rover.to_dict(),
            "camera": self.camera.to_dict(),
            "pose": self.pose.get_state(),
            "memory": self.memory.get_state(),
            "buffer": self.buffer.get_state(),
            "model": None if self.model is None else self.model.get_state(),
            "supervisor": None if self.supervisor is None else self.supervisor.get_state(),
            "rng": self._rng.bit_generator.state,
            "wheel_xy": self._wheel_xy.points(),
            "vib": self._vib.copy(),
            "vib_t0": self._vib_t0,
            "windows_t": np.array([w[0] for w in self._windows], dtype=np.float64),
            "windows_proba": np.array([w[1] for w in self._windows], dtype=np.float64).reshape(-1, len(self.classes)),
            "cells_keys": np.array(list(self._cells), dtype=np.int64),
            "cells_sum": np.array([v[0] for v in self._cells.values()], dtype=np.float64).reshape(-1, len(self.classes)),
            "cells_n": np.array([v[1] for v in self._cells.values()], dtype=np.int64),
            "cells_t": np.array([v[2] for v in self._cells.values()], dtype=np.float64),
            "cells_logsum": np.array([v[3] for v in self._cells.values()], dtype=np.float64).reshape(-1, len(self.classes)),
            "counters": {"n_frames": self.n_frames, "n_retrains": self.n_retrains, "new_patches": self._new_patches,
                         "frames_since_training": self._frames_since_training, "n_windows": self.n_windows,
                         "n_rejected": self.n_rejected},
            "n_labelled": self.n_labelled.copy(),
            "slip": self.slip.get_state(),
        }

    @classmethod
    def from_state(cls, state: dict) -> "TerrainAgent":
        from classifiers.vibration import VibrationClassifier

        if not isinstance(state, dict) or state.get("version") != AGENT_STATE_VERSION:
            raise ValueError(f"agent state: field 'version' must be {AGENT_STATE_VERSION}; got "
                             f"{state.get('version') if isinstance(state, dict) else state!r}")
        sup = None if state["supervisor"] is None else VibrationClassifier.from_state(state["supervisor"])
        model = None if state["model"] is None else VisualClassifier.from_state(state["model"])
        agent = cls(RoverGeometry.from_dict(state["rover"]), CameraModel.from_dict(state["camera"]), state["classes"],
                    sup, AgentConfig.from_dict(state["config"]), visual_model=model, learning=state["learning"])
        agent.pose = PoseTracker.from_state(state["pose"])
        agent.memory = PatchMemory.from_state(state["memory"])
        agent.buffer = TrainingBuffer.from_state(state["buffer"])
        agent._rng.bit_generator.state = dict(state["rng"])
        agent._wheel_xy.extend_points(np.asarray(state["wheel_xy"]).reshape(-1, 3))
        agent._vib = np.array(state["vib"], dtype=np.float32)
        agent._vib_t0 = state["vib_t0"]
        agent._windows.extend((float(t), np.array(p, dtype=np.float64))
                              for t, p in zip(state["windows_t"], state["windows_proba"]))
        # checkpoints from before evidence pooling: the log of the mean stands for each window's
        logsum = state.get("cells_logsum")
        if logsum is None:
            logsum = [np.log(np.maximum(np.asarray(s) / max(int(n), 1), 1e-300)).clip(_LOG_FLOOR) * int(n)
                      for s, n in zip(state["cells_sum"], state["cells_n"])]
        for k, s, n, t, ls in zip(state["cells_keys"], state["cells_sum"], state["cells_n"], state["cells_t"], logsum):
            agent._cells[int(k)] = [np.array(s, dtype=np.float64), int(n), float(t), np.array(ls, dtype=np.float64)]
        cnt = state["counters"]
        agent.n_frames, agent.n_retrains = int(cnt["n_frames"]), int(cnt["n_retrains"])
        agent._new_patches, agent._frames_since_training = int(cnt["new_patches"]), int(cnt["frames_since_training"])
        agent.n_windows, agent.n_rejected = int(cnt["n_windows"]), int(cnt["n_rejected"])
        agent.n_labelled = np.array(state["n_labelled"], dtype=np.int64)
        if "slip" in state:  # checkpoints from before the slip loop start with empty curves
            agent.slip = AgentSlip.from_state(state["slip"])
        return agent


def _synthetic_frames(camera: CameraModel, T_world_body: np.ndarray, rng) -> list[StereoFrame]:
    """Two stereo frames of random colours (the warm-up's input): a wall 2 m ahead filling the
    image, and flat ground 1 m or more below the camera in the lower half of the image only,
    so that both ways of classifying a frame's pixels run (all of them, or only the patches')."""
    T = T_world_camera(T_world_body, camera)
    rays = camera.rays_camera()
    down = rays @ T[:3, :3].T  # world directions, z up
    ground_z = min(0.0, T[2, 3] - 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ground_z - T[2, 3]) / down[..., 2]
    ground = np.where((down[..., 2] < 0) & (t < 20.0), t, np.nan).astype(np.float32)  # rays have z = 1: t is z-depth
    ground[: camera.height_px // 2] = np.nan  # at most half the image in patches
    wall = np.full(ground.shape, 2.0, dtype=np.float32)
    shape = (camera.height_px, camera.width_px, 3)
    return [StereoFrame(t=float(i), index=i, colour_rgb=rng.integers(0, 256, shape, dtype=np.uint8), depth_m=d)
            for i, d in enumerate((wall, ground))]
