"""Grids of runs over any parameters, on every core or on a Dask cluster (no ROS, no bags).

    axes = parse_axis('slipper.play_inner=0:0.002:5'), ...
    for row in run_grid(base_cfg, grid(axes)): ...                         # this machine
    for row in run_grid(base_cfg, cases, scheduler='tcp://host:8786'): ... # a Dask cluster

Rows come in case order as cases finish, whichever runs them; `SweepFile` writes them to a
CSV with fixed columns and lets an interrupted sweep resume.

Each case is a complete run of the profile; its row holds the varied values and, per
analysed channel, the dominant frequency in the coast phase and the peak and RMS over the
whole run (the quantities of the 1961 paper's Figs. 15, 16, 20 and 21).
"""

from __future__ import annotations

import contextlib
import csv
import io
import itertools
import json
import math
import multiprocessing
import os
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

from .model.channels import DEFAULT_MODEL, analysed_for, simulation_channel
from .model.parameters import ConfigError, check_value, resolve, spec_of
from .model.units import MACHINE_ERRORS


@dataclass(frozen=True)
class Axis:
    name: str  # the first parameter: the axis' label
    values: tuple
    names: tuple = ()  # every parameter set to the axis' value (default: just `name`)

    @property
    def parameters(self) -> tuple:
        return self.names or (self.name,)


def parse_axis(text: str) -> Axis:
    """NAME=START:STOP:COUNT (COUNT values from START to STOP inclusive) or NAME=V1,V2,...;
    NAME may list parameters that take the same value: slipper.play_inner,slipper.play_outer=..."""
    name, sep, spec = text.partition('=')
    names = tuple(n.strip() for n in name.split(',') if n.strip())
    if not sep or not names or not spec:
        raise ConfigError(f'--set {text!r}: expected NAME=START:STOP:COUNT or NAME=V1,V2,...')
    for n in names:
        if spec_of(n) is None:
            raise ConfigError(f'--set {text!r}: unknown parameter {n!r}')
    name = names[0]
    kind = spec_of(name).kind
    try:
        if ':' in spec:
            start, stop, count = spec.split(':')
            start, stop, count = float(start), float(stop), int(count)
        else:
            values = [float(v) for v in spec.split(',') if v.strip()]
    except ValueError:
        raise ConfigError(f'--set {text!r}: cannot read the numbers') from None
    if ':' in spec:
        if count < 1:
            raise ConfigError(f'--set {text!r}: COUNT must be at least 1 (an empty grid)')
        if count > MAX_CASES:
            raise ConfigError(f'--set {text!r}: COUNT must be at most {MAX_CASES}')
        values = np.linspace(start, stop, count).tolist()
    if not values:
        raise ConfigError(f'--set {text!r}: no values (an empty grid)')
    if kind is int:
        values = [int(round(v)) for v in values]
    for value in values:
        for n in names:
            reason = check_value(n, value)
            if reason:
                raise ConfigError(f'--set {text!r}: {n}: {reason}')
    return Axis(name, tuple(values), names if len(names) > 1 else ())


MAX_CASES = 1_000_000  # a sweep's cases at most: days of work on a 2-core machine, a CSV of about 1 GB


def grid(axes: Sequence[Axis]) -> list[dict[str, Any]]:
    """Every combination of the axes' values, the last axis varying fastest."""
    total = math.prod(len(a.values) for a in axes)
    if total > MAX_CASES:
        raise ConfigError(f'the grid has {total:.3g} cases; a sweep takes at most {MAX_CASES} (fewer values, or '
                          'several sweeps)')
    cases = []
    for combo in itertools.product(*(a.values for a in axes)):
        cases.append({name: value for axis, value in zip(axes, combo) for name in axis.parameters})
    return cases


DOMINANT = ('front_beam', 'rear_beam', 'yaw', 'front_vertical', 'pitch')  # the frequencies a sweep reports


def run_case(base: Mapping[str, Any], overrides: Mapping[str, Any], model: str, rate_hz: float) -> dict[str, Any]:
    """One run, summarized: the overrides, status, per channel the whole-run peak and RMS,
    and the dominant frequency [Hz] of the beams, yaw and pitch in the coast phase (where
    the paper's periodic motion is established; the whole run if it has no 2-s coast)."""
    return simulate_case(base, overrides, model, rate_hz)[0]


