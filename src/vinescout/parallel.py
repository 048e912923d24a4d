"""Where independent tasks run: local processes, or a Dask cluster given its scheduler.

Sweeps and missions share this one choice, so a run that fits a laptop scales out to a
cluster with one option (``--scheduler tcp://host:8786``) and no code change. Tasks must
be picklable top-level functions over plain data; results come back as they finish.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from vinescout.errors import VinescoutError


class ExecutorError(VinescoutError):
    """The chosen executor cannot be used (no Dask installed, scheduler unreachable)."""


Submit = Callable[..., Any]

SCHEDULER_TIMEOUT_S = 10.0
"""How long ``executor`` tries to reach a Dask scheduler before it gives up."""


def check_executor_options(scheduler: str | None, workers: int | None) -> None:
    """Refuse an empty scheduler address and ``workers`` beside a scheduler (``executor``'s
    rules), for a command to call before it does any work."""
    if scheduler is not None and not scheduler.strip():  # not silently read as "local processes"
        raise ExecutorError("--scheduler: empty address; give a Dask scheduler address such as "
                            "tcp://host:8786, or leave the option out for local processes")
    if scheduler and workers is not None:  # the cluster's own workers run the tasks: --workers would be ignored
        raise ExecutorError(f"--workers {workers} sets local processes, but --scheduler {scheduler!r} runs the tasks "
                            "on the cluster's workers: give one of the two")


def executor(scheduler: str | None, workers: int | None) -> tuple[Submit, Callable[[Iterable], Iterator], Callable[[], None]]:
    """``(submit(fn, *args) -> future, as_completed(futures), close())``.

    ``scheduler``: a Dask scheduler address, reached here (or refused, naming it) so that
    a caller can contact it before writing anything; otherwise ``workers`` local processes
    (default: one per CPU; spawned, so workers share no state with the caller). One
    worker runs each task in this process at submit time: exact tracebacks, no start-up.
    An empty address, or ``workers`` beside a scheduler, is refused rather than ignored.
    """
    check_executor_options(scheduler, workers)
    if scheduler:
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise ExecutorError("--scheduler needs Dask distributed (pip install 'vinescout[sim]')") from None
        try:
            client = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S:g}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ExecutorError(f"--scheduler: cannot reach the Dask scheduler at {scheduler!r} ({exc})") from None

        def submit(fn, *args):
            return client.submit(fn, *args, pure=False)

        return submit, as_completed, client.close
    import concurrent.futures as cf
    import multiprocessing as mp

    n = workers or os.cpu_count() or 1
    if n == 1:
        return InlineExecutor().submit, InlineExecutor.as_completed, (lambda: None)
    pool = cf.ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"))
    return pool.submit, cf.as_completed, (lambda: pool.shutdown(cancel_futures=True))


class InlineExecutor:
    """Runs each task at submit time (one worker: no process start, exact tracebacks)."""

    class _Done:
        def __init__(self, fn, args, kwargs):
            self._value = fn(*args, **kwargs)

        def result(self):
            return self._value

    def submit(self, fn, *args, **kwargs):
        return self._Done(fn, args, kwargs)

    @staticmethod
    def as_completed(futures):
        return iter(futures)
