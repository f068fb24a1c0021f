#!/usr/bin/env python3
"""Identification: play and stiffness back from a run's two accelerometers, on cases made here.

    .venv/bin/python bench/identify.py [--cases N] [--kinds abc] [--quick]

Each case is the reference run (27.43 s, model both, 1 kHz) with the four fitted parameters
drawn between 0.6 and 1.4 times the nominal file's, two stations with noise density
0.02 m/s^2/sqrt(Hz) and a 200-Hz band limit, identified by `sled_ros.identify` from the
stations' records and the nominal file alone. Three kinds:
  (a) straight rails, a steady side wind of 1500 N and a 3000-N gust at 8 s: targets play
      within 3 % (as a pair: on straight rails the two plays can trade places, docs/identification.md),
      stiffness within 5 %;
  (b) a rough rail the identifier is given as a surveyed rail file: play 5 %, stiffness 10 %;
  (c) a rough rail it does not know (the nominal file has another rail.seed): 15 %, 20 %; the
      plays as a pair, as in (a): without the rails, nothing tells the inner play from the outer;
and in each, the share of 95 % intervals that contain the true value (target >= 90 %). Then
the time of one identification of the reference run itself (target <= 60 s on 2 cores), on
the local pool and on a Dask cluster of this machine's cores (target: 0.8 of the pool's speed).
--quick: 3 cases of each kind.
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

FIT = ('slipper.play_inner', 'slipper.play_outer', 'slipper.front.stiffness', 'slipper.rear.stiffness')
SENSORS = {'instruments.noise_density': 0.02, 'instruments.bandwidth_hz': 200.0}
WIND = {'rail.amplitude': 0.0, 'wind.force': 1500.0, 'wind.gust.amplitude': 3000.0, 'wind.gust.start': 8.0,
        'wind.gust.duration': 0.5}
TARGETS = {'a': (3.0, 5.0), 'b': (5.0, 10.0), 'c': (15.0, 20.0)}
NAMES = {'a': '(a) straight rails, wind and gust', 'b': '(b) rough rail, surveyed', 'c': '(c) rough rail, unknown'}


def rail_file(cfg, path: Path) -> Path:
    """The run's rails as a surveyed rail file (columns x, left, right, vertical [m])."""
    from sled_ros.model.simulation import Simulation
    rail = Simulation(cfg, model='lateral').rail
    np.savetxt(path, np.column_stack([rail.x, rail.left, rail.right, rail.vertical]), delimiter=',',
               header='x,left,right,vertical', comments='')
    return path


def make_case(kind: str, index: int, tmp: Path):
    """(nominal configuration, true configuration, bag) of case `index` of a kind."""
    from sled_ros import api
    from sled_ros.model.parameters import resolve
    rng = np.random.default_rng([ord(kind), index])
    base = {**SENSORS, 'instruments.seed': index}
    if kind == 'a':
        base.update(WIND)
    else:
        base['rail.seed'] = 1961 + index
    if kind == 'b':  # the run's rail is the surveyed one, exactly
        base['rail.file'] = str(rail_file(resolve(base), tmp / f'rail_{index}.csv'))
    nominal = resolve(base)
    factors = rng.uniform(0.6, 1.4, len(FIT))
    true = resolve({**base, **{name: nominal[name] * f for name, f in zip(FIT, factors)}})
    if kind == 'c':
        nominal = resolve({**base, 'rail.seed': 7})
    bag = tmp / f'{kind}_{index}'
    api.run(true, bag)
    return nominal, true, bag


