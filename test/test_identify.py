"""Identification: a sled's play and stiffness back from two accelerometers' records, on runs
made here with known parameters (bench/identify.py measures many more cases)."""

import json

import numpy as np
import pytest

from helpers import config_file, sled
from sled_ros import api, runs
from sled_ros.model.parameters import resolve

FIT = ('slipper.play_inner', 'slipper.play_outer', 'slipper.front.stiffness', 'slipper.rear.stiffness')
SENSORS = {'instruments.noise_density': 0.02, 'instruments.bandwidth_hz': 200.0}  # two stations, as by default
STRAIGHT_WINDY = {**SENSORS, 'rail.amplitude': 0.0, 'wind.force': 1500.0, 'profile.hold_s': 0.0}
FACTORS = (1.3, 0.75, 0.7, 1.25)  # the run's parameters over the nominal file's


def truth(tmp_path, nominal: dict, factors=FACTORS):
    """(the nominal file, the true configuration, the bag of its run)."""
    base = resolve(nominal)
    true = {**nominal, **{name: base[name] * f for name, f in zip(FIT, factors)}}
    bag = tmp_path / 'run'
    api.run(true, bag)
    return config_file(tmp_path, nominal, 'nominal.yaml'), resolve(true), bag


@pytest.fixture(scope='module')
def straight(tmp_path_factory):
    """A run on straight rails with a steady side wind, identified from its stations."""
    tmp = tmp_path_factory.mktemp('straight')
    nominal, true, bag = truth(tmp, STRAIGHT_WINDY)
    return api.identify(bag, nominal), true


@pytest.mark.parametrize('name', FIT[2:])
def test_on_straight_rails_each_beams_stiffness_comes_back_within_5_percent(straight, name):
    result, true = straight
    assert result['parameters'][name]['value'] == pytest.approx(true[name], rel=0.05)


def test_on_straight_rails_the_two_plays_come_back_as_a_pair_within_3_percent(straight):
    """Which is which the data cannot tell (a beam's two slippers move together)."""
    result, true = straight
    found = sorted(result['parameters'][name]['value'] for name in FIT[:2])
    assert found == pytest.approx(sorted(true[name] for name in FIT[:2]), rel=0.03)


@pytest.mark.parametrize('name', FIT)
def test_each_95_percent_interval_contains_the_true_value(straight, name):
    result, true = straight
    low, high = result['parameters'][name]['ci95']
    assert low <= true[name] <= high


def test_the_ambiguity_of_the_plays_is_a_warning(straight):
    result, _ = straight
    assert any('trade places' in w for w in result['warnings'])


@pytest.fixture(scope='module')
def even_plays(tmp_path_factory):
    """Straight rails, the two plays equal: where the model is even in their split."""
    tmp = tmp_path_factory.mktemp('even')
    nominal, true, bag = truth(tmp, STRAIGHT_WINDY, factors=(0.8, 0.8, 1.1, 0.9))
    return api.identify(bag, nominal), true


def test_equal_plays_come_back_within_3_percent(even_plays):
    result, true = even_plays
    found = sorted(result['parameters'][name]['value'] for name in FIT[:2])
    assert found == pytest.approx(sorted(true[name] for name in FIT[:2]), rel=0.03)


@pytest.mark.parametrize('name', FIT[:2])
def test_equal_plays_intervals_contain_the_true_value(even_plays, name):
    result, true = even_plays
    low, high = result['parameters'][name]['ci95']
    assert low <= true[name] <= high


@pytest.mark.parametrize('name', FIT[:2])
def test_equal_plays_intervals_are_profiled_not_the_flat_curvatures(even_plays, name):
    """At equal plays the cost is flat in their split to first order: a curvature interval
    there spans tens of percent, the profile of the cost some percent."""
    result, _ = even_plays
    low, high = result['parameters'][name]['ci95']
    assert high - low < 0.25 * result['parameters'][name]['value']


def test_the_fit_reaches_the_noise(straight):
    """NRMSE: the noise (0.28 m/s^2 RMS at 200 Hz) over a signal of a few m/s^2."""
    result, _ = straight
    assert result['fit']['nrmse'] < 0.2


