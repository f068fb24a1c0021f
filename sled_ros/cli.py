"""The `sled` command: argument parsing and printing around `sled_ros.api` (docs/interface.md).

Bad input (missing file, unknown parameter, invalid value, bad arguments) prints one line
on stderr and exits with status 2; nothing prints a traceback for it.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import json
import os
import sys
import time
from typing import Any, Sequence

from . import api
from .exchange import FORMAT_NAMES
from .interrupt import exit_status, signal_name, terminate_as_interrupt
from .outputs import json_safe, printable
from .ros_env import clean_stale_shared_memory
from .model.channels import DEFAULT_MODEL, MODELS, STATION_AXES

EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """Bad input: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        raise UsageError(f'{self.prog}: {message}')


def _parse_set(items: Sequence[str]) -> dict[str, Any]:
    """NAME=VALUE pairs; VALUE is read as YAML (numbers as ROS reads them, booleans, strings)."""
    import yaml

    from .model.parameter_files import load_yaml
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


def _emit_json(obj) -> None:
    print(json.dumps(json_safe(obj), indent=2))


def _warn_cut(result) -> None:
    """A bag read that ends before its run did says so, whatever else is printed."""
    if result.get('cut_short'):
        print(f'warning: {result["cut_short"]}: what follows is of that part', file=sys.stderr)


@contextlib.contextmanager
def _bad_input():
    """The library's ConfigError and BagError as one line and status 2."""
    from .bag import BagError
    from .model.units import ConfigError
    try:
        yield
    except (ConfigError, BagError) as exc:
        raise UsageError(str(exc)) from None


# ---- sled run --------------------------------------------------------------------------
def cmd_run(args) -> int:
    from .analysis.report import format_channels, format_predictability
    from .telemetry.completeness import verdict
    with _bad_input():
        result = api.run(args.config, args.out, model=args.model, rate_hz=args.rate_hz, overrides=_parse_set(args.set),
                         storage=args.storage, compress=args.compress)
    if args.json:
        _emit_json(result)
    else:
        sim_s, wall, integration = result['sim_s'], result['wall_s'], result['integration_wall_s']
        print(f'sled run: {args.config} (model {result["model"]}, {result["rate_hz"]:g} Hz)')
        print(f'  bag      {result["bag"]} ({result["storage"]}, {result["samples"]} samples, '
              f'{result["messages"]} messages): {verdict(result["gaps"])}')
        print(f'  run      {sim_s:.2f} s simulated in {wall:.2f} s with the bag: {result["realtime_factor"]:.1f} x real time'
              f' ({integration:.2f} s integrating and serializing: {sim_s / max(integration, 1e-9):.0f} x)')
        if result['reason']:
            print(f'  stopped  {result["reason"]}')
        print(format_channels(result['channels']))
        print(format_predictability(result['predictability']))
    return 1 if result['status'] == 'diverged' else 0


# ---- sled modes ------------------------------------------------------------------------
def cmd_modes(args) -> int:
    with _bad_input():
        result = api.modes(args.config, args.speed, args.thrust, overrides=_parse_set(args.set))
    if args.json:
        _emit_json(result)
        return 0
    lat = result['lateral']
    print(f'lateral/yaw, linearized at U = {lat["speed"]:.2f} m/s, T* = {lat["thrust"]:.1f} N: '
          + ('stable' if lat['stable'] else f'UNSTABLE ({lat["reason"]})'))
    for i, m in enumerate(lat['modes'], 1):
        print(f'  n{i} = {m["frequency_hz"]:8.3f} Hz   nu{i} = {m["damping_per_s"]:9.4f} 1/s')
    rb = lat['rigid_body_hz']
    print(f'  rigid body on the slipper springs (no aerodynamics): {rb[0]:.2f} Hz, {rb[1]:.2f} Hz')
    print('vertical/pitch modes (shape: z_b [m], theta_b [rad], z_w1, z_w2; unit norm)')
    for i, m in enumerate(result['vertical']['modes'], 1):
        shape = ', '.join(f'{v:6.3f}' for v in m['shape'])
        print(f'  f{i} = {m["frequency_hz"]:8.3f} Hz   damping ratio {m["damping_ratio"]:.4f}   [{shape}]')
    return 0


