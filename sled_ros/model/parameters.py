"""The sled configuration: every parameter of `sled_params`, its unit, range and default.

One table (`SPECS`) drives everything that knows about parameters: the parameter-file
loader, validation, the ROS parameter descriptors of the `sled_params` node and the
table of docs/interface.md. Defaults are the reference sled of docs/model.md in the 1961 paper's Fig. 11
configuration (`config/holloman_1961.yaml` lists the same values) plus the monorail
damper sled of docs/model.md part B for the vertical model. SI units throughout.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping


from .profile import VelocityProfile, read_csv_columns
from .units import FT, G, LB_PER_FT, ConfigError


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False  # True: the value must be strictly greater than `low`
    live: bool = True  # False: takes effect at the next start/reset, not mid-run

    @property
    def kind(self) -> type:
        return type(self.default)

    def describe(self) -> str:
        unit = f' [{self.unit}]' if self.unit else ''
        when = '' if self.live else ' (applies at the next start/reset)'
        return f'{self.description}{unit}{when}'

    def range_text(self) -> str:
        if self.low is None and self.high is None:
            return ''
        lo = '-inf' if self.low is None else f'{self.low:g}'
        hi = 'inf' if self.high is None else f'{self.high:g}'
        return f'{"(" if self.low_open else "["}{lo}, {hi}]'


def _p(name, default, unit, description, low=None, high=None, low_open=False, live=True):
    return ParamSpec(name, default, unit, description, low, high, low_open, live)


PLAY_FIG11 = 0.0026 * FT  # 0.792 mm
SPECS: tuple[ParamSpec, ...] = (
    # slippers (paper: inner and outer play, beam stiffness per slipper)
    _p('slipper.play_inner', PLAY_FIG11, 'm', 'play of each slipper toward the track centre (dead zone)', 0.0, 0.05),
    _p('slipper.play_outer', PLAY_FIG11, 'm', 'play of each slipper away from the track centre (dead zone)', 0.0, 0.05),
    _p('slipper.front.stiffness', 1e5 * LB_PER_FT, 'N/m', 'lateral stiffness of each front slipper (a beam of two: 2k)', 0.0, 1e10, True),
    _p('slipper.rear.stiffness', 2e5 * LB_PER_FT, 'N/m', 'lateral stiffness of each rear slipper (a beam of two: 2k)', 0.0, 1e10, True),
    # lateral/yaw rigid body (docs/model.md part A)
    _p('lateral.mass', 508.0, 'kg', 'sled (forebody) mass', 0.0, 1e6, True),
    _p('lateral.inertia_z', 1151.4, 'kg m^2', 'yaw moment of inertia about the c.g.', 0.0, 1e7, True),
    _p('lateral.l_front', 1.3271, 'm', 'front slipper beam ahead of the c.g. (l1)', 0.0, 50.0, True),
    _p('lateral.l_rear', 1.3950, 'm', 'rear slipper beam behind the c.g. (l2)', 0.0, 50.0, True),
    _p('lateral.l_coupling', 1.8791, 'm', 'pusher coupling point behind the c.g. (l3)', 0.0, 50.0),
    _p('lateral.gauge', 7 * FT, 'm', 'rail gauge D, also the aerodynamic reference length', 0.0, 10.0, True),
    # aerodynamics: Y = q D^2 c_y_beta beta, N = q D^3 (c_n_beta beta + c_n_r psidot D / U)
    _p('aero.rho', 1.0728, 'kg/m^3', 'air density', 0.0, 10.0),
    _p('aero.c_y_beta', 0.5, '1/rad', 'side-force derivative', -20.0, 20.0),
    _p('aero.c_n_beta', -0.075, '1/rad', 'yaw-moment derivative (negative: weathercock-stable)', -20.0, 20.0),
    _p('aero.c_n_r', -0.0914, '1/rad', 'yaw damping derivative of the fins (negative: damping)', -20.0, 20.0),
    _p('aero.drag_area', 0.3615, 'm^2', 'drag area: F_drag = q drag_area', 0.0, 100.0),
    # vertical/pitch 4-DOF monorail sled with elastomer dampers (docs/model.md part B)
    _p('vertical.mass_body', 14.69, 'kg', 'body mass m_b', 0.0, 1e6, True),
    _p('vertical.inertia_y', 1.154, 'kg m^2', 'body pitch inertia I_yy', 0.0, 1e7, True),
    _p('vertical.mass_slipper', 0.79, 'kg', 'mass of each slipper m_w', 0.0, 1e5, True),
    _p('vertical.damper.stiffness', 370e3, 'N/m', 'elastomer damper stiffness k_b (each)', 0.0, 1e10, True),
    _p('vertical.damper.damping', 29.94, 'N s/m', 'elastomer damper damping c_b (each)', 0.0, 1e8),
    _p('vertical.contact.stiffness', 197.6e3, 'N/m', 'slipper-rail contact stiffness k_t (each)', 0.0, 1e10, True),
    _p('vertical.a1', 0.450, 'm', 'front slipper position a1 (lever arm L1 = a1 - e1)', -10.0, 10.0),
    _p('vertical.a2', 0.393, 'm', 'rear slipper position a2 (lever arm L2 = a2 - e2)', -10.0, 10.0),
    _p('vertical.e1', 0.285, 'm', 'front offset e1 (lever arm L1 = a1 - e1)', -10.0, 10.0),
    _p('vertical.e2', 0.195, 'm', 'rear offset e2 (lever arm L2 = a2 - e2)', -10.0, 10.0),
    # velocity profile (paper Fig. 6): u0 -> accelerate -> u_max, hold, brake -> u0
    _p('profile.u0', 200 * FT, 'm/s', 'start and end speed', 0.0, 3000.0, live=False),
    _p('profile.u_max', 1800 * FT, 'm/s', 'top speed (u0 = u_max: constant speed for hold_s)', 0.0, 3000.0, True, live=False),
    _p('profile.accel', 8 * G, 'm/s^2', 'acceleration while the pusher burns', 0.0, 2000.0, True, live=False),
    _p('profile.brake', 8 * G, 'm/s^2', 'deceleration while braking (positive)', 0.0, 2000.0, True, live=False),
    _p('profile.hold_s', 15.0, 's', 'time at top speed', 0.0, 3600.0, live=False),
    _p('profile.file', '', '', 'measured profile CSV (columns t [s], u [m/s]); overrides the phases when set', live=False),
    # initial state
    _p('initial.y', 0.0, 'm', 'initial lateral c.g. offset', -0.05, 0.05, live=False),
    _p('initial.psi', 0.0, 'rad', 'initial yaw angle', -0.0174, 0.0174, live=False),
    _p('initial.z', 0.0, 'm', 'initial vertical body offset', -0.05, 0.05, live=False),
    _p('initial.theta', 0.0, 'rad', 'initial pitch angle', -0.0174, 0.0174, live=False),
    # side wind: constant plus an optional 1-cosine gust, at a centre of pressure
    _p('wind.force', 0.0, 'N', 'constant side-wind force (+y)', -1e6, 1e6),
    _p('wind.gust.amplitude', 0.0, 'N', 'peak of a 1-cosine gust added to wind.force', -1e6, 1e6),
    _p('wind.gust.start', 0.0, 's', 'time the gust begins', 0.0, 1e5),
    _p('wind.gust.duration', 0.0, 's', 'gust length (0: no gust)', 0.0, 1e4),
    _p('wind.x_cp', 0.0, 'm', "the wind's centre of pressure ahead of the c.g. (adds the yaw moment W x_cp)",
       -50.0, 50.0),
    # rail irregularity: random profiles from the FRA spatial PSD, band-limited, scaled to an RMS
    _p('rail.amplitude', 0.005 * 0.0254, 'm', 'RMS lateral irregularity of the left (master) rail; 0 = straight rails', 0.0, 0.01, live=False),
    _p('rail.right_ratio', 2.0, '', 'RMS of the right rail relative to the left', 0.0, 100.0, live=False),
    _p('rail.vertical_amplitude', 0.005 * 0.0254, 'm', 'RMS vertical irregularity of the rail under the vertical model', 0.0, 0.01, live=False),
    _p('rail.seed', 1961, '', 'random seed of the rail profiles', 0, 2**31 - 1, live=False),
    _p('rail.psd_cutoff', 0.8245 / FT, 'rad/m', 'FRA PSD corner wavenumber Omega_c', 0.0, 1e3, True, live=False),
    _p('rail.wavelength_min', 1.0, 'm', 'shortest irregularity wavelength kept', 0.0, 1e4, True, live=False),
    _p('rail.wavelength_max', 100.0, 'm', 'longest irregularity wavelength kept (longer is alignment the sled follows)', 0.0, 1e5, True, live=False),
    _p('rail.spacing', 0.25, 'm', 'sampling interval of the generated rail profiles', 0.0, 10.0, True, live=False),
    _p('rail.file', '', '', 'rail profile CSV (columns x [m], left, right, vertical [m]); overrides the generator', live=False),
    # integration and limits
    _p('integration.step', 1e-3, 's', 'largest RK4 step of the lateral model (a sample interval is split into equal steps)', 0.0, 0.01, True),
    _p('integration.rtol', 1e-5, '', "the lateral model's error tolerance per step, relative to each state's size so far "
       '(0: fixed steps of integration.step)', 0.0, 1e-2),
    _p('integration.vertical_step', 5e-4, 's', 'largest exact step of the vertical model (it samples the rail under the slippers)', 0.0, 0.01, True),
    _p('limits.small_angle', 0.0174, 'rad', 'yaw/pitch beyond which the small-angle regime of the paper is left (flagged)', 0.0, 1.0, True),
    _p('limits.max_angle', 0.1, 'rad', 'yaw/pitch beyond which the run is declared diverged and stops', 0.0, 1.5, True),
    _p('limits.max_displacement', 0.1, 'm', 'lateral/vertical offset beyond which the run is declared diverged and stops', 0.0, 10.0, True),
    # virtual accelerometers (sled_ros.model.instruments): stations, and one sensor model for all
    _p('instruments.stations', ['nose', 'payload'], '', 'accelerometer stations, one /sled/imu/<name> each, placed by '
       'instruments.<name>.x, .y, .z', live=False),
    _p('instruments.noise_density', 0.0, 'm/s^2/sqrt(Hz)', 'white noise of each axis, one-sided density, '
       'before the anti-alias filter (0: none)', 0.0, 100.0, live=False),
    _p('instruments.bias', 0.0, 'm/s^2', 'turn-on bias of each axis, standard deviation (0: none)', 0.0, 1e3, live=False),
    _p('instruments.bias_walk', 0.0, 'm/s^2/sqrt(s)', 'random walk of the bias: its standard deviation after t is '
       'bias_walk sqrt(t) (0: none)', 0.0, 100.0, live=False),
    _p('instruments.bandwidth_hz', 0.0, 'Hz', 'anti-alias low-pass corner, 4-pole Butterworth, below rate_hz / 2 '
       '(0: none)', 0.0, 1e5, live=False),
    _p('instruments.range', 0.0, 'm/s^2', 'full scale: the output is clipped at +-range (0: none)', 0.0, 1e7, live=False),
    _p('instruments.seed', 0, '', 'random seed of the accelerometer and gyro noise and bias', 0, 2**31 - 1, live=False),
    # the gyros: gz-sensors' IMU noise model (white noise, a turn-on bias, its random walk)
    _p('instruments.gyro_noise_density', 0.0, 'rad/s/sqrt(Hz)', 'white noise of each gyro axis, one-sided density '
       '(0: none)', 0.0, 100.0, live=False),
    _p('instruments.gyro_bias', 0.0, 'rad/s', 'turn-on bias of each gyro axis, standard deviation (0: none)', 0.0, 100.0,
       live=False),
    _p('instruments.gyro_bias_walk', 0.0, 'rad/s/sqrt(s)', 'random walk of the gyro bias: its standard deviation after '
       't is gyro_bias_walk sqrt(t) (0: none)', 0.0, 100.0, live=False),
    # an ensemble's default perturbation (sled_ros.ensembles): what is uncertain from run to run
    _p('ensemble.seed', 0, '', "random seed of an ensemble's perturbations (sled ensemble --seed)", 0, 2**31 - 1,
       live=False),
    _p('ensemble.offset', 1.0, '', 'initial.y uniform within +-offset times the smaller play (the sled anywhere '
       'in its dead zone)', 0.0, 1.0, live=False),
    _p('ensemble.play_tolerance', 0.03, '', 'relative standard deviation of each play, normal (manufacturing '
       'tolerance; a play stays at least 0)', 0.0, 0.2, live=False),
    _p('ensemble.rails', 1, '', '1: each run on rails of its own (rail.seed drawn); 0: every run on the same rails',
       0, 1, live=False),
    # telemetry faults (sled_ros.telemetry.faults): what the published and recorded telemetry
    # suffers, never the physics; each recorded on /sled/faults. A station '' is none, '*' every one
    _p('faults.seed', 0, '', 'random seed of the faults (the same seed: the same faults, bit for bit)', 0, 2**31 - 1),
    _p('faults.dropout.rate', 0.0, '', 'fraction of the samples of faults.dropout.topics lost (0: none)', 0.0, 0.99),
    _p('faults.dropout.mean_burst', 1.0, 'samples', 'mean length of a loss burst (a Gilbert-Elliott channel; 1: '
       'each sample lost alone, independently)', 1.0, 1e6),
    _p('faults.dropout.topics', ['/sled/imu/*'], '', 'the sample topics that lose samples (/sled/imu/*: every '
       'station)'),
    _p('faults.dead.station', '', '', 'a station that stops publishing at faults.dead.start_s'),
    _p('faults.dead.start_s', 0.0, 's', 'run time the station dies', 0.0, 1e5),
    _p('faults.dead.end_s', 0.0, 's', 'run time it comes back (0: never)', 0.0, 1e5),
    _p('faults.stuck.station', '', '', 'a station whose output sticks at its value of faults.stuck.start_s'),
    _p('faults.stuck.start_s', 0.0, 's', 'run time the station sticks', 0.0, 1e5),
    _p('faults.stuck.end_s', 0.0, 's', 'run time it comes unstuck (0: never)', 0.0, 1e5),
    _p('faults.saturation.station', '', '', 'a station that saturates below its range'),
    _p('faults.saturation.level', 0.0, 'm/s^2', 'where it saturates: each axis clipped at +-level', 0.0, 1e7),
    _p('faults.spikes.station', '', '', 'a station with spikes (impulses of one sample)'),
    _p('faults.spikes.rate', 0.0, '1/s', 'spikes per second of run, a Poisson process', 0.0, 1e4),
    _p('faults.spikes.size', 0.0, 'm/s^2', 'size of a spike on each axis (its sign drawn)', 0.0, 1e7),
    _p('faults.noise_burst.station', '', '', 'a station with a burst of noise'),
    _p('faults.noise_burst.density', 0.0, 'm/s^2/sqrt(Hz)', 'white noise added during the burst, one-sided density',
       0.0, 1e4),
    _p('faults.noise_burst.start_s', 0.0, 's', 'run time the burst begins', 0.0, 1e5),
    _p('faults.noise_burst.end_s', 0.0, 's', 'run time it ends', 0.0, 1e5),
    _p('faults.stamp_jump.offset_s', 0.0, 's', 'offset added to the stamps of faults.stamp_jump.topics from '
       'faults.stamp_jump.at_s on (a recorder resynchronising; 0: none)', -1e5, 1e5),
    _p('faults.stamp_jump.at_s', 0.0, 's', 'run time the stamps jump', 0.0, 1e5),
    _p('faults.stamp_jump.topics', ['/sled/imu/*'], '', 'the sample topics whose stamps jump'),
    _p('faults.latency.mean_s', 0.0, 's', 'delivery delay of faults.latency.topics, stamps true (paced runs)',
       0.0, 10.0),
    _p('faults.latency.jitter_s', 0.0, 's', 'a uniform 0 to jitter added to each delay (messages then arrive out of '
       'order)', 0.0, 10.0),
    _p('faults.latency.topics', ['/sled/imu/*'], '', 'the sample topics delivered late'),
)
FAULT_KEYS = tuple(s.name for s in SPECS if s.name.startswith('faults.'))
FAULT_TOPIC_LISTS = ('faults.dropout.topics', 'faults.stamp_jump.topics', 'faults.latency.topics')
FAULT_STATIONS = ('faults.dead.station', 'faults.stuck.station', 'faults.saturation.station', 'faults.spikes.station',
                  'faults.noise_burst.station')
# Where the default stations sit (x forward of the c.g., y left, z up [m]): at the nose, ahead
# of the front slipper beam (l_front 1.33 m), and the payload under test just ahead of the c.g.
DEFAULT_STATIONS = {'nose': (2.6, 0.0, 0.3), 'payload': (0.4, 0.0, 0.25)}
STATION_AXES = {'x': 'forward of the c.g.', 'y': 'left of the c.g.', 'z': 'above the c.g.'}
STATION_NAME = re.compile(r'[a-z][a-z0-9_]{0,31}')  # part of a topic name: /sled/imu/<name>
MAX_STATIONS = 16

SPEC: dict[str, ParamSpec] = {s.name: s for s in SPECS}
NODE_NAME = 'sled_params'
# the nodes a parameter file may configure (its top-level sections; '/**' is every node)
NODE_NAMES = (NODE_NAME, 'sled_simulator', 'sled_analyzer', 'sled_recorder', 'sled_foxglove', 'sled_player')


def station_spec(name: str) -> ParamSpec | None:
    """The spec of a station coordinate `instruments.<station>.<x|y|z>` (None if `name` is not one)."""
    parts = name.split('.')
    if len(parts) != 3 or parts[0] != 'instruments' or parts[2] not in STATION_AXES or not STATION_NAME.fullmatch(parts[1]):
        return None
    default = DEFAULT_STATIONS.get(parts[1], (0.0, 0.0, 0.0))['xyz'.index(parts[2])]
    return ParamSpec(name, default, 'm', f'station {parts[1]}: {STATION_AXES[parts[2]]}', -50.0, 50.0, live=False)


def spec_of(name: str) -> ParamSpec | None:
    """The spec of any sled parameter: the fixed ones and each station's coordinates."""
    return SPEC.get(name) or station_spec(name)