@pytest.fixture(scope='module')
def surveyed(tmp_path_factory):
    """A run on a rough rail the identifier is given as a surveyed rail file (the run's own)."""
    from sled_ros.model.simulation import Simulation
    tmp = tmp_path_factory.mktemp('surveyed')
    rail = Simulation(resolve(SENSORS), model='lateral').rail
    survey = tmp / 'rail.csv'
    np.savetxt(survey, np.column_stack([rail.x, rail.left, rail.right, rail.vertical]), delimiter=',',
               header='x,left,right,vertical', comments='')
    nominal, true, bag = truth(tmp, {**SENSORS, 'rail.file': str(survey), 'profile.hold_s': 0.0},
                               factors=(0.7, 1.2, 1.35, 0.8))
    return api.identify(bag, nominal), true


@pytest.mark.parametrize('name, within', [(FIT[0], 0.05), (FIT[1], 0.05), (FIT[2], 0.10), (FIT[3], 0.10)])
def test_on_a_surveyed_rough_rail_each_parameter_comes_back(surveyed, name, within):
    result, true = surveyed
    assert result['parameters'][name]['value'] == pytest.approx(true[name], rel=within)


@pytest.mark.parametrize('name', FIT)
def test_on_a_surveyed_rough_rail_each_interval_contains_the_true_value(surveyed, name):
    result, true = surveyed
    low, high = result['parameters'][name]['ci95']
    assert low <= true[name] <= high


@pytest.fixture(scope='module')
def unknown_rail(tmp_path_factory):
    """A run on a rough rail the nominal file does not have: its rail.seed is another."""
    tmp = tmp_path_factory.mktemp('unknown')
    _, true, bag = truth(tmp, {**SENSORS, 'rail.seed': 1962, 'profile.hold_s': 0.0}, factors=(0.7, 1.2, 1.35, 0.8))
    nominal = config_file(tmp, {**SENSORS, 'rail.seed': 7, 'profile.hold_s': 0.0}, 'unknown.yaml')
    return api.identify(bag, nominal), true


@pytest.mark.parametrize('name', FIT[2:])
def test_on_an_unknown_rough_rail_each_beams_stiffness_comes_back_within_20_percent(unknown_rail, name):
    result, true = unknown_rail
    assert result['parameters'][name]['value'] == pytest.approx(true[name], rel=0.20)


def test_on_an_unknown_rough_rail_the_two_plays_come_back_as_a_pair_within_15_percent(unknown_rail):
    """Without the rails nothing tells the inner play from the outer (docs/identification.md)."""
    result, true = unknown_rail
    estimated = sorted(result['parameters'][name]['value'] for name in FIT[:2])
    assert estimated == pytest.approx(sorted(true[name] for name in FIT[:2]), rel=0.15)


def test_on_an_unknown_rough_rail_the_plays_sum_comes_back_within_5_percent(unknown_rail):
    """The split is what the unknown rails blur; the sum of the plays they leave (docs/identification.md)."""
    result, true = unknown_rail
    assert result['derived']['play_inner + play_outer']['value'] == pytest.approx(true[FIT[0]] + true[FIT[1]], rel=0.05)


def test_on_an_unknown_rough_rail_the_plays_sums_interval_contains_the_true_sum(unknown_rail):
    result, true = unknown_rail
    low, high = result['derived']['play_inner + play_outer']['ci95']
    assert low <= true[FIT[0]] + true[FIT[1]] <= high


@pytest.mark.parametrize('name', FIT)
def test_on_an_unknown_rough_rail_each_interval_contains_the_true_value(unknown_rail, name):
    result, true = unknown_rail
    low, high = result['parameters'][name]['ci95']
    assert low <= true[name] <= high


def test_a_generated_rail_is_not_taken_for_the_tracks_and_the_warning_says_so(unknown_rail):
    result, _ = unknown_rail
    assert any('rail.seed' in w and 'straight rails' in w for w in result['warnings'])


def test_on_unknown_rails_the_warning_gives_the_gauge_variation_the_split_is_known_to(unknown_rail):
    """The nominal rails, 0.127 and 0.254 mm RMS drawn apart: their difference 0.284 mm RMS."""
    result, _ = unknown_rail
    assert any('gauge\'s variation (0.284 mm RMS' in w for w in result['warnings'])


