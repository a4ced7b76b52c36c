"""PatchMemory: observations from several ranges per patch, seeded pixel samples, recall, forgetting."""

from __future__ import annotations

import numpy as np
import pytest

from memory.patch_memory import PatchMemory, cell_keys, cells_from_keys


def _frame(cells, side=4, seed=0):
    """A synthetic frame: every cell a side x side block of pixels; colour = cell number."""
    n = len(cells)
    idx = np.repeat(np.repeat(np.arange(n).reshape(1, n), side, axis=1), side, axis=0)  # (side, n*side)
    rng = np.random.default_rng(seed)
    colour = np.dstack([idx.astype(np.float32), rng.random(idx.shape, dtype=np.float32),
                        np.zeros_like(idx, np.float32), np.ones_like(idx, np.float32)])
    return np.asarray(cells), idx, {"colour": colour}


def test_cell_keys_round_trip_and_sort_like_cells():
    cells = np.array([[-3, 5], [0, -2**31], [7, 2**31 - 1], [0, 0], [-3, -1]])
    keys = cell_keys(cells)
    np.testing.assert_array_equal(cells_from_keys(keys), cells)
    order = np.lexsort((cells[:, 1], cells[:, 0]))
    np.testing.assert_array_equal(np.argsort(keys), order)


def test_store_keeps_observations_from_several_ranges():
    mem = PatchMemory(pixels_per_observation=3, range_step_m=0.5, max_observations_per_patch=3)
    cells, idx, pix = _frame([[10, 0], [11, 0]])
    geo = {"geometry": np.array([[1.0, 0, 0, 0], [2.0, 0, 0, 0]])}
    stored = []
    for f, r in enumerate([4.0, 3.8, 3.4, 3.0, 2.4, 1.9, 1.2]):  # the rover approaches
        stored.append(mem.store(f, f * 2.0, cells, [r, r + 0.2], idx, pix, geo))
    # stored when the range moved by >= 0.5 m, at most 3 times
    assert stored == [2, 0, 2, 0, 2, 0, 0]
    rec = mem.recall(int(cell_keys([[10, 0]])[0]))
    np.testing.assert_allclose(rec.range_m, [4.0, 3.4, 2.4])
    assert rec.frame.tolist() == [0, 2, 4] and rec.n_observations == 3
    assert rec.pixel_features["colour"].shape == (9, 4)  # 3 pixels of 16 per observation
    assert (rec.pixel_features["colour"][:, 0] == 0).all()  # all from the patch itself
    assert np.bincount(rec.pixel_observation).tolist() == [3, 3, 3]
    np.testing.assert_array_equal(rec.patch_features["geometry"][:, 0], [1.0, 1.0, 1.0])
    # recall forgets the patch, the other stays
    assert mem.recall(int(rec.key)) is None and mem.n_patches == 1


def test_pixel_samples_are_seeded_distinct_and_bounded():
    cells, idx, pix = _frame([[0, 0], [0, 1]], side=10)
    a, b, c = (PatchMemory(pixels_per_observation=5, seed=s) for s in (1, 1, 2))
    for m in (a, b, c):
        m.store(0, 0.0, cells, [3.0, 3.0], idx, pix)
    ra, rb, rc = (m.recall(int(cell_keys([[0, 1]])[0])) for m in (a, b, c))
    np.testing.assert_array_equal(ra.pixel_features["colour"], rb.pixel_features["colour"])
    assert not np.array_equal(ra.pixel_features["colour"], rc.pixel_features["colour"])
    sampled = ra.pixel_features["colour"][:, 1]
    assert sampled.size == 5 and np.unique(sampled).size == 5 and (ra.pixel_features["colour"][:, 0] == 1).all()


def test_forget_behind_bounds_the_memory():
    mem = PatchMemory(cell_m=0.2, forget_behind_m=1.0, range_step_m=0.0, max_observations_per_patch=1000)
    sizes = []
    for step in range(200):  # a rover driving +x at 0.1 m per frame, seeing 1-3 m ahead
        x = 0.1 * step
        i0 = int(np.floor((x + 1.0) / 0.2))
        cells = np.array([[i, j] for i in range(i0, i0 + 10) for j in range(-2, 3)])
        idx = np.arange(len(cells)).reshape(1, -1)
        mem.store(step, float(step), cells, np.full(len(cells), 2.0), idx, {})
        mem.forget_behind(x, 0.0, 0.0)
        sizes.append(mem.nbytes())
        centres = (cells_from_keys(mem.keys())[:, 0] + 0.5) * 0.2
        assert centres.min() >= x - 1.0
    assert max(sizes[100:]) <= max(sizes[20:100])  # bounded, whatever the length


