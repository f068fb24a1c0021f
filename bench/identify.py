#!/usr/bin/env python3
"""Identification: play and stiffness back from a run's two accelerometers, on cases made here.

    .venv/bin/python bench/identify.py [--cases N] [--kinds abc] [--quick]

Each case is the reference run (27.43 s, model both, 1 kHz) with the four fitted parameters
drawn between 0.6 and 1.4 times the nominal file's, two stations with noise density
0.02 m/s^2/sqrt(Hz) and a 200-Hz band limit, identified by `sled_ros.identify` from the
stations' records and the nominal file alone. Six kinds:
  (a) straight rails, a steady side wind of 1500 N and a 3000-N gust at 8 s: targets play
      within 3 % (as a pair: on straight rails the two plays can trade places, docs/identification.md),
      stiffness within 5 %;
  (b) a rough rail the identifier is given as a surveyed rail file: play 5 %, stiffness 10 %;
  (c) a rough rail it does not know (the nominal file has another rail.seed): 15 %, 20 %; the
      plays as a pair, as in (a): without the rails, nothing tells the inner play from the outer;
  (d) as (c), on rails this project's generator does not make (a rail file the identifier is
      not given; its nominal file keeps the generated rail's statistics): by turns a flat
      spectrum from 2 to 30 m, 11.9-m (39-ft) rails laid with joint offsets and kinks, and the
      FRA form with another cutoff, from 0.5 to 300 m, right_ratio 1 or 3; each at 0.5 to 2
      times the nominal RMS: (c)'s targets;
  (e) a surveyed rail with survey error (the identifier given the survey: the run's rail plus
      white error of 10 % of its RMS and a 200-m drift of 30 %): (c)'s targets;
  (f) (d)'s cases, their rails surveyed with (e)'s errors and the survey given: (c)'s targets;
and in (d) and (f) the plays' worst error in metres over the RMS of the run's gauge variation
(the right rail less the left: a constant gauge offset is exactly a shift of the plays' split,
so no record of accelerometers tells the split from a gauge that varies); in each kind the
share of 95 % intervals that contain the true value (target >= 90 %), and the plays' sum
(Identification.derived) with its interval, for information. Then the time of one
identification of the reference run itself (target <= 60 s on 2 cores), on the local pool and
on a Dask cluster of this machine's cores (target: 0.8 of the pool's speed).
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
TARGETS = {'a': (3.0, 5.0), 'b': (5.0, 10.0), 'c': (15.0, 20.0), 'd': (15.0, 20.0), 'e': (15.0, 20.0),
           'f': (15.0, 20.0)}
NAMES = {'a': '(a) straight rails, wind and gust', 'b': '(b) rough rail, surveyed', 'c': '(c) rough rail, unknown',
         'd': '(d) unknown rails of other spectra', 'e': '(e) surveyed rail, survey error',
         'f': '(f) (d)\'s rails, surveyed with (e)\'s error'}


def rail_file(cfg, path: Path) -> Path:
    """The run's rails as a surveyed rail file (columns x, left, right, vertical [m])."""
    from sled_ros.model.simulation import Simulation
    rail = Simulation(cfg, model='lateral').rail
    np.savetxt(path, np.column_stack([rail.x, rail.left, rail.right, rail.vertical]), delimiter=',',
               header='x,left,right,vertical', comments='')
    return path


