"""The prescribed motion (velocity profile) and the rail irregularity."""

import numpy as np
import pytest

from helpers import write_params
from sled_ros.model import Simulation, load_config
from sled_ros.model.parameters import defaults, resolve
from sled_ros.model.units import FT, G, ConfigError
from sled_ros.model.profile import ACCELERATE, BRAKE, COAST, STOPPED, VelocityProfile
from sled_ros.model.dynamics import vertical_matrices, vertical_state_space
from sled_ros.model.rail import RailProfile, fra_psd


def test_reference_profile_is_the_papers_fig6():
    profile = VelocityProfile.from_config(defaults())
    assert profile.duration == pytest.approx(27.43, abs=0.005)
    assert profile.t[1] == pytest.approx(6.215, abs=0.002)  # +8 g from 200 to 1800 ft/s
    assert profile.u.max() == pytest.approx(1800 * FT)
    assert list(profile.phases) == [ACCELERATE, COAST, BRAKE]
    _, u, a = profile.at([1.0, 10.0, 25.0])
    assert list(a) == pytest.approx([8 * G, 0.0, -8 * G])
    assert profile.phase(30.0) == STOPPED


def test_position_is_the_integral_of_speed():
    profile = VelocityProfile.from_config(defaults())
    t = np.linspace(0, profile.duration, 200001)
    x, u, _ = profile.at(t)
    integral = np.concatenate(([0], np.cumsum(0.5 * (u[1:] + u[:-1]) * np.diff(t))))
    assert x == pytest.approx(integral, rel=1e-9, abs=1e-6)
    assert profile.length == pytest.approx(12019, rel=1e-3)  # 1.9 km + 8.2 km + 1.9 km


def test_constant_speed_profile():
    profile = VelocityProfile.from_config(resolve({'profile.u0': 100.0, 'profile.u_max': 100.0, 'profile.hold_s': 3.0}))
    assert profile.duration == 3.0
    assert list(profile.phases) == [COAST]


def test_measured_profile_from_csv(tmp_path):
    (tmp_path / 'u.csv').write_text('t,u\n0,50\n1,150\n2,150\n3,40\n')
    cfg = load_config(write_params(tmp_path / 'p.yaml', '    profile:\n      file: u.csv\n'))
    sim = Simulation(cfg, model='lateral', rate_hz=100.0)
    block = sim.run()
    assert len(block) == 301
    assert list(sim.profile.phases) == [ACCELERATE, COAST, BRAKE]
    assert block['u'][50] == pytest.approx(100.0)


@pytest.mark.parametrize('body, fragment', [
    ('t,u\n', 'needs at least two rows'),
    ('t,speed\n0,1\n1,2\n', "missing column 'u'"),
    ('t,u\n0,1\n0,2\n', 'line 3: t is not increasing'),
    ('t,u\n0,1\n1\n', 'line 3: missing or non-numeric'),
    ('t,u\n0,1\n1,-5\n', 'line 3: u is negative'),
    ('', 'empty'),
])
def test_bad_profile_files_name_the_file_and_line(tmp_path, body, fragment):
    path = tmp_path / 'u.csv'
    path.write_text(body)
    with pytest.raises(ConfigError) as err:
        VelocityProfile.from_csv(path)
    assert str(path) in str(err.value)
    assert fragment in str(err.value)


def fra_band_power(lo: float, hi: float, cutoff: float) -> float:
    """The integral of the FRA shape Omega_c^2 / (Omega^2 (Omega^2 + Omega_c^2)) from lo to hi
    [rad/m], in closed form (1/Omega^2 - 1/(Omega^2 + Omega_c^2) integrates to
    -1/Omega - atan(Omega / Omega_c) / Omega_c)."""
    antiderivative = lambda w: -1 / w - np.arctan(w / cutoff) / cutoff  # noqa: E731
    return antiderivative(hi) - antiderivative(lo)


