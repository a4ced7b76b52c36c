"""The camera's own processing: auto exposure and auto white balance, or a fixed setting.

A rover's colour camera does not hand out scene radiance: it meters every frame and adjusts its
exposure (gain x shutter) toward a target brightness, and it balances colour so that the scene
averages to grey. Both act with a delay and both make the scene-dependent errors every real camera
makes, and these, not the raw change of illuminant, are what a colour classifier trained on one
day meets on the next (the self-supervised paper's 76.6 % -> 55.2 %, Table I):

- **auto exposure** (AE): centre-weighted mean luminance of the (clipped) raw image, driven toward
  ``ae_target`` by a first-order loop with time constant ``ae_time_constant_s`` and a dead band
  of ``ae_deadband_ev``, within ``ae_range_ev`` of the nominal exposure; the sensor clips at
  full well, so sunlit rock faces can saturate when the frame is mostly shaded sand, and a frame
  full of dark grass comes out brighter than the same grass beside bright sand;
- **auto white balance** (AWB): grey world on the raw pixels that are neither clipped nor nearly
  black, R and B gains relative to G, smoothed with ``awb_time_constant_s`` and limited to the
  gains of black bodies from ``awb_range_k`` (what a camera's AWB search allows); its typical
  error is the scene's own colour: a frame full of orange rock is pulled toward blue-grey, a
  frame of grey sand is nearly right;
- **fixed** (both off): the Lighting's exposure and a fixed 5500 K balance (the original
  simulator's camera, as on a rover whose images are processed offline).

The loops update after each frame from what that frame metered, over the time to the next frame
(the camera runs at video rate between the logged frames; the scene is taken to change little
in between), and start converged on the first frame (the camera was on before the log began).
Stereo cameras share one setting: the right image is exposed with the left image's gains.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

__all__ = ["CameraResponse", "CAMERA_MODES", "camera_response", "ExposureState"]

CAMERA_MODES = ("auto", "fixed")
_LUMA = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)


@dataclass(frozen=True)
class CameraResponse:
    """Settings of the camera's exposure and white-balance loops (recorded in the manifest)."""

    auto_exposure: bool = True
    auto_white_balance: bool = True
    ae_target: float = 0.16  # metered mean linear luminance (0.16 linear ~ 0.43 after gamma 2.2)
    ae_time_constant_s: float = 1.0
    ae_deadband_ev: float = 0.1
    ae_range_ev: float = 3.0  # AE may move the exposure this far from the nominal one, each way
    awb_time_constant_s: float = 3.0
    awb_range_k: tuple = (2800.0, 10000.0)
    awb_strength: float = 1.0  # fraction of the grey-world correction applied

    @property
    def mode(self) -> str:
        if self.auto_exposure and self.auto_white_balance:
            return "auto"
        if not self.auto_exposure and not self.auto_white_balance:
            return "fixed"
        return "auto-exposure" if self.auto_exposure else "auto-white-balance"

    def to_dict(self) -> dict:
        d = asdict(self)
        d["awb_range_k"] = list(self.awb_range_k)
        d["mode"] = self.mode
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "CameraResponse":
        d = {k: v for k, v in d.items() if k != "mode"}
        if "awb_range_k" in d:
            d["awb_range_k"] = tuple(d["awb_range_k"])
        return cls(**d)


def camera_response(mode="auto", *, auto_exposure: bool | None = None,
                    auto_white_balance: bool | None = None) -> CameraResponse:
    """``mode`` "auto" (AE and AWB on) or "fixed" (both off), or a ``CameraResponse``; either loop
    can be switched on its own with ``auto_exposure`` / ``auto_white_balance``."""
    if isinstance(mode, CameraResponse):
        base = mode
    elif mode in CAMERA_MODES:
        on = mode == "auto"
        base = CameraResponse(auto_exposure=on, auto_white_balance=on)
    else:
        raise ValueError(f"camera (--camera) must be one of {', '.join(CAMERA_MODES)}; got {mode!r}")
    if auto_exposure is not None:
        base = replace(base, auto_exposure=bool(auto_exposure))
    if auto_white_balance is not None:
        base = replace(base, auto_white_balance=bool(auto_white_balance))
    return base


def _wb_limits(range_k):
    from replay.sim.lighting import kelvin_to_rgb

    lo, hi = (kelvin_to_rgb(float(k)) for k in range_k)
    # the gains that would neutralise a black body of each end of the range (relative to G)
    r = sorted([lo[1] / lo[0], hi[1] / hi[0]])
    b = sorted([lo[1] / lo[2], hi[1] / hi[2]])
    return (float(r[0]), float(r[1])), (float(b[0]), float(b[1]))