def simulate_case(base: Mapping[str, Any], overrides: Mapping[str, Any], model: str,
                  rate_hz: float) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """run_case's row, and the run's analysed channels ({channel: samples}; empty for an
    invalid case)."""
    from .analysis.spectrum import dominant_frequency, peak, rms
    from .model.profile import COAST
    from .model.simulation import Simulation

    row: dict[str, Any] = dict(overrides)
    try:
        sim = Simulation({**base, **overrides}, model=model, rate_hz=rate_hz)
    except (ConfigError, ValueError) as exc:
        return {**row, 'status': 'invalid', 'reason': str(exc)}, {}
    wanted = {channel: simulation_channel(key) for channel, key in analysed_for(model).items()}
    data = sim.run_channels(('phase', *wanted.values()))
    row.update(status=sim.status, reason=sim.reason, samples=len(data['phase']), contact_changes=sim.contact_changes)
    coast = data['phase'] == COAST
    window = coast if coast.sum() >= 2 * rate_hz else slice(None)
    for channel, source in wanted.items():
        signal = data[source]
        row[f'{channel}.peak'] = peak(signal)
        row[f'{channel}.rms'] = rms(signal)
        if channel in DOMINANT:
            row[f'{channel}.dominant_hz'] = dominant_frequency(signal[window], rate_hz)
    return row, {channel: data[source] for channel, source in wanted.items()}


def run_batch(base: Mapping[str, Any], cases: Sequence[Mapping[str, Any]], model: str,
              rate_hz: float, task: Callable = run_case) -> list[dict[str, Any]]:
    """task (run_case) for each of a batch of cases: one task of a pool or of a Dask cluster."""
    _keep_freed_memory()
    return [task(base, case, model, rate_hz) for case in cases]


_allocator_tuned = False


def _keep_freed_memory() -> None:
    """In a worker process: let glibc keep freed memory for the next case. A case allocates
    and frees arrays of a few hundred kB thousands of times; above the mmap threshold each goes
    back to the kernel and is faulted in again (Dask's workers' MALLOC_TRIM_THRESHOLD_=65536
    also freezes that threshold at 128 kB). Measured: a 100-case batch in 2.2 to 2.5 s instead
    of 2.7 to 2.9 s. The worker keeps at most ~128 MB."""
    global _allocator_tuned
    if _allocator_tuned:
        return
    _allocator_tuned = True
    try:
        import ctypes
        libc = ctypes.CDLL('libc.so.6')
    except OSError:  # not glibc: nothing to tune
        return
    m_trim_threshold, m_mmap_threshold = -1, -3  # malloc.h
    libc.mallopt(m_mmap_threshold, 64 << 20)
    libc.mallopt(m_trim_threshold, 128 << 20)


def columns(case_names: Sequence[str], model: str) -> list[str]:
    """The CSV's columns, the same for every row whatever its status (an invalid case leaves
    the results empty): the varied parameters, the run's status, per channel its results."""
    out = [*case_names, 'status', 'reason', 'samples', 'contact_changes']
    for channel in analysed_for(model):
        out += [f'{channel}.peak', f'{channel}.rms'] + ([f'{channel}.dominant_hz'] if channel in DOMINANT else [])
    return out


class SweepError(RuntimeError):
    """The sweep cannot go on (no Dask worker, a worker without sled_ros, ...): says why."""


BATCH_MAX = 64  # cases a task at most: enough work that a task's overhead is small
TASKS_A_SLOT = 8  # split the grid into at least this many tasks for each worker slot (balance at the end)
IN_FLIGHT_A_SLOT = 4  # tasks submitted and not yet written, per slot: memory stays bounded
NO_WORKER_S = 60.0  # a cluster without any worker for this long ends the sweep with SweepError


def batch_size(cases: int, slots: int) -> int:
    return max(1, min(BATCH_MAX, math.ceil(cases / (max(slots, 1) * TASKS_A_SLOT))))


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
            raise SweepError(f'a worker process of the pool died: {exc}') from None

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
    a worker lost mid-sweep on another worker, so a lost worker costs no case."""

    def __init__(self, address: str, base: Mapping[str, Any], connect_timeout_s: float = 10.0):
        try:
            from distributed import Client
        except ImportError:  # pragma: no cover - pinned in requirements.txt
            raise SweepError('--scheduler needs the distributed package (requirements.txt)') from None
        try:
            self.client = Client(address, timeout=f'{connect_timeout_s}s', set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f'--scheduler {address}: cannot connect: {exc}') from None
        try:
            self._check_workers(address, base)
        except BaseException:
            self.client.close()
            raise
        self._no_worker_since: float | None = None
        self._slots, self._slots_at = 1, -1e9

    def _check_workers(self, address: str, base: Mapping[str, Any]) -> None:
        try:
            self.client.wait_for_workers(1, timeout=NO_WORKER_S)
        except TimeoutError:
            raise SweepError(f'--scheduler {address}: no worker joined in {NO_WORKER_S:.0f} s '
                             f'(start some: dask worker {address})') from None
        paths = {key: base[key] for key in ('profile.file', 'rail.file') if base.get(key)}
        here = {key: _file_digest(path) for key, path in paths.items()}
        try:
            seen = self.client.run(_worker_check, paths)
        except Exception as exc:  # the worker could not even unpickle the check: no sled_ros
            raise SweepError(f'--scheduler {address}: a worker cannot run sled_ros ({type(exc).__name__}: {exc}); '
                             f'install the same sled_ros on every worker') from None
        from . import __version__
        for worker, (version, digests) in seen.items():
            if version != __version__:
                raise SweepError(f'--scheduler {address}: worker {worker} has sled_ros {version}, this is '
                                 f'{__version__}: the rows would not be the same')
            for key, digest in digests.items():
                if digest != here[key]:
                    raise SweepError(f'--scheduler {address}: worker {worker} does not have {key} {paths[key]} as here '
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
            raise SweepError(f'no Dask worker for {NO_WORKER_S:.0f} s: the sweep cannot go on (--resume continues it)')
        return set(done)

    @staticmethod
    def result(future):
        try:
            return future.result()
        except Exception as exc:  # KilledWorker (its workers died again and again), a lost scheduler, ...
            raise SweepError(f'a batch of cases failed on the cluster: {type(exc).__name__}: {exc}') from None

    def abort(self, futures) -> None:
        """End now: the cluster forgets this sweep's tasks (its workers stay for other work)."""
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


