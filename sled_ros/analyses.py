"""A recorded run analysed as `sled analyze` reports it: the report of its bag, its
predictability, an ensemble of its configuration beside it, the plot. No ROS; above the
ensembles, whose distribution it may run."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .model.units import ConfigError
from .outputs import PLOT_SUFFIXES, check_output


def analyze_bag(bag: str | Path, plot: str | Path | None = None, ensemble: int = 0,
                workers: int | None = None) -> dict[str, Any]:
    """`sled_ros.analyze` (its parameters and result)."""
    from .analysis.recorded import read_run
    from .analysis.report import analyze as analyze_run
    from .telemetry.topics import ENSEMBLE_KEY, PREDICTABILITY_KEY

    if not 0 <= ensemble:
        raise ConfigError(f'ensemble {ensemble}: must be 0 or more runs')
    if plot:
        check_output(plot, PLOT_SUFFIXES, 'plot')
    recorded = read_run(bag)
    report = analyze_run(recorded)
    custom = recorded.custom_data
    if PREDICTABILITY_KEY in custom:
        report['predictability'] = json.loads(custom[PREDICTABILITY_KEY])
    else:  # an older bag, or one cut short: the twin pair of its configuration
        from .model.predictability import predictability
        found = predictability(recorded.config, recorded.model, recorded.rate_hz).as_dict()
        found['method'] += ', from the bag\'s configuration'
        report['predictability'] = found
    if ensemble:
        from .ensembles import distribution
        report['ensemble'] = distribution(recorded.config, ensemble, recorded.model, recorded.rate_hz, workers=workers)
    elif ENSEMBLE_KEY in custom:
        report['ensemble'] = json.loads(custom[ENSEMBLE_KEY])
    if plot:
        from .analysis.plot import plot_run
        report['plot'] = str(plot_run(recorded, report, plot))
    return report


def compare_bag(bag: str | Path, ensemble: str | Path | None = None, config: str | Path | None = None,
                n: int | None = None, seed: int | None = None, plot: str | Path | None = None,
                workers: int | None = None) -> dict[str, Any]:
    """`sled_ros.compare` (its parameters and result)."""
    import tempfile

    from .bag import Bag
    from .telemetry.topics import is_imu_topic, station_of

    if (ensemble is None) == (config is None):
        raise ConfigError('give an ensemble folder, or a configuration and a number of runs to make one')
    if config is not None and n is None:
        raise ConfigError(f'{config}: give the number of runs of its ensemble (-n N)')
    if plot:
        check_output(plot, PLOT_SUFFIXES, 'plot')
    held = Bag(bag)
    stations = sorted(station_of(t) for t in held.topics if is_imu_topic(t))
    if not stations:
        raise ConfigError(f'{bag}: no stations (/sled/imu/<station>): nothing to judge its environment by')
    from .analysis.recorded import read_station, recorded_model
    run = {'model': recorded_model(bag), 'records': {station: read_station(bag, station) for station in stations}}
    if ensemble is not None:
        return _compare(bag, held, run, _read_ensemble(Path(ensemble)), Path(ensemble), plot)
    from .analysis.summary import sample_rate
    from .ensembles import run_ensemble
    rate_hz = round(sample_rate(run['records'][stations[0]][0]), 6)  # the ensemble at the run's rate and model
    with tempfile.TemporaryDirectory(prefix='sled_compare_') as tmp:
        run_ensemble(config, n, Path(tmp) / 'ensemble', seed=seed, workers=workers, rate_hz=rate_hz,
                     model=run['model'])
        return _compare(bag, held, run, _read_ensemble(Path(tmp) / 'ensemble'), None, plot)


def _read_ensemble(folder: Path) -> dict[str, Any]:
    """An ensemble folder's summary and runs; ConfigError for a folder that is not one, or one
    without the stations' spectra."""
    from .ensembles import read_rows
    try:
        summary = json.loads((folder / 'summary.json').read_text())
        rows = read_rows(folder / 'runs.csv')
    except (OSError, ValueError) as exc:
        raise ConfigError(f'{folder}: not a finished ensemble (no readable summary.json and runs.csv: '
                          f'{getattr(exc, "strerror", None) or exc})') from None
    if not (summary.get('station_spectra') or {}).get('stations'):
        raise ConfigError(f'{folder}: the ensemble has no stations\' spectra (made with --no-spectra, before them, '
                          'or of a sled without stations): make it again without --no-spectra')
    return {'summary': summary, 'rows': [r for r in rows if r['status'] == 'finished']}