def test_generated_rails_follow_the_fra_spectrum_and_are_independent():
    """The power of each octave of wavenumbers, as a share of the four octaves', is the FRA
    spectrum's (docs/model.md), within the scatter of one 5-km rail."""
    from scipy.signal import welch
    cfg = defaults()
    rail = RailProfile.from_config(cfg, -10.0, 5000.0)
    f, psd = welch(rail.left, fs=1 / cfg['rail.spacing'], nperseg=4096)  # f in cycles/m
    wavenumber = 2 * np.pi * f
    edges = [0.2, 0.4, 0.8, 1.6, 3.2]  # rad/m, inside the kept band (1 to 100 m)
    measured = np.array([psd[(wavenumber >= lo) & (wavenumber < hi)].sum() for lo, hi in zip(edges, edges[1:])])
    expected = np.array([fra_band_power(lo, hi, cfg['rail.psd_cutoff']) for lo, hi in zip(edges, edges[1:])])
    assert measured / measured.sum() == pytest.approx(expected / expected.sum(), rel=0.2)
    assert abs(np.corrcoef(rail.left, rail.right)[0, 1]) < 0.2
    again = RailProfile.from_config(cfg, -10.0, 5000.0)
    assert np.array_equal(rail.left, again.left)  # the seed fixes the rails
    other = RailProfile.from_config(dict(cfg, **{'rail.seed': 7}), -10.0, 5000.0)
    assert not np.allclose(rail.left, other.left)


def test_generated_rails_follow_the_fra_spectrum_in_band():
    cfg = defaults()
    rail = RailProfile.from_config(cfg, 0.0, 20000.0)
    spectrum = np.abs(np.fft.rfft(rail.left))**2
    k = 2 * np.pi * np.fft.rfftfreq(len(rail.left), rail.dx)
    band = (k > 2 * np.pi / 50) & (k < 2 * np.pi / 2)
    # the ratio of measured to FRA shape is flat in the band: its log-log slope is ~0
    slope = np.polyfit(np.log(k[band]), np.log(spectrum[band] / fra_psd(k[band], cfg['rail.psd_cutoff'])), 1)[0]
    assert abs(slope) < 0.1
    outside = k > 2 * np.pi / cfg['rail.wavelength_min'] * 1.01
    assert spectrum[outside].max() < 1e-20 * spectrum[band].max()


def rail_file(path, x, left, right, vertical):
    np.savetxt(path, np.c_[x, left, right, vertical], delimiter=',', header='x,left,right,vertical', comments='')
    return path


def test_rail_file_passes_through_its_points_and_must_cover_the_run(tmp_path):
    x = np.arange(-20.0, 200.0, 0.5)
    path = rail_file(tmp_path / 'rail.csv', x, 1e-4 * np.sin(x), -1e-4 * np.sin(x), np.zeros_like(x))
    rail = RailProfile.from_csv(path, -10.0, 100.0)
    assert rail.sample('left', x[40:60]) == pytest.approx(1e-4 * np.sin(x[40:60]), abs=1e-15)
    assert rail.sample('left', 3.1) == pytest.approx(1e-4 * np.sin(3.1), rel=1e-3)
    with pytest.raises(ConfigError, match='covers'):
        RailProfile.from_csv(path, -10.0, 1000.0)


@pytest.mark.parametrize('points_per_wavelength', [6, 8, 12, 30])
def test_a_single_sine_rail_file_drives_the_vertical_model_as_its_frequency_response_says(tmp_path,
                                                                                         points_per_wavelength):
    """The steady vertical response to a rail file that is one sine of wavelength lam, sampled
    points_per_wavelength times, against the exact frequency response of M, C, K at U / lam:
    within 0.5 % (before, the file was resampled onto the 0.25-m generator grid and
    interpolated again, losing sinc^2(spacing / lam): 8.8 % at 1.5 m)."""
    u, lam, amplitude = 45.0, 1.5, 1e-4  # 30 Hz: between the body modes and the slipper modes
    spacing = lam / points_per_wavelength
    x = np.arange(-20.0, 300.0, spacing)
    path = rail_file(tmp_path / 'sine.csv', x, 0 * x, 0 * x, amplitude * np.sin(2 * np.pi * x / lam))
    sim = Simulation({'rail.file': str(path), 'profile.u0': u, 'profile.u_max': u, 'profile.hold_s': 5.0},
                     model='vertical', rate_hz=2000.0)
    block = sim.run()
    mass, damping, stiffness = vertical_matrices(sim.cfg)
    c = sim.cfg
    omega = 2 * np.pi * u / lam
    l1, l2, kt = c['vertical.a1'] - c['vertical.e1'], c['vertical.a2'] - c['vertical.e2'], c['vertical.contact.stiffness']
    # the rail under the front slipper leads the c.g. by l1, the rear one lags by l2
    force = kt * amplitude * np.array([0, 0, np.exp(1j * omega * l1 / u), np.exp(-1j * omega * l2 / u)])
    response = np.linalg.solve(stiffness - omega**2 * mass + 1j * omega * damping, force)
    # the motion is the forced response plus the model's own damped modes (0.1 % damped for
    # the body: they ring for the whole run); a least-squares fit of both separates them
    t = block['t']
    modes = [lam_ for lam_ in np.linalg.eigvals(vertical_state_space(sim.cfg)[0]) if lam_.imag > 0]
    basis = [np.cos(omega * t), np.sin(omega * t)]
    for lam_ in modes:
        basis += [np.exp(lam_.real * t) * np.cos(lam_.imag * t), np.exp(lam_.real * t) * np.sin(lam_.imag * t)]
    for channel, exact in (('z', abs(response[0])), ('theta', abs(response[1]))):
        coef, *_ = np.linalg.lstsq(np.array(basis).T, block[channel], rcond=None)
        assert np.hypot(coef[0], coef[1]) == pytest.approx(exact, rel=0.005), channel