def errors(kind: str, result, true) -> dict[str, float]:
    """Each parameter's error [%]; on straight or unknown rails the plays as a pair (the smaller to the smaller)."""
    value = {name: result.parameters[name].value for name in FIT}
    truth = {name: true[name] for name in FIT}
    if kind in 'ac':
        inner, outer = sorted((value[FIT[0]], value[FIT[1]])), sorted((truth[FIT[0]], truth[FIT[1]]))
        value[FIT[0]], value[FIT[1]] = inner
        truth[FIT[0]], truth[FIT[1]] = outer
    return {name: 100.0 * (value[name] / truth[name] - 1.0) for name in FIT}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--cases', type=int, default=20, help='cases of each kind (default 20)')
    parser.add_argument('--kinds', default='abc')
    parser.add_argument('--quick', action='store_true', help='3 cases of each kind')
    args = parser.parse_args()
    cases = 3 if args.quick else args.cases
    from sled_ros.analysis.recorded import read_station
    from sled_ros.identify import identify
    from sled_ros.model.units import ConfigError
    rows = []
    print(f'sled_ros identification benchmark (bench/identify.py): {cases} cases of each kind, 2 stations')
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for kind in args.kinds:
            worst = {'play': 0.0, 'stiffness': 0.0}
            within = {'play': 0, 'stiffness': 0}
            covered = total = refused = 0
            seconds = []
            for i in range(cases):
                nominal, true, bag = make_case(kind, i, tmp)
                records = {s: read_station(bag, s) for s in nominal['instruments.stations']}
                try:
                    result = identify(records, nominal)
                except ConfigError as exc:  # no slipper touched the rail: nothing in the record to identify
                    print(f'  {kind} {i}: refused: {exc}', flush=True)
                    refused += 1
                    continue
                seconds.append(result.seconds)
                err = errors(kind, result, true)
                for group in ('play', 'stiffness'):
                    names = [n for n in FIT if group in n]
                    e = max(abs(err[n]) for n in names)
                    worst[group] = max(worst[group], e)
                    within[group] += e <= TARGETS[kind][group == 'stiffness']
                for name in FIT:
                    low, high = result.parameters[name].ci95
                    covered += low <= true[name] <= high
                    total += 1
                print(f'  {kind} {i}: ' + ', '.join(f'{n.split(".")[-1] if "play" in n else n.split(".")[1]} '
                                                   f'{err[n]:+.2f} %' for n in FIT)
                      + f'; {sum(result.parameters[n].ci95[0] <= true[n] <= result.parameters[n].ci95[1] for n in FIT)}'
                      f'/4 covered; NRMSE {result.nrmse:.3f}; {result.seconds:.1f} s', flush=True)
                for path in bag.iterdir():
                    path.unlink()
                bag.rmdir()
            play_t, stiff_t = TARGETS[kind]
            fitted = cases - refused
            rows += [(f'{NAMES[kind]}: play error, worst of {fitted}', f'{worst["play"]:.2f} %; within {play_t:g} %: '
                      f'{within["play"]} of {fitted}', f'all within {play_t:g} %', within['play'] == fitted),
                     (f'  stiffness error, worst of {fitted}', f'{worst["stiffness"]:.2f} %; within {stiff_t:g} %: '
                      f'{within["stiffness"]} of {fitted}', f'all within {stiff_t:g} %', within['stiffness'] == fitted),
                     ('  cases refused: no slipper touched the rail', f'{refused} of {cases}', '(info)', None),
                     ('  95 % intervals containing the truth', f'{covered} of {total} ({100 * covered / total:.0f} %)',
                      '>= 90 %', covered >= 0.9 * total),
                     ('  time of one identification', f'median {np.median(seconds):.1f} s, worst {max(seconds):.1f} s',
                      '(info)', None)]
        bag = tmp / 'reference'
        from sled_ros import api
        from sled_ros.model.parameters import resolve
        reference = resolve(SENSORS)
        api.run(reference, bag)
        records = {s: read_station(bag, s) for s in reference['instruments.stations']}
        start = time.monotonic()
        identify(records, reference)
        pool = time.monotonic() - start
        rows.append(('the reference run identified on the local pool', f'{pool:.1f} s', '<= 60 s', pool <= 60.0))
        sys.path.insert(0, str(Path(__file__).resolve().parent))  # run with -P: this folder is not on the path
        from dask_sweep import local_cluster
        cores = os.cpu_count() or 1
        with local_cluster(tmp, cores) as address:
            start = time.monotonic()
            identify(records, reference, scheduler=address)
            cluster = time.monotonic() - start
        rows.append((f'  on a Dask cluster of {cores} workers', f'{cluster:.1f} s: {pool / cluster:.2f} of the pool\'s '
                     'speed', '>= 0.8', pool / cluster >= 0.8))
    from sled_ros.bench_lines import print_figures
    print_figures(rows)


if __name__ == '__main__':
    sys.exit(main())
