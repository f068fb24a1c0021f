"""The player: a recorded run played back onto its topics, read again by the recorder, the
analyzer and independent readers (rosbags' AnyReader, the mcap library)."""

import os
import subprocess
import sys
import time

import pytest
from mcap.exceptions import McapError
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosbags.highlevel import AnyReader
from std_srvs.srv import Trigger

from helpers import REFERENCE_BAG, SHORT, STORAGE_NAMES, config_file, sled
from sled_ros import api
from sled_ros.analysis.recorded import read_run
from sled_ros.analysis.report import analyze
from sled_ros.nodes.analyzer import AnalyzerNode
from sled_ros.nodes import wiring
from sled_ros.nodes.player import PlayerNode
from sled_ros.nodes.recorder import RecorderNode
from sled_ros.telemetry import cdr, topics
from sled_ros.telemetry.qos import TOPIC_QOS


def recorded(bag) -> dict[str, list[bytes]]:
    """Every topic's serialized messages, in order, as rosbags reads them (not the project's
    reader), each padded to a multiple of 4 bytes as DDS sends a sample (so a string that
    `sled run` serialized reads as the recorder receives it)."""
    out: dict[str, list[bytes]] = {}
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            out.setdefault(connection.topic, []).append(bytes(raw) + bytes(-len(raw) % 4))
    return out


def simulator_statuses(raws: list[bytes]) -> list[bytes]:
    return [raw for raw in raws if cdr.deserialize(raw, topics.DIAGNOSTICS).status[0].name == topics.SIMULATOR]


@pytest.fixture(scope='module', params=STORAGE_NAMES)
def original(request, tmp_path_factory):
    """The short run from `sled run`, in each storage."""
    tmp = tmp_path_factory.mktemp(request.param)
    bag = tmp / 'short'
    api.run(config_file(tmp, SHORT), bag, rate_hz=200.0, storage=request.param)
    return bag


@pytest.fixture(scope='module')
def replayed(original, tmp_path_factory):
    """The original played at rate 0 into a recorder (its own process's nodes, a domain of its own)."""
    from sled_ros import ros_env
    from sled_ros.testing.harness import RosHarness
    root = tmp_path_factory.mktemp('copies')
    ros_env.keep_dds_local()
    ros_env.use_project_dds_profile()
    with ros_env.DomainLease() as domain:
        harness = RosHarness(domain)
        try:
            recorder = harness.start(RecorderNode, root=str(root))
            player = harness.play(original)
            harness.wait_for(lambda: player.finished.is_set() and recorder.closed, 60, 'the replay and its bag')
        finally:
            harness.close()
    return recorded(original), recorded(recorder.closed[-1]), player


RELIABLE_RECORDED = [t for t in (*topics.SAMPLE_TOPICS, topics.CONFIG) if TOPIC_QOS[t].reliable]


@pytest.mark.parametrize('topic', [*RELIABLE_RECORDED, '/sled/imu/nose', '/sled/imu/payload'])
def test_played_at_rate_0_into_the_recorder_every_reliable_message_comes_back_byte_for_byte(replayed, topic):
    before, after, _ = replayed
    assert after[topic] == before[topic]


def test_the_replayed_bag_has_the_simulators_statuses_to_the_end_of_the_run(replayed):
    """As recorded, up to the status that ends the run: a recorder's bag ends with its run
    (the `sled run` bag repeats the end)."""
    before, after, _ = replayed
    statuses = simulator_statuses(before[topics.DIAGNOSTICS])
    states = [{kv.key: kv.value for kv in cdr.deserialize(raw, topics.DIAGNOSTICS).status[0].values}['state']
              for raw in statuses]
    assert simulator_statuses(after[topics.DIAGNOSTICS]) == statuses[:states.index('finished') + 1]


def test_the_best_effort_clock_comes_back_in_order_with_nothing_invented(replayed):
    before, after, _ = replayed
    index = {raw: i for i, raw in enumerate(before[topics.CLOCK])}
    positions = [index[raw] for raw in after[topics.CLOCK]]  # KeyError: a /clock the run never had
    assert positions == sorted(positions)


def test_the_player_says_it_played_the_whole_bag(replayed):
    before, _, player = replayed
    assert f'played {sum(len(before[topic]) for topic in player.played)} messages' in player.summary


