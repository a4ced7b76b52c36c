"""tortoise visual train --method superpixel-gbdt, evaluate and predict with a superpixel model file."""

import json
import os

import cv2
import numpy as np
import pytest

from replay.cli import main

CLASSES = "sand,gravel"


def make_image(seed, colour=True):
    """Left half smooth reddish sand (0), right half rough gray gravel (1); a top strip unlabelled."""
    rng = np.random.default_rng(seed)
    img = np.zeros((64, 96, 3), np.float32)
    img[:, :48] = (0.75, 0.55, 0.4) + rng.normal(0, 0.01, (64, 48, 3))
    img[:, 48:] = 0.5 + rng.normal(0, 0.2, (64, 48, 1))
    img = (np.clip(img, 0, 1) * 255).astype(np.uint8)
    if not colour:
        img = img.mean(axis=2).astype(np.uint8)
    labels = np.zeros((64, 96), np.uint8)
    labels[:, 48:] = 1
    labels[:4] = 255
    return img, labels


def write(folder, colour=True, n=6, labels=True):
    images, labs = folder / "images", folder / "labels"
    images.mkdir(parents=True)
    labs.mkdir()
    for i in range(n):
        img, lab = make_image(i, colour)
        cv2.imwrite(str(images / f"im{i}.png"), img[..., ::-1] if colour else img)
        if labels:
            cv2.imwrite(str(labs / f"im{i}.png"), lab)
    return images, labs


FAST = ["--max-iter", "20", "--min-samples-leaf", "2", "--cv-folds", "3"]


