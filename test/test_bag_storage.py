"""The fast storages (sled_ros/bag/fast_storage.py), the one place that relies on rosbags'
internals: when a rosbags upgrade changes what they rely on, these tests fail."""

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2.storage_mcap import McapWriter

from helpers import STORAGE_NAMES
from sled_ros.bag import BagWriter, fast_storage, writer as writer_module
from sled_ros.telemetry import diagnostics as diag, topics


@pytest.mark.parametrize('storage', STORAGE_NAMES)
def test_the_rosbags_internals_the_fast_storages_use_are_there(tmp_path, storage):
    with BagWriter(tmp_path / 'b', storage=storage) as bag:
        writer = bag._writer  # the FastWriter: what this test is about
        for name in ('storage', 'connections', 'counts', 'min_timestamp', 'max_timestamp', 'compression_mode',
                     'metapath'):
            assert hasattr(writer, name), f'rosbags Writer.{name}'
        wanted = (('chunk', 'bio', 'chunks', 'compressor', 'compression', 'channel_stats', 'message_start_time',
                   'message_end_time') if storage == 'mcap' else ('cursor', 'conn'))
        for name in wanted:
            assert hasattr(writer.storage, name), f'rosbags {type(writer.storage).__mro__[1].__name__}.{name}'
        if storage == 'mcap':
            for name in ('bio', 'msgs', 'message_start_time', 'message_end_time'):
                assert hasattr(writer.storage.chunk, name), f'rosbags PendingChunk.{name}'


def written(tmp_path, name, storage, blocks, monkeypatch) -> dict[str, bytes]:
    """The files of a bag written `name`'s way: 'one', message by message by rosbags itself
    (its write and close_chunk: the reference; it writes no chunk CRC, so ours is left out of
    the others); 'rec', message by message as a recorder writes (held, then a block a topic);
    'all', each block by write_many. Names of one length found nowhere else in a bag: its name is
    inside its file."""
    if name == 'one':
        monkeypatch.setattr(writer_module, 'HELD_MESSAGES', 1)
        monkeypatch.setattr(fast_storage.McapStorage, 'close_chunk', McapWriter.close_chunk)
    else:
        monkeypatch.setattr(fast_storage.zlib, 'crc32', lambda data: 0)
    # no timed flush: when a sqlite3 transaction commits must not depend on the machine's speed
    with BagWriter(tmp_path / name, storage=storage, flush_interval_s=float('inf')) as bag:
        bag.write(topics.CONFIG, 0, diag.string_message('cfg'))
        for topic, stamps, rows in blocks:
            if name == 'all':
                bag.write_many(topic, stamps, rows)
            else:
                for stamp, row in zip(stamps.tolist(), rows):
                    bag.write(topic, stamp, row.tobytes())
    monkeypatch.undo()
    return {f.name.replace(name, '*'): f.read_bytes().replace(name.encode(), b'*') for f in (tmp_path / name).iterdir()}