# ---- sled analyze ----------------------------------------------------------------------
def cmd_analyze(args) -> int:
    from .analysis.report import format_report
    with _bad_input():
        report = api.analyze(args.bag, args.plot, ensemble=args.ensemble)
    _warn_cut(report)
    if args.json:
        _emit_json(report)
    else:
        print(format_report(report))
        if args.plot:
            print(f'plot: {report["plot"]}')
    return 0


# ---- sled srs --------------------------------------------------------------------------
def cmd_srs(args) -> int:
    with _bad_input():
        result = api.srs(args.bag, args.station, args.axis, args.q, args.fmin, args.fmax, args.per_octave, args.plot,
                         keep_static=args.keep_static, pseudo_velocity=args.pseudo_velocity)
    _warn_cut(result)
    if args.json:
        _emit_json({k: v for k, v in result.items() if k not in ('samples', 'rate_hz')})
        return 0
    top = max(range(len(result['maximax'])), key=result['maximax'].__getitem__)
    print(f'{args.bag}: station {args.station}, {args.axis} axis, Q {args.q:g}, {result["samples"]} samples at '
          f'{result["rate_hz"]:g} Hz')
    print(f'maximax peak {result["maximax"][top]:.4g} m/s^2 at {result["frequencies_hz"][top]:.4g} Hz')
    pv = result.get('pseudo_velocity')
    print('  f [Hz]    maximax   positive   negative  [m/s^2]' + ('   PV [m/s]' if pv else ''))
    for i, row in enumerate(zip(result['frequencies_hz'], result['maximax'], result['positive'], result['negative'])):
        print(f'{row[0]:8.2f} {row[1]:10.4g} {row[2]:10.4g} {row[3]:10.4g}' + (f' {pv[i]:10.4g}' if pv else ''))
    if args.plot:
        print(f'plot: {result["plot"]}')
    return 0


# ---- sled sweep ------------------------------------------------------------------------
def cmd_sweep(args) -> int:
    from .progress import Progress
    from .engine import EngineError
    line = Progress()
    state = {'first': 0, 'total': 0, 'out': args.out, 'start': time.monotonic()}
    where = f'on the Dask cluster at {args.scheduler}' if args.scheduler else 'on this machine'

    def on_start(first: int, total: int, out) -> None:
        state.update(first=first, total=total, out=out, start=time.monotonic())
        if first:
            print(f'sled sweep: {first} of {total} cases already in {out}; running the other {total - first} {where}')
        else:
            print(f'sled sweep: {total} cases {where}')

    show = _bar(line, state, 'runs')
    fix = _parse_set(args.fix)
    if args.seeds is not None:
        from .model.rail import ignores_seed
        with _bad_input():
            from .runs import configuration
            if ignores_seed(configuration(args.config, fix)):
                print('sled sweep: note: the rails do not depend on rail.seed here (straight rails or rail.file); '
                      'every seed repeats the same run', file=sys.stderr)
    try:
        with _bad_input():
            result = api.sweep(args.config, args.set, args.out, fix=fix, seeds=args.seeds, model=args.model,
                               rate_hz=args.rate_hz, workers=args.workers, scheduler=args.scheduler,
                               resume=args.resume, on_start=on_start, progress=show)
    except (KeyboardInterrupt, EngineError) as exc:
        line.end()
        written = state.get('done', state['first'])
        why = _interrupted(exc) if isinstance(exc, KeyboardInterrupt) else f'error: {exc}'
        print(f'sled sweep: {why}; {written} of {state["total"]} cases are in {state["out"]}: the same command with '
              f'--out {state["out"]} --resume runs the rest', file=sys.stderr)
        return exit_status(exc) if isinstance(exc, KeyboardInterrupt) else 1
    line.end()
    failed = result['failed']
    print(f'sled sweep: {result["cases"] - result["first"]} runs in {result["seconds"]:.1f} s, {result["rows"]} in the CSV'
          + (f' ({failed} did not finish: see the status column)' if failed else ''))
    print(f'  csv   {result["csv"]}')
    for plot in result['plots']:
        print(f'  plot  {plot}')
    return 0


