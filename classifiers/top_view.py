"""Inverse perspective mapping: the camera image re-sampled onto a top view of the ground ahead.

The slip paper (Section 3.2) classifies a top view of the region of interest in front of the
rover, not the camera image: "the image viewpoint is converted from the camera view into a top
view ... Inverse perspective transformation is applied". For a pinhole camera and a planar ground
this is one homography, built here from plain arrays and applied with OpenCV's
``warpPerspective``:

- ``K`` (3, 3): the camera intrinsics (OpenCV optical frame: x right, y down, z forward).
- ``T_ground_camera`` (4, 4): maps camera coordinates into a ground frame with z up (for a rover,
  the gravity-levelled body frame: x forward, y left, origin on the ground; see
  :func:`level_camera_pose` for building it from the mount and the tilt).
- ``ground_plane`` ``(a, b, c, d)``: the ground ``a x + b y + c z + d = 0`` in that frame
  (default ``z = 0``). A ground point's top-view position is its (x, y): the view from straight
  above, so a sloped plane is seen as its vertical projection.

The top view is an image whose row ``r`` and column ``c`` are the ground point
``x = x_max - (r + 0.5) res``, ``y = y_max - (c + 0.5) res`` (far ground at the top, the rover's
left on the left, as a driver looking down would see it), for ``roi_m = (x_min, x_max, y_min,
y_max)`` and ``res = resolution_m_px``. Pixels whose ground point is behind the camera or
outside the image are marked invalid, never filled by extrapolation.

Nothing here knows about rovers or logs: the arrays come from whoever calls.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["TopView", "level_camera_pose", "top_view_grid", "ground_to_image_homography", "top_view",
           "project_ground_points", "top_view_to_image"]


def _check_K(K) -> np.ndarray:
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0 or K[2, 2] != 1.0:
        raise ValueError(f"K must be a finite 3x3 pinhole matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0; got {K.tolist()}")
    return K


def _check_pose(T) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all() or not np.allclose(T[3], (0, 0, 0, 1)):
        raise ValueError(f"T_ground_camera must be a finite 4x4 homogeneous transform; got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError("T_ground_camera's rotation part must be a rotation matrix (orthonormal, det +1)")
    return T


def _check_plane(plane) -> np.ndarray:
    plane = np.asarray(plane, dtype=np.float64)
    if plane.shape != (4,) or not np.isfinite(plane).all():
        raise ValueError(f"ground_plane must be 4 finite numbers (a, b, c, d) of a x + b y + c z + d = 0; got {plane.tolist()}")
    n = np.linalg.norm(plane[:3])
    if n == 0 or abs(plane[2]) < 1e-6 * n:
        raise ValueError(f"ground_plane must not be vertical (c != 0 in a x + b y + c z + d = 0); got {plane.tolist()}")
    return plane


def level_camera_pose(T_body_camera, roll_rad: float = 0.0, pitch_rad: float = 0.0) -> np.ndarray:
    """``T_level_camera``: the camera in the gravity-levelled body frame, from the mount and the tilt.

    The level frame shares the body's origin and heading, with z along gravity (up). The body
    is rotated from it by ``R = Ry(-pitch) Rx(roll)`` (x forward, y left, z up; pitch positive
    nose up, the tilt sensor's convention), so ``T_level_camera = [R 0; 0 1] @ T_body_camera``.
    On flat ground with the rover tilted, the ground is ``z = 0`` of this frame (give another
    ``ground_plane`` for a slope ahead).
    """
    T_body_camera = _check_pose(T_body_camera)
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    cp, sp = np.cos(-pitch_rad), np.sin(-pitch_rad)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    T = np.eye(4)
    T[:3, :3] = Ry @ Rx
    return T @ T_body_camera


def _check_roi(roi_m, resolution_m_px) -> tuple[np.ndarray, float, int, int]:
    roi = np.asarray(roi_m, dtype=np.float64)
    if roi.shape != (4,) or not np.isfinite(roi).all() or roi[1] <= roi[0] or roi[3] <= roi[2]:
        raise ValueError(f"roi_m must be (x_min, x_max, y_min, y_max) in metres with x_min < x_max, y_min < y_max; got {roi.tolist()}")
    res = float(resolution_m_px)
    if not (np.isfinite(res) and res > 0):
        raise ValueError(f"resolution_m_px must be > 0 (metres per top-view pixel); got {resolution_m_px!r}")
    rows = int(round((roi[1] - roi[0]) / res))
    cols = int(round((roi[3] - roi[2]) / res))
    if rows < 1 or cols < 1 or rows * cols > 25_000_000:
        raise ValueError(f"roi_m / resolution_m_px gives a {cols}x{rows} px top view; expected 1 .. 25 Mpx")
    return roi, res, rows, cols


def top_view_grid(roi_m, resolution_m_px: float) -> np.ndarray:
    """(rows, cols, 2) ground (x, y) in metres of every top-view pixel centre."""
    roi, res, rows, cols = _check_roi(roi_m, resolution_m_px)
    x = roi[1] - (np.arange(rows) + 0.5) * res
    y = roi[3] - (np.arange(cols) + 0.5) * res
    return np.stack(np.meshgrid(x, y, indexing="ij"), axis=-1)


def _top_to_ground(roi, res, plane) -> np.ndarray:
    """(4, 3) matrix taking a top-view pixel (col, row, 1) to the homogeneous ground point."""
    a, b, c, d = plane
    M = np.zeros((4, 3))
    M[0] = (0.0, -res, roi[1] - 0.5 * res)  # x = x_max - (r + 0.5) res
    M[1] = (-res, 0.0, roi[3] - 0.5 * res)  # y = y_max - (c + 0.5) res
    M[2] = -(a * M[0] + b * M[1] + np.array([0.0, 0.0, d])) / c  # z on the plane
    M[3] = (0.0, 0.0, 1.0)
    return M


def ground_to_image_homography(K, T_ground_camera, roi_m, resolution_m_px: float,
                               ground_plane=(0.0, 0.0, 1.0, 0.0)) -> np.ndarray:
    """(3, 3) homography H with ``image_px ~ H @ (col, row, 1)`` of the top view.

    ``H = K [R^T | -R^T t] M``, where ``(R, t)`` is ``T_ground_camera`` and ``M`` takes a top-view
    pixel to its ground point on ``ground_plane``.
    """
    K = _check_K(K)
    T = _check_pose(T_ground_camera)
    plane = _check_plane(ground_plane)
    roi, res, _, _ = _check_roi(roi_m, resolution_m_px)
    P = K @ np.linalg.inv(T)[:3, :]
    return P @ _top_to_ground(roi, res, plane)


def project_ground_points(K, T_ground_camera, points_m) -> tuple[np.ndarray, np.ndarray]:
    """Image pixels (N, 2) (u right, v down) of ground-frame points (N, 3), and whether each
    lies in front of the camera (z_camera > 0; the others' pixels are meaningless)."""
    K = _check_K(K)
    T = _check_pose(T_ground_camera)
    pts = np.asarray(points_m, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points_m must be (N, 3); got shape {pts.shape}")
    cam = (pts - T[:3, 3]) @ T[:3, :3]  # R^T (p - t), row-wise
    front = cam[:, 2] > 1e-9
    uvw = cam @ K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = uvw[:, :2] / uvw[:, 2:3]
    return uv, front


@dataclass(frozen=True)
class TopView:
    """A camera image re-sampled on the ground.

    ``image`` (rows, cols[, 3]) has the input's dtype; ``valid`` (rows, cols) is True where the
    ground point is in front of the camera and inside the image; ``H_image_top`` maps top-view
    pixels (col, row, 1) to image pixels; ``ground_xy_m`` (rows, cols, 2) is each pixel's ground
    point; ``roi_m`` and ``resolution_m_px`` define the grid.
    """

    image: np.ndarray
    valid: np.ndarray
    H_image_top: np.ndarray
    ground_xy_m: np.ndarray
    roi_m: tuple
    resolution_m_px: float
    image_shape: tuple  # (height, width) of the camera image


def _valid_mask(H, rows, cols, width, height) -> np.ndarray:
    """Top-view pixels whose ground point is in front of the camera and projects inside the image."""
    c, r = np.meshgrid(np.arange(cols, dtype=np.float64), np.arange(rows, dtype=np.float64))
    w = H[2, 0] * c + H[2, 1] * r + H[2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (H[0, 0] * c + H[0, 1] * r + H[0, 2]) / w
        v = (H[1, 0] * c + H[1, 1] * r + H[1, 2]) / w
    # w is z_camera (K's last row is (0, 0, 1)); pixel centres at integers, edges at -0.5 and size - 0.5
    return (w > 1e-9) & (u >= -0.5) & (u <= width - 0.5) & (v >= -0.5) & (v <= height - 0.5)


def top_view(image, K, T_ground_camera, roi_m=(0.5, 2.5, -1.0, 1.0), resolution_m_px: float = 0.01,
             ground_plane=(0.0, 0.0, 1.0, 0.0), interpolation: str = "linear", fill=0) -> TopView:
    """The top view of ``image`` (H, W[, C]) over ``roi_m`` (metres, ground frame).

    ``interpolation`` "linear" for images, "nearest" for label or index images (no mixed values).
    Invalid pixels (behind the camera, outside the image) hold ``fill`` and are False in
    ``valid``. The default region is 2 m x 2 m from 0.5 m ahead (the paper's region of interest
    is 0.8 m^2 in front of the rover; give yours).
    """
    image = np.asarray(image)
    if image.ndim not in (2, 3) or image.shape[0] < 1 or image.shape[1] < 1:
        raise ValueError(f"image must be (H, W) or (H, W, C); got shape {image.shape}")
    flags = {"linear": cv2.INTER_LINEAR, "nearest": cv2.INTER_NEAREST}.get(interpolation)
    if flags is None:
        raise ValueError(f"interpolation must be 'linear' or 'nearest'; got {interpolation!r}")
    H = ground_to_image_homography(K, T_ground_camera, roi_m, resolution_m_px, ground_plane)
    roi, res, rows, cols = _check_roi(roi_m, resolution_m_px)
    src = image
    if image.dtype == np.bool_:
        src = image.astype(np.uint8)
    elif image.dtype in (np.int64, np.uint32, np.uint64):
        if image.size and (image.min() < np.iinfo(np.int32).min or image.max() > np.iinfo(np.int32).max):
            raise ValueError("an integer image must fit in int32 to be warped")
        src = image.astype(np.int32)
    # replicated border: a valid ground point within half a pixel of the edge takes the edge pixel
    out = cv2.warpPerspective(src, H, (cols, rows), flags=flags | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
    if out.ndim < image.ndim:  # OpenCV drops a trailing channel axis of 1
        out = out[..., None]
    valid = _valid_mask(H, rows, cols, image.shape[1], image.shape[0])
    out = out.astype(image.dtype, copy=False)
    out[~valid] = fill
    return TopView(out, valid, H, top_view_grid(roi, res), tuple(float(v) for v in roi), res, image.shape[:2])


def top_view_to_image(values, view: TopView, fill=np.nan, interpolation: str = "nearest") -> np.ndarray:
    """Top-view values (rows, cols[, C]) mapped back onto the camera image (H, W[, C]).

    Each camera pixel takes the value of the top-view pixel its ray meets on the ground
    (``fill`` where the ray misses the region or the ground, e.g. the sky); "nearest" keeps
    labels and probabilities unmixed.
    """
    values = np.asarray(values)
    if values.shape[:2] != view.valid.shape:
        raise ValueError(f"values must be (rows, cols[, C]) = {view.valid.shape} like the top view; got {values.shape}")
    flags = {"linear": cv2.INTER_LINEAR, "nearest": cv2.INTER_NEAREST}.get(interpolation)
    if flags is None:
        raise ValueError(f"interpolation must be 'linear' or 'nearest'; got {interpolation!r}")
    height, width = view.image_shape
    src = np.asarray(values, dtype=np.float32 if values.dtype.kind == "f" else values.dtype)
    src = np.where(view.valid.reshape(view.valid.shape + (1,) * (values.ndim - 2)), src, 0).astype(src.dtype)
    inside = np.ascontiguousarray(view.valid.astype(np.uint8))
    # cv2 handles at most 4 channels per call: warp channel blocks
    chans = 1 if values.ndim == 2 else values.shape[2]
    flat = src.reshape(src.shape[0], src.shape[1], chans)
    parts = []
    for c0 in range(0, chans, 4):
        block = np.ascontiguousarray(flat[..., c0:c0 + 4])
        w = cv2.warpPerspective(block, view.H_image_top, (width, height), flags=flags, borderMode=cv2.BORDER_CONSTANT,
                                borderValue=0)
        parts.append(w.reshape(height, width, -1))
    out = np.concatenate(parts, axis=2).astype(np.float64 if values.dtype.kind == "f" else values.dtype)
    hit = cv2.warpPerspective(inside, view.H_image_top, (width, height), flags=cv2.INTER_NEAREST,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    # rays above the horizon meet the plane behind the camera: the homography maps them into the
    # region too (negative depth), so refuse camera pixels whose back-projection has w <= 0
    Hi = np.linalg.inv(view.H_image_top)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    w_top = Hi[2, 0] * u + Hi[2, 1] * v + Hi[2, 2]
    w_cam = 1.0 / np.where(w_top == 0, np.nan, w_top)  # z_camera of the ground point (H's w is z_camera)
    hit &= np.nan_to_num(w_cam, nan=-1.0) > 0
    if values.ndim == 2:
        out = out[..., 0]
        out = np.where(hit, out, fill)
    else:
        out = np.where(hit[..., None], out, fill)
    return out