def station_parameters(stations) -> list[str]:
    """The coordinate parameters of these stations, in order."""
    return [f'instruments.{station}.{axis}' for station in stations for axis in STATION_AXES]


def names(cfg: Mapping[str, Any]) -> list[str]:
    """Every parameter of a configuration: the fixed ones, then its stations' coordinates."""
    return [s.name for s in SPECS] + station_parameters(cfg['instruments.stations'])


def defaults() -> dict[str, Any]:
    cfg = {s.name: list(s.default) if isinstance(s.default, list) else s.default for s in SPECS}
    cfg.update({name: station_spec(name).default for name in station_parameters(cfg['instruments.stations'])})
    return cfg


def _station_list_problem(value: Any) -> str | None:
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        return f'expected a list of station names, got {type(value).__name__} {value!r}'
    bad = [v for v in value if not STATION_NAME.fullmatch(v)]
    if bad:
        return f'{bad[0]!r}: a station name is lowercase letters, digits and _, starting with a letter (it names a topic)'
    if len(set(value)) != len(value):
        return 'a station is listed twice'
    if len(value) > MAX_STATIONS:
        return f'at most {MAX_STATIONS} stations'
    return None


# the topic names a faults.*.topics list takes: telemetry.topics' own, restated here because the
# model sits below the wire (test_telemetry_faults checks that they agree)
SAMPLE_TOPIC_NAMES = ('/sled/odom', '/sled/accel', '/sled/slippers', '/clock')  # (telemetry.topics.SAMPLE_TOPICS)
IMU_PREFIX = '/sled/imu/'  # (telemetry.topics.IMU_PREFIX)