def test_the_player_leaves_out_only_the_topics_this_python_has_no_message_type_for(replayed):
    import importlib.util
    before, _, player = replayed
    unplayable = {topics.TF, topics.TF_STATIC} if importlib.util.find_spec('tf2_msgs') is None else set()
    assert set(before) - set(player.played) == unplayable


def test_played_into_the_analyzer_it_gives_the_frequencies_of_sled_analyze(ros):
    """One window of the whole run: the analyzer's dominant frequencies of the replayed
    telemetry are those `sled analyze` finds in the bag."""
    run = read_run(REFERENCE_BAG)
    expected = analyze(run)['channels']
    analyzer = ros.start(AnalyzerNode, window_s=float(run.telemetry['t'][-1]), hop_s=60.0)
    probe = ros.probe(topics.ANALYSIS)
    ros.play(REFERENCE_BAG, topics=[topics.SLIPPERS, topics.ODOM, topics.ACCEL, topics.CONFIG])
    (array,) = probe.wait_for_messages(topics.ANALYSIS, 1, timeout=60)
    found = {s.name: {kv.key: kv.value for kv in s.values} for s in array.status}
    assert analyzer.published == 1
    for channel, stats in expected.items():
        assert float(found[channel]['dominant_hz']) == pytest.approx(stats['dominant_hz'], rel=1e-9), channel


class Arrivals(Node):
    """When each /sled/slippers message came (monotonic [s]) and what it was."""

    def __init__(self, context):
        super().__init__('arrivals', context=context)
        self.times, self.raws = [], []
        self.create_subscription(wiring.message_type(topics.SLIPPERS), topics.SLIPPERS, self._take,
                                 wiring.subscriber_qos(topics.SLIPPERS), raw=True)

    def _take(self, raw):
        self.times.append(time.monotonic())
        self.raws.append(raw)


def test_at_rate_2_no_message_leaves_before_its_recorded_time_halved(ros):
    """Two seconds of the run at rate 2: message k arrives no earlier than (its stamp - the
    first's) / 2 after the playback began (how late it may be is the machine's: bench/play.py)."""
    arrivals = ros.add(Arrivals(ros.context))
    began = time.monotonic()
    player = ros.play(REFERENCE_BAG, rate=2.0, start=10.0, topics=[topics.SLIPPERS])
    ros.wait_for(lambda: len(arrivals.times) >= 400, 30, '2 s of the run')
    ros.stop(player)
    stamps = [s / 1e9 for s in cdr.TelemetryDecoder().decode(topics.SLIPPERS, arrivals.raws[:400])['stamp']]
    early = [k for k in range(400) if arrivals.times[k] - began < (stamps[k] - stamps[0]) / 2.0]
    assert early == []


def test_paused_it_sends_nothing_and_a_seek_goes_on_from_the_time_asked_for(ros):
    probe = ros.probe(topics.SLIPPERS)
    player = ros.play(REFERENCE_BAG, rate=1.0, topics=[topics.SLIPPERS], start_paused=True)
    (result,) = ros.call(f'/{topics.PLAYER}/seek', SetParameters, seek_request(20.0)).results
    assert result.successful, result.reason
    time.sleep(0.3)
    assert probe.received[topics.SLIPPERS] == []
    resumed = ros.call(f'/{topics.PLAYER}/resume', Trigger)
    assert resumed.success
    assert resumed.message == 'playing from 20.000 s'  # where it plays from, not where it was paused
    first = probe.wait_for_messages(topics.SLIPPERS, 1)[0]
    assert (first.header.stamp.sec, first.header.stamp.nanosec) == (20, 0)
    ros.stop(player)


def seek_request(offset_s: float) -> SetParameters.Request:
    return SetParameters.Request(parameters=[Parameter('time', value=offset_s).to_parameter_msg()])


def test_a_seek_outside_the_bag_is_refused_with_the_bags_length(ros):
    ros.play(REFERENCE_BAG, rate=1.0, topics=[topics.SLIPPERS], start_paused=True)
    (result,) = ros.call(f'/{topics.PLAYER}/seek', SetParameters, seek_request(99.0)).results
    assert not result.successful
    assert '27.435 s' in result.reason


