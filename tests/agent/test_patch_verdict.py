"""The supervisor's verdict on a crossed patch: how its vibration windows are pooled."""

import numpy as np
import pytest

from agent.config import AgentConfig
from agent.terrain_agent import pool_windows


def _sums(windows):
    p = np.asarray(windows, dtype=np.float64)
    return p.sum(axis=0), np.log(p).sum(axis=0), p.shape[0]


def test_mean_rule_is_the_mean_of_the_windows():
    s, ls, n = _sums([[0.9, 0.05, 0.05], [0.7, 0.2, 0.1]])
    np.testing.assert_allclose(pool_windows(s, ls, n, "mean"), [0.8, 0.125, 0.075])


def test_windows_that_agree_at_085_make_a_confident_patch_with_evidence_but_not_with_the_mean():
    s, ls, n = _sums([[0.85, 0.10, 0.05]] * 8)  # 8 windows, as a 20 cm patch at 3 cm/s
    mean = pool_windows(s, ls, n, "mean")
    pooled = pool_windows(s, ls, n, "evidence", 4.0)  # 8 windows = 2 looks: p ~ 0.85^2
    assert mean.max() < 0.95 <= pooled.max()
    np.testing.assert_allclose(pooled, np.array([0.85, 0.10, 0.05]) ** 2 / np.sum(np.array([0.85, 0.10, 0.05]) ** 2))
    assert pooled.sum() == pytest.approx(1.0)


def test_few_windows_count_as_one_look_and_disagreement_stays_unconfident():
    s, ls, n = _sums([[0.97, 0.02, 0.01]])
    np.testing.assert_allclose(pool_windows(s, ls, n, "evidence", 4.0), [0.97, 0.02, 0.01])  # one window: its own
    s, ls, n = _sums([[0.99, 0.005, 0.005], [0.90, 0.05, 0.05]])  # two windows: one look, their geometric mean
    pooled = pool_windows(s, ls, n, "evidence", 4.0)
    assert 0.90 < pooled.max() < 0.99
    s, ls, n = _sums([[0.95, 0.03, 0.02], [0.03, 0.95, 0.02]] * 3)
    assert pool_windows(s, ls, n, "evidence", 4.0).max() < 0.6


def test_pooling_settings_are_checked():
    assert AgentConfig().supervisor_pooling == "mean"  # the paper's reading (docs/agent.md, Quality)
    assert AgentConfig.from_dict({"supervisor_pooling": "evidence"}).supervisor_pooling == "evidence"
    with pytest.raises(ValueError, match="supervisor_pooling must be 'evidence' or 'mean'"):
        AgentConfig(supervisor_pooling="median")
    with pytest.raises(ValueError, match="supervisor_pooling_windows must be a finite number >= 1"):
        AgentConfig(supervisor_pooling_windows=0.5)


@pytest.fixture(scope="module")
def traverse(tmp_path_factory):
    from classifiers.vibration import VibrationClassifier
    from replay.log.reader import TraverseLog
    from tests.replay.runs.inputs import agent_inputs

    paths = agent_inputs(tmp_path_factory)
    log = TraverseLog.open(paths["replay"])
    return log, VibrationClassifier.load(paths["vib"]), list(log.events())


def test_evidence_pooling_resumes_exactly_and_old_states_still_load(traverse):
    from agent.events import StereoFrame
    from agent.terrain_agent import TerrainAgent
    from tests.replay.runs.inputs import THRESHOLD

    log, sup, events = traverse
    config = AgentConfig(supervisor_threshold=THRESHOLD, supervisor_pooling="evidence")
    a = TerrainAgent(log.rover, log.camera, log.terrain_names, sup, config)
    split = [i for i, e in enumerate(events) if isinstance(e, StereoFrame)][12]
    for e in events[:split + 1]:
        a.observe(e)
    a.pop_labels()
    state = a.get_state()
    assert state["cells_logsum"].shape == state["cells_sum"].shape
    b = TerrainAgent.from_state(state)
    old = dict(state)
    del old["cells_logsum"]  # a checkpoint written before evidence pooling
    c = TerrainAgent.from_state(old)
    for e in events[split + 1:]:
        a.observe(e), b.observe(e), c.observe(e)
    la, lb, lc = a.pop_labels(), b.pop_labels(), c.pop_labels()
    assert la and [(x.patch_id, x.confidence) for x in la] == [(x.patch_id, x.confidence) for x in lb]
    assert [x.patch_id for x in la] == [x.patch_id for x in lc]
    assert all(x.confidence >= THRESHOLD for x in la if x.accepted)
