import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from replay.cli import main
from classifiers.visual import VisualClassifier


CLASSES = "sand,rock"


def make_image(seed, size=48):
    """Left half smooth grey sand, right half striped orange rock; labels to match."""
    rng = np.random.default_rng(seed)
    img = np.zeros((size, size, 3), np.uint8)
    img[:, : size // 2] = 100 + rng.integers(0, 6, (size, size // 2, 1))
    img[:, size // 2:] = (200, 140, 80)
    img[::2, size // 2:] = (240, 180, 110)
    labels = np.zeros((size, size), np.uint8)
    labels[:, size // 2:] = 1
    labels[:4] = 255  # an unlabelled strip
    return img, labels


@pytest.fixture()
def folders(tmp_path):
    images, labels = tmp_path / "images", tmp_path / "labels"
    images.mkdir()
    labels.mkdir()
    for i in range(3):
        img, lab = make_image(i)
        cv2.imwrite(str(images / f"im{i}.png"), img[..., ::-1])
        cv2.imwrite(str(labels / f"im{i}.png"), lab)
    return tmp_path, images, labels


def test_train_evaluate_predict(folders, capsys):
    tmp, images, labels = folders
    model = tmp / "model.pkl"
    assert main(["visual", "train", "--images", str(images), "--labels", str(labels), "--classes", CLASSES,
                 "--patch-px", "12", "--samples-per-class", "40", "--seed", "1", "--out", str(model)]) == 0
    assert model.is_file()
    capsys.readouterr()
    assert main(["visual", "evaluate", "--model", str(model), "--images", str(images), "--labels", str(labels),
                 "--json", "--plots", str(tmp / "plots")]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["classes"] == ["sand", "rock"]
    assert result["patch_accuracy"] >= 0.9 and result["balanced_accuracy"] >= 0.9
    assert set(result["roc_auc"]) == {"sand", "rock"} and set(result["mode_roc_auc"]) == {"colour", "texture"}
    assert result["n_patches"] == 3 * 16  # 4x4 tiles of 12 px, all labelled (8 of 12 rows labelled >= 0.5)
    assert (tmp / "plots" / "roc_fused.png").is_file()
    out = tmp / "pred"
    assert main(["visual", "predict", "--model", str(model), "--images", str(images), "--out", str(out)]) == 0
    class_map = cv2.imread(str(out / "im0.png"), cv2.IMREAD_UNCHANGED)
    proba = np.load(out / "im0.npy")
    assert class_map.shape == (48, 48) and proba.shape == (48, 48, 2)
    truth = make_image(0)[1]
    assert (class_map[truth != 255] == truth[truth != 255]).mean() >= 0.9
    assert (class_map[:12, :12] == class_map[0, 0]).all()  # one class per patch
    np.testing.assert_array_equal(proba.argmax(axis=2), class_map)
    assert not [p for p in os.listdir(out) if p.startswith(".")]  # no temporary files left


def test_bad_inputs_print_one_line(folders, capsys):
    tmp, images, labels = folders
    bad = cv2.imread(str(labels / "im1.png"), cv2.IMREAD_UNCHANGED)
    bad[10, 10] = 7
    cv2.imwrite(str(labels / "im1.png"), bad)
    code = main(["visual", "train", "--images", str(images), "--labels", str(labels), "--classes", CLASSES,
                 "--patch-px", "16", "--out", str(tmp / "m.pkl")])
    err = capsys.readouterr().err
    assert code == 1 and "im1.png" in err and "label value 7" in err and err.count("\n") == 1
    code = main(["visual", "evaluate", "--model", str(tmp / "missing.pkl"), "--images", str(images),
                 "--labels", str(labels)])
    assert code == 1 and "missing.pkl" in capsys.readouterr().err
    code = main(["visual", "train", "--images", str(images), "--labels", str(labels), "--classes", CLASSES,
                 "--modes", "colour,geometry", "--out", str(tmp / "m.pkl")])
    assert code == 1 and "depth" in capsys.readouterr().err


def test_grayscale_images_default_to_the_gray_no_depth_preset(tmp_path, capsys):
    images, labels = tmp_path / "images", tmp_path / "labels"
    images.mkdir()
    labels.mkdir()
    for i in range(2):
        img, lab = make_image(i)
        cv2.imwrite(str(images / f"g{i}.jpg"), cv2.cvtColor(img, cv2.COLOR_RGB2GRAY))
        cv2.imwrite(str(labels / f"g{i}.png"), lab)
    # the plain command picks the settings validated for grayscale images without depth
    assert main(["visual", "train", "--images", str(images), "--labels", str(labels), "--classes", CLASSES,
                 "--patch-px", "16", "--samples-per-class", "30", "--out", str(tmp_path / "m.pkl")]) == 0
    out = capsys.readouterr().out
    assert "trained modes patch_texture " in out and "preset gray-no-depth" in out
    model = VisualClassifier.load(tmp_path / "m.pkl")
    assert model.feature_params["lbp_radii_px"] == (1, 2, 3) and model.feature_params["context_px"] == 128
    assert model.class_prior_ is not None  # the training frequencies
    assert model.training_info_["tile_shifts"] == 2  # classes decided per 8 px cell from 4 shifted 16 px grids
    assert main(["visual", "evaluate", "--model", str(tmp_path / "m.pkl"), "--images", str(images),
                 "--labels", str(labels), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["cell_px"] == 8 and result["n_patches"] == 2 * 36  # 6 x 6 cells (the first row half labelled)
    assert result["pixel_coverage"] == 1.0  # every cell decided, the edge cells too
    # the paper's settings on request: texture and intensity on grayscale images, uniform prior
    assert main(["visual", "train", "--images", str(images), "--labels", str(labels), "--classes", CLASSES,
                 "--preset", "paper", "--patch-px", "16", "--samples-per-class", "30",
                 "--out", str(tmp_path / "p.pkl")]) == 0
    assert "texture, intensity" in capsys.readouterr().out
    assert VisualClassifier.load(tmp_path / "p.pkl").class_prior_ is None
    code = main(["visual", "train", "--images", str(images), "--labels", str(labels), "--classes", CLASSES,
                 "--modes", "colour,texture", "--out", str(tmp_path / "m2.pkl")])
    assert code == 1 and "grayscale" in capsys.readouterr().err


def _tiny_log(path):
    from agent.rover import TORTOISE, CameraModel
    from replay.log.writer import LogWriter

    theta = np.radians(35.0)
    c, s = np.cos(theta), np.sin(theta)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([(0, -1, 0), (-s, 0, -c), (c, 0, -s)])  # camera x, y, z in the body
    T[:3, 3] = (0.3, 0.0, 0.8)
    cam = CameraModel(64, 48, 60.0, 60.0, 32.0, 24.0, T)
    d = cam.rays_camera() @ T[:3, :3].T
    lam = np.where(d[..., 2] < -1e-6, -0.8 / np.minimum(d[..., 2], -1e-6), np.nan)
    depth = lam.astype(np.float32)  # z-depth: rays have z = 1 in the camera frame
    with LogWriter(path, rover=TORTOISE, camera=cam, terrain_names=["sand", "rock"], vibration_fs_hz=1000.0) as w:
        w.write_vibration(np.zeros(4000))
        t = np.arange(0, 4.0, 0.04)
        w.write_telemetry(t, 0 * t, 0 * t, 0 * t, np.zeros((t.size, 4)))
        w.write_fixes(t[:3], np.zeros((3, 3)), np.full(3, 0.05))
        for i in range(2):
            img, _ = make_image(i, 64)
            img = img[:48]
            lab = np.zeros((48, 64), np.uint8)
            lab[:, 32:] = 1
            w.write_frame(i, 1.0 + i, img, depth, lab)
        w.write_ground_truth(t, np.zeros((t.size, 3)), np.zeros((t.size, 3)), 0 * t, 0 * t, 0 * t, np.zeros(t.size, int))


def test_train_from_a_traverse_log(tmp_path, capsys):
    log = tmp_path / "log"
    _tiny_log(log)
    assert main(["visual", "train", "--log", str(log), "--frames", "0-1", "--samples-per-class", "30",
                 "--out", str(tmp_path / "m.pkl")]) == 0
    out = capsys.readouterr().out
    assert "colour, texture, geometry" in out
    assert main(["visual", "evaluate", "--model", str(tmp_path / "m.pkl"), "--log", str(log), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["n_images"] == 2 and result["n_patches"] > 10
    assert set(result["mode_roc_auc"]) == {"colour", "texture", "geometry"}
    assert result["patch_accuracy"] >= 0.9  # sand and rock differ in colour and texture


def _ai4mars() -> Path | None:
    root = Path(os.environ.get("TORTOISE_SHARED_DATA", Path(__file__).resolve().parents[2] / ".." / "shared" / "data"))
    d = root / "ai4mars"
    return d if (d / "images").is_dir() and (d / "masks").is_dir() else None


@pytest.mark.realdata
def test_ai4mars_small_subset(tmp_path, capsys):
    d = _ai4mars()
    if d is None:
        pytest.skip("ai4mars data not available (../shared/data/ai4mars or $TORTOISE_SHARED_DATA)")
    stems = sorted(p.stem for p in (d / "images").glob("*.jpg"))[:24]
    images, labels = tmp_path / "images", tmp_path / "labels"
    images.mkdir()
    labels.mkdir()
    for s in stems:  # symlinks, no copies of the data
        (images / f"{s}.jpg").symlink_to(d / "images" / f"{s}.jpg")
        (labels / f"{s}.png").symlink_to(d / "masks" / f"{s}.png")
    model = tmp_path / "m.pkl"
    split = ["--split-fraction", "0.25", "--split-seed", "0"]
    assert main(["visual", "train", "--images", str(images), "--labels", str(labels),
                 "--classes", "soil,bedrock,sand,big_rock", "--modes", "texture", "--samples-per-class", "200",
                 "--prior", "train", "--split", "train", *split, "--out", str(model)]) == 0
    capsys.readouterr()
    assert main(["visual", "evaluate", "--model", str(model), "--images", str(images), "--labels", str(labels),
                 "--split", "test", *split, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["n_images"] == 6 and result["n_patches"] > 50
    assert result["patch_accuracy"] > 0.5  # far above chance on real NAVCAM texture


def test_frame_lists_accept_ranges_with_steps_and_reject_nonsense():
    import pytest

    from replay.datasets.splits import parse_frames as _parse_frames

    available = list(range(100))
    assert _parse_frames("0,4,10-13,20-30:5,4", available) == [0, 4, 10, 11, 12, 13, 20, 25, 30]
    assert _parse_frames("all", available) == available
    for bad, message in (("x", "is not an index"), ("5-2", "ends before it starts"), ("1-9:0", "is not an index"),
                         ("200", "not labelled frames")):
        with pytest.raises(ValueError, match=message):
            _parse_frames(bad, available)


def test_split_options_are_refused_with_a_log_and_predict_never_overwrites_its_images(tmp_path, capsys):
    from types import SimpleNamespace

    import pytest

    from replay.commands.visual import _refuse_split_with_log

    defaults = dict(split="all", inner_split="all", split_fraction=0.25, split_seed=0, split_fold=0, split_order="random",
                    inner_fraction=0.25, inner_seed=1)
    _refuse_split_with_log(SimpleNamespace(**defaults))
    with pytest.raises(ValueError, match="--split, --split-fraction apply to --images only"):
        _refuse_split_with_log(SimpleNamespace(**{**defaults, "split": "test", "split_fraction": 0.5}))

    from replay.cli import main

    images = tmp_path / "images"
    images.mkdir()
    (images / "a.png").write_bytes(b"precious")
    (tmp_path / "m.model").write_bytes(b"")
    assert main(["visual", "predict", "--model", str(tmp_path / "m.model"), "--images", str(images),
                 "--out", str(images)]) == 1
    assert "is the --images folder" in capsys.readouterr().err
    assert (images / "a.png").read_bytes() == b"precious"


def test_patch_texture_with_lbp_context_and_neighbours_on_grayscale_images_and_a_log(tmp_path, capsys):
    images, labels = tmp_path / "images", tmp_path / "labels"
    images.mkdir()
    labels.mkdir()
    for i in range(3):
        img, lab = make_image(i)
        cv2.imwrite(str(images / f"g{i}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2GRAY))
        cv2.imwrite(str(labels / f"g{i}.png"), lab)
    common = ["--images", str(images), "--labels", str(labels)]
    model = tmp_path / "m.pkl"
    assert main(["visual", "train", *common, "--classes", CLASSES, "--modes", "patch_texture", "--patch-px", "8",
                 "--patch-kernel", "rbf", "--patch-lbp-radii", "1,2", "--patch-context-px", "16",
                 "--neighbour-weight", "0.5", "--samples-per-class", "40", "--out", str(model)]) == 0
    capsys.readouterr()
    from classifiers.visual import VisualClassifier

    m = VisualClassifier.load(model)
    assert m.feature_params_["lbp_radii_px"] == (1, 2) and m.feature_params_["context_px"] == 16
    assert m.neighbour_weight == 0.5 and m.training_info_["neighbour_weight"] == 0.5
    assert main(["visual", "evaluate", "--model", str(model), *common, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["modes"] == ["patch_texture"] and result["patch_accuracy"] >= 0.9
    out = tmp_path / "pred"
    assert main(["visual", "predict", "--model", str(model), "--images", str(images), "--out", str(out)]) == 0
    truth = make_image(0)[1]
    class_map = cv2.imread(str(out / "g0.png"), cv2.IMREAD_UNCHANGED)
    assert (class_map[truth != 255] == truth[truth != 255]).mean() >= 0.9
    # the options shape patch_texture only: refused without it
    assert main(["visual", "train", *common, "--classes", CLASSES, "--modes", "texture", "--patch-context-px", "16",
                 "--out", str(tmp_path / "x.pkl")]) == 1
    assert "add patch_texture to --modes" in capsys.readouterr().err
    # traverse logs: the same options on ground cells
    log = tmp_path / "log"
    _tiny_log(log)
    assert main(["visual", "train", "--log", str(log), "--modes", "colour,patch_texture", "--patch-kernel", "rbf",
                 "--patch-lbp-radii", "1", "--patch-context-px", "9", "--neighbour-weight", "0.5",
                 "--samples-per-class", "30", "--out", str(tmp_path / "log.pkl")]) == 0
    capsys.readouterr()
    assert main(["visual", "evaluate", "--model", str(tmp_path / "log.pkl"), "--log", str(log), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["patch_accuracy"] >= 0.9


def test_split_folds_are_disjoint_and_fold_0_is_the_plain_split():
    from replay.datasets.splits import split_items

    items = list(range(12))
    tests = [split_items(items, "test", 0.25, 3, fold=f) for f in range(4)]
    assert all(len(t) == 3 for t in tests) and tests[0] == split_items(items, "test", 0.25, 3)
    flat = [i for t in tests for i in t]
    assert len(flat) == len(set(flat))
    assert sorted(split_items(items, "train", 0.25, 3, fold=1) + tests[1]) == items
    with pytest.raises(ValueError, match="folds 0..3"):
        split_items(items, "test", 0.25, 3, fold=4)
    by_name = [split_items(items, "test", 0.25, 3, fold=f, order="name") for f in range(4)]
    assert by_name == [[0, 1, 2], [3, 4, 5], [6, 7, 8], [9, 10, 11]]  # contiguous runs of the sorted stems


def test_evaluate_reports_pixels_and_recall_and_balanced_decision_trains(tmp_path, capsys):
    images, labels = tmp_path / "images", tmp_path / "labels"
    images.mkdir()
    labels.mkdir()
    for i in range(8):
        img, lab = make_image(i)
        lab[:, 40:] = np.where(lab[:, 40:] == 255, 255, 2)  # a rare third class: a thin strip of rock
        cv2.imwrite(str(images / f"im{i}.png"), img[..., ::-1])
        cv2.imwrite(str(labels / f"im{i}.png"), lab)
    common = ["--images", str(images), "--labels", str(labels)]
    args = ["visual", "train", *common, "--classes", "sand,rock,edge", "--patch-px", "8",
            "--samples-per-class", "30", "--seed", "2", "--preset", "paper", "--prior", "train"]
    assert main([*args, "--decision", "balanced", "--out", str(tmp_path / "b.model")]) == 0
    out = capsys.readouterr().out
    assert "balanced decision: log-prior offsets sand +0.00" in out and "2 of 8 images held out" in out
    from classifiers.visual import VisualClassifier

    balanced = VisualClassifier.load(tmp_path / "b.model")
    assert balanced.training_info_["decision"] == "balanced" and len(balanced.training_info_["decision_info"]["offsets"]) == 3
    assert main(["visual", "evaluate", "--model", str(tmp_path / "b.model"), *common, "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert set(r["pixel_recall"]) == {"sand", "rock", "edge"} and set(r["patch_recall"]) == {"sand", "rock", "edge"}
    assert r["pixel_coverage"] == 1.0 and 0.0 <= r["pixel_accuracy"] <= 1.0
    assert r["pixel_balanced_accuracy"] == pytest.approx(np.mean(list(r["pixel_recall"].values())))
    n = sum(sum(row) for row in r["pixel_confusion"])
    assert n == r["n_labelled_pixels"] == sum(int((cv2.imread(str(p), 0) < 3).sum()) for p in labels.iterdir())
    assert main(["visual", "evaluate", "--model", str(tmp_path / "b.model"), *common]) == 0
    text = capsys.readouterr().out
    assert "pixel accuracy" in text and "edge         recall pixels" in text
    assert main(["visual", "train", "--log", str(tmp_path), "--decision", "balanced", "--out", str(tmp_path / "x")]) == 1
    assert "--images only" in capsys.readouterr().err
