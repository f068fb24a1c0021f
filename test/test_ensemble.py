"""Ensembles: perturbed runs of one configuration, their statistics with intervals that cover,
converging with the step, reproducible and resumable; bad input refused with nothing on disk."""

import json
import math
import signal

import numpy as np
import pytest
from scipy.stats import norm

from helpers import REFERENCE, SHORT, config_file, sled, start_sled
from sled_ros.analysis.distribution import describe
from sled_ros.ensembles import distribution
from sled_ros.perturbations import Together, members, parse_vary
from sled_ros.model.parameters import ConfigError, defaults, resolve
from sled_ros.model.parameter_files import load_config
from sled_ros.model.simulation import Simulation
from test_sweep import end_processes, wait_for

# a linear sled: no contact (the plays far wider than the motion), straight rails, no steady
# wind; a 1-cosine gust whose amplitude is drawn: the yaw's peak is |amplitude| x a gain
LINEAR = {'slipper.play_inner': 0.05, 'slipper.play_outer': 0.05, 'rail.amplitude': 0.0,
          'rail.vertical_amplitude': 0.0, 'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 1.0,
          'wind.gust.start': 0.1, 'wind.gust.duration': 0.3, 'ensemble.offset': 0.0, 'ensemble.play_tolerance': 0.0}
GUST_SD = 10.0  # N


def yaw_peak(cfg, amplitude):
    return np.abs(Simulation({**cfg, 'wind.gust.amplitude': amplitude}, model='lateral').run_channels(('psi',))['psi']).max()


@pytest.fixture(scope='module')
def linear():
    return resolve(LINEAR)


def test_the_linear_sleds_yaw_peak_is_its_gust_amplitude_times_a_gain(linear):
    assert yaw_peak(linear, 2 * GUST_SD) == pytest.approx(2 * yaw_peak(linear, GUST_SD), rel=1e-9)


def test_the_ensembles_rows_are_the_known_distribution(tmp_path, linear):
    path = config_file(tmp_path, LINEAR)
    out = tmp_path / 'e'
    result = sled('ensemble', '--config', path, '-n', 12, '--model', 'lateral', '--out', out, '--workers', 1,
                  '--vary', f'wind.gust.amplitude=normal:0:{GUST_SD}', '--json')
    assert result.returncode == 0, result.stderr
    gain = yaw_peak(linear, 1.0)
    import csv
    with (out / 'runs.csv').open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 12
    for row in rows:
        assert float(row['yaw.peak']) == pytest.approx(gain * abs(float(row['wind.gust.amplitude'])), rel=1e-9)


def test_the_95_percent_intervals_hold_the_true_p95_in_at_least_90_percent_of_50_repetitions(linear):
    gain = yaw_peak(linear, 1.0)
    true_p95 = gain * GUST_SD * norm.ppf(0.975)  # |N(0, sd)|: half-normal
    held = 0
    for seed in range(50):
        peaks = gain * np.abs(np.random.default_rng(seed).normal(0.0, GUST_SD, 200))
        lo, hi = describe(peaks, seed=seed)['p95']['ci95']
        held += lo <= true_p95 <= hi
    assert held >= 45


def test_the_means_interval_holds_the_true_mean_in_at_least_90_percent_of_50_repetitions():
    held = 0
    for seed in range(50):
        lo, hi = describe(np.random.default_rng(seed).exponential(2.0, 100), seed=seed)['mean']['ci95']
        held += lo <= 2.0 <= hi
    assert held >= 45


def close_within(a, b, name, other=None):
    """|a.name - b.(other or name)| within two combined standard errors (from the intervals)."""
    other = other or name
    se = [(s[f'{n}_ci95'][1] - s[f'{n}_ci95'][0]) / (2 * 1.959964) for s, n in ((a, name), (b, other))]
    return abs(a[name] - b[other]) <= 2 * math.hypot(*se)


@pytest.fixture(scope='module')
def two_steps():
    short = resolve({**load_config(REFERENCE), **SHORT, 'profile.hold_s': 4.0})
    return [distribution(resolve({**short, 'integration.step': step}), 64, 'lateral', 1000.0, seed=3)
            ['channels']['front_beam']['peak'] for step in (1e-3, 2.5e-4)]


@pytest.mark.parametrize('statistic', ['mean', 'p50'])
def test_ensemble_statistics_converge_with_the_step(two_steps, statistic):
    coarse, fine = two_steps
    assert close_within(coarse, fine, statistic)