def _station_of_topic(topic: str) -> str | None:
    """The station (or '*') a /sled/imu/<station> name names; None for any other topic."""
    return topic[len(IMU_PREFIX):] if topic.startswith(IMU_PREFIX) else None


def _topic_list_problem(value: Any) -> str | None:
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        return f'expected a list of topic names, got {type(value).__name__} {value!r}'
    for topic in value:
        station = _station_of_topic(topic)
        if topic not in SAMPLE_TOPIC_NAMES and station != '*' and not (station and STATION_NAME.fullmatch(station)):
            return (f'{topic!r}: not a sample topic ({", ".join(SAMPLE_TOPIC_NAMES)}, /sled/imu/<station> or '
                    '/sled/imu/*)')
    return None


def check_value(name: str, value: Any) -> str | None:
    """Return why `value` cannot be the value of parameter `name`, or None if it can."""
    spec = spec_of(name)
    if spec is None:
        return f'unknown parameter {name!r}'
    kind = spec.kind
    if kind is list and name in FAULT_TOPIC_LISTS:
        return _topic_list_problem(value)
    if kind is list:
        return _station_list_problem(value)
    if name in FAULT_STATIONS:
        if not isinstance(value, str) or not (value in ('', '*') or STATION_NAME.fullmatch(value)):
            return f'{value!r}: a station name, \'*\' (every station) or \'\' (none)'
        return None
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f'expected a number, got {type(value).__name__} {value!r}'
        value = float(value)
        if not math.isfinite(value):
            return f'{value} is not a finite number'
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            return f'expected an integer, got {type(value).__name__} {value!r}'
    elif kind is str:
        if not isinstance(value, str):
            return f'expected a string, got {type(value).__name__} {value!r}'
        return None
    if spec.low is not None and (value < spec.low or (spec.low_open and value == spec.low)):
        return f'{value:g} {spec.unit} is out of range {spec.range_text()}'.replace('  ', ' ')
    if spec.high is not None and value > spec.high:
        return f'{value:g} {spec.unit} is out of range {spec.range_text()}'.replace('  ', ' ')
    return None


