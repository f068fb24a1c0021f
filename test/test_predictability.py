"""Each run's predictability: the finite-time Lyapunov exponent and horizon of its twin run,
against a regular run, a chaotic one and an estimate written here (not the project's)."""

import json

import numpy as np
import pytest
import yaml

from helpers import REFERENCE, sled
from sled_ros.model.parameters import resolve
from sled_ros.model.parameter_files import load_config
from sled_ros.model.predictability import Predictability, from_separation, predictability
from sled_ros.model.simulation import Simulation

# the case of docs/model.md: the wind's centre of pressure 1.5 m ahead, 0.8 mm play, 2 kN, 500 m/s
X_CP = {'wind.force': 2000.0, 'wind.x_cp': 1.5, 'slipper.play_inner': 0.8e-3, 'slipper.play_outer': 0.8e-3,
        'profile.u0': 500.0, 'profile.u_max': 500.0, 'profile.hold_s': 6.0}
# regular: a steady wind at the c.g. on straight rails, the reference profile (a limit cycle)
REGULAR = {'wind.force': 2000.0, 'rail.amplitude': 0.0, 'rail.vertical_amplitude': 0.0}


@pytest.fixture(scope='module')
def reference():
    return load_config(REFERENCE)


def test_a_regular_run_is_predictable_over_the_whole_run(reference):
    p = predictability(resolve({**reference, **REGULAR}), 'both', 1000.0)
    assert p.lyapunov_per_s <= 0.5
    assert p.horizon_s == p.duration_s
    assert not p.beyond_horizon


def independent_exponent(cfg, change_m=1e-12):
    """The growth rate of |d psi| between two runs whose initial y differs by change_m: the slope
    of the log of its 0.1-s maxima, from the start until it reaches 1e-4 of the yaw's peak."""
    a = Simulation(cfg, model='lateral').run_channels(('psi',))['psi']
    b = Simulation({**cfg, 'initial.y': cfg['initial.y'] + change_m}, model='lateral').run_channels(('psi',))['psi']
    relative = np.abs(a - b) / np.abs(a).max()
    maxima = relative[:len(relative) // 100 * 100].reshape(-1, 100).max(axis=1)
    t = np.arange(len(maxima)) * 0.1 + 0.05
    grown = np.flatnonzero(maxima > 1e-4)[0]
    keep = maxima[:grown] > 0
    return np.polyfit(t[:grown][keep], np.log(maxima[:grown][keep]), 1)[0]


def test_the_x_cp_case_is_chaotic_at_the_rate_an_independent_twin_gives(reference):
    cfg = resolve({**reference, **X_CP})
    p = predictability(cfg, 'lateral', 1000.0)
    assert p.lyapunov_per_s == pytest.approx(independent_exponent(cfg), rel=0.3)
    assert p.beyond_horizon


def test_the_horizon_is_where_the_separation_first_passes_a_thousandth():
    d = np.full(1001, 1e-9)
    d[400:] = 2e-3  # passes 1e-3 at sample 400
    p = from_separation(d, 100.0)
    assert p.horizon_s == 4.0
    assert p.lyapunov_per_s == pytest.approx(np.log(2e-3 / 1e-9) / 4.0)


def test_a_separation_that_shrinks_has_a_negative_exponent():
    d = 1e-9 * np.exp(-np.arange(1001) / 100.0)
    p = from_separation(d, 100.0)
    assert p.lyapunov_per_s == pytest.approx(-0.99, rel=1e-6)  # d at T - ENVELOPE_S, the window's largest
    assert p.horizon_s == p.duration_s


def test_sled_run_reports_it_and_writes_it_into_the_bag(tmp_path):
    result = sled('run', '--config', REFERENCE, '--out', tmp_path / 'b', '--json')
    assert result.returncode == 0, result.stderr
    reported = json.loads(result.stdout)['predictability']
    meta = yaml.safe_load((tmp_path / 'b' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert json.loads(meta['custom_data']['sled_ros.predictability']) == reported
    assert reported['beyond_horizon'] is True  # the reference run is chaotic (docs/model.md)
    analysed = sled('analyze', tmp_path / 'b')
    assert f'horizon {reported["horizon_s"]:.2f} s of the run' in analysed.stdout


def test_as_dict_says_whether_the_run_outlasts_its_horizon():
    assert Predictability(1.0, 2.0, 3.0).as_dict()['beyond_horizon'] is True
    assert Predictability(0.0, 3.0, 3.0).as_dict()['beyond_horizon'] is False
