"""The loop a test engineer lives in (issue 46; docs/interface.md, `sled compare`): a run measured,
the sled identified from it and saved, an ensemble drawn from the identification, and the next
runs judged against it: new draws of the same sled fall inside the ensemble's 95 % range about
as often as it says, a sled with both beams twice as stiff does not; bad input is refused."""

import csv
import json

import numpy as np
import pytest

from helpers import REFERENCE_BAG, SHORT, config_file, sled
from sled_ros import api
from sled_ros.model.parameter_files import load_config, read_identified

RUNS = 40  # the ensemble's
NEXT = 20  # new draws of the same sled judged against it
STIFF = ('slipper.front.stiffness', 'slipper.rear.stiffness')


@pytest.fixture(scope='module')
def loop(tmp_path_factory):
    """The short run as 'measured', the sled identified from it into a file, and RUNS runs drawn
    from that file (lateral model, as measured)."""
    tmp = tmp_path_factory.mktemp('loop')
    nominal = config_file(tmp, SHORT)
    api.run(nominal, tmp / 'measured', model='lateral')
    identified = tmp / 'identified.yaml'
    fitted = sled('identify', tmp / 'measured', '--config', nominal, '--rail-from-seed', '--save', identified, '--json')
    assert fitted.returncode == 0, fitted.stderr
    made = sled('ensemble', '--config', identified, '-n', RUNS, '--model', 'lateral', '--out', tmp / 'ensemble', '--json')
    assert made.returncode == 0, made.stderr
    return {'tmp': tmp, 'nominal': nominal, 'identified': identified, 'fit': json.loads(fitted.stdout),
            'ensemble': tmp / 'ensemble', 'summary': json.loads(made.stdout)}


def test_the_saved_file_holds_each_estimate_and_its_interval(loop):
    cfg, (intervals, _) = load_config(loop['identified']), read_identified(loop['identified'])
    for name, p in loop['fit']['parameters'].items():
        assert cfg[name] == p['value']
        assert intervals[name] == tuple(p['ci95'])


def test_the_saved_file_holds_the_estimates_correlation(loop):
    assert np.array_equal(read_identified(loop['identified'])[1], np.array(loop['fit']['correlation']))


def test_the_ensemble_draws_the_fitted_parameters_together_with_their_correlation(loop):
    """Its runs are the file's joint draw (test_ensemble: such draws have their correlation)."""
    from sled_ros.perturbations import identified_draws, members
    cfg = load_config(loop['identified'])
    identified, together = identified_draws(loop['identified'], cfg, set())
    expected = members(cfg, RUNS, 0, [v for v, _ in identified.values()], together=together)
    with (loop['ensemble'] / 'runs.csv').open(newline='') as handle:
        drawn = [{name: float(r[name]) for name in identified} for r in csv.DictReader(handle)]
    assert together is not None
    assert drawn == [{name: case[name] for name in identified} for case in expected]


def test_the_saved_file_runs_the_identified_sled(loop, tmp_path):
    result = sled('run', '--config', loop['identified'], '--model', 'lateral', '--out', tmp_path / 'run', '--json')
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)['status'] == 'finished'


def test_the_ensemble_draws_each_fitted_parameter_from_its_interval(loop):
    perturbation = loop['summary']['perturbation']
    assert all('identified' in perturbation[name] for name in loop['fit']['parameters'])
    with (loop['ensemble'] / 'runs.csv').open(newline='') as handle:
        drawn = np.array([float(r['slipper.front.stiffness']) for r in csv.DictReader(handle)])
    low, high = loop['fit']['parameters']['slipper.front.stiffness']['ci95']
    assert np.std(drawn) == pytest.approx((high - low) / 3.92, rel=0.35)  # 40 draws: the sd within 35 %


@pytest.fixture(scope='module')
def next_runs(loop):
    """NEXT further runs of the same sled (runs RUNS .. RUNS + NEXT - 1 of the ensemble's seed:
    draws it did not make), each judged against the ensemble."""
    from sled_ros.perturbations import identified_draws, members
    cfg = load_config(loop['identified'])
    identified, together = identified_draws(loop['identified'], cfg, set())
    judged = []
    for case in members(cfg, RUNS + NEXT, 0, [v for v, _ in identified.values()], first=RUNS, together=together):
        bag = loop['tmp'] / f'next_{case.pop("run")}'
        api.run(loop['identified'], bag, model='lateral', overrides=case)
        judged.append(api.compare(bag, loop['ensemble']))
    return judged


def test_the_measured_run_is_inside_the_ensemble_of_its_identification(loop):
    assert api.compare(loop['tmp'] / 'measured', loop['ensemble'])['outside'] == []