def test_state_round_trip_continues_identically():
    cells, idx, pix = _frame([[5, 5], [5, 6], [6, 5]], side=6)
    a = PatchMemory(pixels_per_observation=4, range_step_m=0.3, seed=3)
    a.store(0, 0.0, cells, [5.0, 5.0, 5.0], idx, pix, {"geometry": np.eye(3, 4)})
    b = PatchMemory.from_state(a.get_state())
    for m in (a, b):
        m.store(1, 2.0, cells, [4.0, 4.5, 4.9], idx, pix, {"geometry": np.eye(3, 4)})
    for key in cell_keys(cells):
        ra, rb = a.recall(int(key)), b.recall(int(key))
        np.testing.assert_array_equal(ra.pixel_features["colour"], rb.pixel_features["colour"])
        np.testing.assert_array_equal(ra.range_m, rb.range_m)


def _recall_arrays(rec):
    if rec is None:
        return None
    return [rec.t_s, rec.range_m, rec.frame, rec.pixel_observation, *rec.pixel_features.values(),
            *rec.patch_features.values()]


def test_forgotten_rows_marked_then_compacted_are_never_seen(monkeypatch):
    """Forgetting marks rows dead and compacts a chunk only when most of it is dead: recalls,
    counts and the saved state equal those of compacting at every forgetting."""
    import memory.patch_memory as pm

    def drive(mem):
        out = []
        rng = np.random.default_rng(7)
        for step in range(60):  # driving +x at 0.1 m per frame, seeing 0.4-3.4 m ahead, wheel 0.4 m ahead
            x = 0.1 * step
            i0 = int(np.floor((x + 0.4) / 0.2))
            cells = np.array([[i, j] for i in range(i0, i0 + 15) for j in range(-2, 3)])
            idx = np.repeat(np.arange(len(cells)), 4).reshape(2, -1)
            feats = {"colour": rng.random(idx.shape + (3,), dtype=np.float32)}
            mem.store(step, float(step), cells, 0.4 + 0.2 * (cells[:, 0] - i0), idx, feats,
                      {"geometry": rng.random((len(cells), 4))})
            mem.forget_behind(x, 0.0, 0.0)
            out.append(sum(c.n_dead for c in mem._chunks) > 0)
            out.append(_recall_arrays(mem.recall(int(cell_keys([[i0, step % 5 - 2]])[0]))))
            out.append((mem.n_patches, mem.n_observations, mem.n_pixel_samples))
        return out, mem.get_state()

    lazy, lazy_state = drive(PatchMemory(forget_behind_m=0.3, range_step_m=0.3, seed=1))
    eager_forget = pm._Chunk.forget
    monkeypatch.setattr(pm._Chunk, "forget",
                        lambda c, rows: eager_forget(c, rows) and (c.keep(c.key != pm._DEAD) or True))
    eager, eager_state = drive(PatchMemory(forget_behind_m=0.3, range_step_m=0.3, seed=1))
    assert any(lazy[::3]) and not any(eager[::3])  # dead rows held (lazy) / none (eager)
    assert any(r is not None for r in lazy[1::3])
    for a, b in list(zip(lazy, eager))[1::3] + list(zip(lazy, eager))[2::3]:
        if isinstance(a, tuple) or a is None:
            assert a == b
        else:
            for u, v in zip(a, b):
                np.testing.assert_array_equal(u, v)
    for k in ("key", "range_m", "pix_obs", "chunk_rows", "chunk_pixels"):
        np.testing.assert_array_equal(lazy_state[k], eager_state[k])
    np.testing.assert_array_equal(lazy_state["pix"]["colour"], eager_state["pix"]["colour"])


def test_bad_arguments():
    with pytest.raises(ValueError, match="pixels_per_observation"):
        PatchMemory(pixels_per_observation=0)
    mem = PatchMemory()
    cells, idx, pix = _frame([[0, 0]])
    with pytest.raises(ValueError, match="one value per cell"):
        mem.store(0, 0.0, cells, [1.0, 2.0], idx, pix)