@pytest.mark.parametrize('storage', STORAGE_NAMES)
@pytest.mark.parametrize('way', ['all', 'rec'])
def test_a_block_or_held_messages_make_the_same_bag_as_rosbags_message_by_message(tmp_path, monkeypatch, storage,
                                                                                   way):
    """write_many writes numpy rows, and write() holds messages to write them so: the file must
    not differ by a byte from rosbags' own writing, across chunk limits."""
    rng = np.random.default_rng(3)
    blocks = [(topics.ODOM, np.arange(9000) * 1_000_000, rng.integers(0, 256, (9000, 300), dtype=np.uint8)),
              (topics.SLIPPERS, np.arange(3000) * 1_000_000 + 5, rng.integers(0, 256, (3000, 90), dtype=np.uint8)),
              (topics.ODOM, 9_000_000_000 + np.arange(5000) * 1_000_000, rng.integers(0, 256, (5000, 300), dtype=np.uint8))]
    files = written(tmp_path, way, storage, blocks, monkeypatch)
    assert files == written(tmp_path, 'one', storage, blocks, monkeypatch)
    if storage == 'mcap':
        assert len(files['*.mcap']) > 4 * 2**20  # several chunks
    with AnyReader([tmp_path / way]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {topics.CONFIG: 1, topics.ODOM: 14000, topics.SLIPPERS: 3000}
        got = [(t, raw) for c, t, raw in reader.messages() if c.topic == topics.SLIPPERS]
    assert [t for t, _ in got] == blocks[1][1].tolist()
    assert got[17] == (blocks[1][1][17], blocks[1][2][17].tobytes())


@pytest.mark.parametrize('storage', STORAGE_NAMES)
def test_a_writer_killed_mid_bag_loses_at_most_what_it_wrote_since_its_last_flush(tmp_path, monkeypatch, storage):
    """The promise behind a SIGKILLed recorder: at most the last flush interval (0.5 s) is lost.
    A clock of the test's own drives the writer (1 kHz for 2 s); the files as they stand
    then, copied as a kill leaves them (no metadata.yaml), hold every message written up to
    its last flush (1.5 s), read by this project's reader and, for mcap, the mcap library's."""
    import shutil
    import types

    from mcap.exceptions import EndOfFile
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    from sled_ros.bag import Bag, writer as writer_module
    clock = [0.0]
    monkeypatch.setattr(writer_module, 'time', types.SimpleNamespace(monotonic=lambda: clock[0]))
    raw = diag.string_message('x' * 50)
    bag = BagWriter(tmp_path / 'live', storage=storage)
    try:
        for k in range(2000):
            clock[0] = k / 1000
            bag.write(topics.CONFIG, k * 1_000_000, raw)
        shutil.copytree(tmp_path / 'live', tmp_path / 'killed')
    finally:
        bag.close()
    stamps = [t for _, t, _ in Bag(tmp_path / 'killed').messages()]
    assert stamps[:1501] == [k * 1_000_000 for k in range(1501)]  # up to the flush at 1.5 s
    assert stamps == [k * 1_000_000 for k in range(len(stamps))]  # and nothing else out of order
    if storage == 'mcap':
        (file,) = (tmp_path / 'killed').glob('*.mcap')
        count = 0
        with file.open('rb') as f:  # the mcap library's own stream reader, as far as the file is whole
            try:
                for record in StreamReader(f).records:
                    count += isinstance(record, Message)
            except EndOfFile:
                pass
        assert count >= 1501


@pytest.fixture(scope='module')
def short_bag(tmp_path_factory):
    """The short run's bag (mcap, split into chunks of one or two topics, with message indexes)."""
    from helpers import SHORT
    from sled_ros import api
    out = tmp_path_factory.mktemp('short') / 'run'
    api.run(SHORT, out)
    return out


def _mcap_library_messages(file, cut: int | None = None):
    """(topic, log time, data) of every whole message, in file order, by the mcap library."""
    import io

    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader
    channels, out = {}, []
    data = file.read_bytes()[:cut]
    try:
        for record in StreamReader(io.BytesIO(data)).records:
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                out.append((channels[record.channel_id], record.log_time, bytes(record.data)))
    except EndOfFile:
        pass
    return out


def test_a_complete_bag_read_through_its_indexes_is_what_the_mcap_library_reads(short_bag):
    from sled_ros.bag import Bag
    (file,) = short_bag.glob('*.mcap')
    assert list(Bag(short_bag).messages()) == _mcap_library_messages(file)


def test_every_chunk_carries_the_crc_of_its_records_as_the_mcap_library_checks_it(short_bag):
    import io

    from mcap.reader import make_reader
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader
    (file,) = short_bag.glob('*.mcap')
    chunks = [r for r in StreamReader(io.BytesIO(file.read_bytes()), emit_chunks=True).records if isinstance(r, Chunk)]
    assert chunks and all(chunk.uncompressed_crc for chunk in chunks)
    with file.open('rb') as f:  # (the library checks a chunk's CRC where it is not 0)
        reader = make_reader(f, validate_crcs=True)
        assert sum(1 for _ in reader.iter_messages()) == sum(reader.get_summary().statistics.channel_message_counts.values())


def test_one_topic_of_a_complete_bag_is_that_topics_messages_of_the_whole(short_bag):
    from sled_ros.bag import Bag
    (file,) = short_bag.glob('*.mcap')
    expected = [m for m in _mcap_library_messages(file) if m[0] == topics.imu_topic('payload')]
    assert list(Bag(short_bag).messages([topics.imu_topic('payload')])) == expected


def test_a_file_cut_short_is_walked_to_its_last_whole_record_as_the_mcap_library_reads_it(short_bag, tmp_path):
    from sled_ros.bag import Bag
    (file,) = short_bag.glob('*.mcap')
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(file.read_bytes()[:file.stat().st_size * 2 // 3])
    assert list(Bag(cut).messages()) == _mcap_library_messages(file, file.stat().st_size * 2 // 3)


def test_the_topic_counts_of_a_complete_bag_come_from_its_summary_as_a_walk_counts_them(short_bag):
    from sled_ros.bag import Bag
    counts = {}
    (file,) = short_bag.glob('*.mcap')
    for topic, _, _ in _mcap_library_messages(file):
        counts[topic] = counts.get(topic, 0) + 1
    assert {name: t.count for name, t in Bag(short_bag).topics.items()} == counts


def test_a_topic_as_an_array_is_its_messages_byte_for_byte(short_bag):
    """Bag.arrays, the analysis's fast path, against the mcap library's messages of one topic."""
    from sled_ros.bag import Bag
    (file,) = short_bag.glob('*.mcap')
    topic = topics.SLIPPERS
    expected = [m for m in _mcap_library_messages(file) if m[0] == topic]
    times, rows = Bag(short_bag).arrays([topic])[topic]
    assert [(topic, int(t), bytes(r)) for t, r in zip(times, rows)] == expected


@pytest.mark.parametrize('storage', STORAGE_NAMES)
def test_a_bag_of_another_writer_reads_the_same_as_arrays_and_as_messages(tmp_path, storage):
    """rosbags' own Writer (chunks of its own making, messages of several sizes): Bag.arrays
    gives each topic's messages as rosbags' AnyReader reads them, in order."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from sled_ros.bag import Bag
    store = get_typestore(Stores.ROS2_KILTED)
    string = store.types['std_msgs/msg/String']
    plugin = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}[storage]
    with Writer(tmp_path / 'foreign', version=9, storage_plugin=plugin) as writer:
        connections = [writer.add_connection(f'/chatter{i}', string.__msgtype__, typestore=store) for i in range(2)]
        for k in range(300):
            writer.write(connections[k % 2], k * 1_000_000, store.serialize_cdr(string(data='x' * (k % 7)),
                                                                                 string.__msgtype__))
    expected = {}
    with AnyReader([tmp_path / 'foreign']) as reader:  # an independent reader
        for connection, t, raw in reader.messages():
            expected.setdefault(connection.topic, []).append((t, bytes(raw)))
    got = {topic: [(int(t), bytes(r)) for t, r in zip(times, rows)]
           for topic, (times, rows) in Bag(tmp_path / 'foreign').arrays(['/chatter0', '/chatter1']).items()}
    assert got == expected


def _in_log_time_order(messages):
    return sorted(messages, key=lambda m: m[1])  # stable: recording order among equal times


def test_messages_in_log_time_order_are_the_mcap_librarys_sorted_by_time(short_bag):
    from sled_ros.bag import Bag
    bag = Bag(short_bag)
    expected = _in_log_time_order(_mcap_library_messages(short_bag / 'run.mcap'))
    assert [(topic, t, bytes(raw)) for topic, t, raw in bag.time_ordered(bag.topics)] == expected


def test_from_a_time_on_come_that_times_messages_and_the_kept_topics_earlier_ones(short_bag):
    from sled_ros.bag import Bag
    bag = Bag(short_bag)
    since = bag.start_ns + 1_200_000_000
    expected = [m for m in _in_log_time_order(_mcap_library_messages(short_bag / 'run.mcap'))
                if m[1] >= since or m[0] == topics.CONFIG]
    got = bag.time_ordered(bag.topics, since_ns=since, keep={topics.CONFIG})
    assert [(topic, t, bytes(raw)) for topic, t, raw in got] == expected


def test_a_chunk_wholly_before_the_time_asked_for_is_not_decompressed(short_bag, monkeypatch):
    """A seek costs the chunks from there on, not the bag before it."""
    from sled_ros.bag import Bag, mcap_records
    bag = Bag(short_bag)
    since = bag.start_ns + 1_500_000_000
    ends = []  # each decompressed chunk's last log time (after its start time in the chunk record)
    decompress = mcap_records.chunk_records
    monkeypatch.setattr(mcap_records, 'chunk_records', lambda file, content: ends.append(
        mcap_records.U64.unpack_from(content, 8)[0]) or decompress(file, content))
    list(bag.time_ordered([topics.SLIPPERS, topics.ODOM], since_ns=since))
    assert ends and min(ends) >= since
