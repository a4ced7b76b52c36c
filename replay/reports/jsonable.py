"""Results as plain JSON: numpy values to Python, NaN and infinities (figures with no samples) to null."""

from __future__ import annotations

import numpy as np

__all__ = ["json_ready"]


def json_ready(x):
    """``x`` (nested dicts, lists, tuples, numpy arrays and scalars, objects with ``to_dict``) as
    values ``json.dumps`` writes without NaN: keys as strings, non-finite floats as None."""
    if isinstance(x, dict):
        return {str(k): json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_ready(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_ready(x.tolist())
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if np.isfinite(v) else None
    if hasattr(x, "to_dict"):
        return json_ready(x.to_dict())
    return x
