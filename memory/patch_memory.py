"""The pose-tracked patch memory: what each 20 cm ground patch looked like, from several ranges.

Section II.D of the self-supervised paper: the cameras cannot see the ground under the wheels,
so "stereo images of terrain patches are stored in memory and recalled when the rover traverses
them"; "each terrain patch is typically observed from multiple distances, which helps to make
the classification independent of range".

The world is a grid of square cells of side ``cell_m`` (cell (i, j) covers
``[i * cell_m, (i + 1) * cell_m) x [j * cell_m, (j + 1) * cell_m)`` in world x, y). For every
stereo frame, :meth:`PatchMemory.store` keeps, per patch in view, one *observation*: the time,
the frame, the range from the camera, the patch-level feature vectors (geometry: one row per
observation) and a seeded sample of at most ``pixels_per_observation`` of the patch's pixels'
feature vectors (colour, texture). A patch gets a new observation only when its range has
changed by at least ``range_step_m`` since its last stored one, and at most
``max_observations_per_patch`` in all, so a patch seen in 60 frames on the approach keeps a
handful of observations spread over its ranges instead of 60 near-copies.

:meth:`recall` returns (and forgets) everything stored for one patch, when the wheel has
crossed it. :meth:`forget_behind` drops the patches more than ``forget_behind_m`` behind the
rover (along its heading): the wheel will not reach them, and the memory stays bounded on any
length of traverse.

Storage is columnar: one chunk of arrays per frame (observations, and pixel samples pointing
at them), so storing a frame is a few vectorised operations whatever the number of patches.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ["PatchMemory", "PatchRecall", "cell_keys", "cells_from_keys"]

_J_OFFSET = np.int64(2**31)


def cell_keys(cells) -> np.ndarray:
    """(n,) int64 patch ids of (n, 2) integer cells (i, j): ``i * 2**32 + (j + 2**31)``.

    Sorting the ids sorts the cells by (i, j); :func:`cells_from_keys` inverts it."""
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    return (c[:, 0] << np.int64(32)) + (c[:, 1] + _J_OFFSET)


def cells_from_keys(keys) -> np.ndarray:
    """(n, 2) int64 cells (i, j) of patch ids made by :func:`cell_keys`."""
    k = np.asarray(keys, dtype=np.int64).reshape(-1)
    return np.stack([k >> np.int64(32), (k & np.int64(0xFFFFFFFF)) - _J_OFFSET], axis=1)


@dataclass(frozen=True, eq=False)
class PatchRecall:
    """Everything remembered of one patch: its observations, oldest first.

    ``t_s``, ``range_m``, ``frame`` are (n_obs,); ``patch_features`` {mode: (n_obs, d)};
    ``pixel_features`` {mode: (n_pix, d)} with ``pixel_observation`` (n_pix,) the observation
    (row of ``t_s``) each pixel sample came from.
    """

    key: int
    t_s: np.ndarray
    range_m: np.ndarray
    frame: np.ndarray
    patch_features: dict
    pixel_features: dict
    pixel_observation: np.ndarray

    @property
    def n_observations(self) -> int:
        return int(self.t_s.shape[0])


@dataclass
class _Chunk:
    """One frame's stored observations (rows) and pixel samples.

    A forgotten row is first only marked (its key set to ``_DEAD``, which no patch id takes);
    the chunk's arrays are compacted once more than half its rows are dead (copying the arrays
    at every forgetting took most of the memory's time), so nothing reads a dead row."""

    frame: int
    key: np.ndarray  # (n,) int64 patch ids (_DEAD: forgotten)
    t_s: float
    range_m: np.ndarray  # (n,)
    patch: dict  # mode -> (n, d) float64
    pix_obs: np.ndarray  # (m,) int64 row of each pixel sample
    pix: dict  # mode -> (m, d) float32
    n_dead: int = 0

    def keep(self, keep_rows: np.ndarray) -> None:
        new_row = np.cumsum(keep_rows) - 1
        pk = keep_rows[self.pix_obs]
        self.key = self.key[keep_rows]
        self.range_m = self.range_m[keep_rows]
        self.patch = {m: v[keep_rows] for m, v in self.patch.items()}
        self.pix_obs = new_row[self.pix_obs[pk]]
        self.pix = {m: v[pk] for m, v in self.pix.items()}
        self.n_dead = 0

    def forget(self, rows: np.ndarray) -> bool:
        """Forget the live rows where ``rows`` (bool, (n,)) is True; False if none is left."""
        k = int(np.count_nonzero(rows))
        if k == 0:
            return True
        alive = self.key.size - self.n_dead - k
        if alive == 0:
            return False
        self.key[rows] = _DEAD
        self.n_dead += k
        if 2 * self.n_dead > self.key.size:
            self.keep(self.key != _DEAD)
        return True

    def compacted(self) -> "_Chunk":
        """This chunk without its dead rows (itself when it has none)."""
        if self.n_dead == 0:
            return self
        c = _Chunk(self.frame, self.key, self.t_s, self.range_m, self.patch, self.pix_obs, self.pix, self.n_dead)
        c.keep(self.key != _DEAD)
        return c