def test_a_rail_that_is_only_offset_sets_nothing_moving(tmp_path):
    """The vertical model starts at its equilibrium on the rail as it lies under the slippers."""
    x = np.arange(-20.0, 200.0, 0.25)
    path = rail_file(tmp_path / 'offset.csv', x, 0 * x, 0 * x, np.full_like(x, 1e-3))
    block = Simulation({'rail.file': str(path), 'profile.u0': 100.0, 'profile.u_max': 100.0, 'profile.hold_s': 1.0},
                       model='vertical').run()
    assert np.abs(block['z'] - 1e-3).max() < 1e-15
    for channel in ('theta', 'z_rate', 'theta_rate', 'gap1', 'gap2'):
        assert np.abs(block[channel]).max() < 1e-12, channel
    for channel in ('contact1', 'contact2'):  # [N]: 1e-11 N is 5e-17 m of gap, rounding of the 1-mm offset
        assert np.abs(block[channel]).max() < 1e-11, channel


def test_initial_z_and_theta_add_to_the_equilibrium_on_the_rail(tmp_path):
    x = np.arange(-20.0, 200.0, 0.25)
    path = rail_file(tmp_path / 'offset.csv', x, 0 * x, 0 * x, np.full_like(x, 1e-3))
    sim = Simulation({'rail.file': str(path), 'initial.z': 2e-4, 'initial.theta': 1e-3, 'profile.u0': 100.0,
                      'profile.u_max': 100.0, 'profile.hold_s': 1.0}, model='vertical')
    assert sim.vertical_state[:4] == pytest.approx([1.2e-3, 1e-3, 1e-3, 1e-3], abs=1e-15)


def test_straight_rails_leave_a_centred_sled_at_rest():
    block = Simulation({'rail.amplitude': 0.0, 'rail.vertical_amplitude': 0.0}, model='both').run()
    for channel in ('y', 'psi', 's_front', 's_rear', 'z', 'theta', 'contact1'):
        assert np.abs(block[channel]).max() == 0.0


def test_a_sine_of_six_file_spacings_keeps_its_amplitude(tmp_path):
    """docs/model.md: a rail file is read at its own resolution; a sine of six spacings keeps
    99.7 % of its amplitude (and the spline adds no more than that)."""
    spacing, wavelength, amplitude = 0.5, 3.0, 1e-3
    x = np.arange(-20.0, 200.0 + spacing / 2, spacing)
    wave = amplitude * np.sin(2 * np.pi * x / wavelength)
    path = tmp_path / 'rail.csv'
    np.savetxt(path, np.column_stack([x, wave, wave, wave]), delimiter=',', header='x,left,right,vertical',
               comments='')
    rail = RailProfile.from_csv(path, 0.0, 150.0)
    inside = (rail.x > 10.0) & (rail.x < 140.0)
    basis = np.column_stack([np.sin(2 * np.pi * rail.x[inside] / wavelength), np.cos(2 * np.pi * rail.x[inside] / wavelength)])
    fitted = np.hypot(*np.linalg.lstsq(basis, rail.left[inside], rcond=None)[0])
    assert fitted / amplitude >= 0.997
    assert fitted / amplitude <= 1.003