def run_grid(base: Mapping[str, Any], cases: Sequence[Mapping[str, Any]], model: str = DEFAULT_MODEL,
             rate_hz: float = 1000.0, workers: int | None = None, scheduler: str | None = None,
             first: int = 0, progress: Callable[[int, int], None] | None = None,
             task: Callable = run_case) -> Iterator[dict[str, Any]]:
    """Rows of `task` (run_case, or a module-level function of its signature) for cases[first:],
    in case order, as they finish: on this machine's
    cores (`workers` processes, default every core) or, with `scheduler` (tcp://HOST:PORT), on
    that Dask cluster. Cases go out in batches, a bounded number of them at a time, so a grid
    of 10^5 cases holds a few hundred rows in memory. `progress(done, total)` follows the
    finished cases (counting the `first` already done)."""
    base = resolve(base)
    total = len(cases)
    if first >= total:
        return
    if scheduler is None and ((workers or os.cpu_count() or 1) == 1 or total - first == 1):
        for i in range(first, total):
            row = task(base, cases[i], model, rate_hz)
            if progress:
                progress(i + 1, total)
            yield row
        return
    engine = _DaskCluster(scheduler, base) if scheduler else _LocalPool(workers, task.__module__ == '__main__')
    running: dict = {}  # future -> its first case
    try:
        yield from _ordered(engine, base, cases, first, model, rate_hz, progress, task, running)
    except BaseException:  # Ctrl-C, SIGTERM, an error, a caller that stops reading: end the work now
        engine.abort(running)
        raise
    engine.close()


def _ordered(engine, base, cases, first, model, rate_hz, progress, task, running) -> Iterator[dict[str, Any]]:
    total = len(cases)
    size = batch_size(total - first, engine.slots)
    starts = iter(range(first, total, size))
    finished: dict[int, list] = {}  # first case -> rows, waiting for the batches before it
    done, next_row = first, first
    while True:
        while len(running) + len(finished) < IN_FLIGHT_A_SLOT * engine.slots:  # bounded, waiting rows too
            start = next(starts, None)
            if start is None:
                break
            running[engine.submit(run_batch, base, list(cases[start:start + size]), model, rate_hz, task)] = start
        if not running and not finished:
            return
        for future in engine.wait(list(running)):
            rows = engine.result(future)  # a case's own failure is a row; this raises only for the engine
            finished[running.pop(future)] = rows
            done += len(rows)
            if progress:
                progress(done, total)
        while next_row in finished:
            rows = finished.pop(next_row)
            next_row += len(rows)
            yield from rows