class ExposureState:
    """The running AE/AWB loops of one camera (one per traverse; the right camera shares it)."""

    def __init__(self, response: CameraResponse, nominal_exposure: float, shape_hw):
        self.response = response
        self.nominal_ev = float(np.log2(nominal_exposure))
        self.ev = self.nominal_ev
        self.wb = np.ones(3, dtype=np.float64)  # R, G, B gains on the raw image (G = 1)
        self._r_lim, self._b_lim = _wb_limits(response.awb_range_k)
        self._metered = None
        self._last_t = None
        H, W = shape_hw
        step = max(1, min(H, W) // 60)  # meter on a sparse grid (<= ~60 rows)
        self._sub = (slice(step // 2, None, step), slice(step // 2, None, step))
        yy, xx = np.mgrid[0:H, 0:W][:, self._sub[0], self._sub[1]].astype(np.float32)
        r2 = ((xx - (W - 1) / 2) / (0.35 * W)) ** 2 + ((yy - (H - 1) / 2) / (0.35 * H)) ** 2
        w = np.exp(-0.5 * r2) + 0.25  # centre-weighted, the whole frame counts a little
        self._weights = (w / w.sum()).astype(np.float32)

    @property
    def exposure(self) -> float:
        return float(2.0 ** self.ev)

    def to_dict(self) -> dict:
        return {"exposure": round(self.exposure, 6), "wb_rgb": [round(float(g), 6) for g in self.wb]}

    def _meter(self, linear_rgb: np.ndarray):
        """What the camera measures in a frame at its current exposure: (exposure it wants, grey-world gains)."""
        r = self.response
        raw = np.minimum(linear_rgb[self._sub] * np.float32(self.exposure), np.float32(1.0))  # sensor clips
        lum = float(np.sum((raw @ _LUMA) * self._weights))
        want = self.ev + np.log2(r.ae_target / max(lum, 1e-6))
        want = float(np.clip(want, self.nominal_ev - r.ae_range_ev, self.nominal_ev + r.ae_range_ev))
        mid = np.all((raw > 0.02) & (raw < 0.95), axis=-1)
        if mid.sum() < 16:
            gains = self.wb.copy()
        else:
            m = raw[mid].astype(np.float64).mean(axis=0)
            gains = 1.0 + r.awb_strength * (np.array([m[1] / m[0], 1.0, m[1] / m[2]]) - 1.0)
            gains[0] = np.clip(gains[0], *self._r_lim)
            gains[2] = np.clip(gains[2], *self._b_lim)
        return want, gains

    def _step(self, want_ev: float, gains: np.ndarray, dt_s: float | None) -> None:
        r = self.response
        if r.auto_exposure and abs(want_ev - self.ev) > r.ae_deadband_ev:
            a = 1.0 if dt_s is None else 1.0 - np.exp(-dt_s / r.ae_time_constant_s)
            self.ev += a * (want_ev - self.ev)
        if r.auto_white_balance:
            a = 1.0 if dt_s is None else 1.0 - np.exp(-dt_s / r.awb_time_constant_s)
            self.wb = self.wb + a * (gains - self.wb)

    def expose(self, linear_rgb: np.ndarray, t_s: float | None = None) -> np.ndarray:
        """Expose and white-balance one frame's linear radiance (H, W, 3, float32) in place; return it in [0, 1].

        The setting is the one the loops reached by ``t_s`` from the previous frame's metering
        (``t_s`` None: fully converged); this frame's metering then drives them on.
        """
        if self._metered is None:  # the camera ran before the log began: converge on the first frame
            for _ in range(8):
                self._step(*self._meter(linear_rgb), None)
        else:
            dt = None if (t_s is None or self._last_t is None) else max(float(t_s) - self._last_t, 0.0)
            self._step(*self._metered, dt)
        self._metered = self._meter(linear_rgb)
        self._last_t = None if t_s is None else float(t_s)
        return self.apply(linear_rgb)

    def apply(self, linear_rgb: np.ndarray) -> np.ndarray:
        """Expose and balance with the current setting, without metering (the stereo pair's right image)."""
        out = linear_rgb
        out *= np.float32(self.exposure)
        np.minimum(out, np.float32(1.0), out=out)  # the sensor clips at full well
        if self.response.auto_white_balance:
            out *= self.wb.astype(np.float32)
            np.minimum(out, np.float32(1.0), out=out)
        return out