@pytest.mark.parametrize('quantity', ['front_beam.peak', 'rear_beam.peak', 'yaw.rms', 'nose.lateral', 'payload.lateral'])
def test_new_draws_of_the_same_sled_fall_outside_the_95_percent_range_as_rarely_as_it_says(next_runs, quantity):
    """A new draw of the same sled lies outside the P2.5-P97.5 of 40 runs about 10 % of the time
    (2/41 below, 2/41 above: the runs are exchangeable), 2 of 20; 7 or more would come about
    once in 400. A spectrum is outside when more than a quarter of its frequencies are."""
    assert sum(quantity in judged['outside'] for judged in next_runs) <= 6


def test_a_new_draws_percentile_is_its_rank_among_the_runs(loop, next_runs):
    with (loop['ensemble'] / 'runs.csv').open(newline='') as handle:
        peaks = np.array([float(r['rear_beam.peak']) for r in csv.DictReader(handle)])
    judged = next_runs[0]['channels']['rear_beam']['peak']
    assert judged['percentile'] == pytest.approx(100 * np.mean(peaks < judged['value']))


def test_a_sled_with_both_beams_twice_as_stiff_is_outside(loop, tmp_path):
    cfg = load_config(loop['identified'])
    api.run(loop['identified'], tmp_path / 'stiff', model='lateral', overrides={k: 2 * cfg[k] for k in STIFF})
    plain = sled('compare', tmp_path / 'stiff', '--ensemble', loop['ensemble'], '--json', '--plot', tmp_path / 'j.png')
    gated = sled('compare', tmp_path / 'stiff', '--ensemble', loop['ensemble'], '--fail-outside')
    assert plain.returncode == 0, plain.stderr
    assert 'front_beam.dominant_hz' in json.loads(plain.stdout)['outside']
    assert (tmp_path / 'j.png').read_bytes()[:4] == b'\x89PNG'
    assert gated.returncode == 1


def test_the_made_there_and_then_ensemble_judges_as_a_folder_does(loop, tmp_path):
    """--config FILE -n N makes the ensemble the folder holds (the same seed, rate and model)."""
    bag = loop['tmp'] / 'measured'
    made = sled('compare', bag, '--config', loop['identified'], '-n', RUNS, '--json')
    assert made.returncode == 0, made.stderr
    assert json.loads(made.stdout)['channels'] == api.compare(bag, loop['ensemble'])['channels']


@pytest.fixture(scope='module')
def without_spectra(loop):
    out = loop['tmp'] / 'bare'
    assert sled('ensemble', '--config', loop['nominal'], '-n', 2, '--no-spectra', '--out', out).returncode == 0
    return out


@pytest.mark.parametrize(('args', 'fragment'), [
    (['--ensemble', 'BARE'], "has no stations' spectra"),
    (['--ensemble', 'TMP'], 'not a finished ensemble'),
    (['--config', 'NOMINAL'], 'give the number of runs'),
    (['--ensemble', 'ENSEMBLE', '--config', 'NOMINAL', '-n', '4'], 'give an ensemble folder, or a configuration'),
    ([], 'give an ensemble folder, or a configuration'),
])
def test_bad_input_is_one_line_and_status_2(loop, without_spectra, args, fragment):
    where = {'BARE': without_spectra, 'TMP': loop['tmp'], 'NOMINAL': loop['nominal'], 'ENSEMBLE': loop['ensemble']}
    result = sled('compare', loop['tmp'] / 'measured', *[where.get(a, a) for a in args])
    assert result.returncode == 2, result.stderr
    assert fragment in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize('correlation', [[2.0], 'ones'], ids=['too few numbers', 'not a correlation matrix'])
def test_an_identified_file_with_a_broken_correlation_is_one_line_and_status_2(loop, tmp_path, correlation):
    import yaml
    doc = yaml.safe_load(loop['identified'].read_text())
    section = doc['sled_identification']['ros__parameters']
    section['correlation'] = [2.0] * len(section['correlation']) if correlation == 'ones' else correlation
    broken = tmp_path / 'broken.yaml'
    broken.write_text(yaml.safe_dump(doc))
    result = sled('ensemble', '--config', broken, '-n', 2, '--out', tmp_path / 'never')
    assert result.returncode == 2, result.stderr
    assert 'correlation' in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_a_bag_without_stations_or_at_too_low_a_rate_is_refused(loop, tmp_path):
    api.run(loop['nominal'], tmp_path / 'bare', model='lateral', overrides={'instruments.stations': []})
    for bag, fragment in ((tmp_path / 'bare', 'no stations'), (REFERENCE_BAG, 'cannot resolve')):
        result = sled('compare', bag, '--ensemble', loop['ensemble'])
        assert result.returncode == 2, result.stderr
        assert fragment in result.stderr
