"""`sled analyze`, `sled srs`, `sled bag` and `sled identify`: the commands that read a recorded run,
each command's options beside what it prints (docs/interface.md)."""

from __future__ import annotations

import json
import sys
import time

from .. import api
from ..analysis.srs_conventions import FMIN_HZ, PER_OCTAVE, Q
from ..interrupt import exit_status
from ..model.channels import STATION_AXES
from .common import UsageError, bad_input, emit_json, interrupted, warn_cut


def add_analyze(sub) -> None:
    analyze = sub.add_parser('analyze', help='frequencies, peak and RMS forces of a recorded run, and a plot')
    analyze.add_argument('bag', help='a bag folder (from sled run or the recorder; a cut-short one too)')
    analyze.add_argument('--json', action='store_true')
    analyze.add_argument('--plot', metavar='PNG', help='draw the run (as Fig. 11 of the 1961 paper) into PNG')
    analyze.add_argument('--ensemble', type=int, default=0, metavar='N', help="set the run's peaks beside those of "
                         'N perturbed runs of its configuration (sled ensemble; default: the one the bag holds, if any)')
    analyze.set_defaults(func=cmd_analyze)


def cmd_analyze(args) -> int:
    with bad_input():
        report = api.analyze(args.bag, args.plot, ensemble=args.ensemble)
    warn_cut(report)
    if args.json:
        emit_json(report)
    else:
        from ..analysis.report import format_report
        print(format_report(report))
        if args.plot:
            print(f'plot: {report["plot"]}')
    return 0


def add_compare(sub) -> None:
    comp = sub.add_parser('compare', help="a recorded run against an ensemble's prediction: each channel's peak, RMS "
                          "and frequency, each station's SRS, inside the ensemble's 95 %% range or not")
    comp.add_argument('bag', help='a bag with /sled/imu/<station> topics (sled run, the recorder, sled import)')
    comp.add_argument('--ensemble', metavar='DIR', help="an ensemble's folder (sled ensemble --out, with its spectra)")
    comp.add_argument('--config', help='instead: make the ensemble of this parameter file there and then (with -n)')
    comp.add_argument('-n', type=int, metavar='N', help='the runs of that ensemble')
    comp.add_argument('--seed', type=int, help="its perturbations' seed (default: the file's ensemble.seed)")
    comp.add_argument('--fail-outside', action='store_true', help='exit 1 when a channel or a spectrum is outside')
    comp.add_argument('--json', action='store_true', help='print one JSON object')
    comp.add_argument('--plot', metavar='PNG', help="the run's peaks on the exceedance curves, its SRS over the bands")
    comp.add_argument('--workers', type=int, help='processes for an ensemble made here (default: every core)')
    comp.set_defaults(func=cmd_compare)


def cmd_compare(args) -> int:
    with bad_input():
        result = api.compare(args.bag, args.ensemble, config=args.config, n=args.n, seed=args.seed, plot=args.plot,
                             workers=args.workers)
    warn_cut(result)
    status = 1 if args.fail_outside and result['outside'] else 0
    if args.json:
        emit_json(result)
        return status
    print(f'sled compare: {args.bag} against {result["ensemble"] or "an ensemble of " + str(args.config)} '
          f'({result["runs"]} runs)')
    for channel, per in result['channels'].items():
        print(f'  {channel:<16} ' + '   '.join(
            f'{q} {v["value"]:.4g} (P{v["percentile"]:.0f}{", OUTSIDE" if v["outside"] else ""})'
            for q, v in per.items()))
    for station, axes in result['stations'].items():
        for axis, judged in axes.items():
            where = ', '.join(f'{f:.3g}' for f in judged['above_hz'] + judged['below_hz'])
            print(f'  station {station} {axis}: SRS {"OUTSIDE" if judged["outside"] else "inside"}: '
                  f'{100 * judged["fraction_outside"]:.0f} % of the frequencies outside the P2.5-P97.5 band'
                  + (f' ({where} Hz)' if where else ''))
    if result['not_in_ensemble']:
        print(f'  not in the ensemble: {", ".join(result["not_in_ensemble"])}')
    print(f'verdict: {"outside: " + ", ".join(result["outside"]) if result["outside"] else "inside"}')
    if result.get('plot'):
        print(f'plot: {result["plot"]}')
    return status


