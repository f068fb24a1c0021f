"""Measured recordings in and range formats out (sled import, sled export): each format written
here by its own library (csv, h5py, npTDMS, pychapter10), imported through a map and read back
from the bag; exports opened by those libraries; round trips."""

import json

import numpy as np
import pytest
import yaml

from helpers import REFERENCE, REFERENCE_BAG, SHORT, config_file, sled
from sled_ros.analysis.recorded import read_station
from sled_ros.exchange.bags import export_bag, import_recording

G = 9.80665
RATE = 1000.0
N = 2000
T = np.arange(N) / RATE
# what the sensor read, in g, on three channels named out of order: ch_a is the lateral axis
# upside down, ch_b the vertical, ch_c the along-track axis
ALONG = 8.0 + 0.5 * np.sin(2 * np.pi * 3 * T)
LATERAL = 0.3 * np.sin(2 * np.pi * 11 * T) + 0.1
VERTICAL = 1.0 + 0.05 * np.cos(2 * np.pi * 17 * T)
SOURCE = {'ch_a': -LATERAL, 'ch_b': VERTICAL, 'ch_c': ALONG}
MAP = {'stations': {'nose': {'gravity': 'included',
                             'x': {'channel': 'ch_c', 'unit': 'g'},
                             'y': {'channel': 'ch_a', 'unit': 'g', 'sign': -1},
                             'z': {'channel': 'ch_b', 'unit': 'g'}}}}
EXPECTED = G * np.column_stack([ALONG, LATERAL, VERTICAL])  # m/s^2 in body axes


def write_csv(path, t, channels, units=None):
    import csv
    with path.open('w', newline='') as handle:
        handle.write('# a logger\'s export\n')
        out = csv.writer(handle)
        out.writerow(['time', *channels])
        if units:
            out.writerow(['s', *(units[name] for name in channels)])
        for k in range(len(t)):
            out.writerow([repr(float(t[k])), *(repr(float(channels[name][k])) for name in channels)])


def write_hdf5(path, t, channels, units=None):
    import h5py
    with h5py.File(path, 'w') as f:
        group = f.create_group('acq')
        group.create_dataset('t', data=t)
        for name, values in channels.items():
            group.create_dataset(name, data=values).attrs['unit'] = (units or {}).get(name, 'g')


def write_tdms(path, t, channels, units=None):
    from nptdms import ChannelObject, TdmsWriter
    with TdmsWriter(path) as writer:
        writer.write_segment([ChannelObject('acq', name, values, properties={
            'unit_string': (units or {}).get(name, 'g'), 'wf_increment': float(t[1] - t[0]),
            'wf_start_offset': float(t[0])}) for name, values in channels.items()])


def write_ch10(path, t, channels, units=None, lsb=1e-6):
    """TMATS naming the channels and Analog F1 packets of 32-bit counts, built with pychapter10."""
    from chapter10 import analog, computer
    text = ''.join(f'R-1\\TK1-{n}:{n + 10};R-1\\DSI-{n}:{name};R-1\\ASR-{n}:{float(1 / (t[1] - t[0]))!r};'
                   f'R-1\\ASF-{n}:{lsb!r};' for n, name in enumerate(channels, 1))
    packets = [computer.ComputerF1(channel_id=0, data_type=1, rtc=0, version=12, data=text.encode())]
    for n, values in enumerate(channels.values(), 1):
        for start in range(0, len(t), 500):
            p = analog.AnalogF1(channel_id=n + 10, data_type=0x21, rtc=int(round(t[start] * 1e7)), length=32,
                                mode=0, subchannel_count=1, same=1, factor=0)
            p.append(analog.AnalogF1.Message(np.rint(values[start:start + 500] / lsb).astype('<i4').tobytes(),
                                             parent=p))
            packets.append(p)
    path.write_bytes(b''.join(bytes(p) for p in packets))


WRITERS = {'csv': write_csv, 'h5': write_hdf5, 'tdms': write_tdms, 'ch10': write_ch10}


