"""Running independent study tasks: in this process, on a local Dask cluster, or on an existing one.

A study (data sets x thresholds x seeds) is a list of stages; the tasks of a stage are
independent pure functions of their arguments that write their own output folder and return a
small JSON-able result. They run

- one after another in this process (``workers=1``, no scheduler),
- on a ``dask.distributed.LocalCluster`` of ``workers`` single-threaded worker processes, or
- on an existing Dask cluster (``scheduler="tcp://host:8786"``), the engine researchers already
  run on clusters; Tortoise adds no scheduler of its own.

Results come back in task order whatever order the tasks finish in, so a study's metrics are
byte-identical however it was scheduled (tested with a two-worker LocalCluster).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import Any, Callable

from tqdm import tqdm

__all__ = ["Task", "Runner"]


@dataclass(frozen=True)
class Task:
    """One independent unit of work: ``fn(*args, **kwargs)``; ``name`` labels progress and errors."""

    name: str
    fn: Callable[..., Any]
    args: tuple = ()
    kwargs: dict = field(default_factory=dict)


def _named(exc: Exception, task: str) -> Exception:
    """``exc`` again with the task's name in front, for a one-line error that says which task failed.

    The same type when it can be built from one message; otherwise (``json.JSONDecodeError``,
    ``UnicodeDecodeError`` take several arguments) a plain ValueError / OSError.
    """
    message = f"{task}: {exc}"
    try:
        return type(exc)(message)
    except Exception:
        return (ValueError if isinstance(exc, ValueError) else OSError)(message)


def _call(fn, args, kwargs):
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):  # one core per task: workers, not BLAS threads, give the parallelism
        return fn(*args, **kwargs)


class Runner:
    """Runs stages of tasks; use as a context manager so a local cluster is shut down after."""

    def __init__(self, workers: int = 1, scheduler: str | None = None, progress: bool = True):
        if not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1; got {workers!r}")
        self.workers = workers
        self.scheduler = scheduler
        self.progress = progress
        self._client = None
        self._cluster = None
        self._stack = contextlib.ExitStack()

    def __enter__(self) -> "Runner":
        if self.scheduler is not None or self.workers > 1:
            from distributed import Client, LocalCluster

            if self.scheduler is not None:
                try:
                    self._client = self._stack.enter_context(Client(self.scheduler, timeout="20s"))
                except OSError as exc:
                    raise OSError(f"--scheduler {self.scheduler}: cannot reach a Dask scheduler there ({exc})") from exc
            else:
                # no dashboard, and the scheduler's HTTP server on a free local port: with the default
                # (8787) a second study on the machine got "Port 8787 is already in use" (an error
                # under pytest's filterwarnings) and the server listened on every interface
                self._cluster = self._stack.enter_context(LocalCluster(
                    n_workers=self.workers, threads_per_worker=1, processes=True, dashboard_address=None,
                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}, silence_logs=40))
                self._client = self._stack.enter_context(Client(self._cluster))
        return self

    def __exit__(self, *exc) -> None:
        self._stack.close()

    @property
    def where(self) -> str:
        if self.scheduler is not None:
            return f"Dask cluster at {self.scheduler}"
        if self._client is not None:
            return f"local Dask cluster of {self.workers} worker processes"
        return "this process"

    def run(self, tasks: list[Task], desc: str) -> list:
        """Run ``tasks`` (independent) and return their results in task order."""
        tasks = list(tasks)
        bar = tqdm(total=len(tasks), desc=desc, unit="task", disable=not self.progress or not tasks, leave=True)
        try:
            if self._client is None:
                results = []
                for t in tasks:
                    bar.set_postfix_str(t.name, refresh=False)
                    try:
                        results.append(_call(t.fn, t.args, t.kwargs))
                    except (ValueError, OSError) as exc:
                        raise _named(exc, t.name) from exc
                    bar.update(1)
                return results
            from distributed import as_completed

            futures = [self._client.submit(_call, t.fn, t.args, t.kwargs, key=f"{desc}-{i}-{t.name}", pure=False)
                       for i, t in enumerate(tasks)]
            index = {f.key: i for i, f in enumerate(futures)}
            results: list = [None] * len(tasks)
            for fut in as_completed(futures):
                i = index[fut.key]
                try:
                    results[i] = fut.result()
                except Exception as exc:
                    for other in futures:
                        other.cancel()
                    raise _named(exc, tasks[i].name) if isinstance(exc, (ValueError, OSError)) else exc
                bar.set_postfix_str(tasks[i].name, refresh=False)
                bar.update(1)
            return results
        finally:
            bar.close()
