"""Run a benchmark's jobs, one (row, seed) each: in this process, on a local process pool, or as Ray tasks.

Every preset (the FrozenLake presets, ``scale`` and ``families``) cuts its work into the same jobs whatever the
executor: one row on every held-out map or layout for one seed. A job's result depends on its row, seed and
inputs only (each run draws from streams of its own seed and map), so one process, a pool of any size and a Ray
cluster write the same run files. Each result is handed to the caller's ``save`` as soon as it arrives, so a
failure later never loses a finished result; a failed job is a :class:`JobFailed` naming its row, seed and
results folder.

The pool starts its workers with ``spawn`` (the parent may already run torch, numba or Ray threads, which ``fork``
does not copy safely). Each worker runs one torch thread, one numba thread and one BLAS thread: the pool, not the
libraries, spreads the work. Priors go to the workers as in-memory objects pickled by this process (never a file's
bytes); each worker unpickles a prior once and keeps it, so every worker holds its own copy of the priors. A family
written in a user's file is loaded again in each worker from that file, which must not change during the run.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Any

from gan_transfer.distributed import JobFailed, check_ray_address, init_ray, resolve_executor

#: the prefix of the module name under which a user's family file runs (:mod:`gan_transfer.families.loader`)
USER_MODULE_PREFIX = "gan_transfer_user_family_"


def default_workers() -> int:
    """The cores this process may run on (``os.sched_getaffinity``; every CPU where that is not available)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def command_workers(workers: int | None) -> int:
    """The command line's ``--workers``: as given, else one per available core (the API's default is this process:
    :class:`JobRunner`)."""
    return default_workers() if workers is None else workers


def check_workers(workers: int | None) -> int | None:
    """``workers`` checked: ``None`` (the default: see :class:`JobRunner`) or an integer of at least 1.

    :raises ValueError: anything else.
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers is {workers!r}; expected an integer of at least 1 (or None: the default)")
    return workers


class Payload:
    """An in-memory object (a prior, a family) pickled by this process when first sent to another, unpickled once per
    worker; a job run in this process uses the object itself.

    :param obj: the object.
    """

    def __init__(self, obj: Any) -> None:
        self._obj = obj  # this process's own object
        self._data: bytes | None = None
        self._key: str | None = None
        self.modules = _user_modules(obj)

    @property
    def key(self) -> str:
        """The sha256 of the pickled object (pickled on first use)."""
        self._pickle()
        return str(self._key)

    def _pickle(self) -> None:
        if self._data is None:
            try:
                self._data = pickle.dumps(self._obj, protocol=pickle.HIGHEST_PROTOCOL)
            except Exception as err:  # noqa: BLE001 - named with what could not be sent
                raise ValueError(f"{type(self._obj).__name__} cannot be sent to a worker process ({type(err).__name__}"
                                 f": {err}); run with one worker (workers=1 / --workers 1)") from err
            self._key = hashlib.sha256(self._data).hexdigest()

    def __getstate__(self) -> dict[str, Any]:
        self._pickle()
        return {"_data": self._data, "_key": self._key, "modules": self.modules}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._obj = None

    def get(self) -> Any:
        """The object: this process's own, or the one this worker unpickled first (kept for later jobs)."""
        if self._obj is not None:
            return self._obj
        cached = _PAYLOADS.get(str(self._key))
        if cached is None:
            for name, path in self.modules:
                _load_user_module(name, path)
            # bytes pickled by the parent process of this worker, never read from a file
            cached = _PAYLOADS[str(self._key)] = pickle.loads(self._data)  # noqa: S301
        return cached


#: this worker's unpickled payloads, by their sha256
_PAYLOADS: dict[str, Any] = {}


def _user_modules(obj: Any) -> tuple[tuple[str, str], ...]:
    """``(module name, file)`` of the user family files an object's class comes from (the worker loads them)."""
    name = type(obj).__module__
    module = sys.modules.get(name)
    if name.startswith(USER_MODULE_PREFIX) and getattr(module, "__file__", None):
        return ((name, os.path.abspath(module.__file__)),)
    return ()


def _load_user_module(name: str, path: str) -> None:
    """Run a user's family file in this worker under the module name it had in the parent (its bytes' hash)."""
    if name in sys.modules:
        return
    from gan_transfer.families.loader import load_family_module

    module = load_family_module(path)
    if module.__name__ != name:
        raise ValueError(f"the family file {path} changed while the benchmark ran (its content hash is not the one "
                         "the run started with); rerun to resume")


