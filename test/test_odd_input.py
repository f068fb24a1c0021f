"""Odd input, by family, as a new user types it: output paths no file system takes, plot suffixes,
empty and NaN data in every format, times past what a ROS stamp holds, damaged and cut bags for
every reader, an interrupted import, a full disk, a script without a main guard, an ensemble of
one run. Each ends in one line on stderr naming what is wrong, status 2 for the input (1 for the
machine), no traceback, nothing left that reads as whole, no number the data does not say."""

import csv
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from helpers import REFERENCE, SHORT, config_file, sled, sled_here

NOT_UTF8 = 'bad\udcff\udcfe'  # the bytes b'bad\xff\xfe' as Python hands them over from argv


@pytest.fixture(scope='module')
def inputs(tmp_path_factory):
    """An 8-s run's bag (two blocks of each topic: a cut through the file leaves every topic some
    samples), its configuration, and a small CSV of one station (made once)."""
    from sled_ros import api
    root = tmp_path_factory.mktemp('inputs')
    cfg = config_file(root)
    api.run({**SHORT, 'profile.hold_s': 8.0}, root / 'run')
    recording = root / 'nose.csv'
    write_recording(recording, 'csv', np.arange(2000) / 1000.0, station_columns(2000))
    return {'root': root, 'cfg': cfg, 'bag': root / 'run', 'csv': recording}


def station_columns(n: int, bad=None) -> dict:
    """nose.ax, .ay, .az [m/s^2] of n samples, at rest but for a little noise; `bad`: (index, value) on .ay."""
    rng = np.random.default_rng(1)
    columns = {f'nose.a{axis}': rng.normal(0.0, 0.5, n) for axis in 'xyz'}
    columns['nose.az'] += 9.80665
    if bad is not None:
        columns['nose.ay'][bad[0]] = bad[1]
    return columns


def write_recording(path, fmt: str, t: np.ndarray, columns: dict, increment: float | None = None) -> None:
    """A recording written by the format's own library (never the project's writers)."""
    if fmt == 'csv':
        with path.open('w', newline='') as f:
            out = csv.writer(f)
            out.writerow(['t [s]', *columns])
            out.writerows([[repr(float(t[i])), *(repr(float(v[i])) for v in columns.values())] for i in range(len(t))])
    elif fmt == 'hdf5':
        import h5py
        with h5py.File(path, 'w') as f:
            f['g/t'] = t
            for name, values in columns.items():
                f[f'g/{name}'] = values
    elif fmt == 'tdms':
        from nptdms import ChannelObject, TdmsWriter
        props = {'wf_increment': increment if increment is not None else 1e-3, 'wf_start_offset': 0.0}
        with TdmsWriter(path) as w:
            w.write_segment([ChannelObject('Accel', name, values, properties=props) for name, values in columns.items()])


def assert_one_line(result, status: int, *fragments: str) -> str:
    assert result.returncode == status, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    for fragment in fragments:
        assert fragment in lines[0]
    return lines[0]


# ---- where a command writes ----------------------------------------------------------------
WRITERS = {  # the command line, {out} where the output's name goes
    'run --out': ['run', '--config', '{cfg}', '--out', '{out}'],
    'import --out': ['import', '{csv}', '--out', '{out}'],
    'export --to': ['export', '{bag}', '--to', '{out}.csv'],
    'ensemble --out': ['ensemble', '--config', '{cfg}', '-n', '2', '--out', '{out}'],
    'ensemble --plot': ['ensemble', '--config', '{cfg}', '-n', '2', '--out', 'e', '--plot', '{out}.png'],
    'sweep --out': ['sweep', '--config', '{cfg}', '--set', 'slipper.play_inner=1e-4,2e-4', '--out', '{out}.csv'],
    'analyze --plot': ['analyze', '{bag}', '--plot', '{out}.png'],
    'srs --plot': ['srs', '{bag}', '--station', 'nose', '--plot', '{out}.png'],
    'identify --plot': ['identify', '{bag}', '--config', '{cfg}', '--plot', '{out}.png'],
}
NAMES = {'not UTF-8': (NOT_UTF8, 'not valid UTF-8'), 'a name of 256 bytes': ('b' * 256, 'the file system takes'),
         'a path of 5000 bytes': ('d/' * 2500 + 'x', 'the file system takes')}