@pytest.mark.parametrize('side, sigma', [(0, 2e-4), (1, 3e-4)])
def test_on_unknown_rails_each_slipper_is_blurred_by_its_rails_rms(side, sigma):
    """Left: rail.amplitude; right: right_ratio times it (the generated rails' RMS)."""
    from sled_ros.identify import rail_blur
    assert rail_blur(resolve({'rail.amplitude': 2e-4, 'rail.right_ratio': 1.5}))[side] == pytest.approx(sigma)


@pytest.mark.parametrize('rails, told, unknown', [({'rail.seed': 7}, False, True), ({'rail.seed': 7}, True, False),
                                                  ({'rail.amplitude': 0.0}, False, False)])
def test_a_generated_rail_is_unknown_unless_told_straight_rails_are_known(rails, told, unknown):
    from sled_ros.identify import rail_unknown
    assert rail_unknown(resolve(rails), rail_from_seed=told) is unknown


# ---- the command ---------------------------------------------------------------------------
@pytest.fixture(scope='module')
def windy_bag(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('windy')
    return truth(tmp, STRAIGHT_WINDY)


def test_sled_identify_json_gives_every_fitted_parameter_with_its_interval(windy_bag):
    nominal, true, bag = windy_bag
    result = sled('identify', bag, '--config', nominal, '--fit', 'slipper.front.stiffness', '--json', '--workers', '1')
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert set(out) == {'parameters', 'derived', 'fit', 'correlation', 'warnings', 'cut_short'}
    assert out['cut_short'] is None  # a whole bag
    assert out['correlation'] == [[1.0]]  # one parameter: correlated with itself alone
    assert out['derived'] == {}  # the plays' sum only where both plays are fitted
    assert set(out['parameters']['slipper.front.stiffness']) == {'value', 'ci95', 'nominal', 'unit'}
    assert {'nrmse', 'seconds', 'evaluations'} <= set(out['fit'])


def test_nan_and_inf_samples_are_named_and_left_out_of_the_fit(windy_bag):
    """A record with an inf and two NaN (a dropout, a saturated converter): the fit goes on
    without the window that holds them, and says what it left out."""
    from sled_ros.analysis.recorded import read_station
    from sled_ros.identify import WINDOW_S, identify
    from sled_ros.model import load_config
    nominal, _, bag = windy_bag
    records = {station: read_station(bag, station) for station in ('nose', 'payload')}
    t, accel = records['payload']
    accel = accel.copy()
    bad = int(np.searchsorted(t, 1.5))
    accel[bad, 1], accel[bad + 1:bad + 3, 1] = np.inf, np.nan
    records['payload'] = (t, accel)
    result = identify(records, load_config(nominal), fit=['slipper.front.stiffness'], workers=1)
    named = f'3 samples are NaN or inf (the first at {t[bad]:.3f} s, station payload)'
    assert any(named in warning for warning in result.warnings)
    assert not [w for w in result.windows if w <= t[bad] < w + WINDOW_S]


@pytest.fixture(scope='module')
def no_sled(windy_bag, tmp_path_factory):
    """A logger's recording that no sled made: the windy run's two stations as white noise of
    their own size (a CSV with `sled export`'s names, imported), identified against the run's
    nominal file."""
    from sled_ros.analysis.recorded import read_station
    nominal, _, bag = windy_bag
    tmp = tmp_path_factory.mktemp('no_sled')
    rng = np.random.default_rng(3)
    columns, names = [], ['t [s]']
    for station in ('nose', 'payload'):
        t, accel = read_station(bag, station)
        columns.append(rng.normal(0.0, accel.std(axis=0), accel.shape))
        names += [f'{station}.a{axis} [m/s^2]' for axis in 'xyz']
    recording = tmp / 'noise.csv'
    np.savetxt(recording, np.column_stack([t, *columns]), delimiter=',', header=','.join(names), comments='')
    api.import_recording(recording, tmp / 'noise')
    return sled('identify', tmp / 'noise', '--config', nominal, '--fit', 'slipper.front.stiffness', '--workers', '1')


def test_a_fit_that_does_not_explain_the_record_ends_with_status_1(no_sled):
    assert no_sled.returncode == 1, no_sled.stderr


def test_a_fit_that_does_not_explain_the_record_says_so_and_prints_no_estimates(no_sled):
    assert 'error: the fit does not explain the record' in no_sled.stderr
    assert not [line for line in no_sled.stdout.splitlines() if line.startswith('slipper.front.stiffness')]


@pytest.fixture(scope='module')
def one_parameter(windy_bag, tmp_path_factory):
    """An identification of one parameter (3 starts) with its plot: (result, progress calls)."""
    nominal, _, bag = windy_bag
    calls = []
    result = api.identify(bag, nominal, fit=['slipper.front.stiffness'], workers=1,
                          plot=tmp_path_factory.mktemp('plot') / 'identified.png',
                          progress=lambda *call: calls.append(call))
    return result, calls


def test_progress_ends_with_every_fit_of_its_round_done(one_parameter):
    done, total, _, _ = one_parameter[1][-1]
    assert done == total


def test_progress_names_the_rounds_in_order_from_the_first(one_parameter):
    rounds = [number for _, _, number, _ in one_parameter[1]]
    assert rounds[0] == 1 and rounds == sorted(rounds)


def test_a_rounds_total_is_known_from_its_first_report_on(one_parameter):
    """No total that grows once reached (10/14, 14/14, 15/18): each round's stays."""
    totals = {}
    for _, total, number, _ in one_parameter[1]:
        totals.setdefault(number, set()).add(total)
    assert all(len(seen) == 1 for seen in totals.values()), totals


def test_the_first_round_is_the_starts(one_parameter):
    assert {total for _, total, number, _ in one_parameter[1] if number == 1} == {3}


def test_the_plot_is_a_png(one_parameter):
    from pathlib import Path
    assert Path(one_parameter[0]['plot']).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('args, fragment', [
    (['--fit', 'slipper.play_innr'], 'slipper.play_innr'),
    (['--fit', 'instruments.stations'], 'instruments.stations'),
    (['--stations', 'tail'], 'no station tail'),
    (['--workers', '0'], 'workers'),
], ids=['an unknown parameter', 'a parameter that is not a number', 'a station the bag lacks', 'no workers'])
def test_bad_arguments_get_one_line_and_status_2(windy_bag, args, fragment):
    nominal, _, bag = windy_bag
    result = sled('identify', bag, '--config', nominal, *args)
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith('error:')
    assert fragment in result.stderr


def test_a_station_the_nominal_file_does_not_place_is_refused(windy_bag, tmp_path):
    _, _, bag = windy_bag
    nominal = config_file(tmp_path, {**STRAIGHT_WINDY, 'instruments.stations': ['nose']}, 'nose_only.yaml')
    result = sled('identify', bag, '--config', nominal)
    assert result.returncode == 2
    assert 'payload' in result.stderr


def test_a_bag_without_stations_is_refused(tmp_path):
    cfg = {**STRAIGHT_WINDY, 'instruments.stations': []}
    api.run(cfg, tmp_path / 'bare')
    result = sled('identify', tmp_path / 'bare', '--config', config_file(tmp_path, cfg))
    assert result.returncode == 2
    assert '/sled/imu' in result.stderr


def test_a_run_in_which_the_sled_does_not_move_is_too_little_to_fit(tmp_path):
    still = {**SENSORS, 'rail.amplitude': 0.0, 'profile.hold_s': 0.0}  # straight rails, no wind: nothing moves
    api.run(still, tmp_path / 'still')
    result = sled('identify', tmp_path / 'still', '--config', config_file(tmp_path, still))
    assert result.returncode == 2
    assert 'too little of the run' in result.stderr


@pytest.fixture(scope='module')
def window_model(windy_bag):
    """The fitted windows of the windy run, and its true parameters as theta."""
    from sled_ros.analysis.recorded import read_station
    from sled_ros.identify import model_of, problem_of
    nominal_file, true, bag = windy_bag
    nominal = runs.configuration(nominal_file)
    records = {s: read_station(bag, s) for s in true['instruments.stations']}
    model = model_of(problem_of(records, nominal, FIT))
    return model, np.log([true[name] / nominal[name] for name in FIT])


def _cost(model, theta, states):
    return float(np.sum(model.residual(model.unknowns(theta, states)) ** 2))


def test_windows_states_fitted_again_are_never_worse_than_those_given(window_model):
    model, theta = window_model
    poor = model.fit_states(theta) + np.array([2e-3, 0.0, 0.0, 0.0])  # every window 2 mm aside
    assert _cost(model, theta, model.fit_states(theta, poor)) <= _cost(model, theta, poor)


def test_windows_states_fitted_again_from_poor_ones_are_as_good_as_from_the_runs_start(window_model):
    model, theta = window_model
    chained = model.fit_states(theta)
    poor = chained + np.array([2e-3, 0.0, 0.0, 0.0])
    assert _cost(model, theta, model.fit_states(theta, poor)) <= 1.001 * _cost(model, theta, chained)


def test_a_start_that_wanders_past_a_plays_range_is_held_at_its_edge(window_model):
    """A play of 1e10 m, where a start on rails it cannot explain may wander (no gap closes: the
    cost is flat), is the play at its range's end (0.05 m), not an invalid configuration."""
    model, theta = window_model
    states = model.fit_states(theta)
    wandered, edge = theta.copy(), theta.copy()
    wandered[0] = theta[0] + 30.0
    edge[0] = np.log(0.05 / model.nominal[0])
    assert _cost(model, wandered, states) == _cost(model, edge, states)


def _line_fit(rng, windows, rows, offset_sd):
    """A least-squares fit's Jacobian and residual for a line through noise of sd 1 plus an
    offset shared by each window's rows (sd offset_sd): the residuals are correlated within
    windows when offset_sd > 0."""
    t = np.linspace(-1, 1, windows * rows)
    jac = np.column_stack([np.ones_like(t), t])
    error = rng.normal(0, 1, t.size) + np.repeat(rng.normal(0, offset_sd, windows), rows)
    residual = error - jac @ np.linalg.lstsq(jac, error, rcond=None)[0]  # what the fit leaves
    return {'jac': jac, 'residual': residual}


def test_the_window_clustered_covariance_agrees_with_the_curvatures_for_independent_noise():
    from sled_ros.identify import covariances
    curvature, clustered = covariances(_line_fit(np.random.default_rng(3), 400, 20, 0.0), 1.0, 400)
    assert np.sqrt(clustered[0, 0] / curvature[0, 0]) == pytest.approx(1.0, abs=0.15)


def test_the_window_clustered_covariance_is_wider_where_windows_share_an_error():
    """The mean of 20 rows that share an offset of sd 1 varies sqrt(21) times as much."""
    from sled_ros.identify import covariances
    curvature, clustered = covariances(_line_fit(np.random.default_rng(3), 400, 20, 1.0), 1.0, 400)
    assert np.sqrt(clustered[0, 0] / curvature[0, 0]) == pytest.approx(np.sqrt(21), rel=0.2)


def test_the_windows_are_consecutive_and_inside_the_record():
    from sled_ros.identify import choose_windows
    rng = np.random.default_rng(1)
    measured = rng.normal(0, 0.3, (5000, 2))
    measured[2000:2600] += 5 * np.sin(np.arange(600) / 5)[:, None]  # motion from 2 s to 2.6 s at 1 kHz
    starts = choose_windows(measured, 100)
    assert starts == list(range(2000, 2600, 100))


# ---- in the node suite ----------------------------------------------------------------------
def test_the_analyzer_identifies_a_finished_run_on_sled_identification(ros):
    from sled_ros.nodes.analyzer import AnalyzerNode
    from sled_ros.nodes.params import ParamsNode
    from sled_ros.nodes.simulator import SimulatorNode
    from sled_ros.telemetry import topics
    ros.start(ParamsNode, **{k: v for k, v in STRAIGHT_WINDY.items()})
    analyzer = ros.start(AnalyzerNode, identify=True)
    ros.start(SimulatorNode, time_scale=0.0, min_station_subscribers=1)
    ros.wait_for(lambda: analyzer.identification is not None, 300, 'the identification')
    late = ros.probe(topics.IDENTIFICATION)
    (array,) = late.wait_for_messages(topics.IDENTIFICATION, 1)
    names = {status.name for status in array.status}
    assert names == {*FIT, 'play_inner + play_outer', 'identification'}  # the parameters, the plays' sum, the fit