def _compare(path, held, run: dict[str, Any], found: dict[str, Any], folder: Path | None, plot) -> dict[str, Any]:
    """The judgement of compare_bag: the bag `held`, its run's model and station records
    against an ensemble read by _read_ensemble."""
    import numpy as np

    from .analysis.environments import outside
    from .analysis.station_srs import record_srs
    from .analysis.summary import sample_rate
    from .model.channels import MOVED_AXES
    from .telemetry.topics import SLIPPERS
    spectra = found['summary']['station_spectra']
    frequencies = np.array(spectra['frequencies_hz'])
    stations = list(run['records'])
    missing = [s for s in stations if s not in spectra['stations']]
    if missing == stations:
        raise ConfigError(f'{path}: its stations ({", ".join(stations)}) are none of the ensemble\'s '
                          f'({", ".join(spectra["stations"])})')
    result: dict[str, Any] = {'bag': str(path), 'ensemble': str(folder) if folder else None,
                              'runs': len(found['rows']), 'cut_short': held.cut_short(), 'channels': {},
                              'stations': {}, 'not_in_ensemble': missing, 'outside': []}
    if SLIPPERS in held.topics:
        result['channels'] = _channels_judged(path, found['rows'])
        result['outside'] += [f'{ch}.{q}' for ch, per in result['channels'].items() for q, v in per.items()
                              if v['outside']]
    moved = MOVED_AXES[run['model'] or 'both']  # (an imported bag: its stations' every axis)
    for station in (s for s in stations if s not in missing):
        t, accel = run['records'][station]
        fs = sample_rate(t)
        if not frequencies[-1] < fs / 2:
            raise ConfigError(f'{path}: /sled/imu/{station} at {fs:g} Hz cannot resolve the ensemble\'s spectra up '
                              f'to {frequencies[-1]:.4g} Hz: make the ensemble at its rate (--rate-hz {fs:g})')
        result['stations'][station] = {}
        for axis in (a for a in moved if a in spectra['stations'][station]):
            band = spectra['stations'][station][axis]
            spectrum, _ = record_srs(t, accel, axis, f'{path}: /sled/imu/{station}', fmax=float(frequencies[-1]))
            where = outside(spectrum.maximax, np.array(band['p2_5']), np.array(band['p97_5']))
            result['stations'][station][axis] = {
                'maximax': spectrum.maximax.tolist(), 'fraction_outside': where['fraction'],
                'above_hz': frequencies[where['above']].tolist(), 'below_hz': frequencies[where['below']].tolist(),
                'outside': bool(where['outside'])}
            if where['outside']:
                result['outside'].append(f'{station}.{axis}')
    if plot:
        from .analysis.plot_ensemble import plot_compare
        result['plot'] = str(plot_compare(result, found['rows'], spectra, plot))
    return result


def _channels_judged(path, rows) -> dict[str, Any]:
    """Each analysed channel's peak, RMS and dominant frequency in the bag, as an ensemble's run
    takes them (sled_ros.runs.simulate_case), against the ensemble's finished runs."""
    import numpy as np

    from .analysis.recorded import read_run
    from .analysis.report import phases_from_accel
    from .model.channels import analysed_for
    from .runs import case_quantities
    run = read_run(path)
    tel = run.telemetry
    phase = phases_from_accel(np.nan_to_num(tel.get('accel', np.zeros(len(tel['t'])))))
    channels = {channel: tel[key] for channel, key in analysed_for(run.model).items()
                if key in tel and f'{channel}.peak' in rows[0]}
    out: dict[str, Any] = {}
    for channel, values in case_quantities(channels, phase, run.rate_hz).items():
        out[channel] = {}
        for q, value in values.items():
            members = np.array([float(r[f'{channel}.{q}']) for r in rows], dtype=float)
            low, high = np.percentile(members, [2.5, 97.5])
            out[channel][q] = {'value': float(value), 'percentile': float(100 * np.mean(members < value)
                                                                          + 50 * np.mean(members == value)),
                               'p2_5': float(low), 'p97_5': float(high), 'outside': bool(not low <= value <= high)}
    return out
