#!/usr/bin/env python3
"""Importing a logger's recording: `sled import` against what it cannot do without.

    .venv/bin/python bench/imports.py [--rows N] [--quick]

For a recording of N rows (default 1e6: 1000 s at 1 kHz) of 12 channels (4 stations x 3 axes, in
m/s^2), written by each format's own library (the csv module, h5py, npTDMS), prints per format:
  the plain read with that library (CSV: numpy.loadtxt, the C reader sled import uses; the
    csv module's is slower), the project's bag writer writing the same messages (encoded as
    the import encodes them), and the import itself (sled_ros.api.import_recording, in this
    process), the read the best of 2 runs, the write and the import the best of 3 run in turn;
  the import against read + write (target: at most 2x), its throughput (samples a second, the
    file's MB a second) and the bag's size per million samples, plain and zstd-compressed.
Everything is written in a temporary folder (in /dev/shm where it has 4 GB free, else on disk)
and removed: at most one source file and one bag at a time, about 0.6 GB at 1e6 rows.
"""

import argparse
import csv
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

STATIONS = ('nose', 'front', 'payload', 'rear')
G = 9.80665


def columns(n: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    t = np.arange(n) / 1000.0
    rng = np.random.default_rng(0)
    return t, {f'{s}.a{axis}': rng.normal(0.0, 3.0, n) + (G if axis == 'z' else 0.0)
               for s in STATIONS for axis in 'xyz'}


def write(path: Path, fmt: str, t, channels) -> None:
    if fmt == 'csv':
        with path.open('w', newline='') as f:
            out = csv.writer(f)
            out.writerow(['t [s]', *(f'{name} [m/s^2]' for name in channels)])
            block = np.column_stack([t, *channels.values()])
            out.writerows(block.tolist())
    elif fmt == 'hdf5':
        import h5py
        with h5py.File(path, 'w') as f:
            f['acq/t'] = t
            for name, values in channels.items():
                f[f'acq/{name}'] = values
                f[f'acq/{name}'].attrs['unit'] = 'm/s^2'
    else:
        from nptdms import ChannelObject, TdmsWriter
        with TdmsWriter(path) as w:
            w.write_segment([ChannelObject('acq', name, values, properties={'wf_increment': 1e-3, 'wf_start_offset': 0.0,
                                                                             'unit_string': 'm/s^2'})
                             for name, values in channels.items()])


def plain_read(path: Path, fmt: str) -> None:
    if fmt == 'csv':
        np.loadtxt(path, delimiter=',', skiprows=1)
    elif fmt == 'hdf5':
        import h5py
        with h5py.File(path, 'r') as f:
            [f[f'acq/{n}'][()] for n in f['acq']]
    else:
        from nptdms import TdmsFile
        with TdmsFile.open(path) as f:
            [c[:] for c in f['acq'].channels()]


def bag_write(out: Path, t, channels) -> None:
    from sled_ros.bag import BagWriter
    from sled_ros.telemetry import topics
    from sled_ros.telemetry.cdr import ImuEncoder
    from sled_ros.telemetry.qos import TELEMETRY
    stamps = np.rint(t * 1e9).astype(np.int64)
    with BagWriter(out) as bag:
        for s in STATIONS:
            accel = np.column_stack([channels[f'{s}.a{axis}'] for axis in 'xyz'])
            bag.add_topic(topics.imu_topic(s), topics.IMU_TYPE, TELEMETRY)
            bag.write_many(topics.imu_topic(s), stamps, ImuEncoder(s).encode_measured(accel, stamps))


def best(fn, runs: int = 2) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob('*') if f.is_file())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rows', type=float, default=1e6)
    parser.add_argument('--quick', action='store_true', help='1e5 rows')
    args = parser.parse_args()
    n = int(1e5 if args.quick else args.rows)
    from sled_ros import api
    from sled_ros.bench_lines import print_figures
    t, channels = columns(n)
    samples = n * len(channels)
    rows = []
    # in memory where there is room (tmpfs): the disk's writeback of the 470-MB bags moved the
    # figures by 2x from one run to the next
    memory = Path('/dev/shm')
    room = memory.is_dir() and shutil.disk_usage(memory).free > 4 * 2**30
    with tempfile.TemporaryDirectory(prefix='sled_bench_import_', dir=memory if room else None) as tmp:
        print(f'in {"memory (/dev/shm)" if room else "a temporary folder on disk"}', file=sys.stderr)
        tmp = Path(tmp)
        for fmt, suffix in (('csv', '.csv'), ('hdf5', '.h5'), ('tdms', '.tdms')):
            source = tmp / f'rec{suffix}'
            write(source, fmt, t, channels)
            read_s = best(lambda: plain_read(source, fmt))

            def fresh(name, job):
                def run():
                    shutil.rmtree(tmp / name, ignore_errors=True)
                    job(tmp / name)
                return run
            # in turn, A B A B A B: the machine's drift (the page cache's writeback of 470 MB bags) falls on both
            write_s, import_s = np.inf, np.inf
            for _ in range(3):
                write_s = min(write_s, best(fresh('written', lambda out: bag_write(out, t, channels)), 1))
                import_s = min(import_s, best(fresh('imported', lambda out: api.import_recording(source, out)), 1))
            plain = size(tmp / 'imported')
            zstd_s = best(fresh('compressed', lambda out: api.import_recording(source, out, compress=True)))
            packed = size(tmp / 'compressed')
            what = f'import of {n:.0e} rows x 12 channels ({suffix})'
            ratio = import_s / (read_s + write_s)
            rows += [(f'{what}: plain read ({"numpy.loadtxt" if fmt == "csv" else fmt + " library"})',
                      f'{read_s:.3f} s', '(info)', None),
                     (f'{what}: the same messages through the bag writer', f'{write_s:.2f} s', '(info)', None),
                     (f'{what}: sled import', f'{import_s:.2f} s, {ratio:.2f}x read + write', '<= 2x', ratio <= 2),
                     (f'{what}: throughput', f'{samples / import_s / 1e6:.1f} M samples/s, '
                      f'{source.stat().st_size / 2**20 / import_s:.0f} MB/s of the file', '(info)', None),
                     (f'{what}: bag size', f'{plain / samples * 1e6 / 2**20:.1f} MB per million samples', '(info)', None),
                     (f'{what}: --compress', f'{zstd_s:.2f} s, {packed / samples * 1e6 / 2**20:.1f} MB per million '
                      f'samples ({packed / plain:.0%} of plain)', '(info)', None)]
            print(f'{fmt} done', file=sys.stderr, flush=True)
            for name in ('written', 'imported', 'compressed'):
                shutil.rmtree(tmp / name, ignore_errors=True)
            source.unlink()
    print_figures(rows)
    return 0


if __name__ == '__main__':
    sys.exit(main())