def _args(command, inputs, out):
    return [part.format(out=out, **{k: str(v) for k, v in inputs.items()}) for part in WRITERS[command]]


@pytest.mark.parametrize('name', sorted(NAMES))
@pytest.mark.parametrize('command', sorted(WRITERS))
def test_an_output_name_no_file_system_takes_is_refused_before_the_work(inputs, tmp_path, command, name):
    out, fragment = NAMES[name]
    result = sled_here(*_args(command, inputs, out), cwd=tmp_path)
    assert_one_line(result, 2, fragment)
    assert 'Traceback' not in result.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize('command', sorted(c for c in WRITERS if c.endswith('--plot')))
def test_a_plot_of_a_suffix_no_plot_has_is_refused_before_the_work(inputs, tmp_path, command):
    args = [a.replace('.png', '.txt') for a in _args(command, inputs, 'p')]
    assert_one_line(sled_here(*args, cwd=tmp_path), 2, 'p.txt', '.png, .pdf, .svg')
    assert list(tmp_path.iterdir()) == []


def test_a_plot_is_written_in_the_format_its_suffix_names(inputs, tmp_path):
    result = sled_here('analyze', inputs['bag'], '--plot', 'run.svg', cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / 'run.svg').read_text().lstrip().startswith('<?xml')


# ---- data in every format ------------------------------------------------------------------
FORMATS = {'csv': '.csv', 'hdf5': '.h5', 'tdms': '.tdms'}


@pytest.mark.parametrize('fmt', sorted(FORMATS))
def test_a_recording_without_samples_is_refused_in_one_line(tmp_path, fmt):
    source = tmp_path / f'empty{FORMATS[fmt]}'
    write_recording(source, fmt, np.zeros(0), {name: np.zeros(0) for name in station_columns(0)})
    assert_one_line(sled_here('import', source, '--out', 'bag', cwd=tmp_path), 2, source.name, 'no samples')
    assert not (tmp_path / 'bag').exists()


def test_a_chapter_10_file_without_data_packets_is_refused_in_one_line(tmp_path):
    from chapter10 import computer
    source = tmp_path / 'empty.ch10'
    setup = computer.ComputerF1(channel_id=0, data_type=0x01, rtc=0, version=12, sequence_number=0, data_version=6,
                                data=b'G\\106:17;\r\nR-1\\N:0;\r\n')
    source.write_bytes(bytes(setup))
    assert_one_line(sled_here('import', source, '--out', 'bag', cwd=tmp_path), 2, source.name)
    assert not (tmp_path / 'bag').exists()


@pytest.mark.parametrize('value', [np.nan, np.inf], ids=['nan', 'inf'])
@pytest.mark.parametrize('fmt', sorted(FORMATS))
def test_one_sample_that_is_not_a_number_is_kept_and_said_and_no_spectrum_or_count_is_made_of_it(tmp_path, fmt, value):
    source = tmp_path / f'rec{FORMATS[fmt]}'
    write_recording(source, fmt, np.arange(2000) / 1000.0, station_columns(2000, bad=(700, value)))
    imported = sled_here('import', source, '--out', 'bag', cwd=tmp_path)
    assert imported.returncode == 0, imported.stderr
    assert 'NaN or inf' in imported.stderr
    assert_one_line(sled_here('srs', 'bag', '--station', 'nose', cwd=tmp_path), 2, '1 of 2000 lateral samples',
                    '0.700000 s')
    assert_one_line(sled_here('export', 'bag', '--to', 'out.ch10', cwd=tmp_path), 2, 'nose.ay', 'NaN or inf')
    assert not (tmp_path / 'out.ch10').exists()
    exported = sled_here('export', 'bag', '--to', 'out.csv', cwd=tmp_path)  # a format that carries it
    assert exported.returncode == 0, exported.stderr
    rows = [r for r in csv.reader(line for line in (tmp_path / 'out.csv').open() if not line.startswith('#'))][1:]
    ay = np.array([float(r[2]) for r in rows])
    assert np.array_equal(np.isfinite(ay), np.arange(2000) != 700)


