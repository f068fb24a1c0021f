"""The stations' environments of an ensemble (issue 46): each run's spectrum is `sled srs` of that
run, the MPE (P95/50) and P95/90 are the handbooks' normal tolerance limits on the logs, the test
specification's envelope encloses it, and bad input is refused."""

import csv
import json
import math

import numpy as np
import pytest
from scipy.stats import nct, norm

from helpers import SHORT, config_file, sled
from sled_ros.analysis.environments import envelope, tolerance_factor

RUNS = 8
MARGIN_DB = 6.0


@pytest.fixture(scope='module')
def short(tmp_path_factory):
    return config_file(tmp_path_factory.mktemp('env'), SHORT)


@pytest.fixture(scope='module')
def ensemble(short, tmp_path_factory):
    """RUNS runs of the short configuration, both models, with a 6-dB specification."""
    out = tmp_path_factory.mktemp('ensemble') / 'e'
    result = sled('ensemble', '--config', short, '-n', RUNS, '--model', 'both', '--spec-margin', MARGIN_DB,
                  '--out', out, '--json')
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    spectra = summary['station_spectra']
    shape = (len(spectra['stations']), 2, len(spectra['frequencies_hz']))
    records = np.fromfile(out / 'runs.srs.f8', dtype=np.float64).reshape(-1, *shape)
    return out, summary, records


@pytest.mark.parametrize(('index', 'station', 'axis'), [(0, 'payload', 'lateral'), (RUNS - 1, 'nose', 'vertical')])
def test_a_runs_spectrum_is_sled_srs_of_that_run_made_again(ensemble, short, tmp_path, index, station, axis):
    out, summary, records = ensemble
    from sled_ros import api
    with (out / 'runs.csv').open(newline='') as handle:
        row = list(csv.DictReader(handle))[index]
    drawn = {name: float(row[name]) for name in ('initial.y', 'slipper.play_inner', 'slipper.play_outer')}
    api.run(short, tmp_path / 'again', model='both', overrides={**drawn, 'rail.seed': int(row['rail.seed'])})
    again = api.srs(tmp_path / 'again', station, axis)
    s = list(summary['station_spectra']['stations']).index(station)
    assert again['frequencies_hz'] == pytest.approx(summary['station_spectra']['frequencies_hz'], rel=1e-12)
    assert records[index, s, ('lateral', 'vertical').index(axis)].tolist() == again['maximax']


def test_the_tolerance_factors_are_the_tables():
    """One-sided normal tolerance factors as the tables give them (Natrella, NBS Handbook 91,
    Table A-7): n 10, 95 % at 90 % confidence 2.568, at 95 % 2.911; n 20 at 90 % 2.208; n 5 at
    95 % 4.203."""
    assert tolerance_factor(10, 0.95, 0.90) == pytest.approx(2.568, abs=5e-4)
    assert tolerance_factor(10, 0.95, 0.95) == pytest.approx(2.911, abs=5e-4)
    assert tolerance_factor(20, 0.95, 0.90) == pytest.approx(2.208, abs=5e-4)
    assert tolerance_factor(5, 0.95, 0.95) == pytest.approx(4.203, abs=5e-4)


@pytest.mark.parametrize(('name', 'p', 'confidence'), [('mpe', 0.95, 0.50), ('p95_90', 0.95, 0.90)])
def test_the_limits_are_normal_tolerance_limits_on_the_logs_of_the_runs_spectra(ensemble, name, p, confidence):
    _, summary, records = ensemble
    logs = np.log10(records[:, 1, 0])  # the second station's lateral spectra
    k = nct.ppf(confidence, RUNS - 1, norm.ppf(p) * math.sqrt(RUNS)) / math.sqrt(RUNS)
    expected = 10 ** (logs.mean(axis=0) + k * logs.std(axis=0, ddof=1))
    station = list(summary['station_spectra']['stations'])[1]
    assert summary['station_spectra']['stations'][station]['lateral'][name] == pytest.approx(expected, rel=1e-12)


def test_the_percentiles_are_the_runs_own(ensemble):
    _, summary, records = ensemble
    station = list(summary['station_spectra']['stations'])[0]
    found = summary['station_spectra']['stations'][station]['vertical']
    assert found['p50'] == pytest.approx(np.median(records[:, 0, 1], axis=0), rel=1e-12)


def test_the_mpe_lies_above_the_median_and_below_p95_90(ensemble):
    _, summary, _ = ensemble
    for station in summary['station_spectra']['stations'].values():
        for axis in ('lateral', 'vertical'):
            env = {k: np.array(v) for k, v in station[axis].items()}
            assert np.all(env['log_mean'] < env['mpe']) and np.all(env['mpe'] < env['p95_90'])


def test_the_spec_is_the_mpe_plus_the_margin_and_its_envelope_encloses_it(ensemble):
    _, summary, _ = ensemble
    for station in summary['station_spectra']['stations'].values():
        for axis in ('lateral', 'vertical'):
            env = {k: np.array(v) for k, v in station[axis].items()}
            assert env['spec'] == pytest.approx(env['mpe'] * 10 ** (MARGIN_DB / 20), rel=1e-12)
            assert np.all(env['envelope'] >= env['spec'])
            assert 2 <= len(station[f'{axis}_envelope']['corners_hz']) <= 5


def test_an_envelope_follows_the_spectrum_it_encloses():
    """A spectrum rising as f then flat: the envelope's corners are on it, no more than needed above it."""
    f = np.geomspace(5, 200, 65)
    level = np.minimum(f, 40.0)
    corners, levels = envelope(f, level)
    from sled_ros.analysis.environments import at
    assert np.all(at(f, corners, levels) >= level)
    assert np.max(at(f, corners, levels) / level) < 1.3


def test_the_stations_tables_have_a_row_a_frequency_and_the_summarys_values(ensemble):
    _, summary, _ = ensemble
    station, found = next(iter(summary['station_spectra']['stations'].items()))
    with open(found['csv'], newline='') as handle:
        rows = list(csv.DictReader(handle))
    assert [float(r['frequency_hz']) for r in rows] == summary['station_spectra']['frequencies_hz']
    assert [float(r['vertical.mpe']) for r in rows] == found['vertical']['mpe']


@pytest.mark.parametrize(('args', 'fragment'), [
    (['--spec-margin', 'nan'], 'must be a number from 0 to'),
    (['--spec-margin', '-3'], 'must be a number from 0 to'),
    (['--spec-margin', '3', '--no-spectra'], 'needs the stations'),
])
def test_a_bad_margin_is_one_line_status_2_and_nothing_on_disk(short, tmp_path, args, fragment):
    result = sled('ensemble', '--config', short, '-n', 4, *args, '--out', tmp_path / 'e')
    assert result.returncode == 2, result.stderr
    assert fragment in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / 'e').exists()
