"""The offline command `sled` (INTERFACE.md): run, modes, ...

Bad input (missing file, unknown parameter, invalid value, bad arguments) prints one line
on stderr and exits with status 2; nothing prints a traceback for it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Any, Sequence

from . import __version__

EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """Bad input: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        raise UsageError(f'{self.prog}: {message}')


def _parse_set(items: Sequence[str]) -> dict[str, Any]:
    """NAME=VALUE pairs; VALUE is read as YAML (numbers as ROS reads them, booleans, strings)."""
    import yaml

    from .model.parameters import load_yaml
    out = {}
    for item in items or ():
        name, sep, value = item.partition('=')
        if not sep or not name:
            raise UsageError(f'--set {item!r}: expected NAME=VALUE')
        try:
            out[name.strip()] = load_yaml(value)
        except yaml.YAMLError:
            raise UsageError(f'--set {item!r}: cannot read the value') from None
    return out


def _config(path: str, overrides: dict[str, Any] | None = None):
    from .model.parameters import ConfigError, load_config, resolve
    try:
        cfg = load_config(path)
        return resolve({**cfg, **(overrides or {})}, source=f'{path} (--set)') if overrides else cfg
    except ConfigError as exc:
        raise UsageError(str(exc)) from None


def _simulator_settings(path: str) -> dict[str, Any]:
    """model / rate_hz from the file's sled_simulator section, if it has one."""
    from .model.parameters import ConfigError, read_parameter_file
    try:
        return read_parameter_file(path, 'sled_simulator')
    except ConfigError:
        return {}


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def _emit_json(obj) -> None:
    print(json.dumps(_json_safe(obj), indent=2))


def default_bag_path(stem: str, root: str | Path = 'bags') -> Path:
    """bags/<stem>_<date-time>, with a counter if that exists already."""
    base = f'{stem}_{datetime.now().strftime("%Y%m%d-%H%M%S")}'
    path, i = Path(root) / base, 1
    while path.exists():
        path, i = Path(root) / f'{base}_{i}', i + 1
    return path


# ---- sled run --------------------------------------------------------------------------
def cmd_run(args) -> int:
    import numpy as np

    from . import messages as msgs
    from .analysis.report import format_channels
    from .analysis.summary import summarize, telemetry_from_block
    from .bag import BagError, BagWriter
    from .model.parameters import to_parameter_yaml
    from .model.simulation import Block, Simulation
    from .stream import TelemetryStream

    cfg = _config(args.config, _parse_set(args.set))
    settings = _simulator_settings(args.config)
    model = args.model or settings.get('model', 'both')
    rate_hz = args.rate_hz or float(settings.get('rate_hz', 1000.0))
    try:
        sim = Simulation(cfg, model=model, rate_hz=rate_hz)
    except ValueError as exc:
        raise UsageError(f'{args.config}: {exc}') from None
    out = Path(args.out) if args.out else default_bag_path(Path(args.config).stem)
    run_id = out.name
    try:
        writer = BagWriter(out, storage=args.storage, compress=args.compress)
    except BagError as exc:
        raise UsageError(str(exc)) from None

    stream = TelemetryStream(sim, run_id)
    start = time.perf_counter()
    blocks, integration = [], 0.0
    with writer:
        for topic in msgs.SAMPLE_TOPICS:
            writer.add_topic(topic)
        writer.write(msgs.CONFIG, 0, msgs.string_message(to_parameter_yaml(sim.cfg)))
        while not sim.done:
            tick = time.perf_counter()
            chunk = stream.next(5000)
            integration += time.perf_counter() - tick
            for topic, raw in chunk.messages.items():
                writer.write_many(topic, chunk.stamps, raw)
            for topic, stamp, raw in chunk.events:
                writer.write(topic, stamp, raw)
            blocks.append(chunk.samples.data)
    wall = time.perf_counter() - start

    block = Block(0, np.concatenate(blocks))
    channels = summarize(telemetry_from_block(block, model), rate_hz) if len(block) > 3 else {}
    sim_s = len(block) / rate_hz
    result = {'bag': str(out), 'storage': args.storage, 'model': model, 'rate_hz': rate_hz,
              'samples': len(block), 'messages': writer.count, 'sim_s': sim_s, 'wall_s': wall,
              'realtime_factor': sim_s / wall if wall > 0 else float('inf'),
              'integration_wall_s': integration,  # integrating and serializing, without the bag
              'status': sim.status, 'reason': sim.reason, 'channels': channels}
    if args.json:
        _emit_json(result)
    else:
        print(f'sled run: {args.config} (model {model}, {rate_hz:g} Hz)')
        print(f'  bag      {out} ({args.storage}, {len(block)} samples, {writer.count} messages)')
        print(f'  run      {sim_s:.2f} s simulated in {wall:.2f} s with the bag: {result["realtime_factor"]:.1f} x real time'
              f' ({integration:.2f} s integrating and serializing: {sim_s / max(integration, 1e-9):.0f} x)')
        if sim.reason:
            print(f'  stopped  {sim.reason}')
        print(format_channels(channels))
    return 1 if sim.status == 'diverged' else 0