class TaskRounds:
    """Rounds of tasks on one engine of run_grid's kind, kept between rounds (one pool's
    processes, one cluster connection and its worker check): this machine's `workers`
    processes, or the Dask cluster at `scheduler`, whose workers are checked against `base`
    (sled_ros's version, its profile and rail files). A round of one task, or with one worker,
    runs in this process. Use as a context manager; the engine starts with the first round
    that needs it."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 base: Mapping[str, Any] | None = None):
        self.workers = workers or os.cpu_count() or 1
        self.scheduler, self.base = scheduler, base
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
            self._engine = (_DaskCluster(self.scheduler, resolve(self.base or {})) if self.scheduler
                            else _LocalPool(self.workers, fn.__module__ == '__main__'))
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

    def __enter__(self) -> 'TaskRounds':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class SweepFile:
    """A sweep's CSV, written a row at a time in case order, and beside it <name>.sweep.json,
    what the sweep is (configuration, axes, model), so that --resume continues only the same
    sweep. Rows are one line each (a reason's line breaks become spaces), so the rows done are
    the complete lines; an interrupted last line is cut off when the sweep resumes."""

    PLOTTED = ('status', 'front_beam.peak', 'rear_beam.peak', 'front_beam.dominant_hz', 'front_vertical.dominant_hz')

    def __init__(self, path: Path, spec: dict, case_names: list[str], model: str):
        self.path, self.spec, self.case_names = path, json.loads(json.dumps(spec)), case_names
        if path.suffix != '.csv':
            raise ConfigError(f'{path}: a sweep is written to a .csv file (its record beside it, <name>.sweep.json)')
        self.spec_path = path.with_suffix('.sweep.json')
        self.columns = columns(case_names, model)

    def create(self) -> int:
        """The CSV (its header) and its record, both whole or neither: a full disk leaves nothing
        that would block the next sweep or a --resume."""
        if self.path.exists():
            raise ConfigError(f'{self.path}: exists already; a sweep is never overwritten (--resume continues it)')
        made = []
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            header = io.StringIO()
            csv.writer(header).writerow(self.columns)
            for path, text in ((self.spec_path, json.dumps(self.spec, indent=1) + '\n'), (self.path, header.getvalue())):
                with path.open('x', newline='') as handle:  # another sweep's record is never overwritten
                    made.append(path)
                    handle.write(text)
        except BaseException as exc:
            for path in made:
                path.unlink(missing_ok=True)
            if isinstance(exc, FileExistsError):
                raise ConfigError(f'{exc.filename}: exists already: the record of another sweep; give another '
                                  '--out') from None
            if isinstance(exc, OSError) and exc.errno not in MACHINE_ERRORS:
                raise ConfigError(f'{self.path}: cannot create: {exc.strerror or exc}') from None
            raise  # a full disk: the machine's problem (status 1)
        return 0

    def resume(self, cases) -> int:
        """The number of cases already in the CSV (after checking that it is this sweep's)."""
        try:
            data = self.path.read_bytes()
            spec = json.loads(self.spec_path.read_text())
        except (OSError, ValueError) as exc:
            raise ConfigError(f'--resume {self.path}: cannot read it and {self.spec_path.name} '
                             f'({getattr(exc, "strerror", None) or exc})') from None
        for key in self.spec:
            if spec.get(key) != self.spec[key]:
                detail = ''
                if key == 'configuration':
                    names = sorted(k for k in set(spec.get(key, {})) | set(self.spec[key])
                                   if spec.get(key, {}).get(k) != self.spec[key].get(k))
                    detail = f' ({", ".join(names[:5])})'
                raise ConfigError(f'--resume {self.path}: another sweep: its {key} differs{detail}')
        complete = data[:data.rfind(b'\n') + 1]  # an interrupted last line is dropped
        lines = io.StringIO(complete.decode(errors='replace'), newline='')
        if next(csv.reader(lines), None) != self.columns:
            raise ConfigError(f'--resume {self.path}: not this sweep\'s CSV (its header differs)')
        done = 0
        for done, row in enumerate(csv.DictReader(lines, fieldnames=self.columns), 1):  # one at a time: 10^5 rows
            case = cases[done - 1] if done <= len(cases) else None
            if case is None or any(row[name] != str(case[name]) for name in self.case_names):
                raise ConfigError(f'--resume {self.path}: row {done} is not case {done} of this sweep')
        if len(complete) != len(data):
            with self.path.open('r+b') as handle:
                handle.truncate(len(complete))
        return done

    @contextlib.contextmanager
    def appending(self):
        with self.path.open('a', newline='') as handle:
            writer = csv.DictWriter(handle, fieldnames=self.columns, extrasaction='ignore')

            def append(row):
                if isinstance(row.get('reason'), str):
                    row = dict(row, reason=' '.join(row['reason'].split()))
                writer.writerow(row)
                handle.flush()  # as cases finish: an interruption loses no finished case
            yield append

    def read_rows(self) -> list[dict]:
        """The rows, with what the plots use (numbers as floats)."""
        def number(text):
            try:
                return float(text)
            except ValueError:
                return text
        with self.path.open(newline='') as handle:
            return [{k: (number(v) if k != 'status' else v) for k, v in row.items()
                     if k in self.case_names or k in self.PLOTTED}
                    for row in csv.DictReader(handle)]


def iter_axes(texts: Iterable[str]) -> list[Axis]:
    axes = [parse_axis(t) for t in texts]
    names = [n for a in axes for n in a.parameters]
    if len(set(names)) != len(names):
        raise ConfigError(f'--set: a parameter is given twice ({", ".join(n for n in names if names.count(n) > 1)})')
    return axes
