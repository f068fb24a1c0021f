"""Telemetry faults (faults.*): each kind against its definition, on the stream the simulator
publishes and `sled run` records; their ground truth on /sled/faults; the physics untouched."""

import json
import math

import numpy as np
import pytest

from helpers import config_file, sled
from sled_ros.model.parameters import resolve
from sled_ros.model.simulation import Simulation
from sled_ros.model.units import ConfigError
from sled_ros.telemetry import cdr, topics
from sled_ros.telemetry.faults import parse_event
from sled_ros.telemetry.stream import TelemetryStream

NOSE, PAYLOAD = topics.imu_topic('nose'), topics.imu_topic('payload')
SHORT_RUN = {'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 2.0, 'wind.force': 1500.0}


def streamed(faults: dict, rate_hz: float = 1000.0, chunk: int = 777, run: dict = SHORT_RUN):
    """Every chunk of a lateral run with these faults (names without `faults.`)."""
    cfg = resolve({**run, **{f'faults.{k}': v for k, v in faults.items()}})
    stream = TelemetryStream(Simulation(cfg, model='lateral', rate_hz=rate_hz), 'faulted')
    chunks = []
    while not stream.sim.done:
        chunks.append(stream.next(chunk))
    return chunks


def sent(chunks, topic):
    """(stamps [ns] of the samples sent, their messages) of a topic."""
    parts = [c.sent(topic) for c in chunks if len(c)]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def lost(chunks, topic) -> np.ndarray:
    return np.concatenate([~c.kept[topic] if topic in c.kept else np.zeros(len(c), bool) for c in chunks])


def events(chunks, kind=None):
    found = [parse_event(cdr.deserialize(raw, topics.FAULTS).data) for c in chunks for t, _, raw in c.events
             if t == topics.FAULTS]
    return [e for e in found if kind is None or e.kind == kind]


def burst_lengths(mask: np.ndarray) -> np.ndarray:
    edges = np.diff(np.concatenate(([0], mask.astype(int), [0])))
    return np.nonzero(edges == -1)[0] - np.nonzero(edges == 1)[0]


def accel(rows) -> np.ndarray:
    f = cdr.decode_imu([bytes(r) for r in rows], 'nose')
    return np.column_stack([f['ax'], f['ay'], f['az']])


@pytest.fixture(scope='module')
def bursty():
    """1e5 samples (5 s at 20 kHz) through a Gilbert-Elliott channel: 10 % lost in bursts of 8."""
    return lost(streamed({'dropout.rate': 0.1, 'dropout.mean_burst': 8.0, 'seed': 5},
                         rate_hz=20000.0, run={**SHORT_RUN, 'profile.hold_s': 5.0}), NOSE)


def test_the_loss_fraction_of_bursts_is_the_rate_within_its_sampling_error(bursty):
    p, burst = 0.1, 8.0
    q, g = 1 / burst, p / burst / (1 - p)
    rho = 1 - q - g  # the lag-one correlation of the channel's state: it widens the error
    error = math.sqrt(p * (1 - p) / len(bursty) * (1 + rho) / (1 - rho))
    assert abs(bursty.mean() - p) < 4 * error


def test_the_mean_burst_is_the_mean_burst_asked_for_within_its_sampling_error(bursty):
    lengths = burst_lengths(bursty)
    q = 1 / 8.0
    assert abs(lengths.mean() - 8.0) < 4 * math.sqrt(1 - q) / q / math.sqrt(len(lengths))


def test_independent_loss_leaves_runs_of_the_geometric_mean_length():
    mask = lost(streamed({'dropout.rate': 0.2, 'seed': 2}, rate_hz=20000.0,
                         run={**SHORT_RUN, 'profile.hold_s': 5.0}), PAYLOAD)
    lengths = burst_lengths(mask)
    p = 0.2  # a run goes on with probability p: mean 1 / (1 - p), standard deviation sqrt(p) / (1 - p)
    assert abs(lengths.mean() - 1 / (1 - p)) < 4 * math.sqrt(p) / (1 - p) / math.sqrt(len(lengths))


def test_a_dead_station_sends_nothing_from_its_death_to_its_recovery():
    stamps, _ = sent(streamed({'dead.station': 'nose', 'dead.start_s': 0.5, 'dead.end_s': 1.2}), NOSE)
    silent = (stamps >= 500_000_000) & (stamps < 1_200_000_000)
    assert not silent.any() and stamps[stamps < 500_000_000][-1] == 499_000_000 and 1_200_000_000 in stamps


def test_a_stuck_sensor_repeats_the_value_it_read_when_it_stuck():
    chunks = streamed({'stuck.station': 'nose', 'stuck.start_s': 0.5, 'stuck.end_s': 1.2})
    stamps, rows = sent(chunks, NOSE)
    values = accel(rows)
    stuck = (stamps >= 500_000_000) & (stamps < 1_200_000_000)
    assert np.all(values[stuck] == values[stuck][0]) and not np.all(values[~stuck][:100] == values[stuck][0])


def test_stamps_jump_by_the_offset_exactly_from_the_time_asked_for():
    chunks = streamed({'stamp_jump.offset_s': 0.25, 'stamp_jump.at_s': 1.0})
    true, rows = sent(chunks, NOSE)
    headers = cdr.header_stamps(rows)
    assert np.array_equal(headers - true, np.where(true >= 1_000_000_000, 250_000_000, 0))


def test_spikes_are_impulses_of_the_size_asked_for_at_their_rate():
    plain = accel(sent(streamed({}), NOSE)[1])
    chunks = streamed({'spikes.station': 'nose', 'spikes.rate': 20.0, 'spikes.size': 500.0, 'seed': 4})
    jumps = accel(sent(chunks, NOSE)[1]) - plain
    at = np.nonzero(np.any(jumps != 0, axis=1))[0]
    assert np.allclose(np.abs(jumps[at]), 500.0) and len(at) == len(events(chunks, 'spike'))


def test_saturation_clips_at_the_level_and_each_span_is_named():
    chunks = streamed({'saturation.station': 'nose', 'saturation.level': 12.0})  # (the lateral peaks at 20)
    values = accel(sent(chunks, NOSE)[1])
    at_level = np.any(np.abs(values) >= 12.0, axis=1)
    assert np.abs(values).max() == 12.0 and sum(e.samples for e in events(chunks, 'saturation')) == at_level.sum()


def test_every_gap_is_on_the_ground_truth_and_nothing_else_is():
    chunks = streamed({'dropout.rate': 0.05, 'dropout.mean_burst': 4.0, 'dead.station': 'nose',
                       'dead.start_s': 1.5, 'dead.end_s': 1.7, 'seed': 9})
    for topic in (NOSE, PAYLOAD):
        stamps_of = np.concatenate([c.stamps for c in chunks])
        truth = np.zeros(len(stamps_of), bool)
        for e in events(chunks):
            if e.topic == topic and e.kind in ('dropout', 'dead'):
                truth |= (stamps_of >= e.start_ns) & (stamps_of <= e.end_ns)
        assert np.array_equal(truth, lost(chunks, topic)), topic


def test_the_same_seed_gives_the_same_faults_whatever_the_chunks():
    faults = {'dropout.rate': 0.1, 'dropout.mean_burst': 3.0, 'spikes.station': '*', 'spikes.rate': 5.0,
              'spikes.size': 100.0, 'seed': 11}
    a, b = streamed(faults, chunk=777), streamed(faults, chunk=20)
    assert all(np.array_equal(sent(a, t)[1], sent(b, t)[1]) for t in (NOSE, PAYLOAD))


def test_faults_never_reach_the_physics():
    plain = streamed({})
    faulted = streamed({'dropout.rate': 0.3, 'dropout.topics': ['/sled/imu/*', '/sled/odom'], 'dead.station': 'nose',
                        'dead.start_s': 0.3, 'stuck.station': 'payload', 'stuck.start_s': 0.2,
                        'stamp_jump.offset_s': 1.0, 'seed': 1})
    stamps, odom = sent(faulted, topics.ODOM)
    every = np.concatenate([c.stamps for c in plain])
    assert np.array_equal(odom, sent(plain, topics.ODOM)[1][np.isin(every, stamps)])
    assert np.array_equal(sent(faulted, topics.SLIPPERS)[1], sent(plain, topics.SLIPPERS)[1])


@pytest.mark.parametrize('faults, fragment', [
    ({'dropout.rate': 1.5}, 'out of range'),
    ({'dropout.mean_burst': -1.0}, 'out of range'),
    ({'stuck.station': 'nose', 'stuck.start_s': 60.0}, 'after the run'),
    ({'dropout.topics': ['/sled/nowhere']}, 'not a sample topic'),
    ({'dead.station': 'tail'}, 'is not a station'),
    ({'dropout.rate': 0.9, 'dropout.mean_burst': 2.0}, 'bursts this short'),
])
def test_bad_fault_parameters_are_refused_with_a_reason(tmp_path, faults, fragment):
    with pytest.raises(ConfigError, match=fragment):
        resolve({**SHORT_RUN, **{f'faults.{k}': v for k, v in faults.items()}})


def test_a_bad_fault_in_a_file_is_status_2(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('sled_params:\n  ros__parameters:\n    faults.dropout.rate: 1.5\n')
    done = sled('run', '--config', path, '--out', tmp_path / 'run')
    assert done.returncode == 2 and 'faults.dropout.rate' in done.stderr


def test_sled_run_records_the_faults_and_analyze_names_them(tmp_path):
    path = config_file(tmp_path, {**SHORT_RUN, 'faults.dead.station': 'nose', 'faults.dead.start_s': 1.0})
    assert sled('run', '--config', path, '--out', tmp_path / 'run', '--rate-hz', '200').returncode == 0
    report = sled('analyze', tmp_path / 'run')
    assert 'faults injected (/sled/faults): dead /sled/imu/nose 1' in report.stdout


def test_a_played_run_gets_the_simulators_faults_with_their_ground_truth(ros, tmp_path):
    from sled_ros import api
    api.run(config_file(tmp_path, SHORT_RUN), tmp_path / 'run', model='lateral')
    faults = tmp_path / 'faults.yaml'
    faults.write_text('dead.station: nose\ndead.start_s: 0.5\ndead.end_s: 0.7\nstuck.station: payload\n'
                      'stuck.start_s: 1.0\nstuck.end_s: 1.5\n')
    probe = ros.probe(NOSE, PAYLOAD, topics.FAULTS)
    player = ros.play(tmp_path / 'run', faults=str(faults))
    ros.wait_for(lambda: player.finished.is_set(), 60, 'the end of the bag')
    ros.wait_for(lambda: len(probe.received[topics.FAULTS]) >= 2, 10, 'the ground truth')
    nose = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in probe.decoded(NOSE)])
    payload = accel(probe.received[PAYLOAD])
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in probe.decoded(PAYLOAD)])
    kinds = sorted(json.loads(m.data)['kind'] for m in probe.decoded(topics.FAULTS))
    stuck = (stamps >= 1_000_000_000) & (stamps < 1_500_000_000)
    assert not ((nose >= 500_000_000) & (nose < 700_000_000)).any() and len(nose) == 2001 - 200
    assert np.all(payload[stuck] == payload[stuck][0]) and kinds == ['dead', 'stuck']


