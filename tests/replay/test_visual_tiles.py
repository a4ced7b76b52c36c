import numpy as np
import pytest

from classifiers.patch_context import context_statistics, lbp_patch_histograms
from classifiers.patches import patch_feature_statistics, tile_patch_index
from classifiers.visual import patch_texture_feature_sets, patch_texture_features, pixel_features
from classifiers.images import gray_intensity
from replay.datasets.visual_tiles import cell_px, predict_cells, shifted_tile_grids


def test_shifted_grids_cover_each_cell_with_one_tile_each():
    grids = shifted_tile_grids(40, 48, 16, 8)
    assert len(grids) == 4
    np.testing.assert_array_equal(grids[0][0], tile_patch_index(40, 48, 16)[0])  # the first grid is unshifted
    cells, (r, c) = tile_patch_index(40, 48, 8)
    for idx, n in grids:
        assert idx.min() == 0 and idx.max() == n - 1
        for cell in range(r * c):  # every 8 px cell lies inside one tile of every grid
            assert np.unique(idx[cells == cell]).size == 1
    # the shifted grid's tile edges lie 8 px above / left of the unshifted ones
    idx = grids[3][0]
    assert idx[0, 0] == idx[7, 7] != idx[8, 8] == idx[23, 23] != idx[24, 24]
    assert cell_px(32, 2) == 16 and cell_px(32, None) == 32
    with pytest.raises(ValueError, match="--tile-shifts"):
        cell_px(32, 3)


def test_feature_sets_equal_the_features_of_each_grid_alone():
    rng = np.random.default_rng(0)
    img = np.repeat(rng.integers(0, 255, (40, 48, 1), dtype=np.uint8), 3, axis=2)
    fp = {"texture_scales_px": (2, 4), "texture_windows_px": (6, 10), "lbp_radii_px": (1, 2), "context_px": 9}
    grids = shifted_tile_grids(40, 48, 16, 8)
    sets = patch_texture_feature_sets(img, grids, fp)
    for (idx, n), got in zip(grids, sets):
        np.testing.assert_array_equal(got, patch_texture_features(img, idx, n, fp))
    # ... which are the documented blocks: mean/std, LBP, context statistics, context LBP
    idx, n = grids[1]
    pix = pixel_features(img, ("texture", "intensity"), fp)
    stacked = np.concatenate([pix["texture"], pix["intensity"]], axis=-1)
    own, ctx = lbp_patch_histograms(gray_intensity(img), idx, n, (1, 2), 9)
    expected = np.hstack([patch_feature_statistics(stacked, idx, n), own, context_statistics(stacked, idx, n, 9), ctx])
    np.testing.assert_array_equal(sets[1], expected)


class _TileModel:
    """Stub: each tile's probability of class 1 is its grid number / 4 + 0.1 (known values)."""

    def predict_image_grids(self, image, grids, return_modes=False):
        out = []
        for g, (idx, n) in enumerate(grids):
            p1 = np.full(n, g / 4 + 0.1)
            p1[0] = np.nan if g == 1 else p1[0]  # grid 1's first tile: no prediction
            proba = np.column_stack([1 - p1, p1])
            out.append((proba, {"m": proba}))
        return out


def test_cells_get_the_normalised_geometric_mean_of_their_tiles():
    cells, (r, c) = tile_patch_index(32, 32, 8)
    fused, modes = predict_cells(_TileModel(), np.zeros((32, 32, 3)), cells, r * c, 16, 8, return_modes=True)
    p1 = np.array([0.1, 0.35, 0.6, 0.85])
    g = np.exp(np.mean(np.log(np.column_stack([1 - p1, p1])), axis=0))
    np.testing.assert_allclose(fused[5], g / g.sum())  # an inner cell: all four grids
    g0 = np.exp(np.mean(np.log(np.column_stack([1 - p1, p1])[[0, 2, 3]]), axis=0))
    np.testing.assert_allclose(fused[0], g0 / g0.sum())  # the corner cell: grid 1's tile had none
    np.testing.assert_allclose(modes["m"], fused)


class _Bar:
    """Records what a tqdm bar is told."""

    def __init__(self):
        self.n, self.events = 0, []

    def set_description(self, text):
        self.events.append(("stage", text))

    def set_postfix_str(self, text, refresh=True):
        self.events.append(("postfix", text))

    def update(self, n):
        self.n += n

    def refresh(self):
        pass


def test_training_progress_names_the_stage_and_the_samples_done():
    from replay.datasets.visual import ImagePatches
    from replay.datasets.visual_training import feature_params_from, fit_visual

    rng = np.random.default_rng(1)
    idx, _ = tile_patch_index(32, 32, 8)

    def image(i):
        g = np.repeat(rng.integers(90, 110, (32, 32, 1), dtype=np.uint8), 3, axis=2)
        g[:, 16:] = np.repeat(rng.integers(0, 255, (32, 16, 1), dtype=np.uint8), 3, axis=2)
        lab = np.zeros((32, 32), np.uint8)
        lab[:, 16:] = 1
        return ImagePatches(f"im{i}", g, True, lab, idx, 16, np.tile([0, 0, 1, 1], 4))

    images = [image(i) for i in range(3)]
    settings = {"modes": ("patch_texture",), "samples_per_class": 20, "kernel": "poly", "C": 1.0,
                "patch_kernel": "rbf", "patch_C": 1.0, "pixel_rule": "patch", "prior": "train", "prior_weight": 1.0,
                "neighbour_weight": 0.0,
                "feature_params": feature_params_from("2,4", "6,10", "15", "none", 0, ("patch_texture",))}
    bar = _Bar()
    fit_visual(["a", "b"], lambda: iter(images), settings, progress=bar)
    assert bar.n == 2 * 3 + 1  # each image in both passes, then the SVM fit
    stages = [t for kind, t in bar.events if kind == "stage"]
    assert stages == ["train: counting labels", "train: features and samples", "train: fitting SVMs (patch_texture)"]
    postfixes = [t for kind, t in bar.events if kind == "postfix"]
    assert postfixes[:3] == ["16 labelled patches", "32 labelled patches", "48 labelled patches"]
    assert postfixes[-1] == "40 samples"  # 20 per class
