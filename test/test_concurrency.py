"""The concurrency model of the node layer (sled_ros/nodes/spinner.py): no message that has
arrived is left untaken, no thread is forgotten, no service sees half of a worker's step,
and a run that cannot go on says why. Each race is forced with events, not sleeps."""

import threading
import time
import types

from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from helpers import config_file
from sled_ros.telemetry import cdr, diagnostics as diag, topics
from sled_ros.bag import Bag
from sled_ros.model.simulation import Simulation
from sled_ros.nodes import spinner as spinner_module, wiring
from sled_ros.nodes.params import ParamsNode
from sled_ros.nodes.recorder import RecorderNode
from sled_ros.nodes.simulator import RunProgress, SimulatorNode
from sled_ros.telemetry.stream import TelemetryStream

LONG = {'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 60.0}


def plain_node(ros, name):
    node = Node(name, context=ros.context)
    ros.nodes.append(node)  # ended by the harness, whatever happens
    return node


def test_messages_behind_a_lost_wake_up_are_still_taken(ros):
    """The EventsExecutor takes as many messages as one wake-up counted; a callback that
    raises forfeits the rest of them. The Spinner's drain takes them all the same."""
    publisher, subscriber = plain_node(ros, 'talker'), plain_node(ros, 'listener')
    received = []

    def take(msg):
        received.append(msg.data)
        if msg.data == '0':
            raise RuntimeError('the first message fails (as intended by the test)')

    subscriber.create_subscription(String, '/chatter', take, wiring.subscriber_qos(topics.ODOM))
    pub = publisher.create_publisher(String, '/chatter', wiring.publisher_qos(topics.ODOM))
    ros.wait_for(lambda: pub.get_subscription_count() == 1, 10, 'the subscription')
    for i in range(10):
        pub.publish(String(data=str(i)))
    assert pub.wait_for_all_acked(Duration(seconds=10))  # all ten wait in the reader's history
    ros.spinner.add(subscriber)  # the executor learns of the ten in one wake-up
    ros.wait_for(lambda: len(received) == 10, 5, 'all ten messages')
    assert received == [str(i) for i in range(10)]
    assert ros.spinner.drained == 9


def test_a_subscriber_slower_than_the_simulator_slows_it_down_and_loses_nothing(ros, tmp_path):
    """The time_scale-0 stall of issue 9: a reliable KEEP_ALL subscriber in the simulator's
    process that takes 3000 samples/s while the simulator offers several times that. Its
    history fills to the DDS limit and refuses samples; those must be repaired, not lost
    (with Fast DDS's intraprocess delivery they never were, and the run stopped for good)."""
    listener = plain_node(ros, 'slow_listener')
    stamps = []

    def take(raw):
        stamps.append(raw)
        time.sleep(0.0003)  # a slow consumer: the point of the test, not a wait for anything

    listener.create_subscription(wiring.message_type(topics.SLIPPERS), topics.SLIPPERS, take,
                                 wiring.subscriber_qos(topics.SLIPPERS), raw=True)
    ros.spinner.add(listener)
    ros.start(ParamsNode, config_file=str(config_file(tmp_path, dict(LONG, **{'profile.hold_s': 10.0}))))
    sim = ros.start(SimulatorNode, time_scale=0.0, min_subscribers=1, stall_s=5.0)
    ros.wait_for(lambda: sim.finished, 90, 'the run')
    ros.wait_for(lambda: len(stamps) == 10001, 10, 'every sample')
    decoded = cdr.TelemetryDecoder().decode(topics.SLIPPERS, stamps)['stamp']
    assert list(decoded) == [k * 1_000_000 for k in range(10001)]
    assert sim.stall == ''


class GatedThread(threading.Thread):
    """A thread that runs nothing of its target until someone joins it."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.gate = threading.Event()

    def run(self):
        self.gate.wait()
        super().run()

    def join(self, timeout=None):
        self.gate.set()
        super().join(timeout)


def test_a_pause_right_after_start_stops_the_executor_thread(ros, monkeypatch):
    """pause() comes before the new thread has run a single line: the thread still stops,
    and a later start() spins the executor on one thread, not two."""
    spinner = spinner_module.Spinner(ros.context)
    try:
        spinner.start()
        spinner.pause()  # one ordinary cycle first
        monkeypatch.setattr(spinner_module, 'threading', types.SimpleNamespace(
            Thread=GatedThread, RLock=threading.RLock, current_thread=threading.current_thread))
        spinner.start()
        thread = spinner._thread
        spinner.pause()
        assert not thread.is_alive()
        monkeypatch.undo()
        spinner.start()
        spinners = [t for t in threading.enumerate() if t.name == 'sled_ros-executor' and t is not ros.spinner._thread]
        assert spinners == [spinner._thread]
    finally:
        spinner.shutdown()


class WriterGate:
    """The recorder's lock, holding its writer thread at its next acquire until released."""

    def __init__(self, lock):
        self.lock = lock
        self.armed = False
        self.writer_waiting = threading.Event()
        self.release = threading.Event()

    def __enter__(self):
        if self.armed and threading.current_thread().name == 'sled_recorder':
            self.armed = False
            self.writer_waiting.set()
            self.release.wait(10)
        self.lock.acquire()
        return self

    def __exit__(self, *exc):
        self.lock.release()


def test_a_stop_between_two_batches_of_the_writer_loses_nothing(ros, tmp_path):
    """~/stop comes while the writer is between taking messages from its inbox and writing
    them: every message received before the stop is in the bag, in order."""
    recorder = ros.start(RecorderNode, root=str(tmp_path))
    chunk = TelemetryStream(Simulation({'profile.u0': 100.0, 'profile.u_max': 100.0, 'profile.hold_s': 3.0},
                                       model='lateral'), 'run_gated').next(3000)
    samples = [bytes(row.tobytes()) for row in chunk.messages[topics.SLIPPERS]]
    stamps = [int(s) for s in chunk.stamps]
    running = next(raw for _, _, raw in chunk.events)  # the run's first status names it
    recorder._inbox.append((topics.DIAGNOSTICS, stamps[0], running))
    recorder._inbox.extend((topics.SLIPPERS, t, raw) for t, raw in zip(stamps[:100], samples[:100]))
    ros.wait_for(lambda: recorder._bag is not None, 10, 'the bag of the run')

    gate = WriterGate(recorder._lock)
    recorder._lock, gate.armed = gate, True
    recorder._inbox.extend((topics.SLIPPERS, t, raw) for t, raw in zip(stamps[100:], samples[100:]))
    assert gate.writer_waiting.wait(10)
    try:
        response = recorder._srv_stop(Trigger.Request(), Trigger.Response())
    finally:
        gate.release.set()
    assert response.success
    assert [t for _, t, _ in Bag(recorder.closed[-1]).messages([topics.SLIPPERS])] == stamps


def test_the_progress_read_during_a_reset_is_whole(ros):
    """~/reset replaces the run's progress while another thread reads its position, between
    the two fields position_s divides: the reader still gets one run's position, whole."""
    sim = ros.start(SimulatorNode, time_scale=1.0, config_wait_s=0.0, autostart=False)
    assert ros.call('/sled_simulator/start', Trigger).success
    ros.wait_for(lambda: sim.position_s > 0.05, 10, 'the run')
    assert ros.call('/sled_simulator/stop', Trigger).success  # the worker replaces the progress no more
    reader, fired = threading.current_thread(), []

    class ResettingProgress(RunProgress):
        __slots__ = ()

        def __getattribute__(self, name):
            if name == 'next_k' and threading.current_thread() is reader and not fired:
                fired.append(name)
                assert ros.call('/sled_simulator/reset', Trigger).success  # on the executor's thread
            return super().__getattribute__(name)

    snapshot = ResettingProgress(*sim.progress)
    sim.progress = snapshot  # what the worker would have published last
    position = sim.position_s
    assert fired == ['next_k']  # the reset came in the middle of the read
    assert sim.run_id == ''  # and replaced the progress
    assert position == tuple.__getitem__(snapshot, 1) / tuple.__getitem__(snapshot, 3)  # next_k / rate_hz of one run


def test_a_subscriber_that_never_takes_is_reported_as_a_stall_and_its_departure_ends_it(ros):
    """A reliable subscriber whose node nobody spins (as a process stopped in a debugger):
    its history fills and it acknowledges nothing more. After stall_s the simulator says so,
    once in the log and as an ERROR on /diagnostics that names the topic and the
    subscriptions; when that subscriber goes away the run moves on."""
    stuck = plain_node(ros, 'stuck_listener')  # never added to an executor
    stuck.create_subscription(wiring.message_type(topics.ODOM), topics.ODOM, lambda raw: None,
                              wiring.subscriber_qos(topics.ODOM), raw=True)
    probe = ros.probe(topics.DIAGNOSTICS)
    sim = ros.start(SimulatorNode, time_scale=0.0, stall_s=1.0, min_subscribers=0, config_wait_s=0.0)
    ros.wait_for(lambda: sim.stall, 30, 'the stall to be reported')
    assert topics.ODOM in sim.stall
    assert '/stuck_listener' in sim.stall
    ros.wait_for(lambda: any(s.level == diag.ERROR and s.message == sim.stall
                             for a in probe.decoded(topics.DIAGNOSTICS) for s in a.status), 5, 'the ERROR status')
    stalled_at = sim.position_s
    ros.nodes.remove(stuck)
    stuck.destroy_node()
    ros.wait_for(lambda: sim.position_s > stalled_at + 1.0, 20, 'the run to move again')
    assert sim.stall == ''


def fake_sim(**state):
    values = dict(context=types.SimpleNamespace(ok=lambda: True), stall='', finished=False, run_duration_s=27.4,
                  position_s=7.0, run_status='running')
    return types.SimpleNamespace(**{**values, **state})


def test_the_demo_stops_with_the_reason_when_the_run_cannot_go_on():
    from sled_ros.demo import watch
    recording = types.SimpleNamespace(closed=[], error='')
    stall = 'stalled: no progress for 10.0 s; /sled/odom waits for an acknowledgement ...'
    assert watch(fake_sim(stall=stall), recording, start_wait_s=30.0) == stall
    assert 'did not start' in watch(fake_sim(run_duration_s=0.0), recording, start_wait_s=0.0)
    full_disk = types.SimpleNamespace(closed=[], error='No space left on device')
    assert watch(fake_sim(), full_disk, 30.0) == 'recording stopped: No space left on device'