def check_consistency(cfg: Mapping[str, Any]) -> list[str]:
    """Reasons why a complete configuration is inconsistent (empty when it is fine)."""
    reasons = []
    if not cfg['profile.file']:
        if cfg['profile.u_max'] < cfg['profile.u0']:
            reasons.append('profile.u_max must not be below profile.u0')
        if cfg['profile.u_max'] == cfg['profile.u0'] and cfg['profile.hold_s'] <= 0:
            reasons.append('a constant-speed profile (u0 = u_max) needs profile.hold_s > 0')
    if cfg['vertical.a1'] - cfg['vertical.e1'] <= 0:
        reasons.append('vertical.a1 - vertical.e1 (front lever arm L1) must be positive')
    if cfg['vertical.a2'] - cfg['vertical.e2'] <= 0:
        reasons.append('vertical.a2 - vertical.e2 (rear lever arm L2) must be positive')
    if cfg['rail.wavelength_min'] >= cfg['rail.wavelength_max']:
        reasons.append('rail.wavelength_min must be below rail.wavelength_max')
    if cfg['rail.spacing'] > cfg['rail.wavelength_min'] / 2:
        reasons.append('rail.spacing must be at most half of rail.wavelength_min (Nyquist)')
    if cfg['limits.small_angle'] >= cfg['limits.max_angle']:
        reasons.append('limits.small_angle must be below limits.max_angle')
    for key in ('initial.y', 'initial.z'):
        if abs(cfg[key]) >= cfg['limits.max_displacement']:
            reasons.append(f'{key} must be inside limits.max_displacement')
    reasons += _file_problems(cfg)
    reasons += _fault_problems(cfg)
    return reasons


