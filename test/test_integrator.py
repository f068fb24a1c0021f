"""The integrated time response: against the linear theory, an independent integrator,
conservation laws and the symmetries of the model (docs/model.md part A and B).

Two regimes appear below. With straight rails and a steady side wind (the paper's own
disturbance: its analog computer's drift "can be interpreted as a moderate side wind") the
motion settles into a regular limit cycle and everything converges. With rough rails or a
free initial offset the impacting motion is chaotic (see test_rough_rails_make_the_motion_chaotic):
trajectories then agree only until rounding-level differences have grown, so those cases
are compared over short windows.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from sled_ros.analysis import srs_kernel
from sled_ros.analysis.srs import shock_response_spectrum
from sled_ros.analysis.linear import lateral_analysis
from sled_ros.analysis.spectrum import dominant_frequency
from sled_ros.model import Simulation, ahead_of_time, dynamics
from sled_ros.model.dynamics import (P_VL1, P_VL2, reference_lateral_rhs, vertical_matrices,
                                     vertical_state_space)
from sled_ros.model.parameters import defaults
from sled_ros.model.units import FT, LB_PER_FT

STRAIGHT = {'rail.amplitude': 0.0, 'rail.vertical_amplitude': 0.0}
WIND = dict(STRAIGHT, **{'wind.force': 2000.0})  # the regular regime


def run(overrides, model='lateral', rate_hz=1000.0):
    sim = Simulation(overrides, model=model, rate_hz=rate_hz)
    return sim, sim.run()


def fixed(step):
    """Fixed steps of `step`, no error control."""
    return {'integration.rtol': 0.0, 'integration.step': step}


def relative_error(block, reference, channel):
    return np.abs(block[channel] - reference[channel]).max() / np.abs(reference[channel]).max()


def prony(signals, dt, order=4):
    """Poles s of a linear system from its free response (linear prediction, least squares)."""
    rows, rhs = [], []
    for x in signals:
        x = x / np.abs(x).max()
        for k in range(len(x) - order):
            rows.append(x[k:k + order][::-1])
            rhs.append(-x[k + order])
    coeffs, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    return np.log(np.roots(np.concatenate(([1.0], coeffs))).astype(complex)) / dt


@pytest.mark.parametrize('k_total_lb_ft', [6e5, 6e4, 6e3])
def test_zero_play_response_matches_the_linear_quartic(k_total_lb_ft):
    speed = 1000 * FT
    k_front = k_total_lb_ft / 3 * LB_PER_FT
    cfg = dict(STRAIGHT, **{
        'aero.c_y_beta': 1.0, 'slipper.front.stiffness': k_front, 'slipper.rear.stiffness': 2 * k_front,
        'slipper.play_inner': 0.0, 'slipper.play_outer': 0.0,
        'profile.u0': speed, 'profile.u_max': speed, 'profile.hold_s': 4.0,
        'initial.y': 1e-4, 'initial.psi': 1e-4})
    sim, block = run(cfg)
    poles = sorted((s for s in prony([block['y'], block['psi']], 1 / sim.rate_hz) if s.imag > 0), key=lambda s: -s.imag)
    predicted = lateral_analysis(sim.cfg, speed).modes  # thrust surplus = drag at constant speed
    assert len(poles) == 2
    for pole, mode in zip(poles, predicted):
        assert pole.imag / (2 * np.pi) == pytest.approx(mode.frequency_hz, abs=0.05)
        assert pole.real == pytest.approx(mode.damping_per_s, rel=0.02)


def _features(block):
    return {'dominant_front_hz': dominant_frequency(block['s_front'], 1000.0),
            'dominant_rear_hz': dominant_frequency(block['s_rear'], 1000.0),
            **{f'peak_{c}': np.abs(block[c]).max() for c in ('s1', 's2', 's3', 's4', 's_front', 's_rear')},
            'peak_contact1': np.abs(block['contact1']).max()}


def test_halving_the_step_changes_frequencies_and_peak_forces_by_less_than_half_a_percent():
    cfg = dict(WIND, **{'rail.vertical_amplitude': 1.27e-4})  # the vertical model rides rough rail
    step, vstep = defaults()['integration.step'], defaults()['integration.vertical_step']
    _, coarse = run(cfg, model='both')
    _, fine = run(dict(cfg, **{'integration.step': step / 2, 'integration.vertical_step': vstep / 2}), model='both')
    a, b = _features(coarse), _features(fine)
    assert np.abs(coarse['s_front']).max() > 1000  # the slippers do hit the rails
    for key in a:
        assert a[key] == pytest.approx(b[key], rel=0.005), key


def _contact_edges(block, i):
    return np.nonzero(np.diff((block[f's{i}'] != 0).astype(int)))[0]


def test_contact_changes_do_not_chatter():
    sim_a, coarse = run(WIND)
    sim_b, fine = run(dict(WIND, **{'integration.step': defaults()['integration.step'] / 2}))
    seen = 0
    for i in range(1, 5):  # the same contacts, to the sample (a change may fall either side of one)
        a, b = _contact_edges(coarse, i), _contact_edges(fine, i)
        assert len(a) == len(b)
        assert np.abs(a - b).max() <= 1
        seen += len(a)
    assert seen > 100
    # the integrator located exactly the changes the samples show: no flip-flopping
    assert sim_a.contact_changes == sim_b.contact_changes == seen
    dwell = np.concatenate([np.diff(_contact_edges(coarse, i)) for i in range(1, 5)])
    assert dwell.min() >= 2  # samples (ms)


def _energy_drift(step):
    cfg = dict(STRAIGHT, **{'aero.rho': 0.0, 'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 5.0,
                            'initial.y': 2e-3, 'initial.psi': 1e-3, **fixed(step)})
    sim, b = run(cfg)
    c = sim.cfg
    k = np.array([c['slipper.front.stiffness']] * 2 + [c['slipper.rear.stiffness']] * 2)
    p_in, p_out = c['slipper.play_inner'], c['slipper.play_outer']
    e = np.stack([b[f'e{i}'] for i in range(1, 5)])
    dz = np.where(e > p_out, e - p_out, np.where(e < -p_in, e + p_in, 0.0))
    energy = (0.5 * c['lateral.mass'] * b['y_rate']**2 + 0.5 * c['lateral.inertia_z'] * b['psi_rate']**2
              + 0.5 * (k[:, None] * dz**2).sum(axis=0))
    assert sim.contact_changes > 100
    return np.abs(energy - energy[0]).max() / energy[0]


def test_energy_is_conserved_without_aerodynamics_and_thrust():
    """The contact forces are conservative: only the integrator's own small dissipation
    remains, and at fixed steps it falls with the fourth power of the step or faster over a
    fixed time, contacts and all."""
    step = defaults()['integration.step']
    drift, finer = _energy_drift(step), _energy_drift(step / 2)
    assert drift < 1e-4  # over 5 s and hundreds of impacts
    assert finer < drift / 16


def test_integrator_keeps_fourth_order_with_contacts():
    cfg = dict(WIND, **{'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 1.0})
    sim = Simulation(cfg, model='lateral')
    t = sim.run()['t']
    ref = solve_ivp(reference_lateral_rhs(sim), (0.0, t[-1]), [0.0] * 4, method='DOP853',
                    rtol=1e-13, atol=1e-16, t_eval=t)
    errors = []
    for step in (1e-3, 5e-4, 2.5e-4):
        s, b = run(dict(cfg, **fixed(step)))
        assert s.contact_changes > 100
        errors.append(np.abs(b['y'] - ref.y[0]).max() / np.abs(ref.y[0]).max())
    assert errors[0] < 1e-3
    assert errors[0] / errors[1] > 10
    assert errors[1] / errors[2] > 10  # 16 for fourth order


@settings(max_examples=6, deadline=None)
@given(factor=st.floats(0.25, 4.0))
def test_response_scales_with_play_offsets_and_wind(factor):
    base = dict(WIND, **{'wind.force': 500.0, 'initial.y': 2e-4, 'initial.psi': 1e-4})
    play = defaults()['slipper.play_inner']
    scaled = dict(base, **{'slipper.play_inner': play * factor, 'slipper.play_outer': play * factor,
                           'wind.force': 500.0 * factor, 'initial.y': 2e-4 * factor, 'initial.psi': 1e-4 * factor})
    _, a = run(base)
    _, b = run(scaled)
    for channel in ('s_front', 's_rear', 'y', 'psi'):
        # exact but for the (D/2)(1 - cos psi) bow of the beams: ~1e-4 of the response
        assert np.abs(b[channel] - factor * a[channel]).max() < 1e-3 * factor * np.abs(a[channel]).max()
    assert dominant_frequency(a['s_front'], 1000.0) == pytest.approx(dominant_frequency(b['s_front'], 1000.0), rel=1e-3)


def test_rough_rail_response_scales_until_chaos_sets_in():
    play, amp = defaults()['slipper.play_inner'], defaults()['rail.amplitude']
    _, a = run({})
    _, b = run({'slipper.play_inner': 2 * play, 'slipper.play_outer': 2 * play, 'rail.amplitude': 2 * amp})
    first_contact = a['t'][np.argmax(a['s_front'] != 0)]
    window = a['t'] <= first_contact + 0.3
    assert np.abs(b['s_front'][window] - 2 * a['s_front'][window]).max() < 1e-4 * 2 * np.abs(a['s_front'][window]).max()


def _rail_files(tmp_path):
    sim = Simulation({}, model='lateral')
    r = sim.rail
    x = r.x0 + r.dx * np.arange(len(r.left))
    header = 'x,left,right,vertical'
    np.savetxt(tmp_path / 'rail.csv', np.c_[x, r.left, r.right, r.vertical], delimiter=',', header=header, comments='')
    np.savetxt(tmp_path / 'mirror.csv', np.c_[x, -r.right, -r.left, r.vertical], delimiter=',', header=header, comments='')
    return tmp_path / 'rail.csv', tmp_path / 'mirror.csv'


def test_mirror_image_run_mirrors_every_channel(tmp_path):
    rail, mirror = _rail_files(tmp_path)
    _, a = run({'rail.file': str(rail), 'slipper.play_inner': 6e-4, 'slipper.play_outer': 9e-4,
                'initial.y': 1e-4, 'initial.psi': -2e-4, 'wind.force': 3000.0, 'wind.x_cp': 0.4})
    # mirrored: y -> -y, left and right rails swapped and negated; the plays stay as they are
    # (inner is toward the track centre on both rails: docs/model.md A)
    _, b = run({'rail.file': str(mirror), 'slipper.play_inner': 6e-4, 'slipper.play_outer': 9e-4,
                'initial.y': -1e-4, 'initial.psi': 2e-4, 'wind.force': -3000.0, 'wind.x_cp': 0.4})
    # rough rails: chaotic later (the module docstring). The mirrored run sums the slippers' moments
    # in another order: rounding-level apart (3e-12 of the peak at 1.5 s) until a grazing contact
    # near 1.6 s goes the other way in one step
    window = a['t'] <= 1.5
    assert np.abs(a['s_front'][window]).max() > 1000
    for ours, theirs in [('y', 'y'), ('psi', 'psi'), ('s1', 's2'), ('s2', 's1'), ('s3', 's4'), ('s4', 's3'),
                         ('e1', 'e2'), ('s_front', 's_front'), ('s_rear', 's_rear')]:
        scale = np.abs(a[ours][window]).max()
        assert np.abs(b[theirs][window] + a[ours][window]).max() < 1e-9 * scale, ours


def test_a_constant_gauge_offset_cannot_be_told_from_a_shift_of_the_plays_split(tmp_path):
    """Right rail 2a to the right of the left one, the inner play a larger, the outer a smaller,
    the sled started a to the right: every gap closes where it did on straight rails, a to the
    right, so the motion is the same but for that shift and no accelerometer can tell the two
    runs apart. What the split costs on rails nobody surveyed (docs/identification.md)."""
    a = 2e-4
    base = dict(STRAIGHT, **{'slipper.play_inner': 6e-4, 'slipper.play_outer': 9e-4, 'initial.y': 1e-4,
                             'initial.psi': -2e-4, 'wind.force': 3000.0, 'wind.x_cp': 0.4})
    x = np.array([-100.0, 20_000.0])
    np.savetxt(tmp_path / 'gauge.csv', np.c_[x, [0.0, 0.0], [-2 * a, -2 * a], [0.0, 0.0]], delimiter=',',
               header='x,left,right,vertical', comments='')
    _, straight = run(base)
    _, gauge = run(dict(base, **{'rail.file': str(tmp_path / 'gauge.csv'), 'slipper.play_inner': 6e-4 + a,
                                 'slipper.play_outer': 9e-4 - a, 'initial.y': 1e-4 - a}))
    assert np.abs(straight['s_front']).max() > 1000  # the slippers touch
    assert np.abs(gauge['y'] + a - straight['y']).max() < 1e-9 * np.abs(straight['y']).max()
    for channel in ('psi', 'y_accel', 's_front', 's_rear'):
        assert np.abs(gauge[channel] - straight[channel]).max() < 1e-9 * np.abs(straight[channel]).max(), channel


def test_the_inner_play_closes_first_when_the_wind_pushes_toward_it():
    """Inner play 0.4 mm, outer 1.2 mm, a wind to the left (+y): the right slippers move
    toward the track centre, so they touch first, when the c.g. is 0.4 mm left of the middle."""
    sim, b = run(dict(STRAIGHT, **{'slipper.play_inner': 4e-4, 'slipper.play_outer': 1.2e-3, 'wind.force': 2000.0,
                                   'profile.u0': 100.0, 'profile.u_max': 100.0, 'profile.hold_s': 2.0}))
    touching = np.nonzero((b['s1'] != 0) | (b['s2'] != 0) | (b['s3'] != 0) | (b['s4'] != 0))[0]
    first = touching[0]
    assert b['s1'][first] == 0
    assert b['s3'][first] == 0  # not the left ones
    assert b['s2'][first] < 0 or b['s4'][first] < 0  # a right one, pushed back to the right
    assert b['y'][first - 1] < 4e-4 < b['y'][first]  # the sample before the touch, and the one after it


def test_a_steady_wind_at_its_centre_of_pressure_gives_the_static_equilibrium():
    """Zero play, straight rails, constant speed: the run settles where the linear model's
    static equations put it, 2K y + (2L - Yb U^2) psi = W and
    2L y + (2M - T* l3 - Nb U^2) psi = W x_cp (docs/model.md A, the linearized system)."""
    u, wind, x_cp = 400.0, 3000.0, 0.8
    cfg = dict(STRAIGHT, **{'slipper.play_inner': 0.0, 'slipper.play_outer': 0.0, 'wind.force': wind,
                            'wind.x_cp': x_cp, 'profile.u0': u, 'profile.u_max': u, 'profile.hold_s': 90.0})
    # 90 s: the slower mode decays at 0.24 /s at this speed
    sim, b = run(cfg)
    c = sim.cfg
    k_f, k_r, l1, l2, l3, d = (c['slipper.front.stiffness'], c['slipper.rear.stiffness'], c['lateral.l_front'],
                               c['lateral.l_rear'], c['lateral.l_coupling'], c['lateral.gauge'])
    yb, nb = c['aero.rho'] / 2 * d**2 * c['aero.c_y_beta'], c['aero.rho'] / 2 * d**3 * c['aero.c_n_beta']
    thrust = c['aero.rho'] / 2 * u**2 * c['aero.drag_area']  # at constant speed, the drag
    big_k, big_l, big_m = k_f + k_r, k_f * l1 - k_r * l2, k_f * l1**2 + k_r * l2**2
    y, psi = np.linalg.solve([[2 * big_k, 2 * big_l - yb * u**2], [2 * big_l, 2 * big_m - thrust * l3 - nb * u**2]],
                             [wind, wind * x_cp])
    assert abs(psi) > 1e-6  # the moment W x_cp turns the sled
    assert b['y'][-1] == pytest.approx(y, rel=1e-6)
    assert b['psi'][-1] == pytest.approx(psi, rel=1e-6)


def test_rough_rails_make_the_motion_chaotic():
    """A 1e-12 m change of the initial offset grows to the size of the forces within 11 s."""
    _, a = run({})
    _, b = run({'initial.y': 1e-12})
    peak = np.abs(a['s_front']).max()
    early = a['t'] <= a['t'][np.argmax(a['s_front'] != 0)] + 0.1
    late = (a['t'] > 10) & (a['t'] <= 11)
    assert np.abs(a['s_front'][early] - b['s_front'][early]).max() < 1e-9 * peak
    assert np.abs(a['s_front'][late] - b['s_front'][late]).max() > 0.1 * peak


def test_agrees_with_an_independent_adaptive_integrator():
    """The compiled kernel against a plain numpy right-hand side under scipy's RK45 (rtol
    1e-10), in a rough-rail run with offsets and unequal play: close at the default step,
    converging onto it as the step shrinks."""
    cfg = {'initial.y': 4e-4, 'initial.psi': -3e-4, 'slipper.play_inner': 6e-4, 'wind.force': 500.0,
           'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 0.4}
    sim = Simulation(cfg, model='lateral')
    t = sim.run()['t']
    ref = solve_ivp(reference_lateral_rhs(sim), (0.0, t[-1]), [4e-4, -3e-4, 0.0, 0.0],
                    method='RK45', rtol=1e-10, atol=1e-14, t_eval=t)
    assert ref.success
    assert sim.contact_changes > 20
    step = defaults()['integration.step']
    for factor, tolerance in ((1, 1e-2), (4, 1e-4)):
        _, block = run(dict(cfg, **{'integration.step': step / factor}))
        for i, channel in enumerate(('y', 'psi', 'y_rate', 'psi_rate')):
            assert np.abs(block[channel] - ref.y[i]).max() < tolerance * np.abs(ref.y[i]).max(), (factor, channel)


def test_vertical_model_agrees_with_an_independent_integrator():
    sim = Simulation({'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 0.5,
                      'initial.z': 1e-3, 'initial.theta': 2e-3}, model='vertical')
    block = sim.run()
    a, b = vertical_state_space(sim.cfg)
    l1, l2 = sim.p[P_VL1], sim.p[P_VL2]  # lever arms

    def rhs_rail(t):
        pos = float(sim.profile.at(t)[0])
        return [sim.rail.sample('vertical', pos + l1), sim.rail.sample('vertical', pos - l2)]

    def rhs(t, x):
        return a @ x + b @ rhs_rail(t)

    # at rest at the static equilibrium on the rail under the slippers, plus initial.z, .theta
    _, _, stiffness = vertical_matrices(sim.cfg)
    kt = sim.cfg['vertical.contact.stiffness']
    rail0 = rhs_rail(0.0)
    x0 = np.zeros(8)
    x0[:4] = np.linalg.solve(stiffness, [0, 0, kt * rail0[0], kt * rail0[1]])
    x0[0] += 1e-3
    x0[1] += 2e-3
    ref = solve_ivp(rhs, (0, block['t'][-1]), x0, method='DOP853', rtol=1e-10, atol=1e-14,
                    t_eval=block['t'], max_step=2e-4)
    for i, channel in ((0, 'z'), (1, 'theta'), (4, 'z_rate'), (5, 'theta_rate')):
        assert np.abs(block[channel] - ref.y[i]).max() < 2e-3 * np.abs(ref.y[i]).max(), channel


# Where a coarse step fails (docs/model.md, numerical integration): the wind's centre of
# pressure ahead of the c.g. makes the first impacts so sensitive that an error of 1e-15 m
# at the start has grown ten-million-fold by 3 s.
SENSITIVE = dict(STRAIGHT, **{'wind.force': 2000.0, 'wind.x_cp': 1.5, 'slipper.play_inner': 8e-4,
                              'slipper.play_outer': 8e-4, 'profile.u0': 500.0, 'profile.u_max': 500.0,
                              'profile.hold_s': 3.0})


@pytest.fixture(scope='module')
def converged():
    return run(dict(SENSITIVE, **fixed(1e-3 / 64)))[1]


def test_the_sensitive_case_has_a_converged_solution(converged):
    _, half = run(dict(SENSITIVE, **fixed(1e-3 / 32)))
    assert relative_error(half, converged, 'y') < 1e-5


def test_the_error_falls_as_the_tolerance_tightens(converged):
    errors = [relative_error(run(dict(SENSITIVE, **{'integration.rtol': rtol}))[1], converged, 'y')
              for rtol in (1e-8, 1e-9, 1e-10)]
    assert errors[0] > errors[1] > errors[2]


@pytest.mark.parametrize('channel', ['y', 'psi'])
def test_a_tolerance_of_1e_9_follows_the_sensitive_case_for_3_s(converged, channel):
    _, block = run(dict(SENSITIVE, **{'integration.rtol': 1e-9}))
    assert relative_error(block, converged, channel) < 1e-3


def test_each_step_keeps_its_error_within_the_tolerance():
    """One sample interval from the same state, error-controlled against a 1-us fixed step:
    the error is within rtol of the state's size for each step taken."""
    sim = Simulation(SENSITIVE, model='lateral')
    sim.advance(1500)  # in the impacting motion
    start = sim.snapshot()
    steps = sim.counts[1]
    sim.advance(1)
    steps = sim.counts[1] - steps
    controlled = sim.lateral_state.copy()
    sim.restore(start)
    sim.set_parameters(fixed(1e-6))
    sim.advance(1)
    scale = np.maximum(np.abs(sim.control[1:]), [1e-6, 1e-6, 1e-4, 1e-4])
    assert np.all(np.abs(controlled - sim.lateral_state) <= steps * defaults()['integration.rtol'] * scale)


