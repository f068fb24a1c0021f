"""Ensembles: N runs of one configuration, each perturbed in what is physically uncertain, and
their loads as distributions (no ROS, no bags; runs on the sweep engine).

    cases = members(cfg, 100, seed=0, vary=[parse_vary('wind.force=normal:0:500')])  # perturbations.py
    for row in run_grid(cfg, cases, task=run_member): ...

What each run draws is perturbations.py's.

An ensemble's folder holds runs.csv (a row a run, in run order, as a sweep's), runs.sweep.json
(what the ensemble is, for --resume), runs.envelope.f4 (each run's largest |force| in every
ENVELOPE_S bin, float32, a record a run), runs.srs.f8 and srs_<station>.csv (the stations'
spectra and environments) and summary.json.
"""

from __future__ import annotations

import functools
import math
import os
import shutil
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .analysis.distribution import STATISTICS, describe, runs_needed
from .analysis.srs_conventions import Q
from .analysis.station_srs import run_spectra, spectrum_frequencies
from .model.channels import MOVED_AXES, analysed_for
from .model.parameters import ConfigError
from .model.rail import ignores_seed
from .perturbations import case_names, identified_draws, members, parse_varies
from .runs import DOMINANT, PathLike, simulate_case

MAX_RUNS = 100_000  # an ensemble's runs at most: an hour of this machine's reference runs
FIRST_ROUND = 32  # --until-p95: the runs of the first round
ENVELOPE_S = 0.2  # s: the envelope's bins
QUANTITIES = ('peak', 'rms', 'dominant_hz')
SPECTRA_FILE = 'runs.srs.f8'  # each run's stations' maximax SRS, float64, a record a run
ENVELOPE_FILE = 'runs.envelope.f4'  # each run's envelope (ENVELOPE_S bins), float32, a record a run
MAX_MARGIN_DB = 40.0  # a test specification's margin over the MPE at most [dB]


def check_runs(n: int) -> None:
    if not 1 <= n <= MAX_RUNS:
        raise ConfigError(f'-n {n}: an ensemble has 1 to {MAX_RUNS} runs')


ENVELOPED = ('front_beam', 'rear_beam', 'front_vertical', 'rear_vertical')  # the forces whose envelope is kept


def force_channels(model: str) -> list[str]:
    """The forces of a model whose envelope over time is kept: the beams' and the vertical slippers'."""
    return [ch for ch in analysed_for(model) if ch in ENVELOPED]


def envelope_bins(base: Mapping[str, Any]) -> int:
    """The envelope's bins of every run of an ensemble: those of the base configuration's
    profile (a run that a drawn parameter makes longer is cut there, a shorter one is NaN past
    its end), so that every run's record has one size."""
    from .model.profile import VelocityProfile
    return int(math.floor(VelocityProfile.from_config(base).duration / ENVELOPE_S + 1e-9)) + 1


def run_member(base: Mapping[str, Any], case: Mapping[str, Any], model: str, rate_hz: float,
               spectra: bool = False) -> dict[str, Any]:
    """One run of the ensemble: the sweep's row with 'run' first, and under '_envelope' its
    largest |force| per ENVELOPE_S bin (force_channels x envelope_bins(base), float32); with
    `spectra`, under '_spectra' its stations' maximax SRS as `sled srs` takes them
    (spectra_shape(base, model, rate_hz), float64), from the samples the worker has: no bag."""
    row, data = simulate_case(base, {k: v for k, v in case.items() if k != 'run'}, model, rate_hz, stations=spectra)
    if spectra:
        shape = spectra_shape(base, model, rate_hz)
        found = np.full(shape, np.nan)
        if '_stations' in data:
            spectrum = run_spectra(*data.pop('_stations'), MOVED_AXES[model])[1][..., :shape[2]]
            found[:, :, :spectrum.shape[2]] = spectrum
        row['_spectra'] = found
    forces, bins = force_channels(model), envelope_bins(base)
    env = np.full((len(forces), bins), np.nan, dtype=np.float32)
    per_bin = max(1, int(round(ENVELOPE_S * rate_hz)))
    for j, ch in enumerate(forces):
        signal = np.abs(data.get(ch, np.zeros(0)))[:bins * per_bin]
        n = math.ceil(len(signal) / per_bin)
        if n:  # the last bin may be part full: padded with NaN, which nanmax passes over
            padded = np.full(n * per_bin, np.nan)
            padded[:len(signal)] = signal
            env[j, :n] = np.nanmax(padded.reshape(n, per_bin), axis=1)
    return {'run': case['run'], **row, '_envelope': env}


