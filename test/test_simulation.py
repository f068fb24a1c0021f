"""A run as the nodes and commands drive it: blocks, live changes, limits, divergence."""

import numpy as np
import pytest

from sled_ros.model import Simulation, Status, resolve
from sled_ros.model.dynamics import CHANNELS
from sled_ros.model.units import LB_PER_FT

# The 1961 table's unstable case: the soft block (k_F + k_R = 6e3 lb/ft) under the full thrust
# of the acceleration phase, T* = 18074 lb at 1500 ft/s (A0 < 0). The reference profile takes
# the sled through it.
UNSTABLE = {'slipper.front.stiffness': 2e3 * LB_PER_FT, 'slipper.rear.stiffness': 4e3 * LB_PER_FT,
            'slipper.play_inner': 0.0, 'slipper.play_outer': 0.0, 'aero.c_y_beta': 1.0}


def test_blocks_join_into_the_whole_run():
    whole = Simulation(model='both').run()
    sim = Simulation(model='both')
    parts = [sim.advance(n).data for n in (1, 999, 5000, 30000)]
    assert np.array_equal(np.concatenate(parts), whole.data)
    assert sim.status == Status.FINISHED
    assert sim.done
    assert len(whole) == sim.n_samples == 27433


def test_samples_are_stamped_t0_plus_k_over_rate():
    sim = Simulation(model='lateral', rate_hz=250.0)
    block = sim.advance(1000)
    assert block['t'] == pytest.approx(np.arange(1000) / 250.0)
    assert list(sim.stamp_ns([0, 1, 999])) == [0, 4_000_000, 3_996_000_000]


def test_unstable_configuration_stops_with_a_reason_and_nothing_non_finite():
    sim = Simulation(UNSTABLE, model='lateral')
    block = sim.run()
    assert sim.status == Status.DIVERGED
    assert 'limits.max_angle' in sim.reason or 'limits.max_displacement' in sim.reason
    assert block['phase'][-1] == 0
    assert block['u'][-1] > 1400 * 0.3048  # late in the burn
    assert 0 < len(block) < sim.n_samples
    assert np.isfinite(block.data).all()
    assert sim.advance(10).data.shape == (0, len(CHANNELS))  # a stopped run stays stopped


def test_leaving_the_small_angle_regime_is_flagged_not_hidden():
    gust = {'rail.amplitude': 0.0, 'wind.gust.amplitude': 3e5, 'wind.gust.start': 8.0, 'wind.gust.duration': 0.5,
            'slipper.play_inner': 0.02, 'slipper.play_outer': 0.02}
    sim = Simulation(gust, model='lateral')
    block = sim.run()
    assert sim.status == Status.FINISHED
    flagged = block['small_angle'] > 0
    assert flagged.any()
    assert not flagged.all()
    assert np.all(np.abs(block['psi'][flagged]) > sim.cfg['limits.small_angle'])


def test_a_live_play_change_applies_at_the_next_step_and_the_state_carries_on():
    base = Simulation(model='lateral')
    changed = Simulation(model='lateral')
    a1, b1 = base.advance(5000), changed.advance(5000)
    deferred = changed.set_parameters({'slipper.play_inner': 1.5e-3, 'slipper.play_outer': 1.5e-3,
                                       'rail.seed': 3})
    assert deferred == ['rail.seed']  # the rail stays as it is until the next run
    a2, b2 = base.advance(3000), changed.advance(3000)
    assert np.array_equal(a1.data, b1.data)
    assert b2['y'][0] == a2['y'][0]  # no jump: the state carries on
    assert not np.allclose(a2['s_front'], b2['s_front'])
    assert changed.cfg['slipper.play_inner'] == 1.5e-3


def test_invalid_live_changes_are_refused_and_change_nothing():
    sim = Simulation(model='lateral')
    sim.advance(100)
    before = dict(sim.cfg)
    with pytest.raises(ValueError, match='not a finite number'):
        sim.set_parameters({'slipper.play_inner': float('nan')})
    with pytest.raises(ValueError, match='u_max'):
        sim.set_parameters({'profile.u_max': 10.0})
    with pytest.raises(ValueError, match='unknown parameter'):
        sim.set_parameters({'slipper.front.play': 1e-3, 'slipper.play_inner': 1e-3})
    assert sim.cfg == before


def test_model_selection_leaves_the_other_model_silent():
    lateral = Simulation(model='lateral').run()
    vertical = Simulation(model='vertical').run()
    assert np.abs(lateral['contact1']).max() == 0
    assert np.abs(lateral['s_front']).max() > 0
    assert np.abs(vertical['s_front']).max() == 0
    assert np.abs(vertical['contact1']).max() > 0
    both = Simulation(model='both').run()
    assert np.array_equal(both['s_front'], lateral['s_front'])
    assert np.array_equal(both['contact1'], vertical['contact1'])


@pytest.mark.parametrize('kwargs, fragment', [
    ({'model': 'sideways'}, 'model must be'), ({'rate_hz': 0.0}, 'rate_hz'), ({'rate_hz': float('nan')}, 'rate_hz')])
def test_bad_run_settings(kwargs, fragment):
    with pytest.raises(ValueError, match=fragment):
        Simulation(**kwargs)


def test_a_gust_is_one_minus_cosine():
    """Without air (rho 0) and clear of the slippers (a 5-cm play), the side force is the wind
    alone: m ydd = W(t), W = A (1 - cos(2 pi (t - t0) / T)) / 2 from t0 to t0 + T, else 0."""
    cfg = resolve({'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 2.0, 'aero.rho': 0.0,
                   'rail.amplitude': 0.0, 'rail.vertical_amplitude': 0.0, 'slipper.play_inner': 0.05,
                   'slipper.play_outer': 0.05, 'wind.gust.amplitude': 10.0, 'wind.gust.start': 0.5,
                   'wind.gust.duration': 1.0})
    data = Simulation(cfg, model='lateral').run_channels(('t', 'y_accel', 's_front', 's_rear'))
    assert not np.any(data['s_front'])  # no slipper touched
    assert not np.any(data['s_rear'])
    t = data['t']
    tau = t - 0.5
    wind = np.where((tau >= 0) & (tau <= 1.0), 10.0 * 0.5 * (1 - np.cos(2 * np.pi * tau / 1.0)), 0.0)
    assert data['y_accel'] * cfg['lateral.mass'] == pytest.approx(wind, abs=1e-9)
