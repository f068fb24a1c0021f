"""The nodes, started in this process, exchanging real messages and real parameters."""

import math
import subprocess
import time

import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from sled_ros.telemetry import cdr, diagnostics as diag, topics
from sled_ros.model import resolve
from sled_ros.model.parameter_files import parse_parameters
from sled_ros.model.units import LB_PER_FT
from sled_ros.nodes.analyzer import AnalyzerNode
from sled_ros.nodes.flow_control import DISCOVERY_S
from sled_ros.nodes.params import ParamsNode
from sled_ros.nodes.recorder import RecorderNode
from sled_ros.nodes.simulator import SimulatorNode

SHORT = {'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 1.0}  # 1001 samples at 1 kHz


def params_file(tmp_path, overrides):
    from sled_ros.model.parameter_files import to_parameter_yaml
    path = tmp_path / 'sled.yaml'
    path.write_text(to_parameter_yaml(resolve(overrides)))
    return str(path)


def stamps(probe, topic=topics.SLIPPERS):
    return cdr.TelemetryDecoder().decode(topic, probe.received[topic])['stamp']


def set_parameters(ros, node, **values):
    request = SetParameters.Request()
    request.parameters = [Parameter(name, value=value).to_parameter_msg() for name, value in values.items()]
    return ros.call(f'/{node}/set_parameters', SetParameters, request).results


def diagnostics(probe):
    return [{kv.key: kv.value for kv in msg.status[0].values} | {'_level': msg.status[0].level, '_message': msg.status[0].message}
            for msg in probe.decoded(topics.DIAGNOSTICS) if msg.status[0].name == 'sled_simulator']


def finished(sim_node):
    return lambda: sim_node.finished


def test_real_time_samples_arrive_at_the_rate_with_contiguous_stamps_and_clock(ros, tmp_path):
    probe = ros.probe(topics.SLIPPERS, topics.ODOM, topics.ACCEL, topics.CLOCK, topics.DIAGNOSTICS)
    ros.start(ParamsNode, config_file=params_file(tmp_path, SHORT))
    sim = ros.start(SimulatorNode, min_subscribers=1, time_scale=1.0, rate_hz=1000.0)
    ros.wait_for(finished(sim), 20, 'the run')
    ros.wait_for(lambda: len(probe.received[topics.SLIPPERS]) == 1001, 5, 'the last samples')
    for topic in (topics.SLIPPERS, topics.ODOM, topics.ACCEL):  # every sample, stamps k / rate_hz
        assert list(stamps(probe, topic)) == [k * 1_000_000 for k in range(1001)]
    # paced by the wall clock: 1 s of simulation took about 1 s
    diag = diagnostics(probe)
    assert diag[0]['config_source'] == 'sled_params'
    assert diag[-1]['state'] == 'finished'
    clock = stamps(probe, topics.CLOCK)  # best effort, as ROS expects: a subset, in order, to the end
    assert len(clock) > 500
    assert set(clock) <= set(range(0, 1_001_000_000, 1_000_000))
    assert np.all(np.diff(clock) > 0)
    assert clock[-1] == 1_000_000_000
    assert sim.dropped == 0


def test_a_namespace_moves_the_topics_the_services_and_the_parameter_node(ros, tmp_path):
    space = ['--ros-args', '-r', '__ns:=/track2']
    probe = ros.probe(topics.SLIPPERS, cli_args=space)
    ros.start(ParamsNode, cli_args=space, config_file=params_file(tmp_path, SHORT))
    recorder = ros.start(RecorderNode, cli_args=space, root=str(tmp_path / 'bags'))
    sim = ros.start(SimulatorNode, cli_args=space, autostart=False, time_scale=0.0, min_subscribers=2)
    ros.wait_for(lambda: sim.config_source == 'sled_params', 10, 'sled_params of /track2 to be heard')
    assert ros.call('/track2/sled_simulator/start', Trigger).success  # ~/start inside the namespace
    ros.wait_for(lambda: sim.finished and len(probe.received[topics.SLIPPERS]) == 1001, 20, 'the run')
    assert list(stamps(probe)) == [k * 1_000_000 for k in range(1001)]
    assert sim.count_publishers('/track2/sled/slippers') == 1
    assert sim.count_publishers(topics.SLIPPERS) == 0
    assert sim.count_publishers(topics.DIAGNOSTICS) >= 1  # /diagnostics stays absolute
    ros.wait_for(lambda: recorder.closed, 10, 'the bag')
    from sled_ros.bag import Bag
    assert Bag(recorder.closed[0]).topics[topics.SLIPPERS].count == 1001  # kept under the suite's own name


def test_two_namespaced_suites_side_by_side_each_record_their_own_whole_run(ros, tmp_path):
    """Two sleds in one domain: /track1 runs 1 s, /track2 2 s; each bag has its own run, every
    sample of it, and its own suite's statuses only (read with the mcap package)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    holds = {'/track1': 1.0, '/track2': 2.0}
    sims, recorders = {}, {}
    for space, hold in holds.items():
        args = ['--ros-args', '-r', f'__ns:={space}']
        folder = tmp_path / space.strip('/')
        folder.mkdir()
        ros.start(ParamsNode, cli_args=args, config_file=params_file(folder, dict(SHORT, **{'profile.hold_s': hold})))
        recorders[space] = ros.start(RecorderNode, cli_args=args, root=str(folder / 'bags'))
        ros.start(AnalyzerNode, cli_args=args)
    for space in holds:  # each waits for its own recorder and analyzer
        sims[space] = ros.start(SimulatorNode, cli_args=['--ros-args', '-r', f'__ns:={space}'], time_scale=0.0,
                                min_subscribers=2, min_station_subscribers=2, config_wait_s=10.0)
    ros.wait_for(lambda: all(r.closed for r in recorders.values()), 60, 'both bags')
    for space, hold in holds.items():
        counts, statuses, clock = {}, set(), []
        with open(next(recorders[space].closed[0].glob('*.mcap')), 'rb') as handle:
            for _, channel, _, message in make_reader(handle, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                if channel.topic == topics.DIAGNOSTICS:
                    statuses.update(status.name for status in message.status)
                elif channel.topic == topics.CLOCK:
                    clock.append(message.clock.sec * 1_000_000_000 + message.clock.nanosec)
        n = round(hold * 1000) + 1
        assert counts[topics.SLIPPERS] == n, space
        assert counts['/sled/imu/payload'] == n, space
        assert clock == [k * 1_000_000 for k in range(n)], space  # its own sled's clock, not the other's
        assert f'{space[1:]}/sled_simulator' in statuses
        assert all(name.startswith(space[1:] + '/') for name in statuses), statuses


def test_a_remap_renames_a_topic_of_a_node(ros, tmp_path):
    remap = ['--ros-args', '-r', '/sled/slippers:=/track2/slippers']
    probe = ros.probe(topics.SLIPPERS, cli_args=remap)  # (the sled's subscriber QoS, on the new name)
    sim = ros.start(SimulatorNode, cli_args=remap, config_wait_s=0.0, time_scale=0.0, rate_hz=100.0)
    ros.wait_for(lambda: sim.finished, 20, 'the run on the new name')
    assert sim.count_publishers('/track2/slippers') == 1
    assert sim.count_publishers(topics.SLIPPERS) == 0
    assert len(probe.received[topics.SLIPPERS]) == sim.progress.n_samples


def test_float_parameters_take_integers_at_start_up_but_live_types_stay_strict(ros, tmp_path):
    overrides = tmp_path / 'overrides.yaml'
    overrides.write_text('sled_params:\n  ros__parameters:\n    slipper:\n      play_inner: 0\n')
    params = ros.start(ParamsNode, cli_args=['--ros-args', '--params-file', str(overrides)],
                       config_file=params_file(tmp_path, SHORT))
    sim = ros.start(SimulatorNode, cli_args=['--ros-args', '-p', 'time_scale:=0', '-p', 'rate_hz:=500'],
                    autostart=False)
    assert params.get_parameter('slipper.play_inner').value == 0.0
    assert params.config['slipper.play_inner'] == 0.0
    assert (sim.get_parameter('time_scale').value, sim.get_parameter('rate_hz').value) == (0.0, 500.0)
    assert isinstance(sim.get_parameter('time_scale').value, float)
    (result,) = set_parameters(ros, 'sled_params', **{'slipper.play_inner': 1})  # live: an integer is refused
    assert not result.successful
    assert 'type' in result.reason.lower()


def test_a_paced_run_is_never_ahead_of_the_wall_clock(ros, tmp_path):
    """At time_scale 1 the last of 3001 samples is due 3.000 s after the first (wall_start_ns on
    /diagnostics): the run cannot end sooner, however fast the machine. How close behind it
    keeps is a figure of bench/stream.py, not of a test."""
    import time
    probe = ros.probe(topics.DIAGNOSTICS)
    ros.start(ParamsNode, config_file=params_file(tmp_path, dict(SHORT, **{'profile.hold_s': 3.0})))
    sim = ros.start(SimulatorNode, time_scale=1.0)
    ros.wait_for(finished(sim), 20, 'the run')
    seen_end = time.time_ns()
    starts = [int(d['wall_start_ns']) for d in diagnostics(probe) if int(d.get('wall_start_ns', 0))]
    assert starts
    assert max(starts) - min(starts) < 1e6  # one anchor, told in every status (to the clocks' reading)
    assert seen_end - max(starts) >= 3.0e9 - 1e6


def test_a_paced_run_is_anchored_no_sooner_than_the_start_gate_opens(ros, tmp_path):
    """Its first sample is due DISCOVERY_S after its publishers were made at the soonest, so
    that a subscriber in another process, already running, is matched before it."""
    import time
    probe = ros.probe(topics.DIAGNOSTICS, topics.SLIPPERS)
    ros.start(ParamsNode, config_file=params_file(tmp_path, SHORT))
    made = time.time_ns()
    sim = ros.start(SimulatorNode, time_scale=1.0)
    ros.wait_for(finished(sim), 20, 'the run')
    starts = {int(d['wall_start_ns']) for d in diagnostics(probe) if int(d.get('wall_start_ns', 0))}
    assert min(starts) - made >= DISCOVERY_S * 1e9
    assert len(probe.received[topics.SLIPPERS]) == 1001


def test_a_live_play_change_shows_in_config_and_in_the_slipper_forces(ros, tmp_path):
    probe = ros.probe(topics.SLIPPERS, topics.CONFIG)
    cfg = {'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 4.0, 'rail.amplitude': 0.0, 'wind.force': 3000.0}
    ros.start(ParamsNode, config_file=params_file(tmp_path, cfg))
    sim = ros.start(SimulatorNode, min_subscribers=1, time_scale=1.0)
    ros.wait_for(lambda: sim.position_s > 1.5, 10, 'the first 1.5 s')
    asked_at = sim.position_s
    results = set_parameters(ros, 'sled_params', **{'slipper.play_inner': 1.5e-3, 'slipper.play_outer': 1.5e-3})
    assert all(r.successful for r in results)
    ros.wait_for(finished(sim), 20, 'the run')
    ros.wait_for(lambda: len(probe.received[topics.SLIPPERS]) == 4001, 5, 'every sample')
    latest = parse_parameters(probe.decoded(topics.CONFIG)[-1].data, 'sled_params')
    assert latest['slipper.play_inner'] == 1.5e-3
    # the play the slippers felt: e - (-S / k) for slippers in contact, before and after
    tel = cdr.TelemetryDecoder().decode(topics.SLIPPERS, probe.received[topics.SLIPPERS])
    t = tel['stamp'] / 1e9
    k = resolve(cfg)['slipper.front.stiffness']
    for joint in ('front_left', 'front_right'):
        e, force = tel[f'{joint}.position'], tel[f'{joint}.effort']
        felt = np.abs(e) - np.abs(force) / k
        contact = force != 0
        old = contact & np.isclose(felt, 0.0026 * 0.3048, rtol=1e-6, atol=0)
        new = contact & np.isclose(felt, 1.5e-3, rtol=1e-6, atol=0)
        assert np.array_equal(old | new, contact)  # every contact with one play or the other
        assert old.sum() > 50
        assert new.sum() > 50
        assert t[old].max() < t[new].min()  # one change, once: the old play, then the new
        assert t[new].min() > asked_at  # not before it was asked for
    assert list(tel['stamp']) == [i * 1_000_000 for i in range(4001)]  # the state carried on, nothing lost


@pytest.mark.parametrize('name, value, fragment', [
    ('slipper.play_inner', float('nan'), 'nan'),
    ('slipper.play_inner', math.inf, ''),
    ('slipper.play_inner', -math.inf, ''),
    ('slipper.play_inner', -1e-3, ''),
    ('slipper.front.stiffness', 0.0, 'out of range'),
    ('lateral.mass', 1e300, ''),
    ('lateral.mass', 'heavy', ''),
    ('rail.seed', 1.5, ''),
    ('profile.u_max', 10.0, 'u_max'),
])
def test_invalid_values_are_refused_with_a_reason_and_the_run_goes_on(ros, tmp_path, name, value, fragment):
    probe = ros.probe(topics.SLIPPERS, topics.CONFIG)
    params = ros.start(ParamsNode, config_file=params_file(tmp_path, SHORT))
    before = params.config
    sim = ros.start(SimulatorNode, min_subscribers=1, time_scale=2.0)
    ros.wait_for(lambda: sim.position_s > 0.1, 10, 'the start')
    result, = set_parameters(ros, 'sled_params', **{name: value})
    assert not result.successful
    assert result.reason
    assert fragment in result.reason
    assert params.config == before
    ros.wait_for(finished(sim), 20, 'the run')
    ros.wait_for(lambda: len(probe.received[topics.SLIPPERS]) == 1001, 5, 'every sample')
    assert list(stamps(probe)) == [k * 1_000_000 for k in range(1001)]
    assert len(probe.received[topics.CONFIG]) == 1  # nothing was republished: nothing changed


def quartic_frequencies(cfg, speed, thrust):
    """n1, n2 [Hz] of the linearized lateral model (docs/model.md, "Linearized system"), written
    out here from its equations: the analyzer's figures are checked against this, not against
    the analysis code it calls."""
    m, iz, d, rho = cfg['lateral.mass'], cfg['lateral.inertia_z'], cfg['lateral.gauge'], cfg['aero.rho']
    l1, l2, l3 = cfg['lateral.l_front'], cfg['lateral.l_rear'], cfg['lateral.l_coupling']
    kf, kr = cfg['slipper.front.stiffness'], cfg['slipper.rear.stiffness']
    k, el, em = kf + kr, kf * l1 - kr * l2, kf * l1**2 + kr * l2**2
    yb, nb, nr = (rho / 2 * d**2 * cfg['aero.c_y_beta'], rho / 2 * d**3 * cfg['aero.c_n_beta'],
                  rho / 2 * d**4 * cfg['aero.c_n_r'])
    u, stiff = speed, 2 * em - thrust * l3
    coefficients = [m * iz, u * (yb * iz - m * nr), m * stiff + 2 * k * iz - u**2 * (m * nb + yb * nr),
                    u * (yb * stiff - 2 * k * nr - 2 * el * nb), 2 * k * stiff - 4 * el**2 + u**2 * (2 * el * yb - 2 * k * nb)]
    return sorted((r.imag / (2 * np.pi) for r in np.roots(coefficients) if r.imag > 0), reverse=True)


def test_analyzer_frequency_equals_the_linear_prediction(ros, tmp_path):
    cfg = {'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 4.0, 'rail.amplitude': 0.0,
           'rail.vertical_amplitude': 0.0, 'slipper.play_inner': 0.0, 'slipper.play_outer': 0.0, 'initial.psi': 1e-3}
    probe = ros.probe(topics.ANALYSIS)
    ros.start(ParamsNode, config_file=params_file(tmp_path, cfg))
    analyzer = ros.start(AnalyzerNode, window_s=2.0, hop_s=0.5)
    sim = ros.start(SimulatorNode, min_subscribers=1, time_scale=0.0)
    ros.wait_for(finished(sim), 30, 'the run')
    ros.wait_for(lambda: analyzer.published >= 5, 10, 'the analyses')
    last = {s.name: {kv.key: kv.value for kv in s.values} for s in probe.decoded(topics.ANALYSIS)[-1].status}
    config = resolve(cfg)
    drag = 0.5 * config['aero.rho'] * 300.0**2 * config['aero.drag_area']  # T* at a constant speed
    n1, n2 = quartic_frequencies(config, 300.0, drag)
    assert float(last['lateral_linear']['n1_hz']) == pytest.approx(n1, rel=1e-6)
    assert float(last['lateral_linear']['n2_hz']) == pytest.approx(n2, rel=1e-6)
    assert last['lateral_linear']['stable'] == 'true'
    for channel in ('yaw', 'front_beam', 'rear_beam'):
        dominant = float(last[channel]['dominant_hz'])
        assert min(abs(dominant - n1), abs(dominant - n2)) < 0.25, channel
    assert float(last['vertical_modes']['f1_hz']) == pytest.approx(13.48, abs=0.01)
    assert float(last['yaw']['window_s']) == 2.0


def test_unstable_configuration_stops_cleanly_with_an_error(ros, tmp_path):
    unstable = {'slipper.front.stiffness': 2e3 * LB_PER_FT, 'slipper.rear.stiffness': 4e3 * LB_PER_FT,
                'slipper.play_inner': 0.0, 'slipper.play_outer': 0.0, 'aero.c_y_beta': 1.0}
    probe = ros.probe(topics.SLIPPERS, topics.ODOM, topics.DIAGNOSTICS)
    ros.start(ParamsNode, config_file=params_file(tmp_path, unstable))
    sim = ros.start(SimulatorNode, min_subscribers=1, time_scale=0.0)
    ros.wait_for(finished(sim), 30, 'the run')
    ros.wait_for(lambda: any(d['_level'] == diag.ERROR for d in diagnostics(probe)), 5, 'the error')
    error = next(d for d in diagnostics(probe) if d['_level'] == diag.ERROR)
    assert 'diverged' in error['_message']
    assert error['state'] == 'diverged'
    n = sim.samples_published
    assert 0 < n
    assert n < sim.progress.n_samples
    ros.wait_for(lambda: len(probe.received[topics.SLIPPERS]) == n, 5, 'the samples')
    tel = cdr.TelemetryDecoder().decode(topics.SLIPPERS, probe.received[topics.SLIPPERS])
    assert all(np.isfinite(v).all() for v in tel.values())


def test_services_start_stop_reset(ros, tmp_path):
    ros.start(ParamsNode, config_file=params_file(tmp_path, dict(SHORT, **{'profile.hold_s': 5.0})))
    sim = ros.start(SimulatorNode, autostart=False, time_scale=1.0)
    assert not sim.running
    started = ros.call('/sled_simulator/start', Trigger)
    assert started.success
    assert 'started' in started.message
    ros.wait_for(lambda: sim.position_s > 0.3, 5, 'progress')
    assert not ros.call('/sled_simulator/start', Trigger).success  # already running
    stopped = ros.call('/sled_simulator/stop', Trigger)
    assert stopped.success
    assert sim.wait_parked(10)  # the run loop publishes no more
    t_stop = sim.position_s
    assert not ros.call('/sled_simulator/stop', Trigger).success  # a round trip later: still stopped
    assert sim.position_s == t_stop  # paused
    run_id = sim.run_id
    assert ros.call('/sled_simulator/start', Trigger).success
    assert sim.run_id == run_id  # resumed
    assert ros.call('/sled_simulator/reset', Trigger).success
    assert sim.run_id == ''  # no run
    assert ros.call('/sled_simulator/start', Trigger).success
    assert sim.run_id not in ('', run_id)  # a new one
    assert sim.position_s < 0.2  # a new run from t = 0


def test_without_sled_params_the_reference_configuration_runs(ros):
    probe = ros.probe(topics.DIAGNOSTICS, topics.SLIPPERS)
    sim = ros.start(SimulatorNode, time_scale=0.0, config_wait_s=0.2)
    ros.wait_for(lambda: sim.position_s > 1.0, 10, 'the run')
    assert sim.config_source == 'reference'
    ros.wait_for(lambda: any(d.get('config_source') == 'reference' for d in diagnostics(probe)), 5, 'diagnostics')


def test_sled_params_declaring_its_parameters_starts_no_run_before_its_whole_configuration(ros):
    """A starting sled_params declares its parameters one /parameter_events message at a time
    and publishes /sled/config only then: a simulator started with it waits for the whole (it
    once ran the file's constant speed for the default's 15 s, 15001 samples, not 2001)."""
    probe = ros.probe(topics.PARAMETER_EVENTS)
    sim = ros.start(SimulatorNode, time_scale=0.0, config_wait_s=30.0)
    declaring = ros.add(Node(topics.PARAMS, context=ros.context))  # a sled_params half-way through its start-up
    ros.wait_for(lambda: all(node.count_publishers(topics.PARAMETER_EVENTS) >= 3 for node in (sim, probe)), 10,
                 'the declaring node in the graph')
    for name, value in (('profile.u0', 300.0), ('profile.u_max', 300.0)):
        declaring.declare_parameter(name, value)
    ros.wait_for(lambda: sum(m.node == f'/{topics.PARAMS}' for m in probe.decoded(topics.PARAMETER_EVENTS)) >= 2, 10,
                 'the declarations on /parameter_events')
    time.sleep(0.5)  # (the simulator's subscription had as long as the probe's)
    assert (sim.config_source, sim.run_id) == ('reference', '')


def test_a_run_at_time_scale_0_waits_for_a_first_subscriber_and_gives_it_every_sample(ros):
    sim = ros.start(SimulatorNode, time_scale=0.0, config_wait_s=0.0, rate_hz=100.0)
    ros.wait_for(lambda: sim.run_id, 10, 'the run to be made')
    time.sleep(2 * DISCOVERY_S)
    assert sim.samples_published == 0
    probe = ros.probe(topics.SLIPPERS)
    ros.wait_for(lambda: sim.finished, 20, 'the run')
    assert len(probe.received[topics.SLIPPERS]) == sim.progress.n_samples


class SlowWarmUp(SimulatorNode):
    """A simulator whose warm-up outlasts its config_wait_s, as on a busy machine."""
    def _warm_up(self):
        super()._warm_up()
        time.sleep(1.5)


def test_the_configuration_wait_counts_from_the_first_spin_not_from_a_slow_warm_up(ros, tmp_path):
    ros.start(ParamsNode, config_file=params_file(tmp_path, SHORT))  # the short run: 1.001 s
    sim = ros.start(SlowWarmUp, time_scale=0.0, config_wait_s=1.0)
    ros.wait_for(lambda: sim.run_id, 20, 'the run')
    assert sim.config_source == 'sled_params'
    assert sim.run_duration_s == pytest.approx(1.001)


def test_sigint_while_the_integrator_compiles_ends_the_simulator_without_waiting_for_the_compile(ros, tmp_path):
    """No ahead-of-time build (an empty numba cache): the simulator says it compiles, and a SIGINT
    then ends it before the compile (seconds) is done; rclpy's handler used to wait for it."""
    import os
    import signal
    import subprocess
    import sys
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros.domain_id), NUMBA_CACHE_DIR=str(tmp_path))
    proc = subprocess.Popen([sys.executable, '-P', '-m', 'sled_ros.nodes.simulator'], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        assert 'compiling the integrator' in proc.stdout.readline()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0
        assert 'integrator compiled' not in proc.stdout.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def run_node(node: str, args, cwd, domain_id: int | None = None) -> subprocess.CompletedProcess:
    """A node's executable with `--ros-args ARGS` (on the test's own domain, if it gets as far as DDS)."""
    import os
    import sys
    (cwd / 'BROKEN').write_text('sled_params:\n  ros__parameters: [\n')
    (cwd / 'TYPO').write_text('sled_params:\n  ros__parameters:\n    slipper.front.stifness: 1.0e+8\n')
    env = dict(os.environ, **({'ROS_DOMAIN_ID': str(domain_id)} if domain_id is not None else {}))
    return subprocess.run([sys.executable, '-P', '-m', f'sled_ros.nodes.{node}', '--ros-args', *args], cwd=cwd,
                          capture_output=True, text=True, timeout=60, env=env)


@pytest.mark.parametrize('args, says', [
    (['--params-file', '/nonexistent.yaml'], 'error: --params-file /nonexistent.yaml: no such file'),
    (['--params-file', '/dev/zero'], 'error: --params-file /dev/zero: not a regular file'),
    (['--params-file', 'BROKEN'], 'error: --params-file BROKEN: not valid YAML at line'),
])
@pytest.mark.parametrize('node', ['params', 'simulator', 'recorder', 'analyzer', 'player'])
def test_a_params_file_that_cannot_be_read_is_one_line_and_status_2_for_every_node(tmp_path, node, args, says):
    result = run_node(node, args, tmp_path)
    assert result.returncode == 2
    assert says in result.stdout
    assert 'Traceback' not in result.stdout + result.stderr


@pytest.mark.parametrize('args', [['--params-file', 'TYPO'], ['-p', 'slipper.front.stifness:=1.0e+8']])
def test_sled_params_refuses_a_name_it_does_not_know_and_names_the_nearest(ros, tmp_path, args):
    result = run_node('params', args, tmp_path, ros.domain_id)
    assert result.returncode == 2
    assert ("error: sled_params: unknown parameter 'slipper.front.stifness' (did you mean 'slipper.front.stiffness'?)"
            in result.stdout)


def test_params_node_descriptors_have_units_and_ranges(ros):
    params = ros.start(ParamsNode)
    stiffness = params.describe_parameter('slipper.front.stiffness')
    assert '[N/m]' in stiffness.description
    assert stiffness.floating_point_range[0].to_value == 1e10
    assert params.describe_parameter('rail.seed').integer_range[0].to_value == 2**31 - 1
    assert params.get_parameter('slipper.play_inner').value == pytest.approx(0.0026 * 0.3048)


def test_bringup_runs_the_nodes_in_one_process_and_passes_ros_args(ros, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    from sled_ros.model.parameter_files import to_parameter_yaml
    path = tmp_path / 'short.yaml'
    path.write_text(to_parameter_yaml(resolve(SHORT)) + 'sled_simulator:\n  ros__parameters:\n    rate_hz: 500.0\n')
    probe = ros.probe(topics.SLIPPERS, topics.ANALYSIS)
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros.domain_id))
    proc = subprocess.Popen([sys.executable, '-P', '-m', 'sled_ros.nodes.bringup', '--ros-args', '--params-file',
                             str(path), '-p', 'time_scale:=0.0', '-p', 'min_subscribers:=3', '-p', 'window_s:=0.5', '-p', 'hop_s:=0.25',
                             '-p', f'root:={tmp_path / "bags"}'],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    try:
        ros.wait_for(lambda: len(probe.received[topics.SLIPPERS]) == 501, 180, 'the run (501 samples at 500 Hz)')
        assert list(stamps(probe)) == [k * 2_000_000 for k in range(501)]  # rate_hz from the params file
        ros.wait_for(lambda: len(probe.received[topics.ANALYSIS]) >= 1, 10, 'the analyzer in the same process')
        from sled_ros.bag import Bag
        ros.wait_for(lambda: any((p / 'metadata.yaml').exists() for p in (tmp_path / 'bags').glob('*')), 10,
                     'the recorder in the same process')
        (bag,) = (tmp_path / 'bags').iterdir()
        assert Bag(bag).topics[topics.SLIPPERS].count == 501
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_sigint_closes_the_bag_while_the_nodes_can_still_log_to_rosout(ros, tmp_path):
    """SIGINT to a recorder mid-run: it closes its bag complete and says so, on /rosout too (the
    executable closes its nodes before it ends the context), without any error, and exits 0."""
    import os
    import signal
    import subprocess
    import sys
    from rcl_interfaces.msg import Log
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sled_ros.bag import Bag
    logs = []
    listener = Node('rosout_listener', context=ros.context)
    ros.nodes.append(listener)
    listener.create_subscription(Log, '/rosout', logs.append, QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    ros.spinner.add(listener)
    ros.start(ParamsNode, config_file=params_file(tmp_path, dict(SHORT, **{'profile.hold_s': 30.0})))
    sim = ros.start(SimulatorNode, time_scale=1.0, min_subscribers=1)
    proc = subprocess.Popen([sys.executable, '-P', '-m', 'sled_ros.nodes.recorder', '--ros-args', '-p',
                             f'root:={tmp_path / "bags"}'], env=dict(os.environ, ROS_DOMAIN_ID=str(ros.domain_id)),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    try:
        ros.wait_for(lambda: sim.position_s > 1.0 and list((tmp_path / 'bags').glob('run_*')), 30, 'the recording')
        proc.send_signal(signal.SIGINT)
        output, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, output
    assert 'closed' in output, output
    assert 'Failed' not in output, output
    assert 'Traceback' not in output, output
    (bag,) = (tmp_path / 'bags').glob('run_*')
    assert Bag(bag).complete
    ros.wait_for(lambda: any(m.name == 'sled_recorder' and m.msg.startswith('closed') for m in logs), 5,
                 'the last log line on /rosout')


def test_a_new_station_gets_parameters_of_its_own_live(ros, tmp_path):
    params = ros.start(ParamsNode, config_file=params_file(tmp_path, SHORT))
    probe = ros.probe(topics.CONFIG)
    assert params.get_parameter('instruments.nose.x').value == 2.6
    result = params.set_parameters([Parameter('instruments.stations', Parameter.Type.STRING_ARRAY, ['nose', 'tail'])])
    assert result[0].successful, result[0].reason
    assert params.get_parameter('instruments.tail.x').value == 0.0  # declared, at the c.g. until placed
    assert params.set_parameters([Parameter('instruments.tail.x', value=-3.5)])[0].successful
    refused = params.set_parameters([Parameter('instruments.tail.x', value=math.nan)])[0]
    assert not refused.successful
    assert refused.reason
    assert not params.set_parameters([Parameter('instruments.stations', Parameter.Type.STRING_ARRAY,
                                                ['nose', 'Bad/name'])])[0].successful
    ros.wait_for(lambda: probe.received[topics.CONFIG] and
                 parse_parameters(cdr.deserialize(probe.received[topics.CONFIG][-1], topics.CONFIG).data,
                                  'sled_params').get('instruments.tail.x') == -3.5, 10, 'the new place on /sled/config')


def test_the_analyzer_reports_each_station(ros, tmp_path):
    ros.start(ParamsNode, config_file=params_file(tmp_path, dict(SHORT, **{'wind.force': 3000.0})))  # it touches
    probe = ros.probe(topics.ANALYSIS)
    ros.start(AnalyzerNode, window_s=0.5, hop_s=0.25)
    sim = ros.start(SimulatorNode, time_scale=0.0, min_subscribers=1, min_station_subscribers=1)
    ros.wait_for(lambda: sim.finished, 30, 'the run')
    ros.wait_for(lambda: any(s.name == 'imu_payload' for m in probe.decoded(topics.ANALYSIS) for s in m.status), 10,
                 'a station status')
    statuses = [s for m in probe.decoded(topics.ANALYSIS) for s in m.status if s.name.startswith('imu_')]
    assert {s.name for s in statuses} == {'imu_nose', 'imu_payload'}
    values = {kv.key: float(kv.value) for kv in statuses[-1].values}
    for key in ('peak_lateral', 'peak_vertical', 'rms_lateral', 'rms_vertical', 'peak_along', 'rms_along'):
        assert math.isfinite(values[key]), key
        assert values[key] >= 0, key
    assert values['peak_lateral'] >= values['rms_lateral'] > 0
    assert values['peak_vertical'] > 0


def test_dropped_counts_the_samples_that_were_not_published(ros):
    """A publish() that fails at the tenth sample of a 50-sample chunk loses that sample and
    the forty after it: /diagnostics' `dropped` says 41, not 1."""
    sim = ros.start(SimulatorNode, autostart=False)

    class Failing:
        def __init__(self, real):
            self.real, self.calls = real, 0

        def publish(self, raw):
            self.calls += 1
            if self.calls == 10:
                raise RuntimeError('a publisher that fails (as intended by the test)')
            self.real.publish(raw)

    from sled_ros.model.simulation import Simulation
    from sled_ros.telemetry.stream import TelemetryStream
    stream = TelemetryStream(Simulation(dict(SHORT)), 'run_dropped')
    sim.wrap_publisher(topics.SLIPPERS, Failing)
    sim._outlet.publish(stream, stream.next(50))  # the publishing step alone
    assert sim.dropped == 41


def test_a_paced_run_that_falls_behind_says_so_and_catches_up(ros, tmp_path):
    """A publisher that stalls once for 1 s in the middle of a 3-s paced run (as a busy machine
    would): the simulator logs that it is behind, then publishes the backlog at once and
    keeps the pace again, so the run ends with every sample, well before 1 s late."""
    import threading
    import time

    class StallingOnce:
        def __init__(self, real):
            self.real, self.calls, self.stalled = real, 0, threading.Event()

        def publish(self, raw):
            self.calls += 1
            if self.calls == 1000:  # 1 s into the run
                time.sleep(1.0)  # the fault this test makes, not a wait for anything
                self.stalled.set()
            self.real.publish(raw)

    from rcl_interfaces.msg import Log
    from rclpy.node import Node
    probe = ros.probe(topics.SLIPPERS, topics.DIAGNOSTICS)
    logs = []
    listener = Node('rosout_listener', context=ros.context)
    listener.create_subscription(Log, '/rosout', logs.append, 1000)
    ros.nodes.append(listener)
    ros.spinner.add(listener)
    ros.start(ParamsNode, config_file=params_file(tmp_path, dict(SHORT, **{'profile.hold_s': 3.0})))
    sim = ros.start(SimulatorNode, time_scale=1.0, min_subscribers=1, autostart=False)
    wrapped = []
    sim.wrap_publisher(topics.SLIPPERS, lambda real: wrapped.append(StallingOnce(real)) or wrapped[-1])
    ros.wait_for(lambda: sim.config_source == topics.PARAMS, 10, 'the configuration of sled_params')
    assert ros.call('/sled_simulator/start', Trigger).success
    ros.wait_for(finished(sim), 30, 'the run')
    seen_end = time.time_ns()
    assert wrapped[0].stalled.is_set()
    ros.wait_for(lambda: len(probe.received[topics.SLIPPERS]) == 3001, 10, 'every sample')
    assert list(stamps(probe)) == [k * 1_000_000 for k in range(3001)]
    start = min(int(d['wall_start_ns']) for d in diagnostics(probe) if int(d.get('wall_start_ns', 0)))
    assert seen_end - start < 3.0e9 + 0.9e9  # the backlog of the 1-s stall made up, not carried to the end
    ros.wait_for(lambda: any('behind the pace' in log.msg for log in logs), 5, 'the warning on /rosout')


def test_the_analysis_carries_the_runs_predictability(sled_suite):
    suite = sled_suite({**SHORT, 'profile.hold_s': 3.0})  # longer than the analyzer's 2-s window
    analysis = suite.probe(topics.ANALYSIS)
    suite.run_to_end()
    def statuses():
        return [s for raw in analysis.received[topics.ANALYSIS] for s in cdr.deserialize(raw, topics.ANALYSIS).status
                if s.name == 'predictability']
    suite.harness.wait_for(statuses, 10, 'a predictability status')
    status = statuses()[0]
    values = {kv.key: kv.value for kv in status.values}
    assert float(values['run_duration_s']) == pytest.approx(3.0)
    assert float(values['horizon_s']) <= float(values['run_duration_s'])