def test_samples_stay_on_their_grid_when_steps_are_rejected():
    sim, block = run({}, model='lateral')
    assert sim.counts[2] > 0  # rejected steps
    assert np.array_equal(block['t'], np.arange(len(block)) / 1000.0)


# ---- the ahead-of-time build (sled_ros.warmup, run by scripts/bootstrap) ----------
SAME_RUN = dict(STRAIGHT, **{'wind.force': 2000.0, 'initial.y': 2e-4, 'initial.z': 1e-3, 'profile.hold_s': 0.5})
NUMBA_RUN = '''
import sys
import numpy as np
from sled_ros.analysis import srs, srs_kernel
from sled_ros.model import Simulation, dynamics
run = Simulation({overrides!r}, model='both').run()
np.save(sys.argv[1], run.data)
np.save(sys.argv[2], srs.shock_response_spectrum(run['y_accel'], 1000.0, np.geomspace(5.0, 200.0, 20)).maximax)
print(type(dynamics.advance).__module__, type(srs_kernel.compiled()).__module__)
'''


@pytest.fixture(scope='module')
def numbas_run(tmp_path_factory):
    """(samples, an SRS of its lateral acceleration, the modules of the integrator and of the
    SRS bank that made them) of SAME_RUN in a process told to use numba's compiler (SLED_ROS_JIT)."""
    out = tmp_path_factory.mktemp('jit')
    env = dict(os.environ, **{ahead_of_time.JIT_ONLY: '1'})
    done = subprocess.run([sys.executable, '-P', '-c', NUMBA_RUN.format(overrides=SAME_RUN), str(out / 'run.npy'),
                           str(out / 'srs.npy')], env=env, check=True, timeout=300, capture_output=True, text=True)
    return np.load(out / 'run.npy'), np.load(out / 'srs.npy'), done.stdout.split()