def test_the_configuration_is_latched_again_for_a_subscriber_that_comes_after_the_end(ros):
    player = ros.play(REFERENCE_BAG, topics=[topics.CONFIG])
    ros.wait_for(player.finished.is_set, 30, 'the end of the bag')
    late = ros.probe(topics.CONFIG, name='late')
    late.wait_for_messages(topics.CONFIG, 1)
    assert late.received[topics.CONFIG] == recorded(REFERENCE_BAG)[topics.CONFIG]


def truncated(tmp_path, fraction=0.6):
    """The reference bag's storage file cut at `fraction` of its bytes, as a killed writer leaves it."""
    data = (REFERENCE_BAG / 'reference.mcap').read_bytes()
    bag = tmp_path / 'cut'
    bag.mkdir()
    (bag / 'cut.mcap').write_bytes(data[:int(len(data) * fraction)])
    return bag


def whole_messages(mcap_file, wanted) -> int:
    """The messages of the `wanted` topics that the mcap library reads before the cut."""
    channels, count = {}, 0
    with open(mcap_file, 'rb') as f:
        try:
            for record in StreamReader(f, validate_crcs=False).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    count += channels[record.channel_id] in wanted
        except McapError:
            pass  # the cut
    return count


def test_a_truncated_bag_plays_to_where_it_is_whole_and_says_so(ros, tmp_path):
    bag = truncated(tmp_path)
    played = (topics.SLIPPERS, topics.ODOM)
    probe = ros.probe(*played)
    player = ros.play(bag, topics=list(played))
    ros.wait_for(player.finished.is_set, 30, 'the end of the bag')
    whole = whole_messages(bag / 'cut.mcap', played)
    assert 0 < whole < 2 * 5487
    ros.wait_for(lambda: sum(len(probe.received[t]) for t in played) >= whole, 10, 'every whole message')
    assert sum(len(probe.received[t]) for t in played) == whole
    assert 'cut short' in player.summary


@pytest.fixture
def domain_env(sled_domain_id):
    return {**os.environ, 'ROS_DOMAIN_ID': str(sled_domain_id)}