# ---- sled ensemble -----------------------------------------------------------------------
def cmd_ensemble(args) -> int:
    from .progress import Progress
    from .engine import EngineError
    line = Progress()
    state = {'first': 0, 'total': 0, 'dir': args.out, 'start': time.monotonic()}
    where = f'on the Dask cluster at {args.scheduler}' if args.scheduler else 'on this machine'
    until = _fraction(args.until_p95, '--until-p95') if args.until_p95 is not None else None

    def on_start(first: int, total: int, folder) -> None:
        state.update(first=first, total=total, dir=folder, start=time.monotonic())
        if args.json:
            return
        done = f'{first} runs already in {folder}; ' if first else ''
        goal = f', until every peak p95 is within +-{until:.3g} (at most {args.n})' if until else ''
        print(f'sled ensemble: {done}runs {first + 1} to {total}{goal} {where}', file=sys.stderr)

    try:
        with _bad_input():
            result = api.ensemble(args.config, args.n, args.out, seed=args.seed, vary=args.vary or (),
                                  model=args.model, rate_hz=args.rate_hz, overrides=_parse_set(args.set),
                                  workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                                  until_p95=until, plot=args.plot, on_start=on_start,
                                  progress=_bar(line, state, 'runs'))
    except (KeyboardInterrupt, EngineError) as exc:
        line.end()
        written = state.get('done', state['first'])
        why = _interrupted(exc) if isinstance(exc, KeyboardInterrupt) else f'error: {exc}'
        kept = (f'{written} runs are in {state["dir"]}: the same command with --out {state["dir"]} --resume runs '
                'the rest') if written else 'nothing was kept'
        print(f'sled ensemble: {why}; {kept}', file=sys.stderr)
        return exit_status(exc) if isinstance(exc, KeyboardInterrupt) else 1
    line.end()
    if args.json:
        _emit_json(result)
        return 0
    from .analysis.report import format_ensemble
    print(f'sled ensemble: {result["runs"]} runs of {args.config} (seed {result["seed"]}, model {result["model"]}) '
          f'in {result["seconds"]:.1f} s' + (f'; {result["failed"]} did not finish (status column)'
                                              if result['failed'] else ''))
    print(format_ensemble(result))
    print(f'  csv      {result["csv"]}')
    print(f'  summary  {result["summary"]}')
    if result.get('plot'):
        print(f'  plot     {result["plot"]}')
    return 0


def _fraction(text: str, option: str) -> float:
    """'5%' or '0.05' as 0.05."""
    try:
        value = float(text[:-1]) / 100 if text.endswith('%') else float(text)
    except ValueError:
        raise UsageError(f'{option} {text!r}: expected a percentage (5%) or a fraction (0.05)') from None
    return value


def _bar(line, state: dict, what: str):
    """progress(done, total) drawing a bar of runs on `line`, with the time left."""
    def show(done: int, total: int) -> None:
        state['done'] = done
        elapsed = time.monotonic() - state['start']
        left = elapsed / max(done - state['first'], 1) * (total - done)
        bar = '#' * int(30 * done / total)
        line.show(f'  [{bar:<30}] {done}/{total} {what}, {elapsed:.1f} s, {left:.1f} s left', final=done == total)
    return show