# `colcon test` imports the package from its source tree, where no build is made (the install has
# it: test_install checks it there)
installed_build = pytest.mark.skipif(not Path(dynamics.__file__).resolve().is_relative_to(Path(sys.prefix).resolve()),
                                 reason='sled_ros is imported from its source tree, which has no ahead-of-time build')


@installed_build
@pytest.mark.parametrize('build', [dynamics.BUILD, srs_kernel.BUILD], ids=['integrator', 'srs bank'])
def test_the_set_up_built_the_kernels_ahead_of_time(build):
    assert build.module()[1].is_file()


@installed_build
def test_a_run_uses_the_ahead_of_time_build():
    Simulation(SAME_RUN).advance(1)
    assert dynamics.advance.__module__ == dynamics.BUILD.module()[0]


def test_sled_ros_jit_asks_for_numbas_compiler(numbas_run):
    assert [module.split('.')[0] for module in numbas_run[2]] == ['numba', 'numba']


def test_the_build_and_numbas_compiler_give_the_same_samples(numbas_run):
    """Bit for bit, with contacts located and both models: one source, two compilers."""
    assert np.array_equal(numbas_run[0], Simulation(SAME_RUN, model='both').run().data)


def test_the_build_and_numbas_compiler_give_the_same_spectrum(numbas_run):
    """The SRS bank's two compilers (srs_kernel) agree to rounding."""
    built = shock_response_spectrum(Simulation(SAME_RUN, model='both').run()['y_accel'], 1000.0,
                                    np.geomspace(5.0, 200.0, 20)).maximax
    assert np.allclose(numbas_run[1], built, rtol=1e-12, atol=0.0)