# ---- sled modes ------------------------------------------------------------------------
def cmd_modes(args) -> int:
    from .analysis.linear import coast_thrust, lateral_analysis, rigid_body_frequencies
    from .analysis.modal import vertical_modes

    cfg = _config(args.config, _parse_set(args.set))
    speed = cfg['profile.u_max'] if args.speed is None else args.speed
    for name, value in (('--speed', speed), ('--thrust', args.thrust)):
        if value is not None and not math.isfinite(value):
            raise UsageError(f'sled modes: {name} must be a finite number')
    if speed < 0:
        raise UsageError('sled modes: --speed must not be negative')
    thrust = coast_thrust(cfg, speed) if args.thrust is None else args.thrust
    lat = lateral_analysis(cfg, speed, thrust)
    vert = vertical_modes(cfg)
    result = {
        'lateral': {'speed': speed, 'thrust': thrust, 'stable': lat.stable, 'reason': lat.reason,
                    'coefficients': dict(zip(('A4', 'A3', 'A2', 'A1', 'A0'), lat.coefficients)),
                    'hurwitz': lat.hurwitz,
                    'modes': [{'frequency_hz': m.frequency_hz, 'damping_per_s': m.damping_per_s} for m in lat.modes],
                    'rigid_body_hz': list(rigid_body_frequencies(cfg))},
        'vertical': {'modes': [{'frequency_hz': m.frequency_hz, 'shape': list(m.shape),
                                'damped_frequency_hz': m.damped_frequency_hz, 'damping_ratio': m.damping_ratio}
                               for m in vert]},
    }
    if args.json:
        _emit_json(result)
        return 0
    print(f'lateral/yaw, linearized at U = {speed:.2f} m/s, T* = {thrust:.1f} N: '
          + ('stable' if lat.stable else f'UNSTABLE ({lat.reason})'))
    for i, m in enumerate(lat.modes, 1):
        print(f'  n{i} = {m.frequency_hz:8.3f} Hz   nu{i} = {m.damping_per_s:9.4f} 1/s')
    rb = rigid_body_frequencies(cfg)
    print(f'  rigid body on the slipper springs (no aerodynamics): {rb[0]:.2f} Hz, {rb[1]:.2f} Hz')
    print('vertical/pitch modes (shape: z_b [m], theta_b [rad], z_w1, z_w2; unit norm)')
    for i, m in enumerate(vert, 1):
        shape = ', '.join(f'{v:6.3f}' for v in m.shape)
        print(f'  f{i} = {m.frequency_hz:8.3f} Hz   damping ratio {m.damping_ratio:.4f}   [{shape}]')
    return 0