def map_file(tmp_path, data=MAP, time=None, prefix=''):
    data = json.loads(json.dumps(data))
    for axes in data['stations'].values():
        for axis in 'xyz':
            axes[axis]['channel'] = prefix + axes[axis]['channel']
    if time:
        data['time'] = time
    path = tmp_path / 'map.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


PREFIX = {'csv': '', 'h5': 'acq/', 'tdms': 'acq/', 'ch10': ''}


@pytest.fixture(params=sorted(WRITERS))
def imported(request, tmp_path):
    """The recording written by its format's own library, imported through MAP: (format, bag)."""
    kind = request.param
    source = tmp_path / f'logger.{kind}'
    WRITERS[kind](source, T, SOURCE)
    result = import_recording(source, tmp_path / 'bag', map_path=map_file(tmp_path, prefix=PREFIX[kind]))
    return kind, tmp_path / 'bag', result


def test_each_format_comes_in_as_specific_force_in_body_axes(imported):
    kind, bag, _ = imported
    _, accel = read_station(bag, 'nose')
    tolerance = 1e-6 * G if kind == 'ch10' else 1e-12  # Chapter 10: the counts' least count, 1e-6 g
    assert np.max(np.abs(accel - EXPECTED)) <= tolerance


def test_each_format_is_stamped_from_its_own_time_base(imported):
    _, bag, _ = imported
    t, _ = read_station(bag, 'nose')
    assert np.array_equal(np.rint(t * 1e9), np.arange(N) * 1e6)


def test_a_clean_recording_has_no_problems(imported):
    assert imported[2]['problems'] == []


def imported_with(tmp_path, station, t=T, channels=SOURCE, units=None, kind='csv', **options):
    source = tmp_path / f'logger.{kind}'
    WRITERS[kind](source, t, channels, units)
    result = import_recording(source, tmp_path / 'bag', map_path=map_file(tmp_path, {'stations': {'nose': station}},
                                                                          prefix=PREFIX[kind]), **options)
    return result, read_station(tmp_path / 'bag', 'nose')


PCM_SYNC = (0xFE6B, 0x2840)  # a 32-bit frame sync pattern, two 16-bit words
PCM_LSB = 1e-3  # g per count


def write_ch10_pcm(path, t, channels, words=8, first_word=3, rtc0=123_456):
    """A Chapter 10 file of PCM F1 packets built with pychapter10: a minor frame of `words`
    16-bit words per sample time, the sync words first, then each channel's signed count in
    turn from word `first_word`; a packet of 100 frames, each with its time stamp."""
    from chapter10 import pcm
    frames = np.zeros((len(t), words), dtype='<u2')
    frames[:, :2] = PCM_SYNC
    for k, values in enumerate(channels.values()):
        frames[:, first_word - 1 + k] = np.rint(values / PCM_LSB).astype('<i2').view('<u2')
    stamps = rtc0 + np.rint(t * 1e7).astype(np.int64)
    packets = []
    for start in range(0, len(t), 100):
        p = pcm.PCMF1(channel_id=7, data_type=0x09, rtc=int(stamps[start]), iph=1, unpacked=1,
                      minor_frame_indicator=1, major_frame_indicator=1)
        for k in range(start, min(start + 100, len(t))):
            p.append(pcm.PCMF1.Message(frames[k].tobytes(), parent=p, ipts=int(stamps[k]), lock_status=0xF))
        packets.append(p)
    path.write_bytes(b''.join(bytes(p) for p in packets))


def pcm_map(tmp_path, words=8, **measurement):
    """MAP with its channels read from word 3, 4, 5 of PCM channel 7."""
    data = json.loads(json.dumps(MAP))
    data['pcm'] = [{'channel_id': 7, 'frame_words': words, 'measurements': {
        name: {'word': 3 + k, 'scale': PCM_LSB, 'unit': 'g', **measurement} for k, name in enumerate(SOURCE)}}]
    return map_file(tmp_path, data)


def test_chapter_10_pcm_words_come_in_through_the_maps_frame_layout(tmp_path):
    write_ch10_pcm(tmp_path / 'pcm.ch10', T, SOURCE)
    import_recording(tmp_path / 'pcm.ch10', tmp_path / 'bag', map_path=pcm_map(tmp_path))
    _, accel = read_station(tmp_path / 'bag', 'nose')
    assert np.max(np.abs(accel - EXPECTED)) <= 0.5 * PCM_LSB * G + 1e-12


