import pytest

from replay.study.parallel import Runner, Task


def _square_after(x, delay_s):
    import time

    time.sleep(delay_s)
    return {"x": x, "y": x * x}


def _fail(x):
    raise ValueError(f"bad {x}")


def test_local_runner_keeps_task_order():
    tasks = [Task(f"t{i}", _square_after, (i, 0.0)) for i in range(5)]
    with Runner(workers=1, progress=False) as r:
        assert r.run(tasks, "squares") == [{"x": i, "y": i * i} for i in range(5)]
        assert r.where == "this process"


def _bad_json(x):
    import json

    return json.loads("{" + x)


def test_a_failing_task_is_named_in_its_one_line_error():
    with Runner(workers=1, progress=False) as r:
        with pytest.raises(ValueError, match="^t1: bad 1$"):
            r.run([Task("t0", _square_after, (0, 0.0)), Task("t1", _fail, (1,))], "fails")
        # an error type that cannot be built from one message stays a ValueError (not a TypeError)
        with pytest.raises(ValueError, match="^parse: Expecting"):
            r.run([Task("parse", _bad_json, ("x",))], "json")


def test_workers_must_be_positive():
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        Runner(workers=0)


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_results_in_order():
    import socket

    # later tasks finish first; results still come back in task order
    tasks = [Task(f"t{i}", _square_after, (i, 0.3 - 0.1 * i)) for i in range(3)]
    busy = socket.socket()  # distributed's default HTTP port taken (another study, a dashboard): no warning
    try:
        busy.bind(("127.0.0.1", 8787))
        busy.listen()
    except OSError:
        pass  # already taken by someone else: the same situation
    with busy, Runner(workers=2, progress=False) as r:
        assert "local Dask cluster" in r.where
        assert r.run(tasks, "squares") == [{"x": i, "y": i * i} for i in range(3)]
        with pytest.raises(ValueError, match="t1: bad 1"):
            r.run([Task("t0", _square_after, (0, 0.0)), Task("t1", _fail, (1,))], "fails")
