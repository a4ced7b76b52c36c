"""Every knob of the self-supervised loop, in one documented dataclass.

:class:`AgentConfig` holds the supervisor threshold, the training-set cap, the modes, the patch
memory's sampling and forgetting, the retraining policy, the visual SVMs' parameters, the pose
filter's noise (a :class:`agent.pose.PoseConfig`, as a ``pose`` section) and the seed. A config
file (JSON or YAML) holds any subset of the fields; the rest keep their defaults, an unknown
name is an error. ``tortoise replay --print-config`` writes the defaults with each field's
description; ``docs/agent.md`` lists them.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

from agent.pose import PoseConfig
from classifiers.visual import MODES

__all__ = ["AgentConfig", "load_config", "describe_config"]


def _knob(default, doc: str):
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata={"doc": doc})
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class AgentConfig:
    """Settings of :class:`agent.terrain_agent.TerrainAgent` (paper values where it gives one)."""

    supervisor_threshold: float = _knob(
        0.95, "vibration confidence (mean probability of the top class over a patch's windows) a patch "
              "needs before its remembered features become training samples (paper: 0.95)")
    samples_per_class: int = _knob(400, "training samples kept per class and mode, oldest forgotten (paper: 400)")
    modes: tuple = _knob(("colour", "texture", "geometry"), "visual sensing modes learned and fused")
    cell_m: float = _knob(0.2, "side of the square ground patches (m; paper: 0.2)")
    min_windows_per_patch: int = _knob(1, "vibration windows a crossed patch needs before it can be labelled")
    supervisor_pooling: str = _knob(
        "mean", "how a crossed patch's window probabilities make its verdict: 'evidence' (their normalised "
                    "geometric mean to the power max(1, n / supervisor_pooling_windows): n windows count as that "
                    "many independent looks; more labels, not a better camera classifier on the simulated series, "
                "docs/agent.md) or 'mean' (their mean, the paper's reading)")
    supervisor_pooling_windows: float = _knob(
        4.0, "evidence pooling: consecutive windows of one patch per independent look (they hear the same "
             "ground, so they are not independent; 4 chosen on held-out days, docs/agent.md)")
    samples_per_patch: int = _knob(
        24, "at most this many samples per mode drawn (seeded) from one labelled patch's stored observations, "
            "so that the cap spans many patches rather than the last one or two")
    pixels_per_observation: int = _knob(8, "pixels sampled (seeded) per patch each time a patch is stored")
    range_step_m: float = _knob(0.5, "a patch is stored again only when its range changed by this much (m)")
    max_observations_per_patch: int = _knob(16, "observations kept per patch (from the farthest range down)")
    max_store_range_m: float = _knob(8.0, "patches farther from the camera than this are not stored (m)")
    forget_behind_m: float = _knob(2.0, "patches more than this far behind the rover are forgotten (m)")
    retrain_every_frames: int = _knob(
        1, "retrain at most once every this many stereo frames (1: at most once per frame, as the paper)")
    retrain_min_new_patches: int = _knob(1, "retrain only once this many newly labelled patches have arrived")
    min_samples_per_class: int = _knob(10, "a class enters a mode's training once it has this many samples")
    jump_m: float = _knob(0.5, "2.5-D outlier rule: jump (m) against the 5 neighbouring rows (paper: 0.5)")
    outlier_rows: int = _knob(5, "2.5-D outlier rule: rows compared (paper: 5)")
    visual_kernel: str = _knob("poly", "kernel of the visual SVMs ('poly' or 'linear')")
    visual_degree: int = _knob(2, "degree of the polynomial kernel (paper: low order)")
    visual_C: float = _knob(1.0, "SVM regularisation C of every mode")
    visual_coef0: float = _knob(1.0, "polynomial kernel coef0")
    seed: int = _knob(0, "seed of every random choice (pixel samples, per-patch draws, SVM probability fits)")
    pose: dict = _knob({}, "pose filter noise settings (agent.pose.PoseConfig fields; docs/pose.md); "
                           "missing ones keep their defaults")

    def __post_init__(self):
        def bad(name, expected):
            raise ValueError(f"AgentConfig.{name} must be {expected}; got {getattr(self, name)!r}")

        modes = self.modes
        if isinstance(modes, str):
            modes = tuple(m.strip() for m in modes.split(",") if m.strip())
        object.__setattr__(self, "modes", tuple(modes))
        if not self.modes or len(set(self.modes)) != len(self.modes) or any(m not in MODES for m in self.modes):
            bad("modes", f"distinct names among {', '.join(MODES)}")
        if not (isinstance(self.supervisor_threshold, (int, float)) and 0.0 <= self.supervisor_threshold <= 1.0):
            bad("supervisor_threshold", "a number in [0, 1]")
        for name in ("samples_per_class", "min_windows_per_patch", "samples_per_patch", "pixels_per_observation",
                     "max_observations_per_patch", "retrain_every_frames", "retrain_min_new_patches",
                     "min_samples_per_class", "outlier_rows", "visual_degree"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                bad(name, "an integer >= 1")
        for name in ("cell_m", "max_store_range_m", "jump_m", "visual_C"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                bad(name, "a finite number > 0")
            object.__setattr__(self, name, float(v))
        for name in ("range_step_m", "forget_behind_m", "visual_coef0"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (v < 0 and name != "visual_coef0"):
                bad(name, "a finite number >= 0" if name != "visual_coef0" else "a finite number")
            object.__setattr__(self, name, float(v))
        object.__setattr__(self, "supervisor_threshold", float(self.supervisor_threshold))
        if self.supervisor_pooling not in ("evidence", "mean"):
            bad("supervisor_pooling", "'evidence' or 'mean'")
        v = self.supervisor_pooling_windows
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 1):
            bad("supervisor_pooling_windows", "a finite number >= 1")
        object.__setattr__(self, "supervisor_pooling_windows", float(v))
        if self.visual_kernel not in ("poly", "linear"):
            bad("visual_kernel", "'poly' or 'linear' (the pixel modes are compiled for these)")
        if self.visual_kernel == "poly" and self.visual_degree > 2:
            bad("visual_degree", "1 or 2 (the per-pixel SVMs are compiled for degree <= 2)")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            bad("seed", "an integer >= 0")
        if not isinstance(self.pose, dict):
            bad("pose", "a mapping of PoseConfig settings")
        object.__setattr__(self, "pose", PoseConfig.from_dict(dict(self.pose)).to_dict())

    def pose_config(self) -> PoseConfig:
        return PoseConfig.from_dict(dict(self.pose))

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["modes"] = list(self.modes)
        d["pose"] = dict(self.pose)
        return d

    @classmethod
    def from_dict(cls, d: dict, where: str = "config") -> "AgentConfig":
        """Settings from a mapping; unknown names are an error (naming ``where``)."""
        if not isinstance(d, dict):
            raise ValueError(f"{where}: must be a mapping of setting names to values; got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"{where}: unknown setting(s) {', '.join(unknown)}; expected some of {', '.join(sorted(known))}")
        try:
            return cls(**d)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None

    def replace(self, **changes) -> "AgentConfig":
        d = self.to_dict()
        d.update({k: v for k, v in changes.items() if v is not None})
        return AgentConfig.from_dict(d)


def load_config(path) -> AgentConfig:
    """An :class:`AgentConfig` from a JSON (``.json``) or YAML (anything else) file."""
    path = Path(path)
    if not path.is_file():
        raise OSError(f"{path}: no such config file")
    text = path.read_text()
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import yaml

            data = yaml.safe_load(text)
    except Exception as exc:  # json.JSONDecodeError, yaml.YAMLError
        raise ValueError(f"{path}: not a readable {'JSON' if path.suffix.lower() == '.json' else 'YAML'} file ({exc})".replace("\n", " ")) from None
    return AgentConfig.from_dict({} if data is None else data, where=str(path))


def describe_config(config: AgentConfig | None = None) -> str:
    """A YAML text of every setting with its description as a comment (a config file template)."""
    import yaml

    config = AgentConfig() if config is None else config
    lines = ["# tortoise agent settings (docs/agent.md); every field is optional"]
    for f in fields(AgentConfig):
        lines.append(f"# {f.metadata['doc']}")
        value = config.to_dict()[f.name]
        if f.name == "pose":
            lines.append("pose:")
            for k, v in value.items():
                lines.append(f"  {k}: {json.dumps(v)}")
        else:
            lines.append(yaml.safe_dump({f.name: value}, default_flow_style=True, width=1000).strip().strip("{}"))
    return "\n".join(lines) + "\n"

