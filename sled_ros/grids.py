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
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

from .engine import in_order, slots
from .model.channels import DEFAULT_MODEL, analysed_for
from .model.parameters import ConfigError, check_value, files_of, resolve, spec_of
from .model.units import MACHINE_ERRORS
from .runs import DOMINANT, PathLike, run_batch, run_case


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


def columns(case_names: Sequence[str], model: str) -> list[str]:
    """The CSV's columns, the same for every row whatever its status (an invalid case leaves
    the results empty): the varied parameters, the run's status, per channel its results."""
    out = [*case_names, 'status', 'reason', 'samples', 'contact_changes']
    for channel in analysed_for(model):
        out += [f'{channel}.peak', f'{channel}.rms'] + ([f'{channel}.dominant_hz'] if channel in DOMINANT else [])
    return out


BATCH_MAX = 64  # cases a task at most: enough work that a task's overhead is small
TASKS_A_SLOT = 8  # split the grid into at least this many tasks for each worker slot (balance at the end)


def batch_size(cases: int, slots: int) -> int:
    return max(1, min(BATCH_MAX, math.ceil(cases / (max(slots, 1) * TASKS_A_SLOT))))


def run_grid(base: Mapping[str, Any], cases: Sequence[Mapping[str, Any]], model: str = DEFAULT_MODEL,
             rate_hz: float = 1000.0, workers: int | None = None, scheduler: str | None = None,
             first: int = 0, progress: Callable[[int, int], None] | None = None,
             task: Callable = run_case) -> Iterator[dict[str, Any]]:
    """Rows of `task` (run_case, or a module-level function of its signature) for cases[first:],
    in case order, as they finish, on the task engine (sled_ros.engine: this machine's cores,
    `workers` processes, default every core, or with `scheduler`, tcp://HOST:PORT, that Dask
    cluster). Cases go out in batches, a bounded number of them at a time, so a grid of 10^5
    cases holds a few hundred rows in memory. `progress(done, total)` follows the finished
    cases (counting the `first` already done)."""
    base = resolve(base)
    total = len(cases)
    if first >= total:
        return
    done = first

    def batches(slots: int):
        size = batch_size(total - first, slots)
        return ((base, list(cases[start:start + size]), model, rate_hz, task) for start in range(first, total, size))

    def finished(rows):
        nonlocal done
        done += len(rows)
        if progress:
            progress(done, total)

    inline = scheduler is None and (slots(workers) == 1 or total - first == 1)
    for rows in in_order(run_batch, batches, workers=workers, scheduler=scheduler, files=files_of(base), on_done=finished,
                         inline=inline):
        yield from rows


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


def seed_axis(cfg: Mapping[str, Any], axes: Sequence, seeds: int):
    """The axis of `seeds` rails (rail.seed from the configuration's on): a single rough-rail
    run is one sample of a spread (docs/model.md: the rough-rail run is chaotic)."""
    if seeds < 1:
        raise ConfigError(f'seeds {seeds}: must be at least 1')
    if any('rail.seed' in axis.parameters for axis in axes):
        raise ConfigError('seeds and an axis of rail.seed both vary the rails: give one of them')
    first = int(cfg['rail.seed'])
    if first + seeds - 1 > 2**31 - 1:
        raise ConfigError(f'seeds {seeds}: rail.seed {first} + {seeds} passes 2147483647')
    return Axis('rail.seed', tuple(range(first, first + seeds)))


def run_sweep(config: PathLike | Mapping[str, Any], axes: Sequence[str], out: PathLike | None = None, *,
              fix: Mapping[str, Any] | None = None, seeds: int | None = None, model: str | None = None,
              rate_hz: float | None = None, workers: int | None = None, scheduler: str | None = None,
              resume: bool = False, plot: bool = True,
              on_start: Callable[[int, int, Path], None] | None = None,
              progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """sled_ros.sweep: its parameters and result (sled_ros.api.sweep)."""
    from . import __version__
    from .engine import check_engine
    from .outputs import check_name
    from .runs import configuration, simulator_settings

    cfg = configuration(config, fix)
    parsed = iter_axes(axes)
    if seeds is not None:
        parsed.append(seed_axis(cfg, parsed, seeds))
    cases = grid(parsed)
    model, rate_hz = simulator_settings(config, model, rate_hz)
    if resume and not out:
        raise ConfigError('resume needs out: the CSV of the interrupted sweep')
    check_engine(workers, scheduler)
    stem = 'sweep' if isinstance(config, Mapping) else Path(config).stem
    from .telemetry.topics import timestamp
    out = Path(out) if out else Path('sweeps') / f'{stem}_{timestamp()}.csv'
    check_name(out)
    record = SweepFile(out, {'sled_ros': __version__, 'model': model, 'rate_hz': rate_hz,
                             'axes': [[list(a.parameters), list(a.values)] for a in parsed], 'cases': len(cases),
                             'configuration': dict(sorted(cfg.items()))},
                       list(cases[0]), model)
    first = record.resume(cases) if resume else record.create()
    if on_start:
        on_start(first, len(cases), out)
    start = time.monotonic()
    with record.appending() as append:
        for row in run_grid(cfg, cases, model=model, rate_hz=rate_hz, workers=workers, scheduler=scheduler,
                            first=first, progress=progress):
            append(row)
    rows = record.read_rows()
    plots = []
    if plot:
        from .analysis.plot import plot_sweep
        plots = [str(p) for p in plot_sweep(rows, [a.name for a in parsed], out)]
    return {'csv': str(out), 'cases': len(cases), 'first': first, 'rows': len(rows),
            'failed': sum(r['status'] != 'finished' for r in rows), 'seconds': time.monotonic() - start,
            'plots': plots}