def _fault_problems(cfg: Mapping[str, Any]) -> list[str]:
    """Faults that name what the run does not have, or times it never reaches."""
    problems = []
    stations = set(cfg['instruments.stations'])
    for key in FAULT_STATIONS:
        if cfg[key] not in ('', '*') and cfg[key] not in stations:
            problems.append(f'{key}: {cfg[key]!r} is not a station (instruments.stations: {", ".join(sorted(stations))})')
    for key in FAULT_TOPIC_LISTS:
        for topic in cfg[key]:
            station = _station_of_topic(topic)
            if station not in (None, '*') and station not in stations:
                problems.append(f'{key}: {topic} names no station of this run ({", ".join(sorted(stations))})')
    if cfg['faults.dropout.rate'] > 0 and cfg['faults.dropout.mean_burst'] > 1:
        if cfg['faults.dropout.rate'] / (1 - cfg['faults.dropout.rate']) / cfg['faults.dropout.mean_burst'] > 1:
            problems.append('faults.dropout.rate: this fraction lost cannot come in bursts this short '
                            '(rate / (1 - rate) / mean_burst must be at most 1)')
    try:
        duration = VelocityProfile.from_config(cfg).duration
    except (ConfigError, ValueError, OSError):
        duration = None  # (the profile's own problem is named above)
    for kind in ('dead', 'stuck', 'noise_burst'):
        station, start, end = cfg[f'faults.{kind}.station'], cfg[f'faults.{kind}.start_s'], cfg[f'faults.{kind}.end_s']
        if not station:
            continue
        if end and end <= start:
            problems.append(f'faults.{kind}.end_s must be after faults.{kind}.start_s (or 0: never)')
        if duration is not None and start >= duration:
            problems.append(f'faults.{kind}.start_s: {start:g} s is after the run ({duration:.2f} s)')
    if kind == 'noise_burst' and cfg['faults.noise_burst.station'] and not cfg['faults.noise_burst.end_s']:
        problems.append('faults.noise_burst.end_s: a burst needs its end')
    return problems