def test_late_messages_come_at_least_their_latency_after_the_samples_beside_them(ros, tmp_path):
    """A paced run, the nose's messages 50 ms late: against the payload's (not delayed), which
    come as soon as the machine delivers them, the nose's earliest arrival on the run's clock
    is at least 50 ms later, less the payload's smallest delivery time (a lower bound: a busy
    machine makes the nose's later still, never earlier)."""
    import time

    from rclpy.node import Node

    from sled_ros.nodes import wiring
    from sled_ros.nodes.params import ParamsNode
    from sled_ros.nodes.simulator import SimulatorNode

    class Arrivals(Node):
        def __init__(self, context):
            super().__init__('arrivals', context=context)
            self.at = {NOSE: [], PAYLOAD: []}
            for topic in self.at:
                self.create_subscription(wiring.message_type(topic), topic,
                                         lambda raw, t=topic: self.at[t].append((time.monotonic(), cdr.header_stamp(raw))),
                                         wiring.subscriber_qos(topic), raw=True)
    run = {**SHORT_RUN, 'profile.hold_s': 1.0, 'faults.latency.mean_s': 0.05, 'faults.latency.topics': [NOSE]}
    ros.start(ParamsNode, config_file=str(config_file(tmp_path, run)))
    arrivals = ros.add(Arrivals(ros.context))
    sim = ros.start(SimulatorNode, time_scale=1.0, min_station_subscribers=1)
    ros.wait_for(lambda: sim.finished and len(arrivals.at[NOSE]) == 1001, 30, 'the run and its late messages')
    earliest = {t: min(wall - stamp / 1e9 for wall, stamp in arrivals.at[t]) for t in arrivals.at}
    assert earliest[NOSE] - earliest[PAYLOAD] >= 0.05 - 0.005