def other_rails(index: int, rms: float, x_max: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, left, right) [m] of rails the project's generator does not make (kind d), by turns:
    a flat spectrum from 2 to 30 m; 11.9-m rails laid with joint offsets and kinks; the FRA form
    with another cutoff from 0.5 to 300 m. Scaled to 0.5 to 2 times `rms`, the right rail 1 or
    3 times the left."""
    from sled_ros.model.rail import fra_psd
    rng = np.random.default_rng([1865, index])
    x = np.arange(-20.0, x_max, 0.25)  # (the run starts a few metres behind x = 0)
    right_ratio = (1.0, 3.0)[index % 2]
    scale = rms * rng.uniform(0.5, 2.0)

    def spectral(psd, shortest, longest):
        k = 2 * np.pi * np.fft.rfftfreq(len(x), 0.25)
        band = (k >= 2 * np.pi / longest) & (k <= 2 * np.pi / shortest)
        amplitude = np.where(band, np.sqrt(psd(np.where(k > 0, k, 1.0))), 0.0)
        return np.fft.irfft(amplitude * np.exp(2j * np.pi * rng.uniform(size=len(k))), len(x))

    def joints():
        length = 11.8872  # 39 ft
        ends = np.arange(x[0], x_max + length, length)
        offsets, kinks = rng.normal(0, 1, len(ends)), rng.normal(0, 1, len(ends)) / length
        at = np.minimum(np.searchsorted(ends, x, side='right') - 1, len(ends) - 1)
        return offsets[at] + kinks[at] * (x - ends[at])

    kind = index % 3
    draws = []
    for _ in range(2):
        if kind == 0:
            draw = spectral(lambda k: np.ones_like(k), 2.0, 30.0)
        elif kind == 1:
            draw = joints()
        else:
            draw = spectral(lambda k: fra_psd(k, 0.8), 0.5, 300.0)
        draws.append(draw / np.sqrt(np.mean(draw ** 2)))
    return x, scale * draws[0], scale * right_ratio * draws[1]


def surveyed_with_error(x, left, right, vertical, index: int, path: Path) -> Path:
    """The run's rails (kinds e, f), sampled at x [m], as a survey would give them: plus white
    error of 10 % of their RMS at each point and a 200-m drift of 30 %."""
    rng = np.random.default_rng([1866, index])
    columns = []
    for profile in (left, right):
        rms = float(np.sqrt(np.mean(profile ** 2)))
        drift = 0.3 * rms * np.sqrt(2) * np.sin(2 * np.pi * x / 200.0 + rng.uniform(0, 2 * np.pi))
        columns.append(profile + 0.1 * rms * rng.normal(size=len(profile)) + drift)
    np.savetxt(path, np.column_stack([x, *columns, vertical]), delimiter=',', header='x,left,right,vertical',
               comments='')
    return path


def make_case(kind: str, index: int, tmp: Path):
    """(nominal configuration, true configuration, bag) of case `index` of a kind."""
    from sled_ros import api
    from sled_ros.model.parameters import resolve
    rng = np.random.default_rng([ord('d' if kind == 'f' else kind), index])  # (f): (d)'s cases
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
    if kind in 'cdf':
        nominal = resolve({**base, 'rail.seed': 7})  # the nominal file's rail: its statistics, not the run's
    survey = tmp / f'survey_{index}.csv'
    if kind in 'df':  # the run on rails of another kind, in a file the identifier is not given
        x, left, right = other_rails(index, nominal['rail.amplitude'], 12_100.0)  # the 12-km run
        path = tmp / f'other_{index}.csv'
        np.savetxt(path, np.column_stack([x, left, right, np.zeros_like(x)]), delimiter=',',
                   header='x,left,right,vertical', comments='')
        true = resolve({**true, 'rail.file': str(path)})
        if kind == 'f':  # (d)'s rails surveyed at their file's points
            nominal = resolve({**nominal, 'rail.file': str(surveyed_with_error(x, left, right, 0 * x, index, survey))})
    if kind == 'e':  # the identifier given a survey of the run's rails, with its errors
        from sled_ros.model.simulation import Simulation
        rail = Simulation(true, model='lateral').rail
        nominal = resolve({**nominal, 'rail.file': str(surveyed_with_error(rail.x, rail.left, rail.right,
                                                                           rail.vertical, index, survey))})
    bag = tmp / f'{kind}_{index}'
    api.run(true, bag)
    return nominal, true, bag


def run_gauge_variation(true) -> float:
    """The RMS of the gauge's variation, the right rail less the left, over the run's own track
    [m] (the identifier's rails.gauge_variation is the nominal file's)."""
    from sled_ros.model.simulation import Simulation
    rail = Simulation(true, model='lateral').rail
    return float(np.sqrt(np.mean((rail.right - rail.left) ** 2)))


def paired(kind: str, result, true) -> tuple[dict[str, float], dict[str, float]]:
    """(each estimate, its true value); on straight or unknown rails the plays as a pair (the
    smaller to the smaller)."""
    value = {name: result.parameters[name].value for name in FIT}
    truth = {name: true[name] for name in FIT}
    if kind in 'acd':
        inner, outer = sorted((value[FIT[0]], value[FIT[1]])), sorted((truth[FIT[0]], truth[FIT[1]]))
        value[FIT[0]], value[FIT[1]] = inner
        truth[FIT[0]], truth[FIT[1]] = outer
    return value, truth


def errors(kind: str, result, true) -> dict[str, float]:
    """Each parameter's error [%], paired as `paired` pairs them."""
    value, truth = paired(kind, result, true)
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
    from sled_ros.identify.result import PLAY_SUM
    from sled_ros.model.units import ConfigError
    rows = []
    print(f'sled_ros identification benchmark (bench/identify.py): {cases} cases of each kind, 2 stations')
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for kind in args.kinds:
            worst = {'play': 0.0, 'stiffness': 0.0}
            within = {'play': 0, 'stiffness': 0}
            covered = total = refused = 0
            sum_worst, sum_covered = 0.0, 0  # the plays' sum (result.derived), which unknown rails leave determined
            seconds = []
            in_gauge = 0.0  # (d), (f): the plays' worst error [m] over the gauge variation's RMS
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
                case_covered = sum(result.parameters[n].ci95[0] <= true[n] <= result.parameters[n].ci95[1] for n in FIT)
                covered += case_covered
                total += len(FIT)
                both = result.derived[PLAY_SUM]
                true_sum = true[FIT[0]] + true[FIT[1]]
                sum_error = 100.0 * (both.value / true_sum - 1.0)
                sum_worst = max(sum_worst, abs(sum_error))
                sum_covered += both.ci95[0] <= true_sum <= both.ci95[1]
                gauge = run_gauge_variation(true) if kind in 'df' else None
                if gauge:
                    value, truth = paired(kind, result, true)
                    play_m = max(abs(value[n] - truth[n]) for n in FIT[:2])
                    in_gauge = max(in_gauge, play_m / gauge)
                print(f'  {kind} {i}: ' + ', '.join(f'{n.split(".")[-1] if "play" in n else n.split(".")[1]} '
                                                   f'{err[n]:+.2f} %' for n in FIT)
                      + f'; sum {sum_error:+.2f} %'
                      + f'; {case_covered}/{len(FIT)} covered; NRMSE {result.nrmse:.3f}; {result.seconds:.1f} s'
                      + (f'; gauge variation {1e3 * gauge:.3f} mm RMS, the plays within {play_m / gauge:.2f} of it'
                         if gauge else ''), flush=True)
                for path in bag.iterdir():
                    path.unlink()
                bag.rmdir()
            play_t, stiff_t = TARGETS[kind]
            fitted = cases - refused
            rows += [(f'{NAMES[kind]}: play error, worst of {fitted}', f'{worst["play"]:.2f} %; within {play_t:g} %: '
                      f'{within["play"]} of {fitted}', f'all within {play_t:g} %', within['play'] == fitted),
                     (f'  stiffness error, worst of {fitted}', f'{worst["stiffness"]:.2f} %; within {stiff_t:g} %: '
                      f'{within["stiffness"]} of {fitted}', f'all within {stiff_t:g} %', within['stiffness'] == fitted),
                     *([('  play error over the gauge variation\'s RMS, worst', f'{in_gauge:.2f}', '(info)', None)]
                       if kind in 'df' else []),
                     ('  the plays\' sum: error, worst', f'{sum_worst:.2f} %; its 95 % interval holding the true sum: '
                      f'{sum_covered} of {fitted}', '(info)', None),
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
