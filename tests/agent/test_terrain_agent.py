"""TerrainAgent on a tiny simulated traverse: the loop, no made-up predictions, state round trip."""

from __future__ import annotations

import numpy as np
import pytest

from agent.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from agent.config import AgentConfig
from agent.events import StereoFrame
from agent.terrain_agent import TerrainAgent
from tests.replay.runs.inputs import THRESHOLD, agent_inputs


@pytest.fixture(scope="module")
def traverse(tmp_path_factory):
    from classifiers.vibration import VibrationClassifier
    from replay.log.reader import TraverseLog

    paths = agent_inputs(tmp_path_factory)
    log = TraverseLog.open(paths["replay"])
    return log, VibrationClassifier.load(paths["vib"]), list(log.events())


def _agent(log, sup, **config):
    return TerrainAgent(log.rover, log.camera, log.terrain_names, sup,
                        AgentConfig(supervisor_threshold=THRESHOLD, **config))


def test_the_loop_learns_and_says_when_it_has_no_model(traverse):
    log, sup, events = traverse
    agent = _agent(log, sup)
    preds, labels = [], []
    for e in events:
        p = agent.observe(e)
        labels += agent.pop_labels()
        if p is not None:
            preds.append(p)
            np.testing.assert_array_equal(p.T_world_body, agent.pose.T_world_body())  # the tracked pose
    assert len(preds) == len(log.frames)
    first = next(i for i, p in enumerate(preds) if p.has_model)
    assert 0 < first < len(preds) - 1 and agent.n_retrains >= 1
    for p in preds[:first]:
        assert np.isnan(p.proba).all() and p.mode_proba == {} and (p.predicted_class() == -1).all()
    last = preds[-1]
    assert np.isfinite(last.proba).all(axis=1).mean() > 0.9
    assert last.patch_id.shape == last.x_m.shape == last.range_m.shape == (last.n_patches,)
    with pytest.raises(ValueError):
        last.proba[0, 0] = 1.0  # read-only
    # labels: accepted ones cleared the threshold and fed the buffers, by class
    accepted = [lab for lab in labels if lab.accepted]
    assert accepted and all(lab.confidence >= THRESHOLD for lab in accepted)
    assert np.bincount([lab.class_index for lab in accepted], minlength=3).tolist() == agent.n_labelled.tolist()
    counts = agent.buffer.counts()["colour"]
    assert counts.sum() == sum(lab.n_samples["colour"] for lab in accepted) and counts.max() <= 400
    # the supervisor's classes come in the log's order (sand, rock) whatever the model's (rock, sand)
    gt = log.ground_truth()
    right = [lab.class_index == gt["terrain"][np.searchsorted(gt["t_s"], lab.t_s)] for lab in accepted]
    assert np.mean(right) >= 0.8


def test_checkpoint_resumes_exactly(traverse, tmp_path):
    log, sup, events = traverse
    a = _agent(log, sup)
    split = [i for i, e in enumerate(events) if isinstance(e, StereoFrame)][12]
    for e in events[:split + 1]:
        a.observe(e)
    a.pop_labels()
    path = tmp_path / "agent.ckpt"
    save_checkpoint(path, a, identity={"log": "tiny"})
    b, extra, header = load_checkpoint(path, identity={"log": "tiny"})
    assert extra is None and header["kind"] == "TerrainAgentCheckpoint"
    for e in events[split + 1:]:
        pa, pb = a.observe(e), b.observe(e)
        assert (pa is None) == (pb is None)
        if pa is not None:
            assert pa.has_model == pb.has_model
            np.testing.assert_array_equal(pa.proba, pb.proba)
            np.testing.assert_array_equal(pa.patch_id, pb.patch_id)
    assert [lab.patch_id for lab in a.pop_labels()] == [lab.patch_id for lab in b.pop_labels()]
    with pytest.raises(CheckpointError, match="a checkpoint of log 'tiny'; this run's log is 'other'"):
        load_checkpoint(path, identity={"log": "other"})
    bad = tmp_path / "bad.ckpt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="bad.ckpt"):
        load_checkpoint(bad)


def test_inputs_are_checked(traverse):
    log, sup, _ = traverse
    with pytest.raises(ValueError, match="not all among the terrain names"):
        TerrainAgent(log.rover, log.camera, ["gravel", "sand", "grass"], sup)
    with pytest.raises(ValueError, match="needs a supervisor"):
        TerrainAgent(log.rover, log.camera, log.terrain_names, None)
    with pytest.raises(ValueError, match="supervisor_threshold"):
        AgentConfig(supervisor_threshold=1.5)
    with pytest.raises(ValueError, match="unknown setting"):
        AgentConfig.from_dict({"cap": 3})


def test_warm_up_trains_every_class_count_and_changes_nothing(traverse):
    log, sup, events = traverse
    warm, plain = _agent(log, sup), _agent(log, sup)
    before = warm.get_state()
    report = warm.warm_up()
    k = len(log.terrain_names)
    modes = set(warm.config.modes)
    assert sorted(report["classes_per_mode"]) == list(range(2, k + 1))
    for n, per_mode in report["classes_per_mode"].items():  # every mode's SVM saw n classes
        assert set(per_mode) == modes and set(per_mode.values()) == {n}
    assert warm.n_frames == 0 and warm.model is None and len(warm.buffer) == 0 and warm.memory.n_patches == 0
    assert warm.get_state()["rng"] == before["rng"]
    for e in events:
        pw, pp = warm.observe(e), plain.observe(e)
        assert (pw is None) == (pp is None)
        if pw is not None:
            assert pw.has_model == pp.has_model
            np.testing.assert_array_equal(pw.proba, pp.proba)
    assert warm.n_retrains == plain.n_retrains >= 1
    fixed = TerrainAgent(log.rover, log.camera, log.terrain_names, visual_model=plain.model, learning=False)
    assert fixed.warm_up()["classes_per_mode"] == {}
