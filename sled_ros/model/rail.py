"""Rail irregularity: lateral profiles r1(x), r2(x) of the left and right rail and the
vertical profile zr(x) under the monorail sled's slippers.

Generated profiles follow the FRA track-class form of the spatial PSD,
S(Omega) = k A Omega_c^2 / (Omega^2 (Omega^2 + Omega_c^2)), kept between two wavelengths
(longer waves are alignment that the sled follows quasi-statically) and scaled to an RMS
amplitude. Left, right and vertical profiles are independent draws from one seed.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Mapping

import numpy as np

from .units import ConfigError
from .profile import read_csv_columns


def ignores_seed(cfg: Mapping) -> bool:
    """The rails do not depend on rail.seed (straight rails, or a rail file)."""
    return bool((cfg['rail.amplitude'] == 0 and cfg['rail.vertical_amplitude'] == 0) or cfg['rail.file'])


@dataclass(frozen=True)
class RailProfile:
    x0: float  # position of the first sample [m]
    dx: float  # sample spacing [m]
    left: np.ndarray  # lateral irregularity of the left rail [m]
    right: np.ndarray  # lateral irregularity of the right rail [m]
    vertical: np.ndarray  # vertical irregularity under the monorail sled [m]

    @property
    def x_end(self) -> float:
        return self.x0 + self.dx * (len(self.left) - 1)

    @cached_property
    def x(self) -> np.ndarray:
        """Positions of the samples [m]."""
        return self.x0 + self.dx * np.arange(len(self.left))

    def sample(self, which: str, x) -> np.ndarray:
        """Linear interpolation of one profile ('left', 'right', 'vertical') at positions x."""
        return np.interp(x, self.x, getattr(self, which))

    @classmethod
    def straight(cls, x_min: float, x_max: float) -> 'RailProfile':
        z = np.zeros(2)
        return cls(x_min, x_max - x_min, z, z.copy(), z.copy())

    @classmethod
    def generate(cls, x_min: float, x_max: float, spacing: float, amplitude: float,
                 right_ratio: float, vertical_amplitude: float, seed: int, psd_cutoff: float,
                 wavelength_min: float, wavelength_max: float) -> 'RailProfile':
        n = int(np.ceil((x_max - x_min) / spacing)) + 1
        left_rng, right_rng, vertical_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
        args = (n, spacing, psd_cutoff, wavelength_min, wavelength_max)
        return cls(x_min, spacing,
                   _synthesize(*args, amplitude, left_rng),
                   _synthesize(*args, amplitude * right_ratio, right_rng),
                   _synthesize(*args, vertical_amplitude, vertical_rng))

    @classmethod
    def from_csv(cls, path: str | Path, x_min: float, x_max: float) -> 'RailProfile':
        """Read columns x, left, right, vertical [m]; must cover [x_min, x_max].

        Sampled at the file's own resolution (docs/model.md B): a cubic spline through the file's
        points, on a uniform grid FILE_REFINE times finer than its closest points (the
        kernels interpolate linearly on a uniform grid, fast). A wavelength of six file
        spacings keeps 99.7 % of its amplitude; linear interpolation of the file's points
        would keep sinc^2(spacing / wavelength), 91 % there and 81 % at four spacings."""
        cols = read_csv_columns(path, ('x', 'left', 'right', 'vertical'))
        x = cols['x']
        bad = np.nonzero(np.diff(x) <= 0)[0]
        if len(bad):
            raise ConfigError(f'{path}: line {cols["line"][bad[0] + 1]}: x is not increasing')
        if len(x) < 2 or x[0] > x_min or x[-1] < x_max:
            have = f'[{x[0]:.1f}, {x[-1]:.1f}] m' if len(x) else 'nothing'
            raise ConfigError(f'{path}: rail.file: covers {have}, the run needs [{x_min:.1f}, {x_max:.1f}] m')
        lo, hi = max(np.searchsorted(x, x_min, 'right') - 1, 0), min(np.searchsorted(x, x_max), len(x) - 1)
        step = np.diff(x[lo:hi + 1]).min() / FILE_REFINE  # the file's points within the run, and one beyond
        n = int(np.ceil((x[hi] - x[lo]) / step)) + 1
        if n > MAX_RAIL_POINTS:
            raise ConfigError(f'{path}: rail.file: points {step * FILE_REFINE:.2g} m apart over '
                              f'{x[hi] - x[lo]:.0f} m are more than {MAX_RAIL_POINTS:.0e} grid points')
        grid = x[lo] + (x[hi] - x[lo]) * np.arange(n) / (n - 1)
        from scipy.interpolate import CubicSpline
        kept = slice(max(lo - 2, 0), hi + 3)  # a few points beyond, so the spline's ends do not matter
        return cls(x[lo], (x[hi] - x[lo]) / (n - 1),
                   *(CubicSpline(x[kept], cols[c][kept], bc_type='natural')(grid) for c in ('left', 'right', 'vertical')))

    @classmethod
    def from_config(cls, cfg: Mapping, x_min: float, x_max: float) -> 'RailProfile':
        if cfg['rail.file']:
            return cls.from_csv(cfg['rail.file'], x_min, x_max)
        if cfg['rail.amplitude'] == 0 and cfg['rail.vertical_amplitude'] == 0:
            return cls.straight(x_min, x_max)
        return _generated(x_min, x_max, *(cfg[f'rail.{key}'] for key in GENERATOR_KEYS))


FILE_REFINE = 8  # grid points per interval between a rail file's closest points
MAX_RAIL_POINTS = 20_000_000  # about 480 MB for the three profiles

GENERATOR_KEYS = ('spacing', 'amplitude', 'right_ratio', 'vertical_amplitude', 'seed', 'psd_cutoff',
                  'wavelength_min', 'wavelength_max')


@functools.lru_cache(maxsize=8)
def _generated(x_min, x_max, *args) -> RailProfile:
    """Generated rails are a pure function of their parameters: runs of a sweep share them."""
    rail = RailProfile.generate(x_min, x_max, *args)
    for profile in (rail.left, rail.right, rail.vertical):
        profile.setflags(write=False)
    return rail


def fra_psd(wavenumber: np.ndarray, cutoff: float) -> np.ndarray:
    """FRA shape Omega_c^2 / (Omega^2 (Omega^2 + Omega_c^2)), up to the factor k A [m^2 / (rad/m)]."""
    w2 = np.asarray(wavenumber, dtype=float) ** 2
    with np.errstate(divide='ignore'):
        return np.where(w2 > 0, cutoff**2 / (w2 * (w2 + cutoff**2)), 0.0)


def _synthesize(n: int, spacing: float, cutoff: float, wavelength_min: float, wavelength_max: float,
                rms: float, rng: np.random.Generator) -> np.ndarray:
    """A random profile of n samples with the band-limited FRA spectrum and the given RMS."""
    if rms == 0:
        return np.zeros(n)
    wavenumber = 2 * np.pi * np.fft.rfftfreq(n, d=spacing)
    band = (wavenumber >= 2 * np.pi / wavelength_max) & (wavenumber <= 2 * np.pi / wavelength_min)
    if not band.any():
        raise ConfigError(f'rail: the track ({n * spacing:.0f} m) is too short for rail.wavelength_max')
    amplitude = np.where(band, np.sqrt(fra_psd(wavenumber, cutoff)), 0.0)
    spectrum = amplitude * (rng.standard_normal(len(wavenumber)) + 1j * rng.standard_normal(len(wavenumber)))
    profile = np.fft.irfft(spectrum, n)
    return profile * (rms / np.sqrt(np.mean(profile**2)))