# ---- sled bag --------------------------------------------------------------------------
def cmd_bag(args) -> int:
    from .bag import Bag, BagError, repair
    try:
        if args.action == 'repair':
            bag = Bag(args.bag)
            cut = bag.cut_short() if bag.complete else None
            if cut:
                raise BagError(f'{cut}; its metadata.yaml is there: move it away, then sled bag repair')
            if bag.complete:
                print(f'{args.bag}: complete already (metadata.yaml present); nothing to do')
                return 0
            original = repair(args.bag)
            print(f'{args.bag}: repaired ({sum(t.count for t in Bag(args.bag).topics.values())} messages); '
                  f'the original is kept at {original}')
        else:
            from .analysis.recorded import decoding, read_gaps
            from .exchange.bags import IMPORT_KEY
            from .telemetry.cdr import header_stamps
            from .telemetry.completeness import checked, describe, describe_interruption
            from .telemetry.topics import INTERRUPTED_KEY
            bag = Bag(args.bag)
            found = bag.arrays(bag.topics)  # every chunk read: one that fails its CRC is damage, said here
            with decoding(args.bag):  # (the sample topics' stamps from that same read)
                gaps, source = read_gaps(bag, {topic: header_stamps(raws) for topic, (_, raws) in found.items()
                                               if checked(topic)})
            cut = bag.cut_short()
            state = cut.partition(': ')[2] if cut else 'closed' if bag.complete else 'cut short (no metadata.yaml): sled bag repair'
            print(f'{args.bag}: {state}; files {", ".join(f.name for f in bag.files)}')
            for topic in bag.topics.values():
                print(f'  {topic.name:<20} {topic.msgtype:<40} {topic.count}')
            if INTERRUPTED_KEY in bag.custom_data:
                print(describe_interruption(json.loads(bag.custom_data[INTERRUPTED_KEY])))
            imported = json.loads(bag.custom_data.get(IMPORT_KEY, '{}'))
            if imported:
                print(f'imported from {imported.get("source")} ({imported.get("format")})'
                      + (f'; t = 0 at {imported["start_time"]}' if imported.get('start_time') else '')
                      + ('; the stamps are that absolute time' if imported.get('absolute_stamps') else '')
                      + (f'; the file was {imported["cut_short"]}' if imported.get('cut_short') else '')
                      + (f'; {len(imported["skipped"])} packet(s) left out' if imported.get('skipped') else ''))
            lines = describe(gaps)
            if gaps and not lines:
                print(f'every sample on every sample topic ({source}; /clock is best effort)')
            for line in lines:
                print(f'{line} ({source})')
    except BagError as exc:
        raise UsageError(str(exc)) from None
    return 0


# ---- sled import, sled export ------------------------------------------------------------
def cmd_import(args) -> int:
    try:
        with _bad_input():
            result = api.import_recording(args.file, args.out, map_path=args.map, config=args.config, fmt=args.format,
                                          t0_s=args.t0, resample_hz=args.resample, compress=args.compress,
                                          skip_bad_packets=args.skip_bad_packets)
    except KeyboardInterrupt as exc:
        print(f'sled import: {_interrupted(exc)}: no bag left at {args.out}', file=sys.stderr)
        return exit_status(exc)
    for line in result['problems']:  # (with --json too: a cut or a gap is said where a person sees it)
        print(f'warning: {line}', file=sys.stderr)
    if args.json:
        _emit_json(result)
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


def cmd_export(args) -> int:
    with _bad_input():
        result = api.export_bag(args.bag, args.to, topics=args.topics, fmt=args.format)
    _warn_cut(result)
    if args.json:
        _emit_json(result)
        return 0
    print(f'sled export: {args.bag} -> {result["file"]} ({result["format"]}, {len(result["channels"])} channels, '
          f'{result["samples"]} samples)')
    return 0