_DEAD = np.iinfo(np.int64).min  # a forgotten row's key: cell i = -2^31, 430 000 km from the origin


class PatchMemory:
    """A world grid of patches, each with observations from several ranges (see module doc).

    Parameters
    ----------
    cell_m : float
        Patch side (paper: 0.2 m); must match the cells given to :meth:`store`.
    pixels_per_observation : int
        Pixel samples kept per patch and observation (seeded, uniform over the patch's pixels).
    range_step_m : float
        A patch gets a new observation when its range changed by at least this much.
    max_observations_per_patch : int
        At most this many observations per patch (the first ones, i.e. from the farthest ranges
        down, in steps of ``range_step_m``).
    forget_behind_m : float
        :meth:`forget_behind` drops patches whose centre is more than this far behind the rover.
    seed : int
        Seed of the pixel sampling.
    """

    def __init__(self, cell_m: float = 0.2, pixels_per_observation: int = 8, range_step_m: float = 0.5,
                 max_observations_per_patch: int = 16, forget_behind_m: float = 2.0, seed: int = 0):
        if not cell_m > 0:
            raise ValueError(f"cell_m must be > 0; got {cell_m!r}")
        if int(pixels_per_observation) != pixels_per_observation or pixels_per_observation < 1:
            raise ValueError(f"pixels_per_observation must be a positive integer; got {pixels_per_observation!r}")
        if not range_step_m >= 0:
            raise ValueError(f"range_step_m must be >= 0; got {range_step_m!r}")
        if int(max_observations_per_patch) != max_observations_per_patch or max_observations_per_patch < 1:
            raise ValueError(f"max_observations_per_patch must be a positive integer; got {max_observations_per_patch!r}")
        if not forget_behind_m >= 0:
            raise ValueError(f"forget_behind_m must be >= 0; got {forget_behind_m!r}")
        self.cell_m = float(cell_m)
        self.pixels_per_observation = int(pixels_per_observation)
        self.range_step_m = float(range_step_m)
        self.max_observations_per_patch = int(max_observations_per_patch)
        self.forget_behind_m = float(forget_behind_m)
        self.seed = seed
        self._rng = np.random.default_rng(seed)
        self._chunks: deque[_Chunk] = deque()
        # the patches held: sorted ids, the range of each one's last observation, its count
        self._keys = np.zeros(0, dtype=np.int64)
        self._last_range = np.zeros(0)
        self._n_obs = np.zeros(0, dtype=np.int64)

    # -- inspection --------------------------------------------------------------------------

    @property
    def n_patches(self) -> int:
        """Patches with at least one observation."""
        return int(self._keys.size)

    @property
    def n_observations(self) -> int:
        return int(sum(c.key.size - c.n_dead for c in self._chunks))

    @property
    def n_pixel_samples(self) -> int:
        return int(sum(np.count_nonzero(c.key[c.pix_obs] != _DEAD) for c in self._chunks))

    def keys(self) -> np.ndarray:
        """Sorted patch ids held (a copy)."""
        return self._keys.copy()

    def __contains__(self, key) -> bool:
        pos = np.searchsorted(self._keys, np.int64(key))
        return bool(pos < self._keys.size and self._keys[pos] == key)

    def nbytes(self) -> int:
        """Bytes of the stored arrays (what grows with the traverse if forgetting did not work)."""
        total = self._keys.nbytes + self._last_range.nbytes + self._n_obs.nbytes
        for c in self._chunks:
            total += c.key.nbytes + c.range_m.nbytes + c.pix_obs.nbytes
            total += sum(v.nbytes for v in c.patch.values()) + sum(v.nbytes for v in c.pix.values())
        return int(total)

    # -- storing -----------------------------------------------------------------------------

    def store(self, frame: int, t_s: float, cells, range_m, patch_index, pixel_features: dict | None = None,
              patch_features: dict | None = None, eligible=None) -> int:
        """Store one frame's observations; return how many patches got one.

        ``cells`` (P, 2) the frame's patches (i, j); ``range_m`` (P,) their range from the camera;
        ``patch_index`` (H, W) each pixel's row of ``cells`` (-1 none); ``pixel_features``
        {mode: (H, W, d)}; ``patch_features`` {mode: (P, d)}; ``eligible`` (P,) bool, patches
        that may be stored (e.g. within a maximum range; default all).
        """
        pixel_features = pixel_features or {}
        patch_features = patch_features or {}
        keys = cell_keys(cells)
        n = keys.size
        range_m = np.asarray(range_m, dtype=np.float64).reshape(-1)
        if range_m.shape != (n,):
            raise ValueError(f"range_m must have one value per cell ({n}); got shape {range_m.shape}")
        patch_index = np.asarray(patch_index)
        ok = np.ones(n, dtype=bool) if eligible is None else np.asarray(eligible, dtype=bool).reshape(n).copy()
        pos = np.searchsorted(self._keys, keys)
        found = pos < self._keys.size
        found[found] = self._keys[pos[found]] == keys[found]
        if found.any():
            p = pos[found]
            ok[found] &= (np.abs(range_m[found] - self._last_range[p]) >= self.range_step_m) & (
                self._n_obs[p] < self.max_observations_per_patch)
        rows = np.flatnonzero(ok)
        if rows.size == 0:
            return 0
        # pixel samples: at most pixels_per_observation per stored patch, uniform, seeded. A
        # Bernoulli pre-thinning (3x the target; fewer than the target survive it with odds
        # ~1e-4 on a large patch) keeps the sort small; one float sort on patch + uniform key
        # (np.lexsort on two keys took 9 ms on a 640x480 frame's 50 000 candidates).
        flat = patch_index.reshape(-1)
        width = patch_index.shape[1] if patch_index.ndim == 2 else 1
        store_row = np.full(n + 1, -1, dtype=np.int64)  # patch -> row of this chunk (-1: not stored)
        store_row[rows] = np.arange(rows.size)
        row_of_pixel = store_row[flat]  # flat == -1 maps to the sentinel -1
        cand = np.flatnonzero(row_of_pixel >= 0)
        pix_obs = np.zeros(0, dtype=np.int64)
        if cand.size:
            r = row_of_pixel[cand]
            size = np.bincount(r, minlength=rows.size)
            u = self._rng.random(cand.size)
            target = self.pixels_per_observation
            rate = np.minimum(1.0, 3.0 * target / np.maximum(size[r], 1))
            thin = u < rate
            cand, r, u = cand[thin], r[thin], u[thin]
            order = np.argsort(r + u)  # by patch, then by the uniform key (u < 1)
            cand, r = cand[order], r[order]
            first = np.searchsorted(r, np.arange(rows.size))
            rank = np.arange(r.size) - first[r]
            take = rank < target
            cand, pix_obs = cand[take], r[take]
        pix = {}
        for mode, f in pixel_features.items():
            f = np.asarray(f)
            pix[mode] = np.asarray(f[cand // width, cand % width], dtype=np.float32)
        patch = {mode: np.asarray(f, dtype=np.float64)[rows] for mode, f in patch_features.items()}
        self._chunks.append(_Chunk(int(frame), keys[rows], float(t_s), range_m[rows], patch, pix_obs, pix))
        # the index of patches: update the found ones, insert the new ones (kept sorted)
        stored_found = found[rows]
        p = pos[rows][stored_found]
        self._last_range[p] = range_m[rows][stored_found]
        self._n_obs[p] += 1
        new = rows[~stored_found]
        if new.size:
            all_keys = np.concatenate([self._keys, keys[new]])
            order = np.argsort(all_keys, kind="stable")
            self._keys = all_keys[order]
            self._last_range = np.concatenate([self._last_range, range_m[new]])[order]
            self._n_obs = np.concatenate([self._n_obs, np.ones(new.size, dtype=np.int64)])[order]
        return int(rows.size)

    # -- recall and forgetting ---------------------------------------------------------------

    def _remove_keys(self, remove_index: np.ndarray) -> None:
        keep = np.ones(self._keys.size, dtype=bool)
        keep[remove_index] = False
        self._keys, self._last_range, self._n_obs = self._keys[keep], self._last_range[keep], self._n_obs[keep]

    def _drop_rows(self, drop_fn) -> None:
        self._chunks = deque(c for c in self._chunks if c.forget(drop_fn(c)))

    def recall(self, key: int, forget: bool = True) -> PatchRecall | None:
        """All observations of patch ``key`` (oldest first), or None if it has none; with
        ``forget`` the patch is removed from the memory (its samples are used once)."""
        key = np.int64(key)
        pos = int(np.searchsorted(self._keys, key))
        if pos >= self._keys.size or self._keys[pos] != key:
            return None
        t, rng_m, frames, pobs = [], [], [], []
        patch, pix = {}, {}
        n_obs = 0
        for c in self._chunks:
            rows = np.flatnonzero(c.key == key)
            if rows.size == 0:
                continue
            t.append(np.full(rows.size, c.t_s))
            rng_m.append(c.range_m[rows])
            frames.append(np.full(rows.size, c.frame, dtype=np.int64))
            for m, v in c.patch.items():
                patch.setdefault(m, []).append(v[rows])
            sel = np.isin(c.pix_obs, rows)
            # row index within this chunk -> observation number within the recall
            local = np.searchsorted(rows, c.pix_obs[sel])
            pobs.append(local + n_obs)
            for m, v in c.pix.items():
                pix.setdefault(m, []).append(v[sel])
            n_obs += rows.size
        out = PatchRecall(
            int(key), np.concatenate(t), np.concatenate(rng_m), np.concatenate(frames),
            {m: np.concatenate(v) for m, v in patch.items()}, {m: np.concatenate(v) for m, v in pix.items()},
            np.concatenate(pobs) if pobs else np.zeros(0, dtype=np.int64),
        )
        if forget:
            self._remove_keys(np.array([pos]))
            self._drop_rows(lambda c: c.key == key)
        return out

    def forget_behind(self, x_m: float, y_m: float, yaw_rad: float) -> int:
        """Drop the patches whose centre is more than ``forget_behind_m`` behind a rover at
        (x_m, y_m) heading ``yaw_rad`` (measured along the heading); return how many."""
        if self._keys.size == 0:
            return 0
        c, s = np.cos(yaw_rad), np.sin(yaw_rad)
        limit = -self.forget_behind_m

        def behind(keys):
            cells = cells_from_keys(keys)
            cx = (cells[:, 0] + 0.5) * self.cell_m
            cy = (cells[:, 1] + 0.5) * self.cell_m
            return (cx - x_m) * c + (cy - y_m) * s < limit

        gone = behind(self._keys)
        n = int(np.count_nonzero(gone))
        if n:
            self._remove_keys(np.flatnonzero(gone))
            # every live stored row's patch is in the index, so the rows to drop are those whose
            # patch is behind: one pass over all chunks' rows (np.isin per chunk took 5 ms a frame)
            chunks = list(self._chunks)
            keys = np.concatenate([ch.key for ch in chunks])
            drop = behind(keys) & (keys != _DEAD)
            ends = np.cumsum([ch.key.size for ch in chunks]).tolist()
            self._chunks = deque(ch for ch, a, b in zip(chunks, [0] + ends[:-1], ends) if ch.forget(drop[a:b]))
        return n

    # -- state -------------------------------------------------------------------------------

    def get_state(self) -> dict:
        chunks = [c.compacted() for c in self._chunks]
        modes_patch = sorted({m for c in chunks for m in c.patch})
        modes_pix = sorted({m for c in chunks for m in c.pix})
        return {
            "params": {"cell_m": self.cell_m, "pixels_per_observation": self.pixels_per_observation,
                       "range_step_m": self.range_step_m, "max_observations_per_patch": self.max_observations_per_patch,
                       "forget_behind_m": self.forget_behind_m, "seed": self.seed},
            "rng": self._rng.bit_generator.state,
            "keys": self._keys.copy(), "last_range": self._last_range.copy(), "n_obs": self._n_obs.copy(),
            "chunk_frame": np.array([c.frame for c in chunks], dtype=np.int64),
            "chunk_t_s": np.array([c.t_s for c in chunks], dtype=np.float64),
            "chunk_rows": np.array([c.key.size for c in chunks], dtype=np.int64),
            "chunk_pixels": np.array([c.pix_obs.size for c in chunks], dtype=np.int64),
            "key": np.concatenate([c.key for c in chunks]) if chunks else np.zeros(0, np.int64),
            "range_m": np.concatenate([c.range_m for c in chunks]) if chunks else np.zeros(0),
            "pix_obs": np.concatenate([c.pix_obs for c in chunks]) if chunks else np.zeros(0, np.int64),
            "patch": {m: np.concatenate([c.patch[m] for c in chunks]) for m in modes_patch},
            "pix": {m: np.concatenate([c.pix[m] for c in chunks]) for m in modes_pix},
        }

    @classmethod
    def from_state(cls, state: dict) -> "PatchMemory":
        mem = cls(**state["params"])
        rng_state = dict(state["rng"])
        mem._rng.bit_generator.state = rng_state
        mem._keys = np.asarray(state["keys"], dtype=np.int64).copy()
        mem._last_range = np.asarray(state["last_range"], dtype=np.float64).copy()
        mem._n_obs = np.asarray(state["n_obs"], dtype=np.int64).copy()
        r0 = p0 = 0
        for frame, t_s, nr, npix in zip(state["chunk_frame"], state["chunk_t_s"], state["chunk_rows"],
                                        state["chunk_pixels"]):
            r1, p1 = r0 + int(nr), p0 + int(npix)
            mem._chunks.append(_Chunk(
                int(frame), np.asarray(state["key"][r0:r1], dtype=np.int64).copy(), float(t_s),
                np.asarray(state["range_m"][r0:r1], dtype=np.float64).copy(),
                {m: np.asarray(v[r0:r1], dtype=np.float64).copy() for m, v in state["patch"].items()},
                np.asarray(state["pix_obs"][p0:p1], dtype=np.int64).copy(),
                {m: np.asarray(v[p0:p1], dtype=np.float32).copy() for m, v in state["pix"].items()},
            ))
            r0, p0 = r1, p1
        return mem