def test_the_convergence_check_fails_on_a_wrong_statistic(two_steps):
    coarse, fine = two_steps
    assert not close_within(coarse, fine, 'p50', other='p95')


def test_run_i_draws_the_same_whatever_the_ensembles_size(linear):
    assert members(linear, 10, seed=4)[3:] == members(linear, 10, seed=4, first=3)
    assert members(linear, 5, seed=4) == members(linear, 10, seed=4)[:5]


def test_the_default_model_keeps_the_offset_in_the_play_and_draws_rails():
    cfg = resolve()
    drawn = members(cfg, 200, seed=0)
    play = min(cfg['slipper.play_inner'], cfg['slipper.play_outer'])
    assert max(abs(m['initial.y']) for m in drawn) <= play
    assert len({m['rail.seed'] for m in drawn}) == 200
    plays = np.array([m['slipper.play_inner'] for m in drawn]) / cfg['slipper.play_inner'] - 1
    assert np.std(plays) == pytest.approx(cfg['ensemble.play_tolerance'], rel=0.2)


@pytest.fixture(scope='module')
def short_config(tmp_path_factory):
    return config_file(tmp_path_factory.mktemp('ens'), SHORT)


ARGS = ('-n', 120, '--model', 'lateral', '--seed', 7)


@pytest.fixture(scope='module')
def whole(short_config, tmp_path_factory):
    out = tmp_path_factory.mktemp('whole') / 'e'
    result = sled('ensemble', '--config', short_config, *ARGS, '--out', out, '--json', '--plot', out.parent / 'e.png')
    assert result.returncode == 0, result.stderr
    return out, json.loads(result.stdout)


def test_the_same_seed_gives_the_same_csv(short_config, whole, tmp_path):
    out, _ = whole
    again = sled('ensemble', '--config', short_config, *ARGS, '--out', tmp_path / 'e', '--workers', 1)
    assert again.returncode == 0, again.stderr
    assert (tmp_path / 'e' / 'runs.csv').read_bytes() == (out / 'runs.csv').read_bytes()
    assert (tmp_path / 'e' / 'runs.envelope.f4').read_bytes() == (out / 'runs.envelope.f4').read_bytes()


