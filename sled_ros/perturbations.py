"""What each run of an ensemble draws: the default perturbation, `--vary NAME=DIST`, and the
fitted parameters of an identified sled's file (no ROS, no runs).

The default perturbation (the `ensemble.*` parameters, docs/model.md): the initial lateral
offset uniform within +-ensemble.offset times the smaller play, each play normal around its
value with ensemble.play_tolerance relative standard deviation, and with ensemble.rails each
run on rails of its own (rail.seed drawn). `--vary NAME=DIST` draws any other number
parameter. Run i's draws come from numpy's generator seeded with (seed, i) alone, so an
ensemble of N runs is the first N of any larger one with its seed, and a resumed or extended
ensemble repeats none and changes none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from .model.parameters import ConfigError, check_value, spec_of
from .model.rail import ignores_seed

DISTRIBUTIONS = ('normal', 'uniform', 'lognormal')  # NAME=normal:MEAN:SD, uniform:LO:HI, lognormal:MEDIAN:SIGMA
SUPPORT_SIGMAS = 6.0  # a normal or lognormal must keep this many standard deviations inside the range
DEFAULTS = ('initial.y', 'slipper.play_inner', 'slipper.play_outer', 'rail.seed')  # what the default model draws
Z_975 = 1.959963984540054  # a normal's 97.5th percentile: a 95 % interval is +-Z_975 standard deviations


@dataclass(frozen=True)
class Vary:
    name: str
    kind: str  # one of DISTRIBUTIONS
    a: float  # normal: mean; uniform: low; lognormal: median
    b: float  # normal: standard deviation; uniform: high; lognormal: sigma of the log

    def draw(self, rng: np.random.Generator) -> float:
        if self.kind == 'normal':
            return self.a + self.b * rng.standard_normal()
        if self.kind == 'uniform':
            return self.a + (self.b - self.a) * rng.random()
        return self.a * math.exp(self.b * rng.standard_normal())

    def support(self) -> tuple[float, float]:
        """The values it gives (SUPPORT_SIGMAS standard deviations for a normal or lognormal)."""
        if self.kind == 'normal':
            return self.a - SUPPORT_SIGMAS * self.b, self.a + SUPPORT_SIGMAS * self.b
        if self.kind == 'uniform':
            return self.a, self.b
        return self.a * math.exp(-SUPPORT_SIGMAS * self.b), self.a * math.exp(SUPPORT_SIGMAS * self.b)

    def text(self) -> str:
        return f'{self.name}={self.kind}:{self.a!r}:{self.b!r}'


def parse_vary(text: str) -> Vary:
    """NAME=normal:MEAN:SD, NAME=uniform:LO:HI or NAME=lognormal:MEDIAN:SIGMA, for a number
    parameter; ConfigError when its values could leave the parameter's range."""
    name, sep, spec = text.partition('=')
    name = name.strip()
    where = f'--vary {text!r}'
    if not sep or not name or not spec:
        raise ConfigError(f'{where}: expected NAME=normal:MEAN:SD, NAME=uniform:LO:HI or NAME=lognormal:MEDIAN:SIGMA')
    p = spec_of(name)
    if p is None:
        raise ConfigError(f'{where}: unknown parameter {name!r}')
    if p.kind is not float:
        raise ConfigError(f'{where}: {name} is not a number parameter (a {p.kind.__name__}); only those are drawn')
    kind, *numbers = spec.split(':')
    if kind not in DISTRIBUTIONS:
        raise ConfigError(f'{where}: unknown distribution {kind!r} (one of {", ".join(DISTRIBUTIONS)})')
    try:
        a, b = (float(v) for v in numbers)
    except ValueError:
        raise ConfigError(f'{where}: expected two numbers after {kind}:') from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ConfigError(f'{where}: the numbers must be finite')
    if kind == 'uniform' and b < a:
        raise ConfigError(f'{where}: uniform:LO:HI needs LO <= HI')
    if kind != 'uniform' and b < 0:
        raise ConfigError(f'{where}: the {"standard deviation" if kind == "normal" else "sigma"} must be at least 0')
    if kind == 'lognormal' and a <= 0:
        raise ConfigError(f'{where}: lognormal:MEDIAN:SIGMA needs a median above 0')
    vary = Vary(name, kind, a, b)
    lo, hi = vary.support()
    if check_value(name, lo) or check_value(name, hi):
        spread = '' if kind == 'uniform' else f' (within {SUPPORT_SIGMAS:g} standard deviations)'
        raise ConfigError(f'{where}: gives {name} from {lo:g} to {hi:g}{spread}, outside its range '
                          f'{p.range_text()} {p.unit}'.rstrip())
    return vary