@pytest.mark.parametrize('step', [1e-4, 5e-4, 2e-3])
def test_the_vertical_transition_is_scipys_matrix_exponential(step):
    """dynamics.expm (numpy, so that `sled run` need not import scipy) against scipy.linalg.expm
    on the Van Loan matrix the vertical transition exponentiates."""
    a, b = vertical_state_space(defaults())
    big = np.zeros((12, 12))
    big[:8, :8], big[:8, 8:10], big[8:10, 10:12] = a * step, b * step, np.eye(2)
    reference = scipy.linalg.expm(big)
    assert np.abs(dynamics.expm(big) - reference).max() < 1e-12 * np.abs(reference).max()


# ---- the identifier's model of rails it does not know (Simulation's contact_blur) ------
BLUR_LEFT, BLUR_RIGHT = 1e-4, 2.5e-4  # [m]
UNEVEN = dict(STRAIGHT, **{'slipper.play_inner': 5e-4, 'slipper.play_outer': 9e-4})


def averaged_dead_zone(e, lower, upper, sigma):
    """E[dz(e - r)], r ~ N(0, sigma^2), by quadrature over +-10 sigma."""
    r = np.linspace(-10 * sigma, 10 * sigma, 200_001)
    x = e - r
    dz = np.where(x > upper, x - upper, np.where(x < -lower, x + lower, 0.0))
    density = np.exp(-0.5 * (r / sigma) ** 2) / (sigma * np.sqrt(2 * np.pi))
    return np.trapezoid(dz * density, r)


