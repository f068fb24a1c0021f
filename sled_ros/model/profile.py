"""The prescribed along-track motion: speed U(t) and position x(t).

A profile is a list of breakpoints (t_k, U_k) with constant acceleration between them, so
that U is piecewise linear and x piecewise quadratic, both exact. The paper's three phases
(Fig. 6) and a measured profile from a CSV file are the same representation.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from .units import ConfigError, G

ACCELERATE, COAST, BRAKE, STOPPED = 0, 1, 2, 3
PHASE_NAMES = ('accelerate', 'coast', 'brake', 'stopped')


def thrust_surplus(cfg: Mapping, speed, accel=0.0):
    """The thrust surplus T* = m dU/dt + q A_drag [N] that prescribes the motion: positive when
    pushing, q = rho U^2 / 2 (speed [m/s], accel [m/s^2]; scalars or arrays)."""
    return cfg['lateral.mass'] * accel + 0.5 * cfg['aero.rho'] * speed * speed * cfg['aero.drag_area']


# a measured profile's segment counts as coasting when |dU/dt| is below this
COAST_THRESHOLD = 0.1 * G  # m/s^2


@dataclass(frozen=True)
class VelocityProfile:
    t: np.ndarray  # breakpoint times [s], increasing, t[0] = 0
    u: np.ndarray  # speed at the breakpoints [m/s]
    phases: np.ndarray  # phase code of each segment (len(t) - 1)

    def __post_init__(self):
        if self.t.ndim != 1 or len(self.t) < 2 or len(self.u) != len(self.t):
            raise ValueError('a profile needs at least two breakpoints')
        if not np.all(np.diff(self.t) > 0):
            raise ValueError('profile times must increase')

    @property
    def accel(self) -> np.ndarray:
        """Acceleration of each segment [m/s^2]."""
        return np.diff(self.u) / np.diff(self.t)

    @property
    def x(self) -> np.ndarray:
        """Position at the breakpoints [m] (x(0) = 0)."""
        dt = np.diff(self.t)
        return np.concatenate(([0.0], np.cumsum(0.5 * (self.u[1:] + self.u[:-1]) * dt)))

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def length(self) -> float:
        """Track length covered by the run [m]."""
        return float(self.x[-1])

    def segment(self, t) -> np.ndarray:
        return np.clip(np.searchsorted(self.t, t, side='right') - 1, 0, len(self.t) - 2)

    def at(self, t):
        """(x [m], U [m/s], dU/dt [m/s^2]) at time(s) t."""
        t = np.asarray(t, dtype=float)
        i = self.segment(t)
        tau = t - self.t[i]
        a = self.accel[i]
        return self.x[i] + self.u[i] * tau + 0.5 * a * tau**2, self.u[i] + a * tau, a

    def phase(self, t) -> np.ndarray:
        """Phase code (ACCELERATE, COAST, BRAKE, STOPPED) at time(s) t."""
        t = np.asarray(t, dtype=float)
        return np.where(t >= self.t[-1], STOPPED, self.phases[self.segment(t)])

    @classmethod
    def from_phases(cls, u0: float, u_max: float, accel: float, brake: float, hold_s: float):
        """Start at u0, accelerate to u_max, hold for hold_s, brake back to u0 (paper Fig. 6)."""
        t, u, phases = [0.0], [u0], []
        if u_max > u0:
            t.append(t[-1] + (u_max - u0) / accel)
            u.append(u_max)
            phases.append(ACCELERATE)
        if hold_s > 0:
            t.append(t[-1] + hold_s)
            u.append(u_max)
            phases.append(COAST)
        if u_max > u0:
            t.append(t[-1] + (u_max - u0) / brake)
            u.append(u0)
            phases.append(BRAKE)
        return cls(np.array(t), np.array(u), np.array(phases, dtype=np.int64))

    @classmethod
    def from_samples(cls, t, u):
        """A measured profile: speed samples, linear between them; phases from dU/dt."""
        t = np.asarray(t, dtype=float)
        u = np.asarray(u, dtype=float)
        a = np.diff(u) / np.diff(t)
        phases = np.where(a > COAST_THRESHOLD, ACCELERATE, np.where(a < -COAST_THRESHOLD, BRAKE, COAST))
        return cls(t - t[0], u, phases.astype(np.int64))

    @classmethod
    def from_csv(cls, path: str | Path):
        """Read a measured profile: a CSV with a header row naming columns `t` [s] and `u` [m/s]."""
        rows = read_csv_columns(path, ('t', 'u'))
        t, u, line = rows['t'], rows['u'], rows['line']
        if len(t) < 2:
            raise ConfigError(f'{path}: profile.file: needs at least two rows of t, u')
        bad = np.nonzero(np.diff(t) <= 0)[0]
        if len(bad):
            raise ConfigError(f'{path}: line {line[bad[0] + 1]}: t is not increasing')
        if np.any(u < 0):
            raise ConfigError(f'{path}: line {line[np.argmax(u < 0)]}: u is negative')
        return cls.from_samples(t, u)

    @classmethod
    def from_config(cls, cfg: Mapping):
        if cfg['profile.file']:
            return cls.from_csv(cfg['profile.file'])
        return cls.from_phases(cfg['profile.u0'], cfg['profile.u_max'], cfg['profile.accel'],
                               cfg['profile.brake'], cfg['profile.hold_s'])


def read_csv_columns(path: str | Path, columns: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Numeric columns of a CSV file with a header row, plus 'line' (the file line of each row).

    ConfigError names the file and the line or column at fault.
    """
    path = Path(path)
    try:
        with path.open(newline='') as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None:
                raise ConfigError(f'{path}: the file is empty')
            header = [h.strip() for h in header]
            missing = [c for c in columns if c not in header]
            if missing:
                raise ConfigError(f'{path}: missing column {missing[0]!r} (header: {",".join(header)})')
            idx = [header.index(c) for c in columns]
            data, lines = [], []
            for lineno, row in enumerate(reader, start=2):
                if not row or all(not cell.strip() for cell in row):
                    continue
                try:
                    values = [float(row[i]) for i in idx]
                except (IndexError, ValueError):
                    raise ConfigError(f'{path}: line {lineno}: missing or non-numeric value') from None
                if not all(np.isfinite(values)):
                    raise ConfigError(f'{path}: line {lineno}: value is not finite')
                data.append(values)
                lines.append(lineno)
    except FileNotFoundError:
        raise ConfigError(f'{path}: no such file') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f'{path}: cannot read: {exc.__class__.__name__}') from None
    arr = np.array(data, dtype=float).reshape(-1, len(columns))
    out = {c: arr[:, i] for i, c in enumerate(columns)}
    out['line'] = np.array(lines, dtype=int)
    return out