def spectra_shape(base: Mapping[str, Any], model: str, rate_hz: float) -> tuple[int, int, int]:
    """(stations, axes, natural frequencies) of each run's spectra record."""
    return len(base['instruments.stations']), len(MOVED_AXES[model]), len(spectrum_frequencies(rate_hz))


def summarize(rows: Sequence[Mapping[str, Any]], model: str, seed: int, within: float = 0.05,
              ) -> dict[str, Any]:
    """The ensemble's statistics over its finished runs.

    Returns
    -------
    dict
        ``runs``, ``finished``, ``failed`` (rows whose status is not 'finished'), and
        ``channels``: {channel: {quantity: {statistic: value, statistic_ci95: [lo, hi], ...}}}
        for the quantities peak, rms and (beams, yaw, pitch) dominant_hz, STATISTICS each;
        the peak's also ``p95_runs_needed``, the runs still needed for its p95's interval to
        come within +-`within` of it (0: it is; -1: it cannot, the p95 being 0; None: too few
        runs for an interval).
    """
    finished = [r for r in rows if r['status'] == 'finished']
    out: dict[str, Any] = {'runs': len(rows), 'finished': len(finished), 'failed': len(rows) - len(finished),
                           'channels': {}}
    for k, channel in enumerate(analysed_for(model)):
        per = {}
        for q in QUANTITIES:
            if q == 'dominant_hz' and channel not in DOMINANT:
                continue
            values = np.array([float(r[f'{channel}.{q}']) for r in finished], dtype=float)
            stats = describe(values, seed=seed + 7919 * k + len(per))  # a stream of its own each
            entry: dict[str, Any] = {}
            for name in STATISTICS:
                entry[name] = stats[name]['value']
                entry[f'{name}_ci95'] = stats[name]['ci95']
                if stats[name].get('open'):
                    entry[f'{name}_ci95_open'] = True
            if q == 'peak':
                entry['p95_runs_needed'] = runs_needed(stats['p95'], int(np.isfinite(values).sum()), within)
            per[q] = entry
        out['channels'][channel] = per
    return out


def still_needed(summary: Mapping[str, Any]) -> int:
    """The most runs any channel's peak p95 still needs (its interval within the asked width)."""
    needs = [c['peak']['p95_runs_needed'] for c in summary['channels'].values()]
    if any(n is None for n in needs):  # too few runs for an interval at all
        return FIRST_ROUND
    return max([n for n in needs if n >= 0], default=0)


def distribution(cfg: Mapping[str, Any], n: int, model: str, rate_hz: float, seed: int | None = None,
                 workers: int | None = None) -> dict[str, Any]:
    """An ensemble kept in memory (no files): summarize() of n perturbed runs of `cfg`, with
    ``seed``; what `sled demo` and `sled analyze --ensemble N` print beside a run's peaks."""
    from .grids import run_grid
    check_runs(n)
    seed = int(cfg['ensemble.seed']) if seed is None else seed
    rows = []
    for row in run_grid(cfg, members(cfg, n, seed), model=model, rate_hz=rate_hz, workers=workers, task=run_member):
        row.pop('_envelope')
        rows.append(row)
    return {'seed': seed, **summarize(rows, model, seed)}