# ---- sled analyze ----------------------------------------------------------------------
def _analyze_bag(path, plot: str | None):
    from .analysis.plot import plot_run
    from .analysis.report import analyze
    from .bag import BagError, read_run
    try:
        run = read_run(path)
    except BagError as exc:
        raise UsageError(str(exc)) from None
    report = analyze(run)
    if plot:
        report['plot'] = str(plot_run(run, report, plot))
    return report


def cmd_analyze(args) -> int:
    from .analysis.report import format_report
    report = _analyze_bag(args.bag, args.plot)
    if args.json:
        _emit_json(report)
    else:
        print(format_report(report))
        if args.plot:
            print(f'plot: {report["plot"]}')
    return 0


# ---- sled srs --------------------------------------------------------------------------
AXES = ('along', 'lateral', 'vertical')


def cmd_srs(args) -> int:
    import numpy as np

    from .analysis.srs import octave_frequencies, shock_response_spectrum
    from .bag import BagError, read_station
    try:
        t, accel = read_station(args.bag, args.station)
    except BagError as exc:
        raise UsageError(str(exc)) from None
    if len(t) < 3:
        raise UsageError(f'{args.bag}: /sled/imu/{args.station} has {len(t)} samples; an SRS needs more')
    fs = 1.0 / float(np.median(np.diff(t)))
    fmax = args.fmax if args.fmax is not None else fs / 5
    if not (0 < args.fmin <= fmax < fs / 2):
        raise UsageError(f'need 0 < --fmin ({args.fmin:g}) <= --fmax ({fmax:g}) < half the sample rate ({fs / 2:g} Hz)')
    if not args.q > 0.5:
        raise UsageError(f'--q must be more than 0.5, not {args.q:g}')
    if args.per_octave < 1:
        raise UsageError('--per-octave must be at least 1')
    spectrum = shock_response_spectrum(accel[:, AXES.index(args.axis)], fs,
                                       octave_frequencies(args.fmin, fmax, args.per_octave), args.q)
    result = {'station': args.station, 'axis': args.axis, 'q': args.q, 'frequencies_hz': spectrum.frequencies_hz.tolist(),
              'maximax': spectrum.maximax.tolist(), 'positive': spectrum.positive.tolist(),
              'negative': spectrum.negative.tolist()}
    if args.plot:
        from .analysis.plot import plot_srs
        result['plot'] = str(plot_srs({f'{args.station}, {args.axis}': spectrum}, args.plot,
                                      f'{args.bag}: shock response spectrum, Q {args.q:g}, '
                                      f'1/{args.per_octave} octave'))
    if args.json:
        _emit_json(result)
        return 0
    top = int(np.argmax(spectrum.maximax))
    print(f'{args.bag}: station {args.station}, {args.axis} axis, Q {args.q:g}, {len(t)} samples at {fs:g} Hz')
    print(f'maximax peak {spectrum.maximax[top]:.4g} m/s^2 at {spectrum.frequencies_hz[top]:.4g} Hz')
    print('  f [Hz]    maximax   positive   negative  [m/s^2]')
    for row in zip(spectrum.frequencies_hz, spectrum.maximax, spectrum.positive, spectrum.negative):
        print(f'{row[0]:8.2f} {row[1]:10.4g} {row[2]:10.4g} {row[3]:10.4g}')
    if args.plot:
        print(f'plot: {result["plot"]}')
    return 0