def test_train_choose_evaluate_predict(tmp_path, capsys):
    images, labels = write(tmp_path)
    model = tmp_path / "sp.npz"
    assert main(["visual", "train", "--method", "superpixel-gbdt", "--images", str(images), "--labels", str(labels),
                 "--classes", CLASSES, "--n-segments", "12,24", *FAST, "--split", "train", "--split-fraction", "0.34",
                 "--seed", "1", "--out", str(model)]) == 0
    out = capsys.readouterr().out
    assert "CV {'n_segments': 12}" in out and "CV {'n_segments': 24}" in out and "4 images" in out
    assert main(["visual", "evaluate", "--model", str(model), "--images", str(images), "--labels", str(labels),
                 "--split", "test", "--split-fraction", "0.34", "--json", "--plots", str(tmp_path / "plots")]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["method"] == "superpixel-gbdt" and result["n_images"] == 2 and result["classes"] == ["sand", "gravel"]
    assert result["pixel_accuracy"] > 0.9 and result["superpixel_accuracy"] > 0.9
    assert set(result["pixel_recall"]) == {"sand", "gravel"} and result["n_pixels"] == 2 * 60 * 96
    assert (tmp_path / "plots" / "roc_superpixel_gbdt.png").is_file()
    pred = tmp_path / "pred"
    assert main(["visual", "predict", "--model", str(model), "--images", str(images), "--out", str(pred)]) == 0
    class_map = cv2.imread(str(pred / "im0.png"), cv2.IMREAD_UNCHANGED)
    proba = np.load(pred / "im0.npy", allow_pickle=False)
    assert class_map.shape == (64, 96) and proba.shape == (64, 96, 2) and proba.dtype == np.float32
    np.testing.assert_array_equal(proba.argmax(axis=2), class_map)
    truth = make_image(0)[1]
    assert (class_map[truth != 255] == truth[truth != 255]).mean() > 0.9
    assert not [p for p in os.listdir(pred) if p.startswith(".")]


def test_same_seed_same_model(tmp_path):
    images, labels = write(tmp_path, n=3)
    args = ["visual", "train", "--method", "superpixel-gbdt", "--images", str(images), "--labels", str(labels),
            "--classes", CLASSES, "--n-segments", "12", *FAST, "--seed", "2"]
    assert main(args + ["--out", str(tmp_path / "a.npz")]) == 0
    assert main(args + ["--out", str(tmp_path / "b.npz")]) == 0
    from classifiers.persistence import read_state_file

    ha, sa = read_state_file(tmp_path / "a.npz", "SuperpixelGBDT")  # a zip of .npy arrays + JSON, not a pickle
    hb, sb = read_state_file(tmp_path / "b.npz", "SuperpixelGBDT")
    assert ha == hb and sa["header"] == sb["header"] and sa["arrays"].keys() == sb["arrays"].keys()
    assert all(np.array_equal(sa["arrays"][k], sb["arrays"][k]) for k in sa["arrays"])


def test_grayscale_images_get_glcm_and_intensity_and_refuse_lab(tmp_path, capsys):
    images, labels = write(tmp_path, colour=False, n=3)
    base = ["visual", "train", "--method", "superpixel-gbdt", "--images", str(images), "--labels", str(labels),
            "--classes", CLASSES, "--n-segments", "12", *FAST]
    assert main(base + ["--out", str(tmp_path / "g.npz")]) == 0
    assert "(glcm, intensity;" in capsys.readouterr().out
    code = main(base + ["--superpixel-modes", "lab,glcm", "--out", str(tmp_path / "x.npz")])
    err = capsys.readouterr().err
    assert code == 1 and "lab needs colour images" in err and err.count("\n") == 1
    # a colour model refuses grayscale images at evaluation, naming the file
    colour_dir = tmp_path / "colour"
    ci, cl = write(colour_dir, n=3)
    assert main(["visual", "train", "--method", "superpixel-gbdt", "--images", str(ci), "--labels", str(cl),
                 "--classes", CLASSES, "--n-segments", "12", *FAST, "--out", str(tmp_path / "c.npz")]) == 0
    capsys.readouterr()
    code = main(["visual", "evaluate", "--model", str(tmp_path / "c.npz"), "--images", str(images), "--labels", str(labels)])
    err = capsys.readouterr().err
    assert code == 1 and "im0.png" in err and "needs a colour image; got a grayscale image" in err and err.count("\n") == 1


def test_bad_inputs_are_one_line(tmp_path, capsys):
    images, labels = write(tmp_path, n=3)
    base = ["visual", "train", "--method", "superpixel-gbdt", "--images", str(images), "--labels", str(labels)]
    # label values beyond the classes: class count mismatch
    code = main(base + ["--classes", "sand", "--out", str(tmp_path / "m.npz")])
    err = capsys.readouterr().err
    assert code == 1 and "label value 1" in err and err.count("\n") == 1
    # images without labels
    unlabelled = tmp_path / "u"
    ui, ul = write(unlabelled, n=2, labels=False)
    code = main(["visual", "train", "--method", "superpixel-gbdt", "--images", str(ui), "--labels", str(ul),
                 "--classes", CLASSES, "--out", str(tmp_path / "m.npz")])
    err = capsys.readouterr().err
    assert code == 1 and "no label image" in err and err.count("\n") == 1
    # an SVM option with the GBDT method
    code = main(base + ["--classes", CLASSES, "--kernel", "linear", "--out", str(tmp_path / "m.npz")])
    err = capsys.readouterr().err
    assert code == 1 and "--kernel set the SVM method" in err
    # a GBDT option with the SVM method
    code = main(base[:2] + base[4:] + ["--classes", CLASSES, "--n-segments", "50", "--out", str(tmp_path / "m.npz")])
    err = capsys.readouterr().err
    assert code == 1 and "--n-segments apply to --method superpixel-gbdt" in err
    # a model whose classes do not match the evaluation labels
    assert main(base + ["--classes", CLASSES, "--n-segments", "12", *FAST, "--out", str(tmp_path / "m.npz")]) == 0
    capsys.readouterr()
    three = tmp_path / "three"
    ti, tl = write(three, n=2)
    lab = cv2.imread(str(tl / "im0.png"), cv2.IMREAD_UNCHANGED)
    lab[10:20, 10:20] = 2
    cv2.imwrite(str(tl / "im0.png"), lab)
    code = main(["visual", "evaluate", "--model", str(tmp_path / "m.npz"), "--images", str(ti), "--labels", str(tl)])
    err = capsys.readouterr().err
    assert code == 1 and "label value 2" in err and err.count("\n") == 1
    assert not (tmp_path / "x.npz").exists()


@pytest.fixture(scope="module")
def tiny_log(tmp_path_factory):
    from replay.sim import simulate_traverse

    return simulate_traverse(tmp_path_factory.mktemp("sim") / "log", length_m=1.2, terrains=["sand", "rock"],
                             lighting="sun", image_size=(96, 72), frame_period_s=4.0, vibration_fs_hz=22050.0, seed=3)


def test_traverse_log_through_the_top_view(tiny_log, tmp_path, capsys):
    model = tmp_path / "log.npz"
    assert main(["visual", "train", "--method", "superpixel-gbdt", "--log", str(tiny_log), "--frames", "0-5",
                 "--n-segments", "30", "--max-iter", "20", "--min-samples-leaf", "2", "--top-view-res-m", "0.04",
                 "--out", str(model)]) == 0
    capsys.readouterr()
    assert main(["visual", "evaluate", "--model", str(model), "--log", str(tiny_log), "--frames", "6-10", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["n_frames"] == 5 and result["resolution_m_px"] == 0.04 and result["cell_m"] == 0.2
    assert result["n_pixels"] > 0 and result["n_patches"] > 0  # camera pixels and top-view cells both scored
    assert result["pixel_accuracy"] > 0.6 and result["patch_accuracy"] > 0.6
    code = main(["visual", "train", "--method", "superpixel-gbdt", "--log", str(tiny_log), "--classes", "a,b,c",
                 "--out", str(tmp_path / "x.npz")])
    err = capsys.readouterr().err
    assert code == 1 and "differ from the log's terrain names" in err and err.count("\n") == 1


def test_probabilities_for_the_svm_ground_cells(tiny_log, tmp_path):
    from classifiers.superpixel_gbdt import SuperpixelGBDT
    from replay.datasets.superpixel import frame_patch_probabilities
    from replay.datasets.visual import log_frame_patches
    from replay.log.reader import TraverseLog

    model = tmp_path / "log.npz"
    assert main(["visual", "train", "--method", "superpixel-gbdt", "--log", str(tiny_log), "--n-segments", "30",
                 "--max-iter", "10", "--min-samples-leaf", "2", "--top-view-res-m", "0.04", "--out", str(model)]) == 0
    log = TraverseLog.open(tiny_log)
    cells = log_frame_patches(log, 5)  # the SVM's 20 cm world cells of frame 5
    p = frame_patch_probabilities(SuperpixelGBDT.load(model), log, 5, cells.patch_index, cells.n_patches)
    seen = np.isfinite(p).all(axis=1)
    assert p.shape == (cells.n_patches, 3) and 0 < seen.sum() < cells.n_patches  # near cells only
    np.testing.assert_allclose(p[seen].sum(axis=1), 1.0, rtol=1e-5)