FILE_PARAMETERS = ('profile.file', 'rail.file')  # the parameters that name a file a run reads


def files_of(cfg: Mapping[str, Any]) -> dict[str, str]:
    """{parameter: path} of the files a configuration's runs read (every worker needs them)."""
    return {key: cfg[key] for key in FILE_PARAMETERS if cfg.get(key)}


def _file_problems(cfg: Mapping[str, Any]) -> list[str]:
    """A profile or rail file that is named must exist and read."""
    problems = []
    for key in FILE_PARAMETERS:
        path = cfg.get(key)
        if path:
            try:
                stat = Path(path).stat()
                version = (stat.st_mtime_ns, stat.st_size)
            except OSError:
                version = None  # missing: the reader says so
            problem = _file_problem(key, str(path), version)
            if problem:
                problems.append(problem)
    return problems


@functools.lru_cache(maxsize=64)
def _file_problem(key: str, path: str, version: tuple | None) -> str | None:
    """Read once per version of the file: every live change of any parameter checks the
    whole configuration, and a long rail file takes a while to read."""
    try:
        if key == 'profile.file':
            VelocityProfile.from_csv(path)
        else:
            read_csv_columns(path, ('x', 'left', 'right', 'vertical'))
    except ConfigError as exc:
        return f'{key}: {exc}'
    return None