def test_chapter_10_pcm_samples_are_stamped_by_their_frames_time_stamps(tmp_path):
    write_ch10_pcm(tmp_path / 'pcm.ch10', T, SOURCE)
    import_recording(tmp_path / 'pcm.ch10', tmp_path / 'bag', map_path=pcm_map(tmp_path))
    t, _ = read_station(tmp_path / 'bag', 'nose')
    assert np.array_equal(np.rint(t * 1e9), np.arange(N) * 1e6)


def test_a_pcm_count_read_unsigned_is_not_the_signed_value(tmp_path):
    write_ch10_pcm(tmp_path / 'pcm.ch10', T, SOURCE)
    import_recording(tmp_path / 'pcm.ch10', tmp_path / 'bag', map_path=pcm_map(tmp_path, signed=False))
    _, accel = read_station(tmp_path / 'bag', 'nose')
    assert np.max(np.abs(accel - EXPECTED)) > 1.0


def test_a_supercommutated_pcm_word_gives_its_samples_at_their_place_in_the_frame(tmp_path):
    from sled_ros.exchange import formats
    from sled_ros.exchange.chapter10 import PcmLayout, PcmWord
    layout = PcmLayout(7, 8, {'both': PcmWord(word=3, every=2, scale=PCM_LSB)})
    write_ch10_pcm(tmp_path / 'pcm.ch10', T[:200], {'a': LATERAL[:200], 'b': VERTICAL[:200], 'c': -LATERAL[:200]})
    series = formats.read(tmp_path / 'pcm.ch10', ['both'], pcm=[layout]).channels['both']  # words 3, 5, 7 of 8
    word_time = 1e-3 / 8
    assert np.allclose(series.t[:3], [0.0, 2 * word_time, 4 * word_time], rtol=0, atol=1e-12)
    assert np.allclose(series.values[:3], np.rint(np.array([LATERAL[0], -LATERAL[0], 0.0]) / PCM_LSB) * PCM_LSB)


def test_a_channel_asked_of_pcm_frames_without_a_layout_is_refused_naming_the_pcm_channel(tmp_path):
    from sled_ros.exchange import formats
    from sled_ros.model.units import ConfigError
    write_ch10_pcm(tmp_path / 'pcm.ch10', T[:300], {k: v[:300] for k, v in SOURCE.items()})
    with pytest.raises(ConfigError, match="no channel 'ch_a': PCM channel 7 holds measurements only a layout"):
        formats.read(tmp_path / 'pcm.ch10', ['ch_a'])


def test_a_pcm_layout_of_the_wrong_frame_length_is_one_line_and_status_2(tmp_path):
    write_ch10_pcm(tmp_path / 'pcm.ch10', T[:300], {k: v[:300] for k, v in SOURCE.items()})
    done = sled('import', tmp_path / 'pcm.ch10', '--out', tmp_path / 'bag', '--map', pcm_map(tmp_path, words=12))
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1
    assert 'not whole minor frames of 12 words' in done.stderr


def test_an_ac_coupled_accelerometer_gets_the_level_sleds_gravity_added(tmp_path):
    station = {'gravity': 'added', 'x': {'channel': 'ch_c', 'unit': 'g'}, 'y': {'channel': 'ch_a', 'unit': 'g'},
               'z': {'channel': 'ch_b', 'unit': 'g'}}
    ac = {'ch_a': LATERAL, 'ch_b': VERTICAL - 1.0, 'ch_c': ALONG}  # no steady gravity in a piezoelectric signal
    _, (_, accel) = imported_with(tmp_path, station, channels=ac)
    assert np.max(np.abs(accel[:, 2] - G * VERTICAL)) < 1e-12