def parse_varies(texts: Sequence[str]) -> list[Vary]:
    varies = [parse_vary(t) for t in texts]
    names = [v.name for v in varies]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f'--vary: {", ".join(twice)} given twice')
    return varies


@dataclass(frozen=True, eq=False)
class Together:
    """Normal draws of several parameters at once: each Vary's mean and standard deviation,
    correlated by `factor`, the lower Cholesky factor of their correlation matrix."""
    varies: tuple[Vary, ...]
    factor: np.ndarray

    def draw(self, rng: np.random.Generator) -> dict[str, float]:
        z = self.factor @ rng.standard_normal(len(self.varies))
        return {v.name: v.a + v.b * float(zi) for v, zi in zip(self.varies, z)}


def identified_draws(config, cfg: Mapping[str, Any], given: set[str]
                     ) -> tuple[dict[str, tuple[Vary, str]], Together | None]:
    """The fitted parameters of an identified sled's file (`sled identify --save`), each drawn
    normal around its estimate with the standard deviation its 95 % interval implies (width /
    2 z_0.975), unless a --vary draws it: ({name: (its Vary, what the summary says of it)},
    and where the file records the estimates' correlation, the draw of them together (of the
    rest's correlation where a --vary draws some); else None: drawn independently)."""
    from .model.parameter_files import CORRELATION_SLACK, read_identified
    if isinstance(config, Mapping):
        return {}, None
    intervals, correlation = read_identified(config)
    out = {}
    for name, (low, high) in intervals.items():
        if name not in given:
            sd = (high - low) / (2 * Z_975)
            try:
                v = parse_vary(f'{name}=normal:{cfg[name]!r}:{sd!r}')
            except ConfigError as exc:  # (an interval too wide for the parameter's range, say)
                raise ConfigError(f'{config}: the identified {name}: {exc}') from None
            out[name] = (v, f'normal:{cfg[name]:.6g}:{sd:.4g}, identified (95 % interval [{low:.6g}, {high:.6g}])')
    if correlation is None:
        return {name: (v, f'{said}; drawn independently: the identification records no correlation')
                for name, (v, said) in out.items()}, None
    if len(out) < 2:
        return out, None
    order = list(intervals)  # (the correlation's rows and columns)
    kept = [i for i, name in enumerate(order) if name in out]
    names = [order[i] for i in kept]
    r = correlation[np.ix_(kept, kept)]
    factor = np.linalg.cholesky(r + 2 * CORRELATION_SLACK * np.eye(len(kept)))  # (a singular one: a sum pinned)
    for i, name in enumerate(names):
        others = ', '.join(f'{other} {r[i, j]:+.3f}' for j, other in enumerate(names) if j != i)
        out[name] = (out[name][0], f'{out[name][1]}; drawn together with the identification\'s correlation ({others})')
    return out, Together(tuple(out[name][0] for name in names), factor)


def members(cfg: Mapping[str, Any], n: int, seed: int, vary: Sequence[Vary] = (), first: int = 0,
            together: Together | None = None) -> list[dict[str, Any]]:
    """Runs first .. n - 1 of the ensemble: {'run': i, parameter: value, ...} for each; the
    varies of `together` drawn together, after the others.

    The default model's draws are made for every run whatever `vary` replaces, so that the
    other parameters' values do not depend on it."""
    jointly = {v.name for v in together.varies} if together else set()
    play = min(cfg['slipper.play_inner'], cfg['slipper.play_outer'])
    tol, offset = cfg['ensemble.play_tolerance'], cfg['ensemble.offset']
    fixed_rails = not cfg['ensemble.rails'] or ignores_seed(cfg)
    out = []
    for i in range(first, n):
        rng = np.random.default_rng([seed, i])
        u, z_inner, z_outer = rng.random(), rng.standard_normal(), rng.standard_normal()
        rail_seed = int(rng.integers(0, 2**31 - 1))
        case = {'run': i,
                'initial.y': cfg['initial.y'] + offset * play * (2 * u - 1),
                'slipper.play_inner': max(0.0, cfg['slipper.play_inner'] * (1 + tol * z_inner)),
                'slipper.play_outer': max(0.0, cfg['slipper.play_outer'] * (1 + tol * z_outer)),
                'rail.seed': cfg['rail.seed'] if fixed_rails else rail_seed}
        for v in vary:
            if v.name not in jointly:
                case[v.name] = v.draw(rng)
        if together:
            case.update(together.draw(rng))
        out.append(case)
    return out


def case_names(vary: Sequence[Vary]) -> list[str]:
    return ['run', *DEFAULTS, *(v.name for v in vary if v.name not in DEFAULTS)]
