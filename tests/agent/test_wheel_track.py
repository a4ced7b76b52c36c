import numpy as np
import pytest

from agent.wheel_track import WheelTrack


def _place(pose):
    x, y = pose
    return x * 1.5 + 0.1, np.sin(y)  # any function of the recorded pose


def test_places_equal_np_interp_over_the_whole_track_with_repeated_times_and_the_cap():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.choice([0.0, 0.04, 0.04, 0.013], 400))  # repeated times: a fix at an encoder's time
    poses = [(float(a), float(b)) for a, b in rng.normal(size=(400, 2))]
    track = WheelTrack(_place, maxlen=256)
    calls = []
    track._place = lambda p: calls.append(p) or _place(p)
    for ti, p in zip(t, poses):
        track.append_pose(ti, p)
    kept_t, kept = t[-256:], poses[-256:]
    xy = np.array([_place(p) for p in kept])
    queries = np.concatenate([kept_t[::7], kept_t[::5] + 0.004, [kept_t[0] - 1, kept_t[-1] + 1],
                              rng.uniform(kept_t[0], kept_t[-1], 50)])
    for q in queries:
        assert track.at(q) == (float(np.interp(q, kept_t, xy[:, 0])), float(np.interp(q, kept_t, xy[:, 1])))
    assert len(calls) < 256  # only the readings around the queried times were placed
    rows = track.points()
    assert rows.shape == (256, 3)
    np.testing.assert_array_equal(rows[:, 0], kept_t)
    np.testing.assert_array_equal(rows[:, 1:], xy)


def test_points_round_trip_and_empty_track():
    track = WheelTrack(_place)
    with pytest.raises(ValueError, match="empty"):
        track.at(0.0)
    track.extend_points([[0.0, 1.0, 2.0], [1.0, 3.0, 4.0]])
    assert track.at(0.5) == (2.0, 3.0)
    np.testing.assert_array_equal(track.points(), [[0.0, 1.0, 2.0], [1.0, 3.0, 4.0]])