# ---- sled identify -----------------------------------------------------------------------
def cmd_identify(args) -> int:
    from .identify import ROUNDS
    from .progress import Progress
    from .engine import EngineError
    line = Progress()
    began = time.monotonic()

    def show(done: int, total: int, number: int, rounds: int) -> None:
        if not began_fitting and not args.json:  # (bad input is refused before: one line, no header)
            print(f'sled identify: {args.bag} against {args.config}, {where}', file=sys.stderr)
        began_fitting.append(True)
        line.show(f'  round {number} of at most {rounds} ({ROUNDS[number - 1]}): {done}/{total} fits, '
                  f'{time.monotonic() - began:.1f} s', final=done == total)

    names = [n.strip() for n in args.fit.split(',') if n.strip()] if args.fit else None
    stations = [s.strip() for s in args.stations.split(',') if s.strip()] if args.stations else None
    where = f'on the Dask cluster at {args.scheduler}' if args.scheduler else 'on this machine'
    began_fitting: list = []
    try:
        with _bad_input():
            result = api.identify(args.bag, args.config, fit=names, stations=stations, workers=args.workers,
                                  scheduler=args.scheduler, plot=args.plot, progress=show,
                                  rail_from_seed=args.rail_from_seed)
    except EngineError as exc:
        line.end()
        print(f'error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        line.end()
        print(f'sled identify: {_interrupted(exc)}; no estimate (a fit is not kept: the same command starts '
              'it again)', file=sys.stderr)
        return exit_status(exc)
    line.end()
    _warn_cut(result)
    fit = result['fit']
    # a fit that does not explain the record is a failed one; a plot the machine could not write
    # is the machine's problem (docs/interface.md), the estimates stand
    status = 0 if fit['explains'] and not result.get('plot_error') else 1
    if args.json:
        _emit_json(result)
        return status
    if fit['explains']:
        print(f'{"parameter":<26} {"estimate":>12} {"95 % interval":>27} {"nominal":>12}')
        for name, p in [*result['parameters'].items(), *result['derived'].items()]:
            unit = f' {p["unit"]}' if p['unit'] else ''
            print(f'{name:<26} {p["value"]:>12.5g} [{p["ci95"][0]:>11.5g}, {p["ci95"][1]:>11.5g}] {p["nominal"]:>12.5g}{unit}')
    print(f'fit: NRMSE {fit["nrmse"]:.3g} over {len(fit["windows_s"])} windows from {fit["windows_s"][0]:.2f} s, '
          f'{fit["evaluations"]} window runs, {fit["seconds"]:.1f} s')
    for warning in result['warnings']:
        print(f'warning: {warning}')
    if result.get('plot'):
        print(f'plot: {result["plot"]}')
    if not fit['explains']:
        print(f'error: the fit does not explain the record (NRMSE {fit["nrmse"]:.3g}, more than {fit["nrmse_limit"]:g}): '
              f'no estimates; is {args.config} the nominal configuration of this sled?', file=sys.stderr)
    if result.get('plot_error'):
        print(f'error: {result["plot_error"]}', file=sys.stderr)
    return status


# ---- sled play -------------------------------------------------------------------------
def cmd_play(args) -> int:
    from .bag import BagError
    from .bag.playback import ALL, MAX_RATE, MAX_SUBSCRIBERS, Playback
    if not (args.rate == args.rate and 0 <= args.rate <= MAX_RATE):
        raise UsageError(f'sled play: --rate {args.rate!r}: must be 0 (as fast as the subscribers take it) to '
                         f'{MAX_RATE:g}')
    if not 0 <= args.min_subscribers <= MAX_SUBSCRIBERS:
        raise UsageError(f'sled play: --min-subscribers {args.min_subscribers}: must be 0 to {MAX_SUBSCRIBERS}')
    topics = args.topics or list(ALL)
    try:
        playback = Playback(args.bag, topics, args.start)  # a bad bag, topic or start: one line, before ROS starts
        if args.faults:  # a bad faults file, or faults the run cannot have, too
            from .telemetry.faults import read_faults, replay_of
            with _bad_input():
                replay_of(playback.bag, read_faults(args.faults))
    except BagError as exc:
        raise UsageError(str(exc)) from None
    from .play import run_play
    try:
        return run_play(args.bag, args.rate, args.start, topics, args.loop, not args.no_clock, args.min_subscribers,
                        args.faults or '')
    except ValueError as exc:  # what only the node finds: nothing it can publish
        raise UsageError(str(exc)) from None


# ---- sled demo -------------------------------------------------------------------------
def cmd_demo(args) -> int:
    from . import ros_env
    from .demo import run_demo
    config = args.config or ros_env.config_file()
    if config is None:
        raise UsageError('sled demo: config/holloman_1961.yaml not found; give --config FILE')
    from .model.instruments import sensor_problem
    with _bad_input():  # refuse a bad file before starting any node
        from .runs import configuration, simulator_settings
        problem = sensor_problem(configuration(config), simulator_settings(config)[1])
    if problem:
        raise UsageError(f'{config}: {problem}')
    if args.port is not None and not args.foxglove:
        raise UsageError('sled demo: --port is the Foxglove server\'s: give --foxglove too')
    if args.port is not None and not 0 <= args.port <= 65535:
        raise UsageError(f'sled demo: --port {args.port}: must be 0 to 65535 (0: a free port)')
    port = (8765 if args.port is None else args.port) if args.foxglove else None
    return run_demo(str(config), real_time=args.real_time, root=args.out_dir, json_out=args.json, foxglove_port=port,
                    identify=args.identify)


# ---- entry point -----------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """The `sled` command's parser: a subparser a command, each added by its own function below
    (in the order `sled --help` lists them)."""
    parser = _Parser(prog='sled', description='Rocket-sled telemetry emulation: offline commands.')
    sub = parser.add_subparsers(dest='command', parser_class=_Parser)
    sub.required = True
    for add in COMMANDS:
        add(sub)
    return parser


def _add_run(sub) -> None:
    run = sub.add_parser('run', help='a whole run without DDS, straight into a bag')
    run.add_argument('--config', required=True, help='ROS parameter file (section sled_params)')
    run.add_argument('--out', help='bag folder to create (default: bags/<config>_<date-time>)')
    run.add_argument('--json', action='store_true', help='print one JSON object')
    run.add_argument('--model', choices=MODELS, help=f"default: the file's sled_simulator.model, else {DEFAULT_MODEL}")
    run.add_argument('--rate-hz', type=float, help="sample rate (default: the file's sled_simulator.rate_hz, else 1000)")
    run.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    run.add_argument('--compress', action='store_true', help='zstd-compressed mcap chunks')
    run.add_argument('--set', action='append', metavar='NAME=VALUE', help='override a parameter (repeatable)')
    run.set_defaults(func=cmd_run)


def _add_modes(sub) -> None:
    modes = sub.add_parser('modes', help='linearized lateral modes and stability; vertical modes')
    modes.add_argument('--config', required=True)
    modes.add_argument('--speed', type=float, help='U [m/s] (default: profile.u_max)')
    modes.add_argument('--thrust', type=float, help='T* [N] (default: the drag at that speed)')
    modes.add_argument('--json', action='store_true')
    modes.add_argument('--set', action='append', metavar='NAME=VALUE')
    modes.set_defaults(func=cmd_modes)


def _add_analyze(sub) -> None:
    analyze = sub.add_parser('analyze', help='frequencies, peak and RMS forces of a recorded run, and a plot')
    analyze.add_argument('bag', help='a bag folder (from sled run or the recorder; a cut-short one too)')
    analyze.add_argument('--json', action='store_true')
    analyze.add_argument('--plot', metavar='PNG', help='draw the run (as Fig. 11 of the 1961 paper) into PNG')
    analyze.add_argument('--ensemble', type=int, default=0, metavar='N', help="set the run's peaks beside those of "
                         'N perturbed runs of its configuration (sled ensemble; default: the one the bag holds, if any)')
    analyze.set_defaults(func=cmd_analyze)


def _add_sweep(sub) -> None:
    sweep = sub.add_parser('sweep', help='a grid of runs, on every core, to a CSV and plots')
    sweep.add_argument('--config', required=True)
    sweep.add_argument('--set', action='append', required=True, metavar='NAME=START:STOP:COUNT',
                       help='a varied parameter (repeatable; NAME=V1,V2,... works too)')
    sweep.add_argument('--fix', action='append', metavar='NAME=VALUE', help='a parameter held at another value')
    sweep.add_argument('--seeds', type=int, metavar='N',
                       help='run every case on N rough rails (rail.seed, rail.seed + 1, ...); the plots show '
                            'the mean and the range')
    sweep.add_argument('--out', metavar='CSV', help='default: sweeps/<config>_<date-time>.csv')
    sweep.add_argument('--model', choices=MODELS, help=f"default: the file's sled_simulator.model, else {DEFAULT_MODEL}")
    sweep.add_argument('--rate-hz', type=float)
    sweep.add_argument('--workers', type=int, help='processes (default: every core)')
    sweep.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                       help='run the cases on this Dask cluster (dask scheduler / dask worker) instead')
    sweep.add_argument('--resume', action='store_true',
                       help='continue the interrupted sweep in --out CSV: its finished cases are not run again')
    sweep.set_defaults(func=cmd_sweep)


def _add_ensemble(sub) -> None:
    ens = sub.add_parser('ensemble', help='N runs of one configuration, each perturbed in what is uncertain: '
                         'its loads as distributions')
    ens.add_argument('--config', required=True)
    ens.add_argument('-n', type=int, required=True, metavar='N', help='runs (with --until-p95: the most runs)')
    ens.add_argument('--seed', type=int, help="the perturbations' seed (default: the file's ensemble.seed)")
    ens.add_argument('--vary', action='append', metavar='NAME=DIST', help='draw a parameter too: normal:MEAN:SD, '
                     'uniform:LO:HI or lognormal:MEDIAN:SIGMA (repeatable)')
    ens.add_argument('--set', action='append', metavar='NAME=VALUE', help='override a parameter (repeatable)')
    ens.add_argument('--until-p95', metavar='PCT', help="stop once every peak's p95 is known within +-PCT (5%%)")
    ens.add_argument('--out', metavar='DIR', help='the folder to create (default: ensembles/<config>_<date-time>)')
    ens.add_argument('--plot', metavar='PNG', help='exceedance curves of the peak forces, their envelope in time')
    ens.add_argument('--json', action='store_true', help='print one JSON object')
    ens.add_argument('--model', choices=MODELS, help=f"default: the file's sled_simulator.model, else {DEFAULT_MODEL}")
    ens.add_argument('--rate-hz', type=float)
    ens.add_argument('--workers', type=int, help='processes (default: every core)')
    ens.add_argument('--scheduler', metavar='tcp://HOST:PORT', help='run on this Dask cluster instead')
    ens.add_argument('--resume', action='store_true', help='continue the interrupted ensemble in --out DIR')
    ens.set_defaults(func=cmd_ensemble)


def _add_srs(sub) -> None:
    srs = sub.add_parser('srs', help="a station's shock response spectrum from a bag (maximax, positive, negative)")
    srs.add_argument('bag')
    srs.add_argument('--station', required=True, help='an accelerometer station (/sled/imu/<station> in the bag)')
    srs.add_argument('--axis', choices=STATION_AXES, default='lateral')
    srs.add_argument('--q', type=float, default=10.0, help='quality factor of the oscillators (default 10)')
    srs.add_argument('--fmin', type=float, default=5.0, help='lowest natural frequency [Hz] (default 5)')
    srs.add_argument('--fmax', type=float, help='highest [Hz] (default: a fifth of the sample rate)')
    srs.add_argument('--per-octave', type=int, default=12, help='frequencies per octave (default 12)')
    srs.add_argument('--keep-static', action='store_true',
                     help="count the record's first level (gravity, a steady acceleration) in the response")
    srs.add_argument('--pseudo-velocity', action='store_true',
                     help='add the pseudo-velocity [m/s]; the plot becomes a tripartite one')
    srs.add_argument('--json', action='store_true')
    srs.add_argument('--plot', metavar='PNG', help='the spectrum, log-log')
    srs.set_defaults(func=cmd_srs)


def _add_import(sub) -> None:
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


def _add_export(sub) -> None:
    exp = sub.add_parser('export', help="a bag's stations, odometry and slipper forces as CSV, HDF5, TDMS or "
                         'Chapter 10')
    exp.add_argument('bag')
    exp.add_argument('--to', required=True, help='the file to create: .csv, .h5, .tdms or .ch10')
    exp.add_argument('--topics', nargs='+', help='/sled/imu/<station>, /sled/odom, /sled/slippers (default: all)')
    exp.add_argument('--format', choices=FORMAT_NAMES, help='default: from the suffix')
    exp.add_argument('--json', action='store_true', help='print the result as one JSON object')
    exp.set_defaults(func=cmd_export)


def _add_bag(sub) -> None:
    bag = sub.add_parser('bag', help='inspect a bag, or complete one cut short by a crash')
    bag.add_argument('action', choices=('info', 'repair'))
    bag.add_argument('bag')
    bag.set_defaults(func=cmd_bag)


def _add_identify(sub) -> None:
    identify = sub.add_parser('identify', help="slipper play and beam stiffness from a run's accelerometers")
    identify.add_argument('bag', help='a bag with /sled/imu/<station> messages (nothing else in it is read)')
    identify.add_argument('--config', required=True, help='the nominal parameter file: profile, geometry, rails, '
                          'wind, stations, sensor filter, and the starting values')
    identify.add_argument('--fit', metavar='NAME,...', help='parameters to fit (default: slipper.play_inner, '
                          'slipper.play_outer, slipper.front.stiffness, slipper.rear.stiffness)')
    identify.add_argument('--stations', metavar='S,...', help='stations to fit to (default: every one in the bag)')
    identify.add_argument('--json', action='store_true', help='print one JSON object')
    identify.add_argument('--plot', metavar='PNG', help='measured and identified accelerations, the residual '
                          'spectrum, the cost around the estimate')
    identify.add_argument('--rail-from-seed', action='store_true', help="the run's rails are the nominal file's "
                          'generated ones (a run of this emulator from the same file); otherwise a generated rail is '
                          'not taken for the track\'s and the fit is on straight rails')
    identify.add_argument('--workers', type=int, help='processes (default: every core)')
    identify.add_argument('--scheduler', metavar='tcp://HOST:PORT', help='run the fit on this Dask cluster instead')
    identify.set_defaults(func=cmd_identify)


def _add_play(sub) -> None:
    play = sub.add_parser('play', help='play a bag back onto its topics (the player node, in this process)')
    play.add_argument('bag', help='a rosbag2 bag (mcap or sqlite3; a cut-short one plays to where it is whole)')
    play.add_argument('--rate', type=float, default=1.0,
                      help='bag seconds per wall second: 1 (default) the recorded pace, 0.125 the analog computer, '
                           '0 as fast as every reliable subscriber takes it')
    play.add_argument('--start', type=float, default=0.0, help="begin this long after the bag's first message [s]")
    play.add_argument('--topics', nargs='+', metavar='T', help='play only these (a trailing * takes in every topic '
                      'below it; default: all)')
    play.add_argument('--loop', action='store_true', help='at the end, play again from --start (Ctrl-C ends it)')
    play.add_argument('--no-clock', action='store_true', help="no /clock (default: the bag's own, else made from "
                      'the recorded time)')
    play.add_argument('--clock', action='store_false', dest='no_clock', help='/clock (the default)')
    play.add_argument('--faults', metavar='FILE', help='play it with telemetry faults: a YAML file of faults.* '
                      'parameters (dropout.rate: 0.05, ...), their ground truth on /sled/faults')
    play.add_argument('--min-subscribers', type=int, default=0, metavar='N',
                      help='begin once N nodes subscribe to the played topics, so that they miss nothing')
    play.set_defaults(func=cmd_play)


def _add_demo(sub) -> None:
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
    demo.add_argument('--identify', action='store_true', help="at the end, the analyzer identifies the run's plays "
                      'and stiffnesses from its stations (/sled/identification) and the demo shows them')
    demo.set_defaults(func=cmd_demo)


COMMANDS = (_add_run, _add_modes, _add_analyze, _add_sweep, _add_ensemble, _add_srs, _add_import, _add_export, _add_bag,
            _add_identify, _add_play, _add_demo)  # the table of commands, in --help's order


def _refuse_empty(args) -> None:
    """An option given as '' (`--fit ""`, `--out ""`) is a mistake, not a default: no option of
    any command means anything by an empty value."""
    for name, value in vars(args).items():
        if value == '' or (isinstance(value, list) and '' in value):
            raise UsageError(f'--{name.replace("_", "-")} "": an empty value; leave the option out for its default')


def _interrupted(exc: KeyboardInterrupt) -> str:
    return f'interrupted ({signal_name(exc)})'


def main(argv: Sequence[str] | None = None) -> int:
    # a file name that is not UTF-8 prints as its bytes, as ls prints it, instead of raising
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, 'reconfigure'):
            stream.reconfigure(errors='surrogateescape' if stream is sys.stdout else 'backslashreplace')
    terminate_as_interrupt()
    clean_stale_shared_memory()  # what a killed process of DDS left, whatever the command
    try:
        args = build_parser().parse_args(argv)
        _refuse_empty(args)
        status = args.func(args)
        sys.stdout.flush()  # a reader that has gone shows here, inside the handlers below
        return status
    except UsageError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as exc:
        print(_interrupted(exc), file=sys.stderr)
        return exit_status(exc)
    except BrokenPipeError:
        # the reader of the output has gone (`sled bag info BAG | head -1`): stop quietly, as
        # Unix tools do; what is still buffered goes nowhere instead of raising at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell reports a tool ended by the pipe
    except OSError as exc:  # the machine, not the input: a full disk, a folder gone
        name = printable(exc.filename) if exc.filename else ''
        where = f'{name[:240]}{"..." if len(name) > 240 else ""}: ' if name else ''
        what = (exc.strerror or str(exc)).splitlines()[0]  # (h5py's errors: its internals on the lines after)
        if isinstance(exc, FileExistsError):  # made by another command in the meantime: the input's
            print(f'error: {where}exists already; nothing is overwritten', file=sys.stderr)
            return EXIT_BAD_INPUT
        print(f'error: {where}{what}', file=sys.stderr)
        return EXIT_BAD_INPUT if exc.errno == errno.ENAMETOOLONG else 1


if __name__ == '__main__':
    sys.exit(main())
