"""Image sizes as people write them (``640x480``) and as the simulator takes them ((width, height))."""

from __future__ import annotations

__all__ = ["parse_image_size"]


def parse_image_size(text: str, name: str = "--image-size") -> tuple[int, int]:
    """``(width, height)`` in pixels from ``"WxH"`` (``"640x480"``, case-insensitive ``x``);
    ValueError naming ``name`` otherwise. The range is checked where the size is used
    (:func:`replay.sim.simulate_traverse`)."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise ValueError(f"{name} must look like 640x480; got {text!r}") from None
    return w, h