def test_sled_play_gives_a_subscriber_already_running_every_message(ros, original):
    """The subscriber first, then `sled play` in a process of its own, at the recorded pace."""
    from sled_ros.bag import Bag
    probe = ros.probe(topics.SLIPPERS)
    result = sled('play', original, '--rate', '1', env={**os.environ, 'ROS_DOMAIN_ID': str(ros.context.get_domain_id())},
                  timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'every message acknowledged by every reliable subscriber' in result.stdout
    assert len(probe.received[topics.SLIPPERS]) == Bag(original).topics[topics.SLIPPERS].count


def test_a_player_in_a_namespace_plays_into_that_namespace(ros, original):
    space = ['--ros-args', '-r', '__ns:=/track2']
    from sled_ros.bag import Bag
    probe = ros.probe(topics.SLIPPERS, cli_args=space)  # /track2/sled/slippers
    elsewhere = ros.probe(topics.SLIPPERS, name='probe_root')  # /sled/slippers
    player = ros.start(PlayerNode, cli_args=space, bag=str(original), rate=0.0, topics=[topics.SLIPPERS])
    ros.wait_for(lambda: player.finished.is_set(), 60, 'the end of the bag')
    assert len(probe.received[topics.SLIPPERS]) == Bag(original).topics[topics.SLIPPERS].count
    assert elsewhere.received[topics.SLIPPERS] == []


def test_sled_play_of_a_truncated_bag_ends_with_status_0_and_says_where_it_stopped(tmp_path, domain_env):
    result = sled('play', truncated(tmp_path), '--rate', '0', env=domain_env, timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'cut short' in result.stdout


def test_the_player_executable_plays_to_the_end_and_exits(tmp_path, domain_env):
    result = subprocess.run([sys.executable, '-P', '-m', 'sled_ros.nodes.player', '--ros-args', '-p',
                             f'bag:={REFERENCE_BAG}', '-p', 'rate:=0.0', '-p', 'topics:=[/sled/config]'],
                            capture_output=True, text=True, timeout=120, env=domain_env)
    assert result.returncode == 0, result.stderr
    assert 'played 1 message of 1 topic' in result.stderr


def test_the_player_executable_refuses_what_is_not_a_bag_in_one_line(tmp_path, domain_env):
    (tmp_path / 'notes.txt').write_text('not a bag\n')
    result = subprocess.run([sys.executable, '-P', '-m', 'sled_ros.nodes.player', '--ros-args', '-p',
                             f'bag:={tmp_path / "notes.txt"}'], capture_output=True, text=True, timeout=120,
                            env=domain_env)
    assert result.returncode == 2
    assert result.stdout.strip().splitlines() == [f'error: sled_player: {tmp_path / "notes.txt"}: not an mcap file']


# ---- a bag that sled_ros did not write ------------------------------------------------------
@pytest.fixture(params=STORAGE_NAMES)
def foreign_bag(request, tmp_path):
    """A bag written by rosbags' own Writer: /chatter (std_msgs/String, installed here, written
    out of time order) and /tf (tf2_msgs/TFMessage, a type rosbags knows and rclpy here has not)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_KILTED)
    string, tf = store.types['std_msgs/msg/String'], store.types['tf2_msgs/msg/TFMessage']
    path = tmp_path / 'foreign'
    plugin = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}[request.param]
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        chatter = writer.add_connection('/chatter', string.__msgtype__, typestore=store)
        frames = writer.add_connection('/tf', tf.__msgtype__, typestore=store)
        for k in (2, 0, 1):
            writer.write(chatter, k * 10_000_000, store.serialize_cdr(string(data=f'hello {k}'), string.__msgtype__))
        writer.write(frames, 5_000_000, store.serialize_cdr(tf(transforms=[]), tf.__msgtype__))
    return path


def test_a_bag_of_another_writer_plays_its_installed_types_in_log_time_order(ros, foreign_bag):
    from std_msgs.msg import String
    probe = ros.probe(('/chatter', String))
    player = ros.play(foreign_bag)
    ros.wait_for(player.finished.is_set, 30, 'the end of the bag')
    assert [m.data for m in probe.wait_for_messages('/chatter', 3)] == ['hello 0', 'hello 1', 'hello 2']


def test_a_topic_whose_type_is_not_installed_is_left_out_and_named(ros, foreign_bag):
    player = ros.play(foreign_bag)
    assert player.played == ['/chatter']


# ---- flow control, loop ---------------------------------------------------------------------
def test_at_rate_0_a_subscriber_that_never_takes_is_reported_as_a_stall(ros):
    """The simulator's stall detector: after stall_s the player names the topic and the
    subscription it waits for."""
    stuck = Node('stuck_listener', context=ros.context)  # never spun: it acknowledges nothing once full
    stuck.create_subscription(wiring.message_type(topics.SLIPPERS), topics.SLIPPERS, lambda raw: None,
                              wiring.subscriber_qos(topics.SLIPPERS), raw=True)
    try:
        player = ros.start(PlayerNode, bag=str(REFERENCE_BAG), rate=0.0, topics=[topics.SLIPPERS], stall_s=0.5,
                           min_subscribers=1)
        ros.wait_for(lambda: player.stall, 30, 'the stall to be reported')
        assert '/stuck_listener' in player.stall
    finally:
        stuck.destroy_node()


def test_with_loop_it_plays_the_bag_again(ros):
    probe = ros.probe(topics.SLIPPERS)
    player = ros.play(REFERENCE_BAG, start=27.0, topics=[topics.SLIPPERS], loop=True)
    messages = probe.wait_for_messages(topics.SLIPPERS, 2 * 87, timeout=30)
    ros.stop(player)
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in messages]
    assert stamps[87] == stamps[0]


def test_the_read_ahead_gives_its_first_message_before_the_bag_is_read_whole():
    """A start or a seek waits for the first few MB, not the whole buffer: here the source
    stands still after 8 MB and the first message must still come."""
    from threading import Event, Thread

    from sled_ros.bag.playback import ReadAhead
    stand_still = Event()

    def source():
        for k in range(8):
            yield '/sled/odom', k, bytes(2**20)
        stand_still.wait()

    got = []
    reader = Thread(target=lambda: got.append(next(iter(ReadAhead(source())))), daemon=True)
    reader.start()
    reader.join(timeout=30)
    stand_still.set()
    assert got and got[0][1] == 0
