"""A run folder for a fixed superpixel GBDT, on the patches of another run of the same log.

The report (:mod:`replay.reports.report`) scores run folders per patch: each patch of a test
frame has its majority label (``truth``) and the classifier's probabilities (``proba``). To put
the slip paper's superpixel GBDT (:class:`classifiers.superpixel_gbdt.SuperpixelGBDT`) in a
column beside the SVM classifiers, it must be scored on the *same* patches. The agent cuts a
frame into 20 cm world cells through the stereo depth and its tracked pose; a fixed classifier's
run (``tortoise replay --no-learning``, or a study's ``hand_same``) records those patches.
:func:`write_superpixel_run` takes such a run, cuts each of its frames again with the pose it
recorded (``trajectory.csv``: the same cells, checked patch by patch), and gives every patch the
GBDT's probabilities: the top view of the frame, its superpixels, their probabilities mapped back
to the camera pixels and averaged over each patch's pixels
(:func:`replay.datasets.superpixel.frame_patch_probabilities`). Patches outside the GBDT's
top-view region get no prediction (NaN), as unseen patches do in the SVM's runs.

The folder has the run format of ``docs/replay.md``: ``settings.json`` (``visual_model`` the GBDT
file, ``learning`` false, ``classifier`` "SuperpixelGBDT", ``patches_from`` the source run),
``frames.csv`` + ``frames/NNNNNN.npz`` (the source's patch columns and truth, the GBDT's
``proba``; no per-mode columns: the GBDT has no modes), ``images/NNNNNN.png`` class maps,
``summary.json``, and the source's pose tables. Same inputs, same bytes (except ``timing.json``).
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np

from classifiers.atomic_files import atomic_dir
from classifiers.patches import patch_class_map

__all__ = ["write_superpixel_run"]

_COPIED = ("trajectory.csv", "true_trajectory.csv", "track.csv", "labels.csv", "slip_samples.csv")
_PATCH_COLUMNS = ("patch_id", "cell_i", "cell_j", "x_m", "y_m", "range_m", "n_pixels", "truth", "truth_fraction")


def _replaceable_run(path: Path) -> None:
    if not (path / "settings.json").is_file():
        raise FileExistsError(f"{path}: exists and is not a run folder (no settings.json); refusing to replace it")


def write_superpixel_run(model_path, patches_run, out, *, overwrite: bool = False, images: bool = True) -> dict:
    """Apply the SuperpixelGBDT saved at ``model_path`` to every frame of the run folder
    ``patches_run`` (a replay of a log, whose patches and truth are reused) and write the run
    folder ``out``; return its summary. One-line ValueError when the model's classes differ from
    the log's terrains, the log is gone or changed, or a frame's patches cannot be reproduced."""
    import cv2

    from agent.perception import camera_ray_planes, frame_patches
    from agent.rover import T_world_body_from_pose
    from classifiers.superpixel_gbdt import SuperpixelGBDT
    from memory.patch_memory import cell_keys
    from replay.datasets.superpixel import frame_patch_probabilities
    from replay.log.reader import TraverseLog
    from replay.runs.files import file_sha256, log_fingerprint, write_csv, write_json, write_npz
    from replay.runs.folder import RunFolder

    wall0, cpu0 = time.perf_counter(), time.process_time()
    src = RunFolder(patches_run)
    model = SuperpixelGBDT.load(model_path)
    log_path = src.settings["log"]
    log = TraverseLog.open(log_path)
    if log_fingerprint(log.path) != src.settings.get("log_fingerprint"):
        raise ValueError(f"{log_path}: is not the log {src.path} replayed (log_fingerprint differs)")
    names = [str(c) for c in log.terrain_names]
    if [str(c) for c in model.classes_] != names or src.classes != names:
        raise ValueError(f"{model_path}: classes {[str(c) for c in model.classes_]} differ from the log's terrain "
                         f"names {names} (same names, same order)")
    config = src.settings["config"]
    cell_m, jump_m, rows = float(config["cell_m"]), float(config["jump_m"]), int(config["outlier_rows"])
    rays = camera_ray_planes(log.camera)
    # the true tilt at the run's frames (the log's ground truth interpolated at each frame time,
    # exactly what the top view asks of it) without parsing the whole ground truth again
    true = src.true_trajectory()
    gt = true if true is not None and len(true["t_s"]) else log.ground_truth()
    track = src.trajectory()
    if track is None:
        raise ValueError(f"{src.path / 'trajectory.csv'}: missing; the run's poses are needed to cut its frames again")
    poses = {int(f): i for i, f in enumerate(track["frame"])}
    src_info = getattr(model, "training_info_", {}).get("source", {})
    replace = _replaceable_run if overwrite else False
    n_frames, n_patches, n_predicted, frame_rows = 0, 0, 0, []
    with atomic_dir(out, replace=replace) as work:
        (work / "frames").mkdir()
        if images:
            (work / "images").mkdir()
        for r in src.frames():
            index = int(r["frame"])
            row = poses.get(index)
            if row is None:
                raise ValueError(f"{src.path / 'trajectory.csv'}: has no pose for frame {index}")
            T = T_world_body_from_pose(*(float(track[c][row]) for c in ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad",
                                                                          "yaw_rad")))
            frame = log.frame(index)
            fp = frame_patches(frame.depth_m, log.camera, T, cell_m, rays, jump_m, rows)
            table = src.frame(index)
            if fp.n_patches != table["patch_id"].shape[0] or not np.array_equal(cell_keys(fp.cells), table["patch_id"]):
                raise ValueError(f"{src.path}: frame {index}: its {table['patch_id'].shape[0]} patches could not be "
                                 f"cut again from the log and the recorded pose (got {fp.n_patches})")
            proba = (frame_patch_probabilities(model, log, index, fp.patch_index, fp.n_patches, gt=gt, frame=frame)
                     if fp.n_patches else np.zeros((0, len(names))))
            arrays = {c: table[c] for c in _PATCH_COLUMNS if c in table}
            arrays["proba"] = proba.astype(np.float32)
            name = f"{index:06d}"
            write_npz(work / "frames" / f"{name}.npz", **arrays)
            image = ""
            if images:
                image = f"images/{name}.png"
                if not cv2.imwrite(str(work / image), patch_class_map(fp.patch_index, proba)):
                    raise OSError(f"{work / image}: could not write")
            frame_rows.append([index, float(r["t_s"]), f"frames/{name}.npz", image, int(fp.n_patches), True, False,
                               bool(int(r["has_labels"]))])
            n_frames += 1
            n_patches += int(fp.n_patches)
            n_predicted += int(np.isfinite(proba).all(axis=1).sum())
        for f in _COPIED:
            if (src.path / f).is_file():
                shutil.copyfile(src.path / f, work / f)
        write_csv(work / "frames.csv", ("frame", "t_s", "file", "image", "n_patches", "has_model", "retrained",
                                        "has_labels"), frame_rows)
        settings = dict(src.settings)
        settings.update({"visual_model": str(model_path), "model_sha256": {"visual_model": file_sha256(model_path)},
                         "vibration_model": None, "learning": False, "images": bool(images),
                         "frames": [row[0] for row in frame_rows], "classifier": "SuperpixelGBDT",
                         "patches_from": str(patches_run),
                         "top_view": {"roi_m": src_info.get("roi_m"), "resolution_m_px": src_info.get("resolution_m_px")}})
        write_json(work / "settings.json", settings)
        summary = {"frames": n_frames, "frames_with_model": n_frames, "first_model_frame": frame_rows[0][0] if frame_rows
                   else None, "retrains": 0, "classes": names, "modes": [], "patches": n_patches,
                   "patches_predicted": n_predicted}
        if "pose_error" in src.summary:
            summary["pose_error"] = src.summary["pose_error"]
        write_json(work / "summary.json", summary)
        write_json(work / "timing.json", {"note": "timings of this process only (not reproducible)",
                                          "wall_s": time.perf_counter() - wall0, "cpu_s": time.process_time() - cpu0})
    return summary