def run_ensemble(config: PathLike | Mapping[str, Any], n: int, out: PathLike | None = None, *, seed: int | None = None,
                 vary: Sequence[str] = (), model: str | None = None, rate_hz: float | None = None,
                 overrides: Mapping[str, Any] | None = None, workers: int | None = None, scheduler: str | None = None,
                 resume: bool = False, until_p95: float | None = None, plot: PathLike | None = None,
                 spectra: bool = True, spec_margin_db: float | None = None,
                 on_start: Callable[[int, int, Path], None] | None = None,
                 progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """sled_ros.ensemble: its parameters and result (sled_ros.api.ensemble)."""
    from . import __version__
    from .engine import check_engine, check_reachable
    from .grids import SweepFile
    from .outputs import PLOT_SUFFIXES, check_output, check_room
    from .runs import configuration, simulator_settings

    cfg = configuration(config, overrides)
    check_runs(n)
    varies = parse_varies(vary)
    identified, together = identified_draws(config, cfg, {v.name for v in varies})
    varies += [v for v, _ in identified.values()]
    model, rate_hz = simulator_settings(config, model, rate_hz)
    check_engine(workers, scheduler)
    seed = int(cfg['ensemble.seed']) if seed is None else seed
    spectra = _checked_options(cfg, seed, spectra, spec_margin_db, until_p95, resume, out)
    stem = 'ensemble' if isinstance(config, Mapping) else Path(config).stem
    folder = _folder(out, stem, resume)
    if plot is not None:
        check_output(plot, PLOT_SUFFIXES, 'plot')
    _check_runs_at_rate(config, cfg, model, rate_hz)
    sizes = (4 * len(force_channels(model)) * envelope_bins(cfg),  # a run's envelope and spectra [bytes]
             8 * math.prod(spectra_shape(cfg, model, rate_hz)) if spectra else 0)
    if scheduler:
        check_reachable(scheduler)
    if not resume:
        folder.parent.mkdir(parents=True, exist_ok=True)
        check_room(folder / 'runs.csv', n * (sum(sizes) + 1000), 'the ensemble\'s records')  # a row: < 1 kB
    record = SweepFile(folder / 'runs.csv', {'sled_ros': __version__, 'model': model, 'rate_hz': rate_hz, 'runs': n,
                                              'seed': seed, 'vary': [v.text() for v in varies],
                                              'configuration': dict(sorted(cfg.items())), 'spectra': spectra},
                       case_names(varies), model)
    cases = members(cfg, n, seed, varies, together=together)
    first = _opened(record, folder, resume, cases)
    start = time.monotonic()
    _run_members(record, folder, cfg, cases, first, sizes, model=model, rate_hz=rate_hz, workers=workers,
                 scheduler=scheduler, seed=seed, until_p95=until_p95, created=not resume, on_start=on_start,
                 progress=progress)
    rows = read_rows(record.path)
    summary = {'config': str(config) if not isinstance(config, Mapping) else None, 'model': model, 'rate_hz': rate_hz,
               'seed': seed, 'perturbation': _perturbation(cfg, varies, identified),
               **summarize(rows, model, seed, until_p95 or 0.05), 'p95_within': until_p95 or 0.05}
    if spectra:
        summary['station_spectra'] = station_environments(folder, rows, cfg, model, rate_hz, spec_margin_db)
    summary_path = _write_summary(folder, summary)
    result = {'dir': str(folder), 'csv': str(record.path), 'summary': str(summary_path), 'first': first,
              'seconds': time.monotonic() - start, **summary}
    if plot:
        from .analysis.plot_ensemble import plot_ensemble
        forces = force_channels(model)
        env = np.fromfile(folder / ENVELOPE_FILE, dtype=np.float32).reshape(-1, len(forces), envelope_bins(cfg))
        bands = summary.get('station_spectra', {})
        result['plot'] = str(plot_ensemble(rows, env, forces, ENVELOPE_S, plot, f'{stem}: {len(rows)} runs',
                                           bands.get('stations'), bands.get('frequencies_hz', ())))
    return result


def _checked_options(cfg: Mapping[str, Any], seed: int, spectra: bool, spec_margin_db: float | None,
                     until_p95: float | None, resume: bool, out: PathLike | None) -> bool:
    """ConfigError for an ensemble's options that do not go together; whether it takes spectra."""
    if not 0 <= seed <= 2**31 - 1:
        raise ConfigError(f'seed {seed}: must be 0 to 2147483647')
    if spec_margin_db is not None and not (math.isfinite(spec_margin_db) and 0 <= spec_margin_db <= MAX_MARGIN_DB):
        raise ConfigError(f'spec margin {spec_margin_db!r} dB: must be a number from 0 to {MAX_MARGIN_DB:g}')
    spectra = spectra and bool(cfg['instruments.stations'])  # (a sled without stations has none)
    if spec_margin_db is not None and not spectra:
        raise ConfigError('a spec margin needs the stations\' spectra: the configuration has no stations'
                          if not cfg['instruments.stations'] else 'a spec margin needs the stations\' spectra')
    if until_p95 is not None and not (math.isfinite(until_p95) and 0 < until_p95 < 1):
        raise ConfigError(f'until_p95 {until_p95:g}: must be a fraction between 0 and 1 (0.05 for 5 %)')
    if resume and not out:
        raise ConfigError('resume needs out: the folder of the interrupted ensemble')
    return spectra


def _folder(out: PathLike | None, stem: str, resume: bool) -> Path:
    """The ensemble's folder: `out`, else ensembles/<stem>_<date-time>; new, or there to resume."""
    from .outputs import check_name
    from .telemetry.topics import timestamp
    folder = Path(out) if out else Path('ensembles') / f'{stem}_{timestamp()}'
    check_name(folder, ENVELOPE_FILE)
    if not resume and folder.exists():
        raise ConfigError(f'{folder}: exists already; an ensemble is never overwritten (--resume continues it)')
    if resume and not folder.is_dir():
        raise ConfigError(f'--resume {folder}: no such ensemble folder')
    return folder


def _check_runs_at_rate(config, cfg: Mapping[str, Any], model: str, rate_hz: float) -> None:
    """A configuration that cannot run at this rate (its sensors, say) is refused before any file."""
    from .model.simulation import Simulation
    try:
        Simulation(cfg, model=model, rate_hz=rate_hz)
    except ValueError as exc:
        raise ConfigError(f'{config if not isinstance(config, Mapping) else "configuration"}: {exc}') from None


def _perturbation(cfg: Mapping[str, Any], varies: Sequence, identified: Mapping[str, tuple]) -> dict[str, str]:
    """What each run draws, in words: the default's draws that no --vary or identified draw replaces, then those."""
    replaced = {v.name for v in varies}
    plays = ', '.join(p for p in ('slipper.play_inner', 'slipper.play_outer') if p not in replaced)
    default = {'initial.y': f'uniform within +-{cfg["ensemble.offset"]:g} x the smaller play',
               plays: f'normal, {cfg["ensemble.play_tolerance"]:g} relative standard deviation',
               'rail.seed': 'drawn' if cfg['ensemble.rails'] and not ignores_seed(cfg) else 'fixed'}
    return {**{k: v for k, v in default.items() if k and k not in replaced},
            **{v.name: v.text().partition('=')[2] for v in varies},
            **{name: said for name, (_, said) in identified.items()}}


def _opened(record, folder: Path, resume: bool, cases: list) -> int:
    """The runs already in the record: 0 for a new one (its folder made), else those of the one resumed."""
    if resume:
        return record.resume(cases)
    folder.mkdir()
    try:
        return record.create()
    except ConfigError:
        shutil.rmtree(folder, ignore_errors=True)
        raise


def _run_members(record, folder: Path, cfg: Mapping[str, Any], cases: list, first: int, sizes: tuple[int, int], *,
                 model: str, rate_hz: float, workers, scheduler, seed: int, until_p95: float | None, created: bool,
                 on_start, progress) -> None:
    """Run the cases from `first`, each run's envelope and spectra (`sizes` [bytes]) written
    before its row; with `until_p95`, in rounds until the p95s are known well enough. A new
    folder in which no run finished is removed, whatever stopped it."""
    from .grids import run_grid
    from .outputs import writing
    envelope_path, spectra_path = folder / ENVELOPE_FILE, folder / SPECTRA_FILE
    n, done = len(cases), first
    try:
        with envelope_path.open('ab') as envelopes, open(spectra_path if sizes[1] else os.devnull, 'ab') as spectrums:
            envelopes.truncate(first * sizes[0])  # a record is written before its row: cut to the rows
            if sizes[1]:
                spectrums.truncate(first * sizes[1])
            target = n if until_p95 is None else min(n, max(first, FIRST_ROUND))
            if on_start:
                on_start(first, target, folder)
            with record.appending() as append:
                while True:
                    for row in run_grid(cfg, cases[:target], model=model, rate_hz=rate_hz, workers=workers,
                                        scheduler=scheduler, first=done, progress=progress,
                                        task=functools.partial(run_member, spectra=bool(sizes[1]))):
                        if sizes[1]:
                            with writing(spectra_path):
                                spectrums.write(row.pop('_spectra').tobytes())
                                spectrums.flush()
                        with writing(envelope_path):
                            envelopes.write(row.pop('_envelope').tobytes())
                            envelopes.flush()
                        with writing(record.path):
                            append(row)
                        done += 1
                    if until_p95 is None or done >= n:
                        return
                    more = still_needed(summarize(read_rows(record.path), model, seed, until_p95))
                    if more == 0:
                        return
                    target = min(n, done + max(more, FIRST_ROUND // 4))
    except BaseException:
        if created and done == 0:
            shutil.rmtree(folder, ignore_errors=True)  # nothing was run: nothing is left
        raise


def _write_summary(folder: Path, summary: Mapping[str, Any]) -> Path:
    """summary.json, whole or not at all."""
    import json

    from .outputs import json_safe, writing
    path = folder / 'summary.json'
    tmp = path.with_suffix('.json.part')
    try:
        with writing(tmp):
            tmp.write_text(json.dumps(json_safe(summary), indent=1) + '\n')
    except BaseException:
        tmp.unlink(missing_ok=True)  # no part of a summary left beside the runs
        raise
    tmp.replace(path)
    return path


def station_environments(folder: Path, rows: Sequence[Mapping[str, Any]], cfg: Mapping[str, Any], model: str,
                         rate_hz: float, margin_db: float | None = None) -> dict[str, Any]:
    """Each station's environment over the finished runs (analysis.environments), written as
    srs_<station>.csv (a row a natural frequency) beside runs.srs.f8: {station: {'csv', axis:
    {statistic: [a value a frequency]}}}, with the spec and its envelope given a margin."""
    import csv

    from .analysis.environments import axes_environments
    from .outputs import writing
    frequencies = spectrum_frequencies(rate_hz)
    records = np.fromfile(folder / SPECTRA_FILE, dtype=np.float64).reshape(-1, *spectra_shape(cfg, model, rate_hz))
    finished = np.array([r['status'] == 'finished' for r in rows], dtype=bool)[:len(records)]
    spectra = records[finished]
    spectra = spectra[np.isfinite(spectra).all(axis=(1, 2, 3))]
    if len(spectra) < 2:
        return {'runs': len(spectra), 'problem': f'{len(spectra)} finished runs with spectra: a tolerance limit needs 2'}
    out: dict[str, Any] = {}
    for i, station in enumerate(cfg['instruments.stations']):
        per, columns = axes_environments(spectra[:, i], MOVED_AXES[model], frequencies, margin_db)
        path = folder / f'srs_{station}.csv'
        with writing(path), path.open('w', newline='') as handle:
            writer = csv.writer(handle)
            writer.writerow(list(columns))
            writer.writerows(zip(*(np.asarray(v).tolist() for v in columns.values())))
        out[station] = {'csv': str(path), **per}
    return {'runs': len(spectra), 'q': Q, 'keep_static': False, 'frequencies_hz': frequencies.tolist(),
            'margin_db': margin_db, 'stations': out}


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of an ensemble's runs.csv, as text."""
    import csv
    with path.open(newline='') as handle:
        return list(csv.DictReader(handle))