def test_millivolts_become_acceleration_through_the_sensitivity(tmp_path):
    station = {'x': {'channel': 'ch_c', 'unit': 'g'}, 'y': {'channel': 'ch_a', 'unit': 'mV', 'sensitivity': 10.0},
               'z': {'channel': 'ch_b', 'unit': 'g'}}
    millivolts = {'ch_a': 10.0 * LATERAL, 'ch_b': VERTICAL, 'ch_c': ALONG}
    _, (_, accel) = imported_with(tmp_path, station, channels=millivolts, units={'ch_a': 'mV', 'ch_b': 'g', 'ch_c': 'g'})
    assert np.max(np.abs(accel[:, 1] - G * LATERAL)) < 1e-12


def test_a_gap_stays_a_gap_and_is_named(tmp_path):
    keep = np.r_[0:700, 900:N]
    result, (t, _) = imported_with(tmp_path, MAP['stations']['nose'], t=T[keep],
                                   channels={k: v[keep] for k, v in SOURCE.items()})
    assert len(t) == len(keep)
    assert any('1 gap(s), about 200 samples missing' in line for line in result['problems'])


def test_nan_samples_are_named_with_their_count_and_first_time(tmp_path):
    broken = dict(SOURCE, ch_a=SOURCE['ch_a'].copy())
    broken['ch_a'][501:504] = np.nan
    result, _ = imported_with(tmp_path, MAP['stations']['nose'], channels=broken)
    assert any('3 samples NaN or inf (the first at 0.501000 s)' in line for line in result['problems'])


def test_a_reading_at_the_sensors_full_scale_is_not_taken_for_the_acceleration(tmp_path):
    station = json.loads(json.dumps(MAP['stations']['nose']))
    station['x']['range'] = 8.4  # g: the thrust's swing reaches it
    result, (_, accel) = imported_with(tmp_path, station)
    saturated = np.abs(ALONG) >= 8.4
    assert np.isnan(accel[saturated, 0]).all() and any('saturated' in line for line in result['problems'])


def test_resampling_is_band_limited(tmp_path):
    """A 200-Hz tone at 1 kHz taken to 2.5 kHz: between the samples a band-limited resampling
    finds the tone (a linear interpolation is 18 % off)."""
    tone = dict(SOURCE, ch_a=-np.sin(2 * np.pi * 200 * T))
    result, (t, accel) = imported_with(tmp_path, MAP['stations']['nose'], channels=tone, resample_hz=2500.0)
    middle = slice(500, -500)  # away from the ends, where a finite filter has no neighbours
    assert len(t) == 5000
    assert np.max(np.abs(accel[middle, 1] / G - np.sin(2 * np.pi * 200 * t[middle]))) < 0.01


def test_resampling_across_a_gap_is_refused(tmp_path):
    from sled_ros.model.units import ConfigError
    keep = np.r_[0:700, 900:N]
    with pytest.raises(ConfigError, match='gap'):
        imported_with(tmp_path, MAP['stations']['nose'], t=T[keep], channels={k: v[keep] for k, v in SOURCE.items()},
                      resample_hz=2000.0)


