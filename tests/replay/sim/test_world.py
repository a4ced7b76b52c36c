"""The world: every path crosses its terrains, slopes are bounded, patches are not stripes."""

from __future__ import annotations

import numpy as np
import pytest

from replay.sim.world import TERRAIN_NAMES, make_world


@pytest.mark.parametrize("seed,terrains", [(0, ["sand", "rock", "grass"]), (1, ["grass", "sand"]), (2, ["rock", "grass", "sand"])])
def test_path_crosses_each_terrain_in_order(seed, terrains):
    world = make_world(12.0, terrains, np.random.default_rng(seed), ahead_m=6.0, half_width_m=5.0)
    xs = np.arange(0.3, 12.3, 0.01)
    track = world.class_at(xs, np.full(xs.shape, -0.25))
    ids = [TERRAIN_NAMES.index(t) for t in terrains]
    for k in ids:
        assert np.mean(track == k) > 0.1
    # in order: the median position of each terrain along the track increases
    med = [np.median(xs[track == k]) for k in ids]
    assert med == sorted(med)
    # only the listed terrains exist in this world
    assert set(np.unique(world.class_map)) <= set(ids)


def test_slopes_and_steep_rock_faces():
    world = make_world(15.0, ["sand", "rock", "grass"], np.random.default_rng(3), ahead_m=8.0, half_width_m=6.0)
    slope = world.slope_deg()
    rock = world.class_map == 1
    # steep faces exist off the path; the sand flats stay gentle
    assert np.percentile(slope[rock], 99) > 35
    assert np.percentile(slope[world.class_map == 0], 50) < 10


def test_patches_are_blobs_not_stripes():
    world = make_world(15.0, ["sand", "rock", "grass"], np.random.default_rng(4), ahead_m=8.0, half_width_m=6.0)
    # a stripe world would have the same class sequence along x at every y; ours does not
    rows = [world.cell_of(0.0, y)[0] for y in (-4.0, -2.0, 2.0, 4.0)]
    seqs = world.class_map[rows]
    assert np.mean(seqs[0] != seqs[-1]) > 0.1
    # and each class occupies several separate, rounded regions
    from scipy import ndimage

    n_regions = sum(ndimage.label(world.class_map == k)[1] for k in range(3))
    assert n_regions >= 5


def test_bad_terrain_names():
    with pytest.raises(ValueError):
        make_world(5.0, ["sand", "lava"], np.random.default_rng(0))
