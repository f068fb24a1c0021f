"""Bad input, everywhere: every parameter of every node against every kind of bad value while
a run streams and records (each refused with a reason, nothing changed, no sample lost, the
bag unharmed), and every kind of bad file given to the commands."""

import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from helpers import REPO, sled
from physical_limits import LIMITS, boundary_values
from sled_ros.bag import Bag
from sled_ros.model.parameters import SPECS, check_consistency, check_value, defaults, resolve
from sled_ros.model.parameter_files import to_parameter_yaml
from sled_ros.nodes.foxglove import FoxgloveNode
from sled_ros.telemetry import cdr, topics
from sled_ros.nodes.analyzer import AnalyzerNode
from sled_ros.nodes.params import ParamsNode
from sled_ros.nodes.recorder import RecorderNode
from sled_ros.nodes.simulator import SimulatorNode

# 20 minutes of real time: longer than the module takes on a loaded machine
RUN = {'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 1200.0}


def bad_values(spec):
    """Values the parameter must refuse: not finite, out of range, of the wrong type."""
    if spec.kind is float:
        candidates = [('nan', math.nan), ('+inf', math.inf), ('-inf', -math.inf), ('1e300', 1e300),
                      ('-1e300', -1e300), ('text', 'soft'), ('bool', True)]
        if spec.low is not None:
            candidates += [('negative' if spec.low == 0 else 'below range', spec.low - max(1.0, abs(spec.low)))]
            if spec.low == 0 and spec.low_open:
                candidates += [('zero', 0.0)]
        if spec.high is not None:
            candidates += [('above range', spec.high * 2 + 1.0)]
    elif spec.kind is int:
        candidates = [('float', 1.5), ('text', 'x'), ('negative', -1), ('above range', 2**31), ('1e300', 1e300)]
    elif spec.kind is list:  # station names: each names a topic
        candidates = [('not a list', 'nose'), ('capital', ['Nose']), ('slash', ['a/b']), ('twice', ['a', 'a']),
                      ('empty name', ['']), ('seventeen', [f's{i}' for i in range(17)]), ('number', 12.0)]
    else:
        candidates = [('number', 12.0), ('missing file', '/nonexistent/sled_ros/file.csv')]
    return candidates


MATRIX = [(s.name, label, value) for s in SPECS for label, value in bad_values(s)]
# a station's coordinates, as the reference configuration's stations have them
MATRIX += [(name, label, value) for name in ('instruments.nose.x', 'instruments.payload.z')
           for label, value in [('nan', math.nan), ('+inf', math.inf), ('text', 'far'), ('above range', 51.0),
                                ('below range', -51.0), ('bool', True)]]
# just past each bound of the independent table of what a sled can be
MATRIX += [(name, label, value) for name in LIMITS for label, value, allowed in boundary_values(name) if not allowed]
BOUNDARIES = [(name, label, value, allowed) for name in LIMITS for label, value, allowed in boundary_values(name)]
INCONSISTENT = [
    {'profile.u_max': 50.0},  # below u0
    {'vertical.e1': 0.5},  # lever arm L1 <= 0
    {'rail.wavelength_min': 200.0},  # above wavelength_max
    {'limits.small_angle': 0.2},  # above max_angle
    {'initial.y': 0.0499, 'limits.max_displacement': 0.01},
]
# Bad values that depend on another parameter (the pace rate_hz x time_scale, at time_scale 1)
# or on what the node accepts beyond its declared range; the rest come from the declarations.
CROSS_PARAMETER = [('sled_simulator', 'rate_hz', 5000.0), ('sled_simulator', 'rate_hz', 0.0),
                   ('sled_simulator', 'time_scale', 8.0), ('sled_simulator', 'time_scale', 1e300),
                   ('sled_analyzer', 'window_s', 1e300),
                   ('sled_params', 'config_file', '/nonexistent.yaml')]  # read-only: loaded at start


def declared_bad_values(descriptor, value):
    """Values a parameter must refuse, from what its node declares (the descriptor that
    `ros2 param describe` shows): the wrong type, not finite, outside the declared range,
    not one of the declared choices, and any change at all of a read-only one."""
    kind = descriptor.type
    if kind == ParameterType.PARAMETER_DOUBLE:
        bad = [math.nan, math.inf, -math.inf, 'text', True]
        for r in descriptor.floating_point_range:
            bad += [r.from_value - max(1.0, abs(r.from_value)), r.to_value * 2 + 1.0]
    elif kind == ParameterType.PARAMETER_INTEGER:
        bad = [1.5, 'x', True]
        for r in descriptor.integer_range:
            bad += [r.from_value - 1, r.to_value + 1]
    elif kind == ParameterType.PARAMETER_BOOL:
        bad = ['yes', 1.0]
    elif kind == ParameterType.PARAMETER_STRING:
        bad = [12.0, ['a']]
        if descriptor.additional_constraints.startswith('one of:'):
            bad += ['none of these']
    elif kind == ParameterType.PARAMETER_STRING_ARRAY:
        bad = [12.0, 'not a list']
    else:
        raise AssertionError(f'{descriptor.name}: a parameter type the test does not know ({kind})')
    if descriptor.read_only:
        bad += [value + ['/other'] if isinstance(value, list) else f'{value}_other' if isinstance(value, str)
                else not value if isinstance(value, bool) else value + 1]
    return bad


def test_the_table_of_limits_covers_every_numeric_parameter():
    numeric = {s.name for s in SPECS if s.kind in (float, int)}
    assert numeric <= set(LIMITS)


@pytest.mark.parametrize('name, label, value, allowed', BOUNDARIES, ids=[f'{n}-{label}' for n, label, _, _ in BOUNDARIES])
def test_each_bound_is_where_a_sled_puts_it(name, label, value, allowed):
    reason = check_value(name, value)
    assert (reason is None) == allowed, reason or f'{name} = {value!r} is allowed'


@pytest.fixture(scope='module')
def live(tmp_path_factory):
    """params, simulator (real time), analyzer and recorder, running through the whole module."""
    from sled_ros.testing.harness import RosHarness
    tmp = tmp_path_factory.mktemp('live')
    harness = RosHarness()
    try:
        config = tmp / 'run.yaml'
        config.write_text(to_parameter_yaml(resolve(RUN)))
        params = harness.start(ParamsNode, config_file=str(config))
        # what the last test reads, and no more: the bag stays small however long the module takes
        recorder = harness.start(RecorderNode, root=str(tmp / 'bags'), topics=[topics.SLIPPERS, topics.CONFIG])
        harness.start(AnalyzerNode)
        harness.start(FoxgloveNode, port=0)  # a free port on 127.0.0.1
        sim = harness.start(SimulatorNode, time_scale=1.0, min_subscribers=2)
        # (generous: without a build ahead of time the integrator's first compile takes a minute or more)
        harness.wait_for(lambda: recorder.recording_run is not None and sim.position_s > 0.2, 180, 'the run and its bag')
        client_node = Node('bad_input_client', context=harness.context)
        clients = {name: client_node.create_client(SetParameters, f'/{name}/set_parameters')
                   for name in ('sled_params', 'sled_simulator', 'sled_analyzer', 'sled_recorder', 'sled_foxglove')}
        harness.spinner.add(client_node)
        harness.nodes.append(client_node)
        for client in clients.values():
            assert client.wait_for_service(timeout_sec=10)
        yield harness, params, sim, recorder, clients
    finally:
        harness.close()


def set_remote(clients, node, values):
    request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    future = clients[node].call_async(request)
    deadline = time.monotonic() + 10
    while not future.done():
        assert time.monotonic() < deadline, 'no answer'
        time.sleep(0.002)
    return future.result().results


@pytest.mark.parametrize('name, label, value', MATRIX, ids=[f'{n}-{label}' for n, label, _ in MATRIX])
def test_every_sled_parameter_refuses_every_bad_value(live, name, label, value):
    _, params, _, _, clients = live
    before = params.config
    results = set_remote(clients, 'sled_params', {name: value})
    assert not results[0].successful, results[0]
    assert results[0].reason.strip(), results[0]
    assert params.config == before


@pytest.mark.parametrize('values', INCONSISTENT, ids=lambda v: ','.join(v))
def test_inconsistent_combinations_are_refused_atomically(live, values):
    _, params, _, _, clients = live
    before = params.config
    request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    # one atomic call: no partial change either
    from rcl_interfaces.srv import SetParametersAtomically
    client = params.create_client(SetParametersAtomically, '/sled_params/set_parameters_atomically')
    assert client.wait_for_service(timeout_sec=5)
    future = client.call_async(SetParametersAtomically.Request(parameters=request.parameters))
    deadline = time.monotonic() + 10
    while not future.done():
        assert time.monotonic() < deadline
        time.sleep(0.002)
    result = future.result().result
    params.destroy_client(client)
    assert not result.successful
    assert result.reason
    assert params.config == before


def the_other_nodes_cases(harness):
    """(node, parameter, bad value) for every parameter every node but sled_params declares."""
    cases = list(CROSS_PARAMETER)
    for node in harness.nodes:
        if node.get_name() in ('sled_simulator', 'sled_analyzer', 'sled_recorder', 'sled_foxglove'):
            names = sorted(node.get_parameters_by_prefix(''))
            for name, descriptor in zip(names, node.describe_parameters(names)):
                cases += [(node.get_name(), name, bad)
                          for bad in declared_bad_values(descriptor, node.get_parameter(name).value)]
    return cases


def test_the_other_nodes_refuse_every_bad_value_of_every_parameter_they_declare(live):
    harness, _, sim, _, clients = live
    cases = the_other_nodes_cases(harness)
    covered = {(node, name) for node, name, _ in cases}
    assert {('sled_simulator', 'params_node'), ('sled_analyzer', 'params_node'), ('sled_recorder', 'root'),
            ('sled_simulator', 'use_sim_time'), ('sled_recorder', 'use_sim_time'), ('sled_simulator', 'stall_s'),
            ('sled_foxglove', 'port'), ('sled_foxglove', 'reliable')} <= covered
    accepted = []
    for node, name, value in cases:
        target = next(n for n in harness.nodes if n.get_name() == node)
        pace = sim.get_parameter('time_scale').value, sim.get_parameter('rate_hz').value
        before = target.get_parameter(name).value
        result = set_remote(clients, node, {name: value})[0]
        if result.successful or not result.reason.strip():
            accepted.append((node, name, value, result.reason))
        if (target.get_parameter(name).value, sim.get_parameter('time_scale').value,
                sim.get_parameter('rate_hz').value) != (before, *pace):
            accepted.append((node, name, value, 'changed'))
    assert accepted == [], accepted
    assert len(cases) > 100


def test_after_all_that_the_run_lost_nothing_and_the_bag_is_unharmed(live):
    harness, params, sim, recorder, _ = live
    assert sim.running
    assert sim.dropped == 0
    position = sim.position_s
    assert harness.call('/sled_recorder/stop', Trigger).success  # closes the bag, complete
    bag = recorder.closed[-1]
    assert Bag(bag).complete
    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts['/sled/config'] == 1  # nothing was republished: nothing changed
    stamps = cdr.TelemetryDecoder().decode(topics.SLIPPERS, [r for _, _, r in Bag(bag).messages([topics.SLIPPERS])])['stamp']
    assert list(stamps) == [k * 1_000_000 for k in range(len(stamps))]  # from the start, without a gap
    assert stamps[-1] / 1e9 >= position - 0.5


# ---- bad files given to the commands --------------------------------------------------------
def _file(tmp_path, kind):
    """A parameter file with one kind of fault; returns (path, what the message must name)."""
    path = tmp_path / 'bad.yaml'
    body = {
        'empty': '',
        'invalid yaml': 'sled_params: {ros__parameters: [unclosed\n',
        'unknown name': 'sled_params:\n  ros__parameters:\n    slipper:\n      ply_inner: 0.001\n',
        'wrong type': 'sled_params:\n  ros__parameters:\n    aero:\n      rho: dense\n',
        'profile rows missing': 'sled_params:\n  ros__parameters:\n    profile:\n      file: short.csv\n',
        'profile not monotonic': 'sled_params:\n  ros__parameters:\n    profile:\n      file: back.csv\n',
        'misspelled section': 'sled_parms:\n  ros__parameters:\n    slipper:\n      play_inner: 0.001\n',
        'no sled_params section': 'sled_simulator:\n  ros__parameters:\n    rate_hz: 500.0\n',
        'a key twice': 'sled_params:\n  ros__parameters:\n    wind:\n      force: 1.0\n      force: 2.0\n',
        'a key dotted and nested': ('sled_params:\n  ros__parameters:\n    wind.force: 1.0\n    wind:\n'
                                    '      force: 2.0\n'),
        'two sled_params sections': ('sled_params:\n  ros__parameters:\n    wind: {force: 1.0}\n'
                                     'sled_params:\n  ros__parameters:\n    wind: {force: 2.0}\n'),
        'too large': 'sled_params:\n  ros__parameters:\n' + ''.join(f'    k{i}: {i}\n' for i in range(80_000)),
    }[kind]
    path.write_text(body)
    (tmp_path / 'short.csv').write_text('t,u\n0,100\n1\n2,100\n')
    (tmp_path / 'back.csv').write_text('t,u\n0,100\n2,100\n1,100\n')
    key = {'unknown name': 'slipper.ply_inner', 'wrong type': 'aero.rho', 'profile rows missing': 'profile.file',
           'profile not monotonic': 'profile.file', 'misspelled section': 'sled_parms',
           'no sled_params section': 'no sled_params section', 'a key twice': "'force' is given twice (lines 4 and 5)",
           'a key dotted and nested': "'wind.force' is given twice (lines 3 and 5)",
           'two sled_params sections': "'sled_params' is given twice (lines 1 and 4)",
           'too large': 'larger than a parameter file can be'}.get(kind)
    return path, key


FILE_FAULTS = ['missing', 'empty', 'invalid yaml', 'unknown name', 'wrong type', 'profile rows missing',
               'profile not monotonic', 'misspelled section', 'no sled_params section', 'a key twice',
               'a key dotted and nested', 'two sled_params sections', 'too large', 'not a regular file']
COMMANDS = {'run': ['run', '--config'], 'modes': ['modes', '--config'],
            'sweep': ['sweep', '--set', 'slipper.play_inner=0:0.001:2', '--config'], 'demo': ['demo', '--config']}


@pytest.mark.parametrize('command', sorted(COMMANDS))
@pytest.mark.parametrize('fault', FILE_FAULTS)
def test_commands_refuse_bad_files_in_one_line(tmp_path, command, fault):
    if fault == 'missing':
        path, key = tmp_path / 'nope.yaml', None
    elif fault == 'not a regular file':  # read without a bound, it never ends
        path, key = Path('/dev/zero'), 'not a regular file'
    else:
        path, key = _file(tmp_path, fault)
    result = subprocess.run([sys.executable, '-P', '-m', 'sled_ros.cli', *COMMANDS[command], str(path)],
                            capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert str(path) in lines[0], result.stderr
    assert key is None or key in lines[0]
    assert 'Traceback' not in result.stderr


def test_the_params_node_refuses_a_bad_file_at_start(tmp_path):
    path, _ = _file(tmp_path, 'wrong type')
    result = subprocess.run([sys.executable, '-P', '-m', 'sled_ros.nodes.params', '--ros-args', '-p',
                             f'config_file:={path}'], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert result.returncode == 2
    assert 'aero.rho' in result.stdout + result.stderr


def test_the_reference_configuration_passes_every_check():
    assert check_consistency(defaults()) == []


REFERENCE_FILE = str(REPO / 'config' / 'holloman_1961.yaml')
BAD_ARGUMENTS = {  # what the one line must say
    'a rate the disk cannot take': (['run', '--config', REFERENCE_FILE, '--rate-hz', '1e9', '--out', 'b'], 'rate_hz'),
    'no rate at all': (['run', '--config', REFERENCE_FILE, '--rate-hz', '0', '--out', 'b'], 'rate_hz'),
    'a filter at Nyquist': (['run', '--config', REFERENCE_FILE, '--set', 'instruments.bandwidth_hz=500', '--out', 'b'],
                            'below half the sample rate'),
    'a speed past any sled': (['modes', '--config', REFERENCE_FILE, '--speed', '1e300'], 'speed'),
    'an SRS of 1e8 frequencies an octave': (['srs', str(REPO / 'bags' / 'reference'), '--station', 'nose',
                                             '--per-octave', '100000000'], 'per_octave'),
    'a grid of 1e8 cases': (['sweep', '--config', REFERENCE_FILE, '--set', 'slipper.play_inner=0:0.01:10000',
                             '--set', 'slipper.play_outer=0:0.01:10000', '--out', 's.csv'], '1e+08 cases'),
    'a scheduler that is not Dask': (['sweep', '--config', REFERENCE_FILE, '--set', 'slipper.play_inner=1e-4,2e-4',
                                      '--scheduler', 'foo://x', '--out', 't.csv'], 'foo://x'),
    'a sweep that is not a CSV': (['sweep', '--config', REFERENCE_FILE, '--set', 'slipper.play_inner=1e-4,2e-4',
                                   '--out', 'sweeps/play'], '.csv'),
    'a plot in no folder': (['analyze', str(REPO / 'bags' / 'reference'), '--plot', 'nowhere/x.png'], 'nowhere'),
    'a dangling link as the bag': (['run', '--config', REFERENCE_FILE, '--out', 'dangling'], 'exists already'),
    'a parameter file played as a bag': (['play', REFERENCE_FILE], 'not an mcap file'),
    'a bag that is not there played': (['play', 'dangling'], 'no such bag'),
    'a play rate below 0': (['play', str(REPO / 'bags' / 'reference'), '--rate', '-1'], '--rate'),
    'a topic the bag lacks played': (['play', str(REPO / 'bags' / 'reference'), '--topics', '/sled/nope'], '/sled/nope'),
    'only /clock played without a clock': (['play', str(REPO / 'bags' / 'reference'), '--topics', '/clock',
                                            '--no-clock'], 'nothing to play'),
    'a start past the bag': (['play', str(REPO / 'bags' / 'reference'), '--start', '99'], 'outside the bag'),
    'a player waiting for 101 subscribers': (['play', str(REPO / 'bags' / 'reference'), '--min-subscribers', '101'],
                                             '--min-subscribers 101: must be 0 to 100'),
    'a play rate just past the top': (['play', str(REPO / 'bags' / 'reference'), '--rate', '1000.001'],
                                      '--rate 1000.001:'),
    'an empty --fit': (['identify', str(REPO / 'bags' / 'reference'), '--config', REFERENCE_FILE, '--fit', ''],
                       '--fit ""'),
    'an empty --stations': (['identify', str(REPO / 'bags' / 'reference'), '--config', REFERENCE_FILE, '--stations', ''],
                            '--stations ""'),
    'an empty --out': (['run', '--config', REFERENCE_FILE, '--out', ''], '--out ""'),
    'an --out of 300 characters': (['run', '--config', REFERENCE_FILE, '--out', 'b' * 300], 'a name of 300 bytes'),
    'an --out whose files would be too long': (['run', '--config', REFERENCE_FILE, '--out', 'b' * 252],
                                               'the file system takes 255 at most'),
}


@pytest.mark.parametrize('case', sorted(BAD_ARGUMENTS))
def test_bad_arguments_get_one_line_status_2_and_nothing_on_disk(tmp_path, case):
    args, fragment = BAD_ARGUMENTS[case]
    (tmp_path / 'dangling').symlink_to(tmp_path / 'no-such-target')
    before = sorted(p.name for p in tmp_path.iterdir())
    result = sled(*args, cwd=tmp_path, timeout=120)
    assert result.returncode == 2, result.stdout + result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert fragment in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing made, nothing changed


def test_the_demo_refuses_a_filter_at_nyquist_before_starting_a_node(tmp_path):
    config = tmp_path / 'nyquist.yaml'
    config.write_text(to_parameter_yaml(resolve({'instruments.bandwidth_hz': 500.0})))
    result = sled('demo', '--config', config, '--out-dir', tmp_path / 'bags', timeout=120)
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'below half the sample rate' in result.stderr
    assert not (tmp_path / 'bags').exists()