@pytest.mark.parametrize('fmt', sorted(FORMATS))
def test_times_past_what_a_ros_stamp_holds_are_refused(tmp_path, fmt):
    source = tmp_path / f'far{FORMATS[fmt]}'
    write_recording(source, fmt, np.array([0.0, 1e300]), station_columns(2), increment=1e300)
    assert_one_line(sled_here('import', source, '--out', 'bag', cwd=tmp_path), 2, source.name, '1e+300 s')
    assert not (tmp_path / 'bag').exists()


def test_a_chapter_10_export_refuses_times_past_its_time_counter(tmp_path):
    from sled_ros.bag import BagWriter
    from sled_ros.telemetry import topics
    from sled_ros.telemetry.cdr import ImuEncoder
    from sled_ros.telemetry.qos import TELEMETRY
    stamps = 400 * 86400 * 10**9 + np.arange(100, dtype=np.int64) * 10**6  # 400 days in: past its 325
    with BagWriter(tmp_path / 'late') as bag:
        bag.add_topic(topics.imu_topic('nose'), topics.IMU_TYPE, TELEMETRY)
        bag.write_many(topics.imu_topic('nose'), stamps, ImuEncoder('nose').encode_measured(np.ones((100, 3)), stamps))
    assert_one_line(sled_here('export', 'late', '--to', 'late.ch10', cwd=tmp_path), 2, 'relative time counter')
    assert not (tmp_path / 'late.ch10').exists()