def test_the_summary_and_the_plot_are_written(whole):
    out, result = whole
    assert json.loads((out / 'summary.json').read_text())['channels'] == result['channels']
    assert (out.parent / 'e.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    peak = result['channels']['front_beam']['peak']
    assert peak['p50_ci95'][0] <= peak['p50'] <= peak['p50_ci95'][1]
    assert peak['p95_runs_needed'] >= 0


def test_an_interrupted_ensemble_resumes_to_the_uninterrupted_csv(short_config, whole, tmp_path):
    out = tmp_path / 'e'
    csv_path = out / 'runs.csv'

    def rows():
        return max(0, len(csv_path.read_bytes().splitlines()) - 1) if csv_path.exists() else 0
    job = start_sled('ensemble', '--config', short_config, *ARGS, '--out', out, '--workers', 2)
    try:
        wait_for(lambda: rows() >= 1 or job.poll() is not None, 120, 'the first row')
        job.send_signal(signal.SIGSTOP)  # no more rows: the Ctrl-C comes mid-ensemble, whatever the speed
        assert rows() < 120, 'the ensemble was over before it could be interrupted'
        job.send_signal(signal.SIGINT)
        job.send_signal(signal.SIGCONT)
        _, stderr = job.communicate(timeout=60)
    finally:
        end_processes(job)
    assert job.returncode == 130, stderr
    assert '--resume' in stderr, stderr
    again = sled('ensemble', '--config', short_config, *ARGS, '--out', out, '--resume')
    assert again.returncode == 0, again.stderr
    assert csv_path.read_bytes() == (whole[0] / 'runs.csv').read_bytes()
    assert (out / 'runs.envelope.f4').read_bytes() == (whole[0] / 'runs.envelope.f4').read_bytes()


def test_until_p95_stops_once_every_p95_is_within_the_asked_width_or_at_n(short_config, tmp_path):
    result = sled('ensemble', '--config', short_config, '-n', 200, '--model', 'lateral', '--until-p95', '30%',
                  '--out', tmp_path / 'e', '--json')
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert 32 <= summary['runs'] <= 200
    widest = max((c['peak']['p95_ci95'][1] - c['peak']['p95_ci95'][0]) / 2 / c['peak']['p95']
                 for c in summary['channels'].values() if c['peak']['p95'])
    assert widest <= 0.3 or summary['runs'] == 200


@pytest.mark.parametrize('args, fragment', [
    (['-n', 10, '--vary', 'slipper.play_inner=normal:0.0005:0.0002'], 'outside its range'),
    (['-n', 10, '--vary', 'slipper.play_inner=uniform:-0.001:0.001'], 'outside its range'),
    (['-n', 0], '1 to 100000'),
    (['-n', 1000000000], '1 to 100000'),
    (['-n', 10, '--vary', 'slipper.nothing=normal:1:0.1'], "unknown parameter 'slipper.nothing'"),
    (['-n', 10, '--vary', 'wind.force=gamma:1:1'], "unknown distribution 'gamma'"),
    (['-n', 10, '--vary', 'wind.force=normal:0:-1'], 'at least 0'),
    (['-n', 10, '--scheduler', 'nowhere:8786'], 'expected a Dask address'),
    (['-n', 10, '--scheduler', 'tcp://127.0.0.1:9'], 'cannot connect'),
    (['-n', 10, '--until-p95', 'lots'], 'expected a percentage'),
    (['-n', 10, '--until-p95', '150%'], 'a fraction between 0 and 1'),
])
def test_bad_input_is_one_line_status_2_and_nothing_on_disk(short_config, tmp_path, args, fragment):
    result = sled('ensemble', '--config', short_config, *args, '--out', tmp_path / 'out' / 'e', cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert fragment in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_an_existing_folder_is_never_overwritten(short_config, whole):
    out, _ = whole
    before = (out / 'runs.csv').read_bytes()
    result = sled('ensemble', '--config', short_config, *ARGS, '--out', out)
    assert result.returncode == 2
    assert 'exists already' in result.stderr
    assert (out / 'runs.csv').read_bytes() == before


def test_a_lognormal_is_positive_and_has_the_stated_median():
    vary = parse_vary('slipper.front.stiffness=lognormal:1e6:0.1')
    values = [vary.draw(np.random.default_rng([0, i])) for i in range(2000)]
    assert min(values) > 0
    assert np.median(values) == pytest.approx(1e6, rel=0.02)


def test_parameters_drawn_together_have_their_means_deviations_and_correlation():
    """2000 draws: each mean within 4 standard errors, each deviation within 5 %, the correlation
    within 0.05 (its standard error is (1 - r^2) / sqrt(2000), 0.01 at most)."""
    r = np.array([[1.0, -0.8, 0.3], [-0.8, 1.0, 0.0], [0.3, 0.0, 1.0]])
    varies = tuple(parse_vary(t) for t in ('slipper.front.stiffness=normal:1.5e6:1e4', 'slipper.rear.stiffness=normal:'
                                           '3e6:3e4', 'lateral.mass=normal:508:5'))
    together = Together(varies, np.linalg.cholesky(r))
    drawn = np.array([[case[v.name] for v in varies] for case in members(defaults(), 2000, 0, varies, together=together)])
    assert np.all(np.abs(drawn.mean(axis=0) - [1.5e6, 3e6, 508]) < 4 * np.array([1e4, 3e4, 5]) / np.sqrt(2000))
    assert drawn.std(axis=0) == pytest.approx([1e4, 3e4, 5], rel=0.05)
    assert np.abs(np.corrcoef(drawn.T) - r).max() < 0.05


def test_a_string_parameter_cannot_be_drawn():
    with pytest.raises(ConfigError, match='not a number parameter'):
        parse_vary('rail.file=normal:0:1')


def test_runs_of_other_lengths_keep_one_envelope_record_size(short_config, tmp_path):
    out = tmp_path / 'e'
    result = sled('ensemble', '--config', short_config, '-n', 6, '--model', 'lateral', '--workers', 1, '--out', out,
                  '--vary', 'profile.hold_s=uniform:1:3', '--plot', tmp_path / 'e.png')
    assert result.returncode == 0, result.stderr
    bins = int(resolve(SHORT)['profile.hold_s'] / 0.2) + 1  # the base profile's, at 0.2 s a bin
    assert (out / 'runs.envelope.f4').stat().st_size == 6 * 2 * bins * 4  # 6 runs x 2 beams x bins, float32
