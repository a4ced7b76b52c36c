"""scikit-learn's parameter protocol for the project's learners, written once.

A learner lists its constructor arguments in ``_PARAM_NAMES`` (the constructor stores each
unchanged, as scikit-learn expects); the mixin gives ``get_params``, ``set_params`` (unknown
names refused in the project's error style) and a ``repr`` of the arguments, so ``clone``,
grid searches and pipelines work on every learner alike.
"""

from __future__ import annotations

__all__ = ["ParamsMixin"]


class ParamsMixin:
    """``get_params`` / ``set_params`` / ``__repr__`` from the class's ``_PARAM_NAMES``."""

    _PARAM_NAMES: tuple[str, ...] = ()

    def get_params(self, deep: bool = True) -> dict:
        """The constructor's arguments as given (``deep`` is accepted for scikit-learn: no
        parameter is itself an estimator)."""
        return {name: getattr(self, name) for name in self._PARAM_NAMES}

    def set_params(self, **params):
        """Set constructor arguments (they take effect at the next ``fit``); returns the learner."""
        for key, value in params.items():
            if key not in self._PARAM_NAMES:
                raise ValueError(f"set_params: parameter must be one of {', '.join(self._PARAM_NAMES)}; got {key!r}")
            setattr(self, key, value)
        return self

    def __repr__(self) -> str:
        return f"{type(self).__name__}(" + ", ".join(f"{k}={v!r}" for k, v in self.get_params().items()) + ")"