@dataclass(frozen=True)
class Job:
    """One unit of work: one row on every map or layout for one seed.

    :param row: the row's name (for messages and the caller's ``save``).
    :param seed: the seed.
    :param where: what the results belong to (a folder, a family and size), for messages.
    :param fn: a module-level function, called as ``fn(*args)``; returns the job's result.
    :param args: its arguments (:class:`Payload` ones are unpacked first).
    """

    row: str
    seed: int
    where: str
    fn: Callable[..., Any]
    args: tuple[Any, ...]


def _thread_limits(torch_threads: int = 1) -> None:
    """One numba and BLAS thread, ``torch_threads`` torch threads, in a worker."""
    import numba
    import torch

    numba.set_num_threads(1)
    torch.set_num_threads(int(torch_threads))
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl ships with the install
        return
    threadpool_limits(1)


def _run_job(fn: Callable[..., Any], args: tuple[Any, ...]) -> Any:
    """A job's call, its payloads unpacked (in whichever process runs it)."""
    return fn(*(a.get() if isinstance(a, Payload) else a for a in args))


def _ray_job(fn: Callable[..., Any], torch_threads: int, *args: Any) -> Any:
    _thread_limits(torch_threads)
    return _run_job(fn, args)


class JobRunner:
    """Runs jobs on one executor; open it with :func:`job_runner` (one pool or Ray session serves many calls).

    :param executor: ``"process"`` or ``"ray"``.
    :param workers: processes of the pool, or CPUs of a new local Ray. ``None``: with ``"process"``, every job in
        this process, since a pool's spawned workers import the calling script again and a script without
        ``if __name__ == "__main__":`` would start the benchmark in each of them (the command line passes
        :func:`default_workers`, one per core); with ``"ray"``, one CPU per available core. 1 with ``"process"``:
        every job in this process.
    :param address: a Ray cluster address (``"ray"`` only).
    :param torch_threads: torch threads of each job.
    """

    def __init__(self, executor: str = "process", workers: int | None = None, address: str | None = None,
                 torch_threads: int = 1) -> None:
        self.executor = resolve_executor(executor, address, legacy_local=True)
        self.workers = check_workers(workers)
        self.address = address
        self.torch_threads = int(torch_threads)
        self._pool: ProcessPoolExecutor | None = None
        self._ray_started = False
        self._ray_ready = False

    @property
    def size(self) -> int:
        """The most jobs run at once: the pool's workers, or the CPUs of a new local Ray."""
        if self.workers is not None:
            return self.workers
        return default_workers() if self.executor == "ray" else 1

    def at_once(self, n_jobs: int) -> int:
        """The processes ``n_jobs`` jobs run on at once (1: this process)."""
        return max(1, min(n_jobs, self.size))

    def check(self) -> None:
        """Refuse a dead Ray address before any work."""
        if self.executor == "ray":
            check_ray_address(self.address)

    def run(self, jobs: Sequence[Job], save: Callable[[Job, Any], None]) -> int:
        """Run every job; ``save(job, result)`` in this process as each result arrives.

        :return: how many jobs ran.
        :raises JobFailed: the first job that failed, once the jobs already running have finished and been saved
            (on the pool, the jobs not started are dropped; on Ray, every other job runs and is saved).
        """
        jobs = list(jobs)
        if not jobs:
            return 0
        if self.executor == "ray":
            return self._run_ray(jobs, save)
        if self.at_once(len(jobs)) == 1 and self._pool is None:  # one job, or one worker: no process to start
            return self._run_here(jobs, save)
        return self._run_pool(jobs, save)

    def _run_here(self, jobs: list[Job], save: Callable[[Job, Any], None]) -> int:
        import torch

        previous = torch.get_num_threads()
        torch.set_num_threads(self.torch_threads)
        try:
            for saved, job in enumerate(jobs):
                try:
                    result = _run_job(job.fn, job.args)
                except Exception as err:
                    raise JobFailed(job, err, traceback.format_exc(), saved) from err
                save(job, result)
        finally:
            torch.set_num_threads(previous)
        return len(jobs)

    def _run_pool(self, jobs: list[Job], save: Callable[[Job, Any], None]) -> int:
        if self._pool is None:
            # spawn, not fork: this process may already run numba, torch or Ray threads. The pool starts a worker
            # per job submitted, up to its size, so a call of fewer jobs starts fewer processes
            self._pool = ProcessPoolExecutor(max_workers=self.size, mp_context=get_context("spawn"),
                                             initializer=_thread_limits, initargs=(self.torch_threads,))
        for job in jobs:  # every payload pickled here first: one that cannot be sent fails before any job runs
            for a in job.args:
                if isinstance(a, Payload):
                    a._pickle()
        pending: dict[Future, Job] = {self._pool.submit(_run_job, job.fn, job.args): job for job in jobs}
        try:
            return _collect(pending, save)
        except JobFailed as err:
            if err.error_type == "BrokenProcessPool":  # a dead worker breaks the pool: a later call starts anew
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None
            raise

    def _run_ray(self, jobs: list[Job], save: Callable[[Job, Any], None]) -> int:
        if not self._ray_ready:
            self._ray_started = init_ray(self.address, num_cpus=self.workers)  # a dead address fails in a minute
            self._ray_ready = True
        import ray

        remote = ray.remote(num_cpus=1)(_ray_job)
        refs: dict[str, Any] = {}

        def put(a: Any) -> Any:  # one copy of each payload in the object store
            if isinstance(a, Payload):
                if a.key not in refs:
                    refs[a.key] = ray.put(a)
                return refs[a.key]
            return a

        # object refs given as arguments arrive resolved: the payload itself
        pending = {remote.remote(job.fn, self.torch_threads, *(put(a) for a in job.args)): job for job in jobs}
        saved = 0
        first: tuple[Job, BaseException, str] | None = None
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            job = pending.pop(ready[0])
            try:
                result = ray.get(ready[0])
            except Exception as err:  # noqa: BLE001 - a task's error, named with its job
                # Ray cannot tell a queued task from a running one (cancelling interrupts both): every other task
                # finishes and is saved, then the first failure is raised
                if first is None:
                    first = (job, getattr(err, "cause", None) or err, str(err))
                continue
            save(job, result)
            saved += 1
        if first is not None:
            raise JobFailed(*first, saved)
        return len(jobs)

    def close(self) -> None:
        """Stop the pool's workers (after the running jobs) and a Ray this runner started."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._ray_started:
            import ray

            ray.shutdown()
            self._ray_started = self._ray_ready = False


def _collect(pending: dict[Future, Job], save: Callable[[Job, Any], None]) -> int:
    """Save each pool result as it arrives; on the first failure, drop the jobs not started, save the running ones
    as they finish, then raise."""
    saved, total, first = 0, len(pending), None
    while pending:
        done, _ = wait(list(pending), return_when=FIRST_COMPLETED)
        for future in done:
            job = pending.pop(future)
            if future.cancelled():
                continue
            try:
                result = future.result()
            except Exception as err:  # noqa: BLE001 - a job's error, named with its job
                if first is None:
                    cause = err.__cause__  # the worker's traceback, as text
                    first = (job, err, str(cause) if cause is not None else traceback.format_exc())
                    for other in pending:  # not started yet: dropped; running ones finish and are saved
                        other.cancel()
                continue
            save(job, result)
            saved += 1
    if first is not None:
        job, err, details = first
        failed = JobFailed(job, err, details, saved)
        if isinstance(err, BrokenProcessPool):
            failed.args = (f"a worker process died while running row {job.row!r} seed {job.seed} or another job "
                           f"({job.where}): killed for memory, or a script that starts the benchmark without `if "
                           "__name__ == '__main__':` (the pool's spawned workers import the script again); "
                           f"{saved} finished results of this call are saved, a rerun computes only what is missing",)
        raise failed
    return total


@contextmanager
def job_runner(executor: str | JobRunner = "process", workers: int | None = None, address: str | None = None,
               torch_threads: int = 1) -> Iterator[JobRunner]:
    """A :class:`JobRunner` for a block: the one given (left open), or a new one closed at the end.

    The pool and Ray start on the first call that has jobs, so a rerun that reuses every result starts nothing.
    """
    if isinstance(executor, JobRunner):
        yield executor
        return
    runner = JobRunner(executor, workers, address, torch_threads)
    try:
        yield runner
    finally:
        runner.close()