@pytest.mark.parametrize('values, fragment', [
    ({'faults.dropout.rate': 1.5}, 'out of range'),
    ({'faults.dead.station': 'tail'}, 'is not a station'),
])
def test_a_bad_fault_set_live_is_refused_with_its_reason(ros, values, fragment):
    from sled_ros.nodes.params import ParamsNode
    ros.start(ParamsNode)
    with pytest.raises(ValueError, match=fragment):
        ros.set_parameters(topics.PARAMS, values)


def test_a_fault_set_mid_run_applies_from_the_next_sample():
    stream = TelemetryStream(Simulation(resolve(SHORT_RUN), model='lateral', rate_hz=1000.0), 'live')
    before = stream.next(500)
    stream.sim.set_parameters({'faults.dead.station': 'nose', 'faults.dead.start_s': 0.0})
    after = stream.next(500)
    assert NOSE not in before.kept and not after.kept[NOSE].any()


def test_every_fault_kind_names_itself_on_the_ground_truth():
    from sled_ros.telemetry.faults import KINDS
    chunks = streamed({'dropout.rate': 0.05, 'dead.station': 'nose', 'dead.start_s': 1.0, 'dead.end_s': 1.1,
                       'stuck.station': 'payload', 'stuck.start_s': 0.5, 'stuck.end_s': 0.6,
                       'saturation.station': 'nose', 'saturation.level': 12.0, 'spikes.station': 'payload',
                       'spikes.rate': 5.0, 'spikes.size': 50.0, 'noise_burst.station': 'nose',
                       'noise_burst.density': 0.1, 'noise_burst.start_s': 1.5, 'noise_burst.end_s': 1.6,
                       'stamp_jump.offset_s': 0.5, 'stamp_jump.at_s': 1.8, 'latency.mean_s': 0.01, 'seed': 3})
    assert {e.kind for e in events(chunks)} == set(KINDS)


def test_the_topic_names_the_fault_parameters_take_are_the_wires():
    """The model restates the sample topics' names for faults.*.topics (it sits below the wire)."""
    from sled_ros.model import parameters
    assert (parameters.SAMPLE_TOPIC_NAMES, parameters.IMU_PREFIX) == (topics.SAMPLE_TOPICS, topics.IMU_PREFIX)