# ---- CSV and TDMS as loggers leave them --------------------------------------------------------
def test_a_csv_that_begins_with_a_byte_order_mark_imports(inputs, tmp_path):
    source = tmp_path / 'bom.csv'
    source.write_bytes(b'\xef\xbb\xbf' + inputs['csv'].read_bytes())
    result = sled_here('import', source, '--out', 'bag', cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert '2000 samples' in result.stdout


def test_a_csv_with_a_column_twice_is_refused(tmp_path):
    source = tmp_path / 'twice.csv'
    source.write_text('t [s],nose.ax,nose.ay,nose.az,nose.ax\n0,1,2,3,4\n0.001,1,2,3,4\n')
    assert_one_line(sled_here('import', source, '--out', 'bag', cwd=tmp_path), 2, "'nose.ax' is given twice",
                    'columns 2 and 5')


def test_a_csv_header_wider_than_any_recording_is_refused(tmp_path):
    source = tmp_path / 'wide.csv'
    source.write_text(','.join(['t', *(f'c{i}' for i in range(5000))]) + '\n')
    assert_one_line(sled_here('import', source, '--out', 'bag', cwd=tmp_path), 2, 'a header of 5001 columns')


def test_a_tdms_file_cut_in_its_data_imports_what_is_whole_and_says_it_is_cut(tmp_path):
    source = tmp_path / 'cut.tdms'
    write_recording(source, 'tdms', np.arange(2000) / 1000.0, station_columns(2000))
    source.write_bytes(source.read_bytes()[:int(source.stat().st_size * 0.7)])
    result = sled_here('import', source, '--out', 'bag', cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert 'nptdms' not in result.stderr.lower()  # the library's own warnings are not the user's
    assert 'cut short' in result.stderr


# ---- damaged and cut bags, every reader ---------------------------------------------------------
READERS = {'export': ['export', '{bag}', '--to', 'out.csv'], 'analyze': ['analyze', '{bag}'],
           'srs': ['srs', '{bag}', '--station', 'nose'], 'bag info': ['bag', 'info', '{bag}']}


def damaged(source, tmp_path, how: str):
    import shutil
    bag = tmp_path / 'bag'
    shutil.copytree(source, bag)
    (file,) = bag.glob('*.mcap')
    size = file.stat().st_size
    if how == 'bytes overwritten':
        with file.open('r+b') as f:
            f.seek(size // 2)
            f.write(np.random.default_rng(0).integers(0, 256, 100_000, dtype=np.uint8).tobytes())
    else:
        os.truncate(file, size * 7 // 10)
        if how == 'cut, without metadata':
            (bag / 'metadata.yaml').unlink()
    return bag


@pytest.mark.parametrize('reader', sorted(READERS))
def test_a_bag_with_damaged_bytes_is_refused_by_every_reader(inputs, tmp_path, reader):
    bag = damaged(inputs['bag'], tmp_path, 'bytes overwritten')
    result = sled_here(*[a.format(bag=bag) for a in READERS[reader]], cwd=tmp_path)
    assert_one_line(result, 2, 'damaged')
    assert not (tmp_path / 'out.csv').exists()


@pytest.mark.parametrize('how', ['cut, with its metadata', 'cut, without metadata'])
@pytest.mark.parametrize('reader', sorted(READERS))
def test_a_cut_bag_is_read_as_far_as_it_goes_and_every_reader_says_where_it_ends(inputs, tmp_path, reader, how):
    bag = damaged(inputs['bag'], tmp_path, how)
    result = sled_here(*[a.format(bag=bag) for a in READERS[reader]], cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    said = result.stderr if reader != 'bag info' else result.stdout.splitlines()[0]
    assert 'cut short at' in said
    assert ("of the run's 8.00 s" in said) == (how == 'cut, with its metadata')


def test_the_player_ends_on_damaged_bytes_with_one_line(inputs, tmp_path):
    bag = damaged(inputs['bag'], tmp_path, 'bytes overwritten')
    result = sled('play', bag, '--rate', '0', cwd=tmp_path, timeout=120)
    assert result.returncode == 2, result.stdout + result.stderr
    assert [line for line in result.stderr.splitlines() if line.startswith('error:')][0].count('damaged') == 1


# ---- an import interrupted, a full disk ---------------------------------------------------------
def test_an_import_interrupted_while_writing_leaves_no_bag(inputs, tmp_path, monkeypatch):
    from sled_ros.bag import BagWriter
    from sled_ros.interrupt import Terminated

    def killed(self, *args):  # SIGTERM arriving inside the write, as it does with a large file
        raise Terminated()
    monkeypatch.setattr(BagWriter, 'write_many', killed)
    result = sled_here('import', inputs['csv'], '--out', 'bag', cwd=tmp_path)
    assert_one_line(result, 143, 'interrupted (SIGTERM)', 'no bag left at bag')
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize('suffix', ['.csv', '.h5', '.tdms', '.ch10'])
def test_an_export_to_a_full_disk_names_its_file_and_leaves_none(inputs, small_disk, suffix):
    fill(small_disk, leave=64 * 1024)
    out = small_disk / f'run{suffix}'
    result = sled_here('export', inputs['bag'], '--to', out, cwd=small_disk)
    assert_one_line(result, 1, str(out), 'No space left on device')
    assert not out.exists()


def fill(disk, leave: int = 0) -> None:
    """Take all of `disk`'s free space but `leave` bytes, with a file 'filler'."""
    free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
    (disk / 'filler').write_bytes(b'\0' * max(0, free - leave))


def test_an_ensemble_on_a_full_disk_says_what_would_not_fit(inputs, small_disk):
    fill(small_disk)
    result = sled_here('ensemble', '--config', inputs['cfg'], '-n', '2', '--out', small_disk / 'e', cwd=small_disk)
    assert_one_line(result, 2, "the ensemble's records would take")
    assert sorted(p.name for p in small_disk.iterdir()) == ['filler']


# ---- the library from a script, an ensemble of one ------------------------------------------------
def test_the_readme_example_runs_as_a_script_without_a_main_guard(tmp_path):
    script = tmp_path / 'api.py'
    script.write_text(textwrap.dedent(f'''\
        import sled_ros
        print('script started')
        result = sled_ros.run({str(REFERENCE)!r}, out='bags/ref')
        report = sled_ros.analyze('bags/ref')
        loads = sled_ros.ensemble({str(REFERENCE)!r}, 4, out='e', workers=2)
        print(loads['finished'], 'of', loads['runs'])
        '''))
    done = subprocess.run([sys.executable, '-P', str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ['script started', '4 of 4']  # the workers did not run it again


def test_an_ensemble_of_one_run_bounds_nothing(inputs, tmp_path):
    result = sled_here('ensemble', '--config', inputs['cfg'], '-n', '1', '--out', 'e', '--json', cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    peak = json.loads(result.stdout)['channels']['front_beam']['peak']
    assert peak['p95_ci95'] == [None, None]  # (NaN in JSON: null)
    assert peak['std'] is None
    assert peak['p95_runs_needed'] is None


def test_an_ensemble_of_a_few_runs_prints_no_library_warnings(inputs, tmp_path):
    result = sled_here('ensemble', '--config', inputs['cfg'], '-n', '2', '--out', 'e', '--workers', '1', cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert 'Warning' not in result.stderr