# ---- export, and round trips -------------------------------------------------------------------
@pytest.fixture(scope='module', params=sorted(WRITERS))
def exported(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp(request.param)
    path = tmp / f'reference.{request.param}'
    export_bag(REFERENCE_BAG, path)
    return request.param, path


def test_an_export_imported_again_gives_the_same_samples(exported, tmp_path):
    kind, path = exported
    import_recording(path, tmp_path / 'again')
    for station in ('nose', 'payload'):
        t, accel = read_station(REFERENCE_BAG, station)
        t2, accel2 = read_station(tmp_path / 'again', station)
        assert np.array_equal(np.rint(t * 1e9), np.rint(t2 * 1e9))
        # Chapter 10: 32-bit counts of a channel's peak / (2^31 - 1); the others float64 exactly
        tolerance = np.max(np.abs(accel), axis=0) / (2**31 - 1) if kind == 'ch10' else 0.0
        assert np.all(np.abs(accel2 - accel) <= tolerance)


def test_the_export_says_its_units_to_its_formats_own_reader(exported):
    kind, path = exported
    if kind == 'csv':
        header = [line for line in path.read_text().splitlines() if not line.startswith('#')][0].split(',')
        units = {cell.split(' [')[0]: cell.split(' [')[1][:-1] for cell in header}
    elif kind == 'h5':
        import h5py
        with h5py.File(path) as f:
            units = {name: f['nose'][name].attrs['unit'] for name in f['nose'] if name != 't'}
    elif kind == 'tdms':
        from nptdms import TdmsFile
        units = {c.name: c.properties['unit_string'] for c in TdmsFile.read(path)['nose'].channels()}
    else:
        from chapter10 import C10, computer
        setup = next(p for p in C10(str(path)) if isinstance(p, computer.ComputerF1))
        names = {k.split(b'-')[-1]: v.decode() for k, v in setup['R-1\\DSI'].items()}
        units = {names[k.split(b'-')[-1]]: v.decode() for k, v in setup['R-1\\AMN'].items()}
    assert units['nose.ay'] == 'm/s^2'


def test_a_tdms_export_carries_the_waveform_time_base(tmp_path):
    path = tmp_path / 'reference.tdms'
    export_bag(REFERENCE_BAG, path, ['/sled/imu/nose'])
    from nptdms import TdmsFile
    channel = TdmsFile.read(path)['nose']['nose.ay']
    assert channel.properties['wf_increment'] == pytest.approx(1 / 200.0, rel=1e-12)


def test_identification_of_an_imported_export_gives_the_same_estimates(tmp_path):
    from sled_ros import api
    config = config_file(tmp_path, SHORT)
    api.run(config, tmp_path / 'run', rate_hz=400.0)
    export_bag(tmp_path / 'run', tmp_path / 'run.h5')
    import_recording(tmp_path / 'run.h5', tmp_path / 'measured', config=config)
    fit = dict(fit=['slipper.front.stiffness'], workers=1, rail_from_seed=True)
    original = api.identify(tmp_path / 'run', config, **fit)['parameters']['slipper.front.stiffness']
    measured = api.identify(tmp_path / 'measured', config, **fit)['parameters']['slipper.front.stiffness']
    assert measured['value'] == original['value']


# ---- bad input ---------------------------------------------------------------------------------
def sparse(path, size):
    with path.open('wb') as handle:
        handle.truncate(size)
    return path


@pytest.mark.parametrize('case, fragment', [
    ('a parameter file imported as TDMS', 'not a readable tdms file'),
    ('an empty file', 'empty'),
    ('a 10-GB sparse file', 'larger than a recording'),
    ('a map naming a channel the file lacks', "no channel 'ch_z'"),
    ('a unit the map does not know', "'furlongs': not a unit"),
    ('a time column that goes back', 'goes back'),
    ('a suffix of no format', 'cannot tell the format'),
    ('millivolts without a sensitivity', 'needs the sensitivity'),
])
def test_bad_input_is_one_line_and_status_2_and_nothing_on_disk(tmp_path, case, fragment):
    source = tmp_path / 'logger.csv'
    write_csv(source, T[:50], {k: v[:50] for k, v in SOURCE.items()})
    station = json.loads(json.dumps(MAP['stations']['nose']))
    if case == 'a parameter file imported as TDMS':
        source = tmp_path / 'cfg.tdms'
        source.write_bytes(REFERENCE.read_bytes())
    elif case == 'an empty file':
        source.write_bytes(b'')
    elif case == 'a 10-GB sparse file':
        source = sparse(tmp_path / 'huge.tdms', 10 * 2**30)
    elif case == 'a map naming a channel the file lacks':
        station['x']['channel'] = 'ch_z'
    elif case == 'a unit the map does not know':
        station['y']['unit'] = 'furlongs'
    elif case == 'a time column that goes back':
        t = T[:50].copy()
        t[20] = t[10]
        write_csv(source, t, {k: v[:50] for k, v in SOURCE.items()})
    elif case == 'a suffix of no format':
        source = source.rename(tmp_path / 'logger.dat')
    elif case == 'millivolts without a sensitivity':
        station['y']['unit'] = 'mV'
    done = sled('import', source, '--out', tmp_path / 'bag', '--map',
                map_file(tmp_path, {'stations': {'nose': station}}))
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and fragment in done.stderr
    assert not (tmp_path / 'bag').exists()
