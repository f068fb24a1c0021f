"""Real data as it comes: the layouts acquisition software writes (each input written here with the
format's own library: the csv module, h5py, npTDMS, pychapter10), checksums that are checked,
files cut short said, absolute time kept, and exports that come back whole, as a run
`sled analyze` reads like the original."""

import json
import struct

import numpy as np
import pytest
import yaml

from helpers import SHORT, config_file, sled_here
from sled_ros.analysis.recorded import read_station
from sled_ros.bag import Bag
from sled_ros.exchange.bags import import_recording
from sled_ros.telemetry.topics import IMPORT_KEY
from sled_ros.model.units import ConfigError
from test_exchange import EXPECTED, G, MAP, SOURCE, T, map_file, write_ch10, write_ch10_pcm, pcm_map

START = np.datetime64('2026-12-25T08:00:00.123456789', 'ns')  # a recording's absolute start (UTC)
START_NS = int(START.astype(np.int64))


def imported_accel(bag):
    t, accel = read_station(bag, 'nose')
    return t, accel


def write_map(tmp_path, **keys):
    data = {**json.loads(json.dumps(MAP)), **keys}
    path = tmp_path / 'map.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def import_info(bag) -> dict:
    return json.loads(Bag(bag).custom_data[IMPORT_KEY])


# ---- CSV as loggers write it --------------------------------------------------------------------
def csv_lines(times, delimiter=',', decimal='.'):
    def number(v):
        text = repr(float(v))
        return text.replace('.', ',') if decimal == ',' else text
    rows = [delimiter.join(['time', *SOURCE])]
    for k, t in enumerate(times):
        rows.append(delimiter.join([t if isinstance(t, str) else number(t), *(number(SOURCE[n][k]) for n in SOURCE)]))
    return rows


