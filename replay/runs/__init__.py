"""Runs: a traverse log driven through the agent, and the run folder it leaves.

- :func:`replay.runs.runner.replay_log` replays a log and writes the folder;
- :class:`replay.runs.folder.RunFolder` reads one back (the evaluation report builds on it).

The folder's files and columns are described in ``docs/replay.md``.
"""

from replay.runs.folder import RunFolder
from replay.runs.runner import ReplaySettings, partial_path, patch_truth, replay_log

__all__ = ["RunFolder", "ReplaySettings", "replay_log", "partial_path", "patch_truth"]
