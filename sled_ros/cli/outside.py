"""`sled import` and `sled export`: a measured recording into a bag and a bag out to the
acquisition formats, each command's options beside what it prints (docs/interface.md)."""

from __future__ import annotations

import sys

from .. import api
from ..exchange import FORMAT_NAMES
from ..interrupt import exit_status
from .common import bad_input, emit_json, interrupted, warn_cut


def add_import(sub) -> None:
    imp = sub.add_parser('import', help='a measured recording (CSV, HDF5, TDMS, Chapter 10) into a bag of '
                         '/sled/imu/<station> topics')
    imp.add_argument('file')
    imp.add_argument('--out', required=True, help='the bag folder to create')
    imp.add_argument('--map', help='which channel is which station\'s axis, its unit and sign (YAML: '
                     'docs/interface.md); default: the channel names sled export writes')
    imp.add_argument('--config', help='the nominal parameter file, written as the bag\'s /sled/config')
    imp.add_argument('--format', choices=FORMAT_NAMES, help='default: from the suffix')
    imp.add_argument('--t0', type=float, help='the recording time [s] of the run\'s start (default: the first sample)')
    imp.add_argument('--resample', type=float, metavar='HZ', help='resample to this rate, band-limited '
                     '(scipy.signal.resample_poly); refused across gaps')
    imp.add_argument('--compress', action='store_true', help='zstd-compressed mcap chunks')
    imp.add_argument('--skip-bad-packets', action='store_true', help='Chapter 10: leave out the packets that fail a '
                     'checksum, and count them (default: refuse the file)')
    imp.add_argument('--json', action='store_true', help='print the result as one JSON object')
    imp.set_defaults(func=cmd_import)


def cmd_import(args) -> int:
    try:
        with bad_input():
            result = api.import_recording(args.file, args.out, map_path=args.map, config=args.config, fmt=args.format,
                                          t0_s=args.t0, resample_hz=args.resample, compress=args.compress,
                                          skip_bad_packets=args.skip_bad_packets)
    except KeyboardInterrupt as exc:
        print(f'sled import: {interrupted(exc)}: no bag left at {args.out}', file=sys.stderr)
        return exit_status(exc)
    for line in result['problems']:  # (with --json too: a cut or a gap is said where a person sees it)
        print(f'warning: {line}', file=sys.stderr)
    if args.json:
        emit_json(result)
        return 0
    print(f'sled import: {args.file} ({result["format"]}, {result["map"]}) -> {result["bag"]}')
    for name, s in result['stations'].items():
        print(f'  station {name:<12} {s["samples"]} samples, {s["rate_hz"]:g} Hz, {s["duration_s"]:.3f} s')
    if result['run_topics']:
        print(f'  the run\'s {", ".join(result["run_topics"])}')
    if result['start_time']:
        print(f'  t = 0 at {result["start_time"]}')
    if result['config']:
        print(f'  /sled/config from {result["config"]}')
    return 0


def add_export(sub) -> None:
    exp = sub.add_parser('export', help="a bag's stations, odometry and slipper forces as CSV, HDF5, TDMS or "
                         'Chapter 10')
    exp.add_argument('bag')
    exp.add_argument('--to', required=True, help='the file to create: .csv, .h5, .tdms or .ch10')
    exp.add_argument('--topics', nargs='+', help='/sled/imu/<station>, /sled/odom, /sled/slippers (default: all)')
    exp.add_argument('--format', choices=FORMAT_NAMES, help='default: from the suffix')
    exp.add_argument('--json', action='store_true', help='print the result as one JSON object')
    exp.set_defaults(func=cmd_export)


def cmd_export(args) -> int:
    with bad_input():
        result = api.export_bag(args.bag, args.to, topics=args.topics, fmt=args.format)
    warn_cut(result)
    if args.json:
        emit_json(result)
        return 0
    print(f'sled export: {args.bag} -> {result["file"]} ({result["format"]}, {len(result["channels"])} channels, '
          f'{result["samples"]} samples)')
    return 0