ISO = [str(START + np.timedelta64(int(round(t * 1e9)), 'ns')) for t in T]
CSV_LAYOUTS = {
    'semicolons': ({}, csv_lines(T, ';')),
    'semicolons and decimal commas': ({}, csv_lines(T, ';', ',')),
    'tabs': ({}, csv_lines(T, '\t')),
    'a key,value preamble not marked #': ({}, ['Logger,DAQ-9000', 'Serial,1234', 'Rate [Hz],1000', *csv_lines(T)]),
    'a preamble up to a marker': ({'csv': {'preamble_until': '[Data]'}},
                                  ['[Header]', 'a free text line; with; odd, cells', '[Data]', *csv_lines(T)]),
    'a preamble of N lines': ({'csv': {'preamble': 2}}, ['one', 'two', *csv_lines(T)]),
    'ISO-8601 times with Z': ({'time_format': 'iso8601'}, csv_lines([s + 'Z' for s in ISO])),
    'ISO-8601 times with an offset': ({'time_format': 'iso8601'},
                                      csv_lines([str(np.datetime64(s, 'ns') + np.timedelta64(2, 'h')) + '+02:00'
                                                 for s in ISO])),
    'ISO-8601 times and the map\'s zone': ({'time_format': 'iso8601', 'timezone': 'UTC'}, csv_lines(ISO)),
    'epoch milliseconds': ({'time_format': 'epoch_ms'}, csv_lines(START_NS // 10**6 + np.arange(len(T)))),
}


@pytest.mark.parametrize('layout', sorted(CSV_LAYOUTS))
def test_a_csv_layout_loggers_write_imports_exactly(tmp_path, layout):
    keys, lines = CSV_LAYOUTS[layout]
    source = tmp_path / 'logger.csv'
    source.write_text('\n'.join(lines) + '\n')
    result = import_recording(source, tmp_path / 'bag', map_path=write_map(tmp_path, **keys))
    t, accel = imported_accel(tmp_path / 'bag')
    assert np.array_equal(np.rint(t * 1e9), np.rint(T * 1e9))
    assert np.allclose(accel, EXPECTED, rtol=1e-15, atol=0)  # (g to m/s^2: one rounding)
    absolute = layout.startswith(('ISO', 'epoch'))
    assert (result['start_time'] == str(START) + 'Z') if absolute and 'epoch' not in layout else True
    assert (result['start_time'] is not None) == absolute


def test_iso_times_without_a_zone_and_no_zone_in_the_map_are_refused(tmp_path):
    source = tmp_path / 'logger.csv'
    source.write_text('\n'.join(csv_lines(ISO)) + '\n')
    with pytest.raises(ConfigError, match='without a zone'):
        import_recording(source, tmp_path / 'bag', map_path=write_map(tmp_path, time_format='iso8601'))


def test_a_time_column_that_goes_back_is_named_in_plain_numbers(tmp_path):
    times = T.copy()
    times[500] = times[498]
    source = tmp_path / 'logger.csv'
    source.write_text('\n'.join(csv_lines(times)) + '\n')
    with pytest.raises(ConfigError) as refused:
        import_recording(source, tmp_path / 'bag', map_path=write_map(tmp_path))
    assert "time column 'time'" in str(refused.value)
    assert 'np.float64' not in str(refused.value)


def test_a_csv_cut_inside_its_last_line_imports_the_whole_lines_and_says_it_is_cut(tmp_path):
    source = tmp_path / 'logger.csv'
    text = '\n'.join(csv_lines(T)) + '\n'
    source.write_text(text[:len(text) - 9])  # inside the last row
    result = sled_here('import', source, '--out', 'bag', '--map', write_map(tmp_path), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert 'cut short: its last line ends without a line break' in result.stderr
    t, accel = imported_accel(tmp_path / 'bag')
    assert len(t) == len(T) - 1
    assert np.allclose(accel, EXPECTED[:-1], rtol=1e-15, atol=0)


def write_h5(path, unit=None):
    """acq/t and a dataset per channel of SOURCE, each with `unit` as its attribute if given."""
    import h5py
    with h5py.File(path, 'w') as f:
        f['acq/t'] = T
        for name, values in SOURCE.items():
            f[f'acq/{name}'] = values
            if unit is not None:
                f[f'acq/{name}'].attrs['unit'] = unit


def acq_map(tmp_path, **keys):
    """MAP with its channels in group acq/ (HDF5, TDMS)."""
    stations = {'nose': {axis: {**spec, 'channel': 'acq/' + spec['channel']}
                         for axis, spec in MAP['stations']['nose'].items() if axis in 'xyz'}}
    return write_map(tmp_path, stations=stations, **keys)


def test_an_hdf5_file_cut_short_is_refused_as_cut(tmp_path):
    source = tmp_path / 'logger.h5'
    write_h5(source)
    source.write_bytes(source.read_bytes()[:source.stat().st_size * 2 // 3])
    result = sled_here('import', source, '--out', 'bag', '--map', write_map(tmp_path), cwd=tmp_path)
    assert result.returncode == 2
    assert 'cut short at byte' in result.stderr


# ---- HDF5 as loggers write it -------------------------------------------------------------------
def test_a_column_of_a_2d_dataset_is_named_by_its_column_name_attribute(tmp_path):
    import h5py
    source = tmp_path / 'logger.h5'
    with h5py.File(source, 'w') as f:
        data = f.create_dataset('acq/data', data=np.column_stack([T, *SOURCE.values()]))
        data.attrs['column_names'] = np.array([b't', *(n.encode() for n in SOURCE)])
        data.attrs['units'] = np.array([b'g'])  # one unit for all, as a one-element array
    stations = {'nose': {'x': {'channel': 'acq/data[ch_c]', 'unit': 'g'},
                         'y': {'channel': 'acq/data[ch_a]', 'unit': 'g', 'sign': -1},
                         'z': {'channel': 'acq/data[ch_b]', 'unit': 'g'}}}
    import_recording(source, tmp_path / 'bag', map_path=write_map(tmp_path, stations=stations))
    t, accel = imported_accel(tmp_path / 'bag')
    assert np.array_equal(t, T)
    assert np.allclose(accel, EXPECTED, rtol=1e-15, atol=0)


def test_a_column_of_a_2d_dataset_without_names_is_named_by_its_index(tmp_path):
    import h5py
    source = tmp_path / 'logger.h5'
    with h5py.File(source, 'w') as f:
        f['acq/t'] = T
        f['acq/data'] = np.column_stack(list(SOURCE.values()))  # ch_a, ch_b, ch_c as columns 0, 1, 2
    stations = {'nose': {'x': {'channel': 'acq/data[2]', 'unit': 'g'}, 'y': {'channel': 'acq/data[0]', 'unit': 'g',
                                                                               'sign': -1},
                         'z': {'channel': 'acq/data[1]', 'unit': 'g'}}}
    import_recording(source, tmp_path / 'bag', map_path=write_map(tmp_path, stations=stations))
    assert np.allclose(imported_accel(tmp_path / 'bag')[1], EXPECTED, rtol=1e-15, atol=0)


def test_a_field_of_a_compound_dataset_is_a_channel(tmp_path):
    import h5py
    table = np.zeros(len(T), dtype=[('t', '<f8'), *((n, '<f4') for n in SOURCE)])
    table['t'] = T
    for name, values in SOURCE.items():
        table[name] = values
    source = tmp_path / 'logger.h5'
    with h5py.File(source, 'w') as f:
        f['acq/table'] = table
    stations = {'nose': {axis: {'channel': f'acq/table[{MAP["stations"]["nose"][axis]["channel"]}]', 'unit': 'g',
                                **({'sign': -1} if axis == 'y' else {})} for axis in 'xyz'}}
    import_recording(source, tmp_path / 'bag', map_path=write_map(tmp_path, stations=stations))
    expected = G * np.column_stack([table['ch_c'], -table['ch_a'], table['ch_b']]).astype(float)
    assert np.allclose(imported_accel(tmp_path / 'bag')[1], expected, rtol=1e-15, atol=0)


def test_a_unit_stored_as_a_one_element_array_is_read(tmp_path):
    source = tmp_path / 'logger.h5'
    write_h5(source, unit=np.array([b'g']))
    import_recording(source, tmp_path / 'bag', map_path=acq_map(tmp_path))
    assert np.allclose(imported_accel(tmp_path / 'bag')[1], EXPECTED, rtol=1e-15, atol=0)


def test_a_channel_the_file_lacks_is_named_with_the_files_own_channels(tmp_path):
    import h5py
    source = tmp_path / 'logger.h5'
    with h5py.File(source, 'w') as f:
        f['acq/t'] = T
        f['acq/Nose X'] = SOURCE['ch_c']
    with pytest.raises(ConfigError, match=r"no channel 'ch_c'; the file has: acq/Nose X$"):
        import_recording(source, tmp_path / 'bag', map_path=write_map(tmp_path))


# ---- TDMS: absolute time, cuts --------------------------------------------------------------------
def write_tdms(path, segments=1):
    """acq/<channel> with waveform properties; wf_start_time START to the ns (npTDMS writes a
    datetime64 to the us; its TdmsTimestamp, seconds since 1904 and 2^-64 fractions, whole)."""
    from nptdms import ChannelObject, TdmsWriter
    from nptdms.timestamp import TdmsTimestamp
    seconds, rest = divmod(START_NS, 10**9)
    start = TdmsTimestamp(seconds + 2082844800, (rest * 2**64 + 5 * 10**8) // 10**9)
    n = len(T) // segments
    with TdmsWriter(path) as w:
        for k in range(segments):
            w.write_segment([ChannelObject('acq', name, values[k * n:(k + 1) * n], properties={
                'unit_string': 'g', 'wf_increment': 1e-3, 'wf_start_offset': 0.0, 'wf_start_time': start})
                for name, values in SOURCE.items()])


def test_a_tdms_start_time_reaches_the_bag_bag_info_and_an_export_of_it(tmp_path):
    from nptdms import TdmsFile
    write_tdms(tmp_path / 'logger.tdms')
    result = import_recording(tmp_path / 'logger.tdms', tmp_path / 'bag', map_path=acq_map(tmp_path))
    assert result['start_time'] == str(START) + 'Z'
    assert import_info(tmp_path / 'bag')['start_time'] == str(START) + 'Z'
    info = sled_here('bag', 'info', tmp_path / 'bag', cwd=tmp_path)
    assert f't = 0 at {START}Z' in info.stdout
    assert sled_here('export', tmp_path / 'bag', '--to', 'out.tdms', cwd=tmp_path).returncode == 0
    channel = TdmsFile.read(tmp_path / 'out.tdms', raw_timestamps=True)['nose']['nose.ax']
    stamp = channel.properties['wf_start_time']  # seconds since 1904 and 2^-64 fractions, npTDMS's raw
    assert (stamp.seconds - 2082844800) * 10**9 + round(stamp.second_fractions * 10**9 / 2**64) == START_NS


def test_an_export_of_a_bag_without_an_absolute_time_writes_none(inputs_run, tmp_path):
    from nptdms import TdmsFile
    assert sled_here('export', inputs_run, '--to', 'out.tdms', cwd=tmp_path).returncode == 0
    channel = TdmsFile.read(tmp_path / 'out.tdms')['nose']['nose.ax']
    assert 'wf_start_time' not in channel.properties  # (was: 1970-01-01, a made-up time)


def test_absolute_stamps_on_request_are_the_recordings_time(tmp_path):
    write_tdms(tmp_path / 'logger.tdms')
    import_recording(tmp_path / 'logger.tdms', tmp_path / 'bag', map_path=acq_map(tmp_path, absolute_stamps=True))
    first = next(Bag(tmp_path / 'bag').messages(['/sled/imu/nose']))
    assert first[1] == START_NS


@pytest.mark.parametrize('where', ['data', 'metadata'])
def test_a_tdms_file_cut_in_its_last_segment_imports_what_is_whole_and_says_where_it_is_cut(tmp_path, where):
    import re
    write_tdms(tmp_path / 'logger.tdms', segments=4)
    data = (tmp_path / 'logger.tdms').read_bytes()
    last = [m.start() for m in re.finditer(b'TDSm', data)][-1]
    cut = last + 40 if where == 'metadata' else len(data) - 100
    (tmp_path / 'logger.tdms').write_bytes(data[:cut])
    result = sled_here('import', tmp_path / 'logger.tdms', '--out', 'bag', '--map', acq_map(tmp_path), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert f'cut short in its last segment\'s {where}' in result.stderr
    assert 'WARNING' not in result.stderr
    t, accel = imported_accel(tmp_path / 'bag')
    assert np.allclose(accel, EXPECTED[:len(t)], rtol=1e-15, atol=0)
    assert len(t) == (1500 if where == 'metadata' else len(t))
    assert 'cut short' in import_info(tmp_path / 'bag')['cut_short']


# ---- Chapter 10 integrity ----------------------------------------------------------------------
def checksummed_ch10(path):
    """write_ch10's file, each packet with a 16-bit data checksum (pychapter10 computes it)."""
    from chapter10 import C10
    write_ch10(path, T, SOURCE)
    packets = list(C10(str(path)))
    for p in packets:
        p.data_checksum = 2
    path.write_bytes(b''.join(bytes(p) for p in packets))


def first_analog_packet(data: bytes) -> int:
    at = 0
    while True:
        _, _, length, _, _, _, _, kind = struct.unpack_from('<HHIIBBBB', data, at)
        if kind == 0x21:
            return at
        at += length


def test_a_data_byte_changed_under_its_checksum_is_refused_with_its_packet_and_byte(tmp_path):
    source = tmp_path / 'logger.ch10'
    checksummed_ch10(source)
    data = bytearray(source.read_bytes())
    at = first_analog_packet(bytes(data))
    data[at + 24 + 4 + 40] ^= 0x01  # one sample's low bit, after the CSDW
    source.write_bytes(bytes(data))
    result = sled_here('import', source, '--out', 'bag', '--map', map_file(tmp_path), cwd=tmp_path)
    assert result.returncode == 2
    assert f'packet 2 at byte {at}: its data checksum' in result.stderr
    assert not (tmp_path / 'bag').exists()


def test_with_the_option_a_bad_packet_is_left_out_and_counted(tmp_path):
    source = tmp_path / 'logger.ch10'
    checksummed_ch10(source)
    data = bytearray(source.read_bytes())
    data[first_analog_packet(bytes(data)) + 24 + 4 + 40] ^= 0x01
    source.write_bytes(bytes(data))
    result = sled_here('import', source, '--out', 'bag', '--map', map_file(tmp_path), '--skip-bad-packets',
                       cwd=tmp_path)
    assert '1 packet(s) left out, failing a checksum' in result.stderr
    assert len(import_info(tmp_path / 'bag')['skipped']) == 1


def test_a_header_checksum_that_fails_is_said_as_such(tmp_path):
    source = tmp_path / 'logger.ch10'
    checksummed_ch10(source)
    data = bytearray(source.read_bytes())
    data[first_analog_packet(bytes(data)) + 15] = 0xD5  # the data type byte
    source.write_bytes(bytes(data))
    result = sled_here('import', source, '--out', 'bag', '--map', map_file(tmp_path), cwd=tmp_path)
    assert result.returncode == 2
    assert 'its header checksum' in result.stderr
    assert 'NotImplementedError' not in result.stderr


def test_a_pcm_file_cut_at_70_percent_imports_what_is_whole_and_says_it_is_cut(tmp_path):
    source = tmp_path / 'pcm.ch10'
    write_ch10_pcm(source, T, SOURCE)
    source.write_bytes(source.read_bytes()[:int(source.stat().st_size * 0.7) + 7])  # (inside a packet)
    result = sled_here('import', source, '--out', 'bag', '--map', pcm_map(tmp_path), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert 'cut short in packet' in result.stderr
    assert 'cut short in packet' in import_info(tmp_path / 'bag')['cut_short']


def test_a_chapter_10_file_cut_inside_any_channels_packet_imports_what_every_channel_has(tmp_path):
    from chapter10 import C10
    source = tmp_path / 'logger.ch10'
    write_ch10(source, T, SOURCE)
    setup, *analog = list(C10(str(source)))
    analog.sort(key=lambda p: (p.rtc, p.channel_id))  # in time, as a recorder writes them
    raw = [bytes(p) for p in [setup, *analog]]
    cut_in = 1 + 4  # the second channel's packet of the second block
    source.write_bytes(b''.join(raw[:cut_in]) + raw[cut_in][:len(raw[cut_in]) // 2])
    result = sled_here('import', source, '--out', 'bag', '--map', map_file(tmp_path), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert 'cut short in packet 6' in result.stderr
    t, accel = imported_accel(tmp_path / 'bag')
    assert len(t) == 500  # the first block whole: the second has its first channel's samples only
    assert np.max(np.abs(accel - EXPECTED[:500])) <= 0.5e-6 * G + 1e-12  # (half a count of 1e-6 g)


def test_a_tdms_file_cut_inside_its_last_segments_lead_in_says_it_is_cut(tmp_path):
    import re
    write_tdms(tmp_path / 'logger.tdms', segments=4)
    data = (tmp_path / 'logger.tdms').read_bytes()
    last = [m.start() for m in re.finditer(b'TDSm', data)][-1]
    (tmp_path / 'logger.tdms').write_bytes(data[:last + 10])
    result = sled_here('import', tmp_path / 'logger.tdms', '--out', 'bag', '--map', acq_map(tmp_path), '--json',
                       cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "cut short in its last segment's lead-in" in result.stderr  # (with --json too)
    assert len(imported_accel(tmp_path / 'bag')[0]) == 1500


def test_an_export_to_chapter_10_cut_short_imports_back_as_far_as_it_is_whole(inputs_run, tmp_path):
    assert sled_here('export', inputs_run, '--to', 'run.ch10', cwd=tmp_path).returncode == 0
    data = (tmp_path / 'run.ch10').read_bytes()
    (tmp_path / 'cut.ch10').write_bytes(data[:len(data) * 6 // 10])
    result = sled_here('import', 'cut.ch10', '--out', 'bag', cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert 'cut short in packet' in result.stderr
    assert 'left out' not in result.stderr  # every channel to the same end: the run's topics too
    assert set(Bag(tmp_path / 'bag').topics) >= {'/sled/odom', '/sled/accel', '/sled/slippers', '/sled/imu/nose'}


def sums_hold(data: bytes) -> list[bool]:
    """Each packet's 16-bit data checksum against its body, computed here (IRIG 106-17 ch. 11:
    the sum of the body's 16-bit words after the headers, the checksum last)."""
    out, at = [], 0
    while at < len(data):
        _, _, length, _, _, _, flags, _ = struct.unpack_from('<HHIIBBBB', data, at)
        head = 24 + (12 if flags & 0x80 else 0)
        assert flags & 0x3 == 2  # 16-bit
        body = data[at + head:at + length - 2]
        out.append(sum(struct.unpack(f'<{len(body) // 2}H', body)) & 0xFFFF
                   == struct.unpack_from('<H', data, at + length - 2)[0])
        at += length
    return out


def test_a_chapter_10_export_carries_a_data_checksum_in_every_packet(inputs_run, tmp_path):
    assert sled_here('export', inputs_run, '--to', 'out.ch10', cwd=tmp_path).returncode == 0
    held = sums_hold((tmp_path / 'out.ch10').read_bytes())
    assert len(held) > 10
    assert all(held)


def test_a_chapter_10_time_packet_gives_the_recordings_absolute_start(tmp_path):
    from datetime import datetime

    from chapter10 import C10, time as c10time
    source = tmp_path / 'logger.ch10'
    write_ch10(source, T, SOURCE)
    packets = list(C10(str(source)))
    clock = c10time.TimeF1(channel_id=1, data_type=0x11, rtc=0, date_format=1, time_format=4)
    clock.time = datetime(2026, 12, 25, 8, 0, 0, 120000)  # (10 ms its resolution; given to the constructor, now())
    source.write_bytes(bytes(packets[0]) + bytes(clock) + b''.join(bytes(p) for p in packets[1:]))
    result = import_recording(source, tmp_path / 'bag', map_path=map_file(tmp_path))
    assert result['start_time'] == '2026-12-25T08:00:00.120000000Z'


# ---- round trips ------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def inputs_run(tmp_path_factory):
    from sled_ros import api
    root = tmp_path_factory.mktemp('run')
    api.run(SHORT, root / 'run')
    return root / 'run'


@pytest.fixture(scope='module')
def original_report(inputs_run):
    from sled_ros import api
    return api.analyze(inputs_run)


@pytest.mark.parametrize('suffix', ['.csv', '.h5', '.tdms', '.ch10'])
def test_an_export_of_a_run_imported_again_analyses_like_the_run(inputs_run, original_report, tmp_path, suffix):
    from sled_ros import api
    nominal = config_file(tmp_path)
    api.export_bag(inputs_run, tmp_path / f'run{suffix}')
    result = api.import_recording(tmp_path / f'run{suffix}', tmp_path / 'again', config=nominal)
    assert result['run_topics'] == ['/sled/accel', '/sled/odom', '/sled/slippers']
    again = api.analyze(tmp_path / 'again')
    for channel, figures in original_report['channels'].items():
        for key, value in figures.items():
            assert again['channels'][channel][key] == pytest.approx(value, rel=1e-9, abs=1e-12), (channel, key)
    for station, axes in original_report['stations'].items():
        for axis in ('lateral', 'vertical'):
            assert again['stations'][station][axis]['peak'] == pytest.approx(axes[axis]['peak'], rel=1e-9)
    assert again['samples'] == original_report['samples']
