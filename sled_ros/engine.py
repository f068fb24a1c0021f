"""The task engine: whatever task it is handed (a module-level function and its arguments,
picklable) run on this machine's process pool or on a Dask cluster, results in order, a bounded
number in flight, progress as tasks finish, interrupts and worker failures handled (no ROS; it
imports no run code).

    for result in in_order(fn, tasks, workers=2): ...                 # tasks: [(args...), ...]
    with Rounds(workers, scheduler, files) as rounds:                  # one engine for several rounds
        results = rounds.run(fn, tasks)

A pool's workers are spawned (they must not inherit threads: a DDS participant of the caller,
say), skip the caller's script (unless a task was defined in it), ignore Ctrl-C (their parent
ends them) and die with their parent whatever ends it. A Dask cluster's workers are checked
first: the same sled_ros, the same files at the same paths.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

from .model.units import ConfigError

SCHEDULER_SCHEMES = ('tcp', 'tls', 'ws', 'wss', 'ucx', 'inproc')  # the addresses Dask's comms take
IN_FLIGHT_A_SLOT = 4  # tasks submitted and not yet handed back, per slot: memory stays bounded
NO_WORKER_S = 60.0  # a cluster without any worker for this long ends the work with EngineError


def check_engine(workers: int | None, scheduler: str | None) -> None:
    """ConfigError unless `workers` (processes here) and `scheduler` (a Dask address) can be used."""
    if workers is not None and (workers < 1 or scheduler):
        raise ConfigError(f'workers {workers}: ' + ('the cluster has its own workers (scheduler)' if scheduler
                                                     else 'must be at least 1'))
    scheme, _, where = (scheduler or '').partition('://')
    if scheduler is not None and (scheme not in SCHEDULER_SCHEMES or not where):
        raise ConfigError(f'scheduler {scheduler!r}: expected a Dask address such as tcp://HOST:8786 '
                          f'({", ".join(s + "://" for s in SCHEDULER_SCHEMES)})')


def check_reachable(scheduler: str, timeout_s: float = 5.0) -> None:
    """ConfigError unless something listens at a tcp:// scheduler address (before anything is
    written: an address that answers nothing is bad input)."""
    import socket
    scheme, _, where = scheduler.partition('://')
    if scheme != 'tcp':
        return  # the other transports are Dask's to try
    host, _, port = where.rpartition(':')
    try:
        with socket.create_connection((host.strip('[]') or '127.0.0.1', int(port)), timeout=timeout_s):
            pass
    except (OSError, ValueError) as exc:
        raise ConfigError(f'scheduler {scheduler}: cannot connect ({getattr(exc, "strerror", None) or exc})') from None


class EngineError(RuntimeError):
    """The work cannot go on (no Dask worker, a worker without sled_ros, a pool's worker killed, ...):
    says why."""


def in_order(fn: Callable, tasks: Iterable[tuple] | Callable[[int], Iterable[tuple]], *, workers: int | None = None, scheduler: str | None = None,
             files: Mapping[str, str] | None = None, on_done: Callable[[Any], None] | None = None,
             inline: bool = False) -> Iterator[Any]:
    """fn(*task) for each task, in the tasks' order, as they finish: on `workers` processes of
    this machine (default every core) or, with `scheduler` (tcp://HOST:PORT), on that Dask
    cluster (its workers checked to have `files`, {name: path}, as here). `tasks` may be a
    function of the engine's slots (to size batches of work to it). At most
    IN_FLIGHT_A_SLOT tasks a slot are out or waiting at a time. `on_done(result)` as each
    finishes, in any order. `inline`: in this process, one after the other. Ctrl-C, SIGTERM, an
    error or a caller that stops reading ends the work at once (the pool's running workers are
    killed; the cluster forgets the tasks)."""
    if inline:
        for task in (tasks(1) if callable(tasks) else tasks):
            result = fn(*task)
            if on_done:
                on_done(result)
            yield result
        return
    engine = _engine(workers, scheduler, files, fn)
    running: dict = {}  # future -> its place
    try:
        yield from _ordered(engine, fn, iter(tasks(engine.slots) if callable(tasks) else tasks), on_done, running)
    except BaseException:
        engine.abort(running)
        raise
    engine.close()


def _ordered(engine, fn, tasks: Iterator[tuple], on_done, running) -> Iterator[Any]:
    finished: dict[int, Any] = {}  # place -> result, waiting for the ones before it
    submitted = next_out = 0
    more = True
    while True:
        while more and len(running) + len(finished) < IN_FLIGHT_A_SLOT * engine.slots:
            task = next(tasks, None)
            if task is None:
                more = False
                break
            running[engine.submit(fn, *task)] = submitted
            submitted += 1
        if not running and not finished:
            return
        for future in engine.wait(list(running)):
            result = engine.result(future)  # a task's own failure is its result's; this raises for the engine
            finished[running.pop(future)] = result
            if on_done:
                on_done(result)
        while next_out in finished:
            yield finished.pop(next_out)
            next_out += 1


def slots(workers: int | None) -> int:
    """This machine's task slots: `workers`, default every core."""
    return workers or os.cpu_count() or 1


class Rounds:
    """Rounds of tasks on one engine, kept between rounds (one pool's processes, one cluster
    connection and its worker check): `workers` processes here, or the Dask cluster at
    `scheduler`, whose workers are checked to have `files` ({name: path}) as here. A round of
    one task, or with one worker, runs in this process. Use as a context manager; the engine
    starts with the first round that needs it."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 files: Mapping[str, str] | None = None):
        self.workers = slots(workers)
        self.scheduler, self.files = scheduler, files
        self._engine = None

    def run(self, fn: Callable, tasks: Sequence[tuple], progress: Callable[[int, int], None] | None = None) -> list:
        """[fn(*task) for task in tasks]; `progress(done, total)` as tasks finish."""
        if self.scheduler is None and (self.workers == 1 or len(tasks) == 1):
            results = []
            for task in tasks:
                results.append(fn(*task))
                if progress:
                    progress(len(results), len(tasks))
            return results
        if self._engine is None:
            self._engine = _engine(self.workers, self.scheduler, self.files, fn)
        running: dict = {}
        try:
            running.update((self._engine.submit(fn, *task), i) for i, task in enumerate(tasks))
            results: dict[int, Any] = {}
            while running:
                for future in self._engine.wait(list(running)):
                    results[running.pop(future)] = self._engine.result(future)
                    if progress:
                        progress(len(results), len(tasks))
        except BaseException:  # Ctrl-C, SIGTERM, an error: end the work now
            engine, self._engine = self._engine, None
            engine.abort(running)
            raise
        return [results[i] for i in range(len(tasks))]

    def close(self) -> None:
        if self._engine is not None:
            self._engine.close()
            self._engine = None

    def __enter__(self) -> 'Rounds':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _engine(workers, scheduler, files, fn):
    if scheduler:
        return _DaskCluster(scheduler, files or {})
    return _LocalPool(workers, fn.__module__ == '__main__')


def _worker_start(parent: int) -> None:
    """In a pool's worker: Ctrl-C is for the parent, which ends the pool (a worker's own
    KeyboardInterrupt would only fail its task); the worker ends with its parent, whatever
    ends that (SIGKILL included: no orphan computes on for nobody)."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes
        pr_set_pdeathsig = 1  # linux/prctl.h
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the parent's abort still ends the pool
        pass
    if os.getppid() != parent:  # the parent ended before the signal was armed
        os._exit(1)


_SPAWNING = threading.Lock()


class _WorkerProcess(multiprocessing.context.SpawnProcess):
    """A spawned worker that does not run the caller's script. Spawning runs a script's top
    level again in every worker (as `__mp_main__`), so a script calling sled_ros.ensemble
    without an `if __name__ == '__main__':` guard would start its whole work again in each one
    (and fail there); sled_ros's own tasks need nothing of the script."""

    @staticmethod
    def _Popen(process_obj):
        from multiprocessing import spawn
        with _SPAWNING:  # (the one hook: the preparation data the child starts from)
            prepared = spawn.get_preparation_data

            def without_main(name):
                data = prepared(name)
                data.pop('init_main_from_path', None)
                data.pop('init_main_from_name', None)
                return data

            spawn.get_preparation_data = without_main
            try:
                return multiprocessing.context.SpawnProcess._Popen(process_obj)
            finally:
                spawn.get_preparation_data = prepared


class _WithoutMain(multiprocessing.context.SpawnContext):
    Process = _WorkerProcess


class _LocalPool:
    """This machine's cores: a process pool (spawned: workers must not inherit threads, a DDS
    participant of the caller, say). Its workers skip the caller's script unless a task was
    defined there (`keep_main`)."""

    def __init__(self, workers: int | None, keep_main: bool = False):
        self.slots = workers or os.cpu_count() or 1
        context = multiprocessing.get_context('spawn') if keep_main else _WithoutMain()
        self._pool = ProcessPoolExecutor(max_workers=self.slots, mp_context=context,
                                         initializer=_worker_start, initargs=(os.getpid(),))

    def submit(self, fn, *args):
        return self._pool.submit(fn, *args)

    def wait(self, futures) -> set:
        return wait(futures, timeout=1.0, return_when=FIRST_COMPLETED).done

    @staticmethod
    def result(future):
        try:
            return future.result()
        except BrokenProcessPool as exc:  # a worker process was killed (out of memory, say)
            raise EngineError(f'a worker process of the pool died: {exc}') from None

    def abort(self, futures) -> None:
        """End now (an interruption, an error): the running tasks' workers are killed, not
        waited for (a batch may take seconds)."""
        processes = list((getattr(self._pool, '_processes', None) or {}).values())
        call_queue = getattr(self._pool, '_call_queue', None)
        if call_queue is not None:  # its feeder thread may be stuck writing a task to a killed worker's pipe
            call_queue.cancel_join_thread()
        for process in processes:
            process.kill()
        try:
            self._pool.shutdown(wait=True, cancel_futures=True)
        except RuntimeError:  # interrupted between starting its processes and its manager thread
            for process in processes:
                process.join()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class _DaskCluster:
    """An existing Dask cluster (`dask scheduler` and `dask worker`s). Dask reruns the task of
    a worker lost midway on another worker, so a lost worker costs no task."""

    def __init__(self, address: str, files: Mapping[str, str], connect_timeout_s: float = 10.0):
        try:
            from distributed import Client
        except ImportError:  # pragma: no cover - pinned in requirements.txt
            raise EngineError('--scheduler needs the distributed package (requirements.txt)') from None
        try:
            self.client = Client(address, timeout=f'{connect_timeout_s}s', set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise EngineError(f'--scheduler {address}: cannot connect: {exc}') from None
        try:
            self._check_workers(address, files)
        except BaseException:
            self.client.close()
            raise
        self._no_worker_since: float | None = None
        self._slots, self._slots_at = 1, -1e9

    def _check_workers(self, address: str, paths: Mapping[str, str]) -> None:
        try:
            self.client.wait_for_workers(1, timeout=NO_WORKER_S)
        except TimeoutError:
            raise EngineError(f'--scheduler {address}: no worker joined in {NO_WORKER_S:.0f} s '
                             f'(start some: dask worker {address})') from None
        here = {key: _file_digest(path) for key, path in paths.items()}
        try:
            seen = self.client.run(_worker_check, paths)
        except Exception as exc:  # the worker could not even unpickle the check: no sled_ros
            raise EngineError(f'--scheduler {address}: a worker cannot run sled_ros ({type(exc).__name__}: {exc}); '
                             f'install the same sled_ros on every worker') from None
        from . import __version__
        for worker, (version, digests) in seen.items():
            if version != __version__:
                raise EngineError(f'--scheduler {address}: worker {worker} has sled_ros {version}, this is '
                                 f'{__version__}: the rows would not be the same')
            for key, digest in digests.items():
                if digest != here[key]:
                    raise EngineError(f'--scheduler {address}: worker {worker} does not have {key} {paths[key]} as here '
                                     f'({"missing" if not digest else "other content"}): give every worker the same '
                                     f'file at the same path')

    @property
    def slots(self) -> int:
        """Worker threads of the cluster (asked at most once a second: workers come and go)."""
        now = time.monotonic()
        if now - self._slots_at > 1.0:
            self._slots, self._slots_at = max(1, sum(self.client.nthreads().values())), now
        return self._slots

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    def wait(self, futures) -> set:
        from distributed import wait as dask_wait
        try:
            with self.client.as_current():  # not made the process' default client: a caller's stays
                done = dask_wait(futures, timeout=1.0, return_when='FIRST_COMPLETED').done
        except TimeoutError:
            done = set()
        if done or self.client.nthreads():
            self._no_worker_since = None
        elif self._no_worker_since is None:
            self._no_worker_since = time.monotonic()
        elif time.monotonic() - self._no_worker_since > NO_WORKER_S:
            raise EngineError(f'no Dask worker for {NO_WORKER_S:.0f} s: the work cannot go on')
        return set(done)

    @staticmethod
    def result(future):
        try:
            return future.result()
        except Exception as exc:  # KilledWorker (its workers died again and again), a lost scheduler, ...
            raise EngineError(f'a batch of cases failed on the cluster: {type(exc).__name__}: {exc}') from None

    def abort(self, futures) -> None:
        """End now: the cluster forgets these tasks (its workers stay for other work)."""
        try:
            self.client.cancel(list(futures), force=True)
        except Exception:  # noqa: BLE001 - a scheduler already gone has nothing to cancel
            pass
        self.close()

    def close(self) -> None:
        self.client.close()


def _file_digest(path: str) -> str:
    import hashlib
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
    except OSError:
        return ''


def _worker_check(paths: Mapping[str, str]) -> tuple[str, dict[str, str]]:
    """On a worker: its sled_ros version and the digests of the configuration's files."""
    from . import __version__
    return __version__, {key: _file_digest(path) for key, path in paths.items()}
