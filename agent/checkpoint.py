"""Checkpoints: the agent's whole state in one safe file, and back.

One ``.npz`` archive written through :func:`classifiers.persistence.write_state_file`: a JSON
header (format, kind ``TerrainAgentCheckpoint``, library version, what it is a checkpoint *of*)
and the state's numpy arrays; loading uses ``np.load(allow_pickle=False)``, so a checkpoint
someone sent cannot run code. The state is :meth:`TerrainAgent.get_state` (pose filter, patch
memory, training buffers, visual model, supervisor, random generators, pending vibration) plus
any ``extra`` tree the caller adds (the replay runner adds its recorder: frames written so far,
the series of the summary).

``identity`` is a dict the caller uses to tie a checkpoint to its input (a log fingerprint,
the settings); :func:`load_checkpoint` refuses, in one line, a checkpoint whose identity
differs from the expected one, or one written by another version of Tortoise.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from agent.terrain_agent import TerrainAgent
from classifiers.persistence import ModelFileError, library_version, read_state_file, write_state_file

__all__ = ["save_checkpoint", "load_checkpoint", "CHECKPOINT_KIND", "CheckpointError"]

CHECKPOINT_KIND = "TerrainAgentCheckpoint"


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed here: unreadable, another version, another input."""


def save_checkpoint(path, agent: TerrainAgent, identity: dict | None = None, extra=None) -> None:
    """Write ``agent``'s whole state (and ``extra``) to ``path`` atomically."""
    state = {"agent": agent.get_state(), "extra": extra}
    write_state_file(path, CHECKPOINT_KIND, state, extra_header={"identity": identity or {}})


def load_checkpoint(path, identity: dict | None = None):
    """``(agent, extra, header)`` from a checkpoint; :class:`CheckpointError` (one line) when
    the file is not a checkpoint, was written by another Tortoise version, or its identity
    differs from ``identity`` in any key given there."""
    path = Path(path)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            header, state = read_state_file(path, CHECKPOINT_KIND)
    except ModelFileError as exc:
        raise CheckpointError(str(exc).replace("model file", "checkpoint").replace(" model", " checkpoint")) from None
    del caught
    saved = header.get("library_version")
    if saved != library_version():
        raise CheckpointError(f"{path}: written by tortoise-terrain {saved}; this is {library_version()} "
                              "(a checkpoint resumes only with the version that wrote it: replay from the start)")
    have = header.get("identity") or {}
    for key, want in (identity or {}).items():
        if have.get(key) != want:
            raise CheckpointError(f"{path}: a checkpoint of {key} {have.get(key)!r}; this run's {key} is {want!r}")
    try:
        agent = TerrainAgent.from_state(state["agent"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: corrupt agent state ({exc.__class__.__name__}: {exc})") from None
    return agent, state.get("extra"), header