# ---- sled sweep ------------------------------------------------------------------------
def cmd_sweep(args) -> int:
    from .model.parameters import ConfigError
    from .sweep import SweepError, SweepFile, grid, iter_axes, run_grid
    cfg = _config(args.config, _parse_set(args.fix))
    try:
        axes = iter_axes(args.set)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    if args.seeds is not None:
        axes.append(_seed_axis(cfg, axes, args.seeds))
    cases = grid(axes)
    settings = _simulator_settings(args.config)
    model = args.model or settings.get('model', 'lateral')
    rate_hz = args.rate_hz or float(settings.get('rate_hz', 1000.0))
    if args.resume and not args.out:
        raise UsageError('--resume needs --out: the CSV of the interrupted sweep')
    if args.workers is not None and (args.workers < 1 or args.scheduler):
        raise UsageError(f'--workers {args.workers}: ' + ('the cluster has its own workers (--scheduler)' if args.scheduler
                                                          else 'must be at least 1'))
    if args.scheduler is not None and '://' not in args.scheduler:
        raise UsageError(f'--scheduler {args.scheduler!r}: expected an address such as tcp://HOST:8786')
    out = Path(args.out) if args.out else Path('sweeps') / f'{Path(args.config).stem}_{datetime.now().strftime("%Y%m%d-%H%M%S")}.csv'
    sweep = SweepFile(out, {'sled_ros': __version__, 'model': model, 'rate_hz': rate_hz,
                            'axes': [[list(a.parameters), list(a.values)] for a in axes], 'cases': len(cases),
                            'configuration': dict(sorted(cfg.items()))},
                      list(cases[0]), model)
    try:
        first = sweep.resume(cases) if args.resume else sweep.create()
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    from .progress import Progress
    start, line = time.monotonic(), Progress()
    where = f'on the Dask cluster at {args.scheduler}' if args.scheduler else 'on this machine'
    if first:
        print(f'sled sweep: {first} of {len(cases)} cases already in {out}; running the other {len(cases) - first} {where}')
    else:
        print(f'sled sweep: {len(cases)} cases {where}')
    written = first
    try:
        with sweep.appending() as append:
            for row in run_grid(cfg, cases, model=model, rate_hz=rate_hz, workers=args.workers,
                                scheduler=args.scheduler, first=first,
                                progress=_progress_bar(line, len(cases), start, first)):
                append(row)
                written += 1
    except (KeyboardInterrupt, SweepError) as exc:
        line.end()
        why = 'interrupted' if isinstance(exc, KeyboardInterrupt) else f'error: {exc}'
        print(f'sled sweep: {why}; {written} of {len(cases)} cases are in {out}: the same command with '
              f'--out {out} --resume runs the rest', file=sys.stderr)
        return 130 if isinstance(exc, KeyboardInterrupt) else 1
    line.end()
    rows = sweep.read_rows()
    from .analysis.plot import plot_sweep
    plots = plot_sweep(rows, [a.name for a in axes], out)
    failed = sum(r['status'] != 'finished' for r in rows)
    print(f'sled sweep: {len(cases) - first} runs in {time.monotonic() - start:.1f} s, {len(rows)} in the CSV'
          + (f' ({failed} did not finish: see the status column)' if failed else ''))
    print(f'  csv   {out}')
    for plot in plots:
        print(f'  plot  {plot}')
    return 0


def _seed_axis(cfg, axes, seeds: int):
    """--seeds N: every case on N rails (rail.seed from the configuration's on), for a single
    rough-rail run is one sample of a spread (README: the rough-rail run is chaotic)."""
    from .sweep import Axis
    if seeds < 1:
        raise UsageError(f'--seeds {seeds}: must be at least 1')
    if any('rail.seed' in axis.parameters for axis in axes):
        raise UsageError('--seeds and --set rail.seed=... both vary the rails: give one of them')
    first = int(cfg['rail.seed'])
    if first + seeds - 1 > 2**31 - 1:
        raise UsageError(f'--seeds {seeds}: rail.seed {first} + {seeds} passes 2147483647')
    if (cfg['rail.amplitude'] == 0 and cfg['rail.vertical_amplitude'] == 0) or cfg['rail.file']:
        print('sled sweep: note: the rails do not depend on rail.seed here (straight rails or rail.file); '
              'every seed repeats the same run', file=sys.stderr)
    return Axis('rail.seed', tuple(range(first, first + seeds)))