def add_srs(sub) -> None:
    srs = sub.add_parser('srs', help="a station's shock response spectrum from a bag (maximax, positive, negative)")
    srs.add_argument('bag')
    srs.add_argument('--station', required=True, help='an accelerometer station (/sled/imu/<station> in the bag)')
    srs.add_argument('--axis', choices=STATION_AXES, default='lateral')
    srs.add_argument('--q', type=float, default=Q, help=f'quality factor of the oscillators (default {Q:g})')
    srs.add_argument('--fmin', type=float, default=FMIN_HZ, help=f'lowest natural frequency [Hz] (default {FMIN_HZ:g})')
    srs.add_argument('--fmax', type=float, help='highest [Hz] (default: a fifth of the sample rate)')
    srs.add_argument('--per-octave', type=int, default=PER_OCTAVE, help=f'frequencies per octave (default {PER_OCTAVE})')
    srs.add_argument('--keep-static', action='store_true',
                     help="count the record's first level (gravity, a steady acceleration) in the response")
    srs.add_argument('--pseudo-velocity', action='store_true',
                     help='add the pseudo-velocity [m/s]; the plot becomes a tripartite one')
    srs.add_argument('--json', action='store_true')
    srs.add_argument('--plot', metavar='PNG', help='the spectrum, log-log')
    srs.set_defaults(func=cmd_srs)


def cmd_srs(args) -> int:
    with bad_input():
        result = api.srs(args.bag, args.station, args.axis, args.q, args.fmin, args.fmax, args.per_octave, args.plot,
                         keep_static=args.keep_static, pseudo_velocity=args.pseudo_velocity)
    warn_cut(result)
    if args.json:
        emit_json({k: v for k, v in result.items() if k not in ('samples', 'rate_hz')})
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


def add_bag(sub) -> None:
    bag = sub.add_parser('bag', help='inspect a bag, or complete one cut short by a crash')
    bag.add_argument('action', choices=('info', 'repair'))
    bag.add_argument('bag')
    bag.set_defaults(func=cmd_bag)


def cmd_bag(args) -> int:
    from ..bag import Bag, BagError, repair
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
            bag = Bag(args.bag)  # (a bag that is not there is said before the rest is imported)
            from ..analysis.recorded import decoding, read_gaps
            from ..telemetry.cdr import header_stamps
            from ..telemetry.completeness import checked, describe, describe_interruption
            from ..telemetry.topics import IMPORT_KEY, INTERRUPTED_KEY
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


def add_identify(sub) -> None:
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
    identify.add_argument('--save', metavar='FILE.yaml', help='the identified sled as a parameter file: the nominal '
                          'one with each fitted parameter at its estimate, its 95 %% interval beside it')
    identify.add_argument('--workers', type=int, help='processes (default: every core)')
    identify.add_argument('--scheduler', metavar='tcp://HOST:PORT', help='run the fit on this Dask cluster instead')
    identify.set_defaults(func=cmd_identify)


def cmd_identify(args) -> int:
    from ..identify import ROUNDS
    from ..progress import Progress
    from ..engine import EngineError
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
        with bad_input():
            result = api.identify(args.bag, args.config, fit=names, stations=stations, workers=args.workers,
                                  scheduler=args.scheduler, plot=args.plot, progress=show,
                                  rail_from_seed=args.rail_from_seed, save=args.save)
    except EngineError as exc:
        line.end()
        print(f'error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        line.end()
        print(f'sled identify: {interrupted(exc)}; no estimate (a fit is not kept: the same command starts '
              'it again)', file=sys.stderr)
        return exit_status(exc)
    line.end()
    warn_cut(result)
    fit = result['fit']
    # a fit that does not explain the record is a failed one; a plot the machine could not write
    # is the machine's problem (docs/interface.md), the estimates stand
    status = 0 if fit['explains'] and not result.get('plot_error') else 1
    if args.json:
        emit_json(result)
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
    if result.get('saved'):
        print(f'saved: {result["saved"]} (sled run, ensemble and compare --config load it)')
    if not fit['explains']:
        print(f'error: the fit does not explain the record (NRMSE {fit["nrmse"]:.3g}, more than {fit["nrmse_limit"]:g}): '
              f'no estimates; is {args.config} the nominal configuration of this sled?', file=sys.stderr)
    if result.get('plot_error'):
        print(f'error: {result["plot_error"]}', file=sys.stderr)
    return status