def normalize(name: str, value: Any) -> Any:
    """The stored form of a valid value (integers given for float parameters become floats)."""
    kind = spec_of(name).kind
    return float(value) if kind is float else list(value) if kind is list else value


def updated(base: Mapping[str, Any], changes: Mapping[str, Any], whole: bool = True) -> dict[str, Any]:
    """A copy of `base` with `changes`, every value checked, and (`whole`) their consistency.

    Raises ConfigError naming the offending key, changing nothing.
    """
    cfg = dict(base)
    for name, value in changes.items():
        reason = check_value(name, value)
        if reason:
            raise ConfigError(f'{name}: {reason}')
        cfg[name] = normalize(name, value)
    for name in station_parameters(cfg['instruments.stations']):  # a station listed without a place
        cfg.setdefault(name, station_spec(name).default)
    reasons = check_consistency(cfg) if whole else []
    if reasons:
        raise ConfigError(reasons[0])
    return cfg


def resolve(overrides: Mapping[str, Any] | None = None, source: str = 'configuration') -> dict[str, Any]:
    """Defaults updated by `overrides`; raises ConfigError naming `source` and the offending key."""
    try:
        return updated(defaults(), overrides or {})
    except ConfigError as exc:
        raise ConfigError(f'{source}: {exc}') from None


def markdown_table() -> str:
    """The parameters of sled_params as the table of docs/interface.md (a test keeps the two equal)."""
    lines = ['| parameter | default | unit | range | meaning |', '|---|---|---|---|---|']
    for s in SPECS:
        default = (f'`{s.default!r}`' if isinstance(s.default, (str, list)) else f'{s.default:.6g}')
        live = '' if s.live else ' (next run)'
        lines.append(f'| `{s.name}` | {default} | {s.unit} | {s.range_text()} | {s.description}{live} |')
    for axis, where in STATION_AXES.items():
        placed = ', '.join(f'{name} {place["xyz".index(axis)]:g}' for name, place in DEFAULT_STATIONS.items())
        lines.append(f'| `instruments.<station>.{axis}` | {placed}; else 0 | m | [-50, 50] | the station {where} (next run) |')
    return '\n'.join(lines)
