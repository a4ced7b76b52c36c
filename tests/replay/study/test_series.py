import pytest

from replay.study.series import hand_training_frames
from replay.study.series import test_frame_indices as pick_test_frames


@pytest.mark.parametrize("n_labelled", range(1, 40))
@pytest.mark.parametrize("fraction", [0.05, 0.1, 0.3, 0.5])
def test_hand_training_frames_come_before_every_test_frame(n_labelled, fraction):
    # round(0.3 * 1) and round(0.1 * 5) are 0: the hand-training start must still hold its frame alone
    labelled = list(range(0, 3 * n_labelled, 3))
    hand = hand_training_frames(labelled, 10, fraction)
    tests = pick_test_frames(labelled, 8, fraction)
    assert hand and len(tests) <= 8 and tests == sorted(tests)
    assert not tests or max(hand) < min(tests)
    start = labelled.index(max(hand)) + 1  # the test frames begin right after the hand-training start
    assert len(tests) == min(8, n_labelled - start)
    if tests:
        assert tests[0] == labelled[start] and tests[-1] == labelled[-1]


class _Recorded(Exception):
    pass


class _RecordingRunner:
    """Records the first stage's tasks instead of running them."""

    def __init__(self):
        self.tasks = []

    def run(self, tasks, desc):
        self.tasks = list(tasks)
        raise _Recorded


def test_a_relative_out_reaches_the_tasks_as_an_absolute_path(tmp_path, monkeypatch):
    # a Dask worker runs in its own working directory: "demo-out/logs" would be another folder there
    from replay.study.series import StudySettings, run_study

    monkeypatch.chdir(tmp_path)
    runner = _RecordingRunner()
    with pytest.raises(_Recorded):
        run_study("demo-out", StudySettings(thresholds=(0.95,), datasets=("day1_a", "day2_a")), runner, progress=False)
    assert runner.tasks and all(t.args[0] == str(tmp_path / "demo-out" / "logs") for t in runner.tasks)


def test_light_subsets_group_by_the_previous_data_sets_day():
    from replay.study.series import OTHER_DAY, SAME_DAY, light_subsets

    names = ["day1_a", "day1_b", "day2_a", "day2_b", "day3_a", "day3_b"]
    days = {n: int(n[3]) for n in names}
    groups = light_subsets(names, days)
    # the first data set has no previous one; the first of each later day changed light
    assert groups == {OTHER_DAY: ["day2_a", "day3_a"], SAME_DAY: ["day1_b", "day2_b", "day3_b"]}
    assert light_subsets(["day1_a", "day2_a"], {"day1_a": 1, "day2_a": 2}) == {OTHER_DAY: ["day2_a"]}
