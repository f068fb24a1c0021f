"""`sled run`, `sled modes`, `sled sweep` and `sled ensemble`: each command's options beside
what it prints (docs/interface.md)."""

from __future__ import annotations

import sys
import time

from .. import api
from ..interrupt import exit_status
from ..model.channels import DEFAULT_MODEL, MODELS
from .common import bad_input, bar, emit_json, fraction, interrupted, parse_set


def add_run(sub) -> None:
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


def cmd_run(args) -> int:
    with bad_input():
        result = api.run(args.config, args.out, model=args.model, rate_hz=args.rate_hz, overrides=parse_set(args.set),
                         storage=args.storage, compress=args.compress)
    if args.json:
        emit_json(result)
    else:
        from ..analysis.report import format_channels, format_predictability
        from ..telemetry.completeness import verdict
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


def add_modes(sub) -> None:
    modes = sub.add_parser('modes', help='linearized lateral modes and stability; vertical modes')
    modes.add_argument('--config', required=True)
    modes.add_argument('--speed', type=float, help='U [m/s] (default: profile.u_max)')
    modes.add_argument('--thrust', type=float, help='T* [N] (default: the drag at that speed)')
    modes.add_argument('--json', action='store_true')
    modes.add_argument('--set', action='append', metavar='NAME=VALUE')
    modes.set_defaults(func=cmd_modes)


def cmd_modes(args) -> int:
    with bad_input():
        result = api.modes(args.config, args.speed, args.thrust, overrides=parse_set(args.set))
    if args.json:
        emit_json(result)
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


def add_sweep(sub) -> None:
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


def cmd_sweep(args) -> int:
    from ..progress import Progress
    from ..engine import EngineError
    line = Progress()
    state = {'first': 0, 'total': 0, 'out': args.out, 'start': time.monotonic()}
    where = f'on the Dask cluster at {args.scheduler}' if args.scheduler else 'on this machine'

    def on_start(first: int, total: int, out) -> None:
        state.update(first=first, total=total, out=out, start=time.monotonic())
        if first:
            print(f'sled sweep: {first} of {total} cases already in {out}; running the other {total - first} {where}')
        else:
            print(f'sled sweep: {total} cases {where}')

    show = bar(line, state, 'runs')
    fix = parse_set(args.fix)
    if args.seeds is not None:
        from ..model.rail import ignores_seed
        with bad_input():
            from ..runs import configuration
            if ignores_seed(configuration(args.config, fix)):
                print('sled sweep: note: the rails do not depend on rail.seed here (straight rails or rail.file); '
                      'every seed repeats the same run', file=sys.stderr)
    try:
        with bad_input():
            result = api.sweep(args.config, args.set, args.out, fix=fix, seeds=args.seeds, model=args.model,
                               rate_hz=args.rate_hz, workers=args.workers, scheduler=args.scheduler,
                               resume=args.resume, on_start=on_start, progress=show)
    except (KeyboardInterrupt, EngineError) as exc:
        line.end()
        written = state.get('done', state['first'])
        why = interrupted(exc) if isinstance(exc, KeyboardInterrupt) else f'error: {exc}'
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


def add_ensemble(sub) -> None:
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
    ens.add_argument('--spec-margin', type=float, metavar='DB', help="a test specification: each station's MPE "
                     '(P95/50) plus DB decibels, and its straight-line envelope, in the stations\' CSVs and the plot')
    ens.add_argument('--no-spectra', action='store_true', help="no stations' spectra (the runs' loads only)")
    ens.add_argument('--json', action='store_true', help='print one JSON object')
    ens.add_argument('--model', choices=MODELS, help=f"default: the file's sled_simulator.model, else {DEFAULT_MODEL}")
    ens.add_argument('--rate-hz', type=float)
    ens.add_argument('--workers', type=int, help='processes (default: every core)')
    ens.add_argument('--scheduler', metavar='tcp://HOST:PORT', help='run on this Dask cluster instead')
    ens.add_argument('--resume', action='store_true', help='continue the interrupted ensemble in --out DIR')
    ens.set_defaults(func=cmd_ensemble)


def cmd_ensemble(args) -> int:
    from ..progress import Progress
    from ..engine import EngineError
    line = Progress()
    state = {'first': 0, 'total': 0, 'dir': args.out, 'start': time.monotonic()}
    where = f'on the Dask cluster at {args.scheduler}' if args.scheduler else 'on this machine'
    until = fraction(args.until_p95, '--until-p95') if args.until_p95 is not None else None

    def on_start(first: int, total: int, folder) -> None:
        state.update(first=first, total=total, dir=folder, start=time.monotonic())
        if args.json:
            return
        done = f'{first} runs already in {folder}; ' if first else ''
        goal = f', until every peak p95 is within +-{until:.3g} (at most {args.n})' if until else ''
        print(f'sled ensemble: {done}runs {first + 1} to {total}{goal} {where}', file=sys.stderr)

    try:
        with bad_input():
            result = api.ensemble(args.config, args.n, args.out, seed=args.seed, vary=args.vary or (),
                                  model=args.model, rate_hz=args.rate_hz, overrides=parse_set(args.set),
                                  workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                                  until_p95=until, plot=args.plot, spectra=not args.no_spectra,
                                  spec_margin_db=args.spec_margin, on_start=on_start,
                                  progress=bar(line, state, 'runs'))
    except (KeyboardInterrupt, EngineError) as exc:
        line.end()
        written = state.get('done', state['first'])
        why = interrupted(exc) if isinstance(exc, KeyboardInterrupt) else f'error: {exc}'
        kept = (f'{written} runs are in {state["dir"]}: the same command with --out {state["dir"]} --resume runs '
                'the rest') if written else 'nothing was kept'
        print(f'sled ensemble: {why}; {kept}', file=sys.stderr)
        return exit_status(exc) if isinstance(exc, KeyboardInterrupt) else 1
    line.end()
    if args.json:
        emit_json(result)
        return 0
    from ..analysis.report import format_ensemble
    print(f'sled ensemble: {result["runs"]} runs of {args.config} (seed {result["seed"]}, model {result["model"]}) '
          f'in {result["seconds"]:.1f} s' + (f'; {result["failed"]} did not finish (status column)'
                                              if result['failed'] else ''))
    print(format_ensemble(result))
    print(f'  csv      {result["csv"]}')
    for station, env in result.get('station_spectra', {}).get('stations', {}).items():
        print(f'  srs      {env["csv"]} (station {station}: P50, MPE P95/50, P95/90'
              + (f', spec MPE + {args.spec_margin:g} dB' if args.spec_margin is not None else '') + ')')
    print(f'  summary  {result["summary"]}')
    if result.get('plot'):
        print(f'  plot     {result["plot"]}')
    return 0