@pytest.mark.parametrize('offset', [0.0, 4e-4, 8.5e-4, 1.2e-3, -6e-4, -1e-3])
@pytest.mark.parametrize('slipper', [1, 2, 3, 4])
def test_a_blurred_slipper_pushes_with_the_force_expected_over_its_rails_offsets(offset, slipper):
    """At t = 0 (psi 0, straight rails) every slipper's displacement is initial.y; its force is
    -k E[dz(y - r)] over a normal offset r of its rail's standard deviation, the dead zone's
    edges mirrored left to right (docs/model.md A)."""
    cfg = dict(UNEVEN, **{'initial.y': offset})
    block = Simulation(cfg, model='lateral', contact_blur=(BLUR_LEFT, BLUR_RIGHT)).advance(1)
    p_in, p_out = cfg['slipper.play_inner'], cfg['slipper.play_outer']
    left = slipper in (1, 3)
    k = defaults()['slipper.front.stiffness' if slipper < 3 else 'slipper.rear.stiffness']
    expected = -k * averaged_dead_zone(offset, p_in if left else p_out, p_out if left else p_in,
                                       BLUR_LEFT if left else BLUR_RIGHT)
    assert block[f's{slipper}'][0] == pytest.approx(expected, rel=1e-6, abs=1e-9)