def _progress_bar(line, total: int, start: float, first: int = 0):
    def show(done: int, _total: int) -> None:
        elapsed = time.monotonic() - start
        left = elapsed / max(done - first, 1) * (total - done)
        bar = '#' * int(30 * done / total)
        line.show(f'  [{bar:<30}] {done}/{total} runs, {elapsed:.1f} s, {left:.1f} s left', final=done == total)
    return show


# ---- sled bag --------------------------------------------------------------------------
def cmd_bag(args) -> int:
    from .bag import Bag, BagError, repair
    try:
        if args.action == 'repair':
            bag = Bag(args.bag)
            if bag.complete:
                print(f'{args.bag}: complete already (metadata.yaml present); nothing to do')
                return 0
            original = repair(args.bag)
            print(f'{args.bag}: repaired ({sum(t.count for t in Bag(args.bag).topics.values())} messages); '
                  f'the original is kept at {original}')
        else:
            bag = Bag(args.bag)
            print(f'{args.bag}: {"complete" if bag.complete else "cut short (no metadata.yaml): sled bag repair"}; '
                  f'files {", ".join(f.name for f in bag.files)}')
            for topic in bag.topics.values():
                print(f'  {topic.name:<20} {topic.msgtype:<40} {topic.count}')
    except BagError as exc:
        raise UsageError(str(exc)) from None
    return 0


# ---- sled demo -------------------------------------------------------------------------
def cmd_demo(args) -> int:
    from . import ros_env
    from .demo import run_demo
    config = args.config or ros_env.config_file()
    if config is None:
        raise UsageError('sled demo: config/holloman_1961.yaml not found; give --config FILE')
    _config(str(config))  # refuse a bad file before starting any node
    if args.port is not None and not args.foxglove:
        raise UsageError('sled demo: --port is the Foxglove server\'s: give --foxglove too')
    if args.port is not None and not 0 <= args.port <= 65535:
        raise UsageError(f'sled demo: --port {args.port}: must be 0 to 65535 (0: a free port)')
    port = (8765 if args.port is None else args.port) if args.foxglove else None
    return run_demo(str(config), real_time=args.real_time, root=args.out_dir, json_out=args.json, foxglove_port=port)


# ---- entry point -----------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog='sled', description='Rocket-sled telemetry emulation: offline commands.')
    sub = parser.add_subparsers(dest='command', parser_class=_Parser)
    sub.required = True

    run = sub.add_parser('run', help='a whole run without DDS, straight into a bag')
    run.add_argument('--config', required=True, help='ROS parameter file (section sled_params)')
    run.add_argument('--out', help='bag folder to create (default: bags/<config>_<date-time>)')
    run.add_argument('--json', action='store_true', help='print one JSON object')
    run.add_argument('--model', choices=('lateral', 'vertical', 'both'), help="default: the file's sled_simulator.model, else both")
    run.add_argument('--rate-hz', type=float, help="sample rate (default: the file's sled_simulator.rate_hz, else 1000)")
    run.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    run.add_argument('--compress', action='store_true', help='zstd-compressed mcap chunks')
    run.add_argument('--set', action='append', metavar='NAME=VALUE', help='override a parameter (repeatable)')
    run.set_defaults(func=cmd_run)

    modes = sub.add_parser('modes', help='linearized lateral modes and stability; vertical modes')
    modes.add_argument('--config', required=True)
    modes.add_argument('--speed', type=float, help='U [m/s] (default: profile.u_max)')
    modes.add_argument('--thrust', type=float, help='T* [N] (default: the drag at that speed)')
    modes.add_argument('--json', action='store_true')
    modes.add_argument('--set', action='append', metavar='NAME=VALUE')
    modes.set_defaults(func=cmd_modes)

    analyze = sub.add_parser('analyze', help='frequencies, peak and RMS forces of a recorded run, and a plot')
    analyze.add_argument('bag', help='a bag folder (from sled run or the recorder; a cut-short one too)')
    analyze.add_argument('--json', action='store_true')
    analyze.add_argument('--plot', metavar='PNG', help='draw the run (as Fig. 11 of the 1961 paper) into PNG')
    analyze.set_defaults(func=cmd_analyze)

    sweep = sub.add_parser('sweep', help='a grid of runs, on every core, to a CSV and plots')
    sweep.add_argument('--config', required=True)
    sweep.add_argument('--set', action='append', required=True, metavar='NAME=START:STOP:COUNT',
                       help='a varied parameter (repeatable; NAME=V1,V2,... works too)')
    sweep.add_argument('--fix', action='append', metavar='NAME=VALUE', help='a parameter held at another value')
    sweep.add_argument('--seeds', type=int, metavar='N',
                       help='run every case on N rough rails (rail.seed, rail.seed + 1, ...); the plots show '
                            'the mean and the range')
    sweep.add_argument('--out', metavar='CSV', help='default: sweeps/<config>_<date-time>.csv')
    sweep.add_argument('--model', choices=('lateral', 'vertical', 'both'), help="default: the file's, else lateral")
    sweep.add_argument('--rate-hz', type=float)
    sweep.add_argument('--workers', type=int, help='processes (default: every core)')
    sweep.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                       help='run the cases on this Dask cluster (dask scheduler / dask worker) instead')
    sweep.add_argument('--resume', action='store_true',
                       help='continue the interrupted sweep in --out CSV: its finished cases are not run again')
    sweep.set_defaults(func=cmd_sweep)

    srs = sub.add_parser('srs', help="a station's shock response spectrum from a bag (maximax, positive, negative)")
    srs.add_argument('bag')
    srs.add_argument('--station', required=True, help='an accelerometer station (/sled/imu/<station> in the bag)')
    srs.add_argument('--axis', choices=AXES, default='lateral')
    srs.add_argument('--q', type=float, default=10.0, help='quality factor of the oscillators (default 10)')
    srs.add_argument('--fmin', type=float, default=5.0, help='lowest natural frequency [Hz] (default 5)')
    srs.add_argument('--fmax', type=float, help='highest [Hz] (default: a fifth of the sample rate)')
    srs.add_argument('--per-octave', type=int, default=12, help='frequencies per octave (default 12)')
    srs.add_argument('--json', action='store_true')
    srs.add_argument('--plot', metavar='PNG', help='the spectrum, log-log')
    srs.set_defaults(func=cmd_srs)

    bag = sub.add_parser('bag', help='inspect a bag, or complete one cut short by a crash')
    bag.add_argument('action', choices=('info', 'repair'))
    bag.add_argument('bag')
    bag.set_defaults(func=cmd_bag)

    demo = sub.add_parser('demo', help='the main job: every node in one process, the reference run recorded, '
                          'analysed and plotted')
    demo.add_argument('--config', default=None, help='default: config/holloman_1961.yaml of the installation')
    demo.add_argument('--real-time', action='store_true', help='pace the run by the wall clock (27.43 s) to watch it')
    demo.add_argument('--out-dir', default='bags', help='where the bag and the plot go (default: bags/)')
    demo.add_argument('--json', action='store_true', help='print the analysis as one JSON object')
    demo.add_argument('--foxglove', action='store_true',
                      help='watch it in the Foxglove app: a Foxglove WebSocket server on 127.0.0.1; the run '
                           'in real time, from when a client subscribes')
    demo.add_argument('--port', type=int, help='the Foxglove server\'s port (default 8765; 0: a free one)')
    demo.set_defaults(func=cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        status = args.func(args)
        sys.stdout.flush()  # a reader that has gone shows here, inside the handlers below
        return status
    except UsageError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of the output has gone (`sled bag info BAG | head -1`): stop quietly, as
        # Unix tools do; what is still buffered goes nowhere instead of raising at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell reports a tool ended by the pipe


if __name__ == '__main__':
    sys.exit(main())
