"""Linearized lateral/yaw analysis (paper section VI, docs/model.md "Linearized system").

Straight rails, zero play, sin psi = psi, cos psi = 1; per-slipper stiffnesses k_F, k_R:

    m ydd + Yb U ydot + 2K y + (2L - Yb U^2) psi = 0
    Iz psidd - Nr U psidot + (2M - T* l3 - Nb U^2) psi + Nb U ydot + 2L y = 0

with K = k_F + k_R, L = k_F l1 - k_R l2, M = k_F l1^2 + k_R l2^2, Yb = (rho/2) D^2 c_y_beta,
Nb = (rho/2) D^3 c_n_beta, Nr = (rho/2) D^4 c_n_r. The characteristic quartic
A4 s^4 + A3 s^3 + A2 s^2 + A1 s + A0 gives the modes s = -nu +/- i omega.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from ..model.profile import thrust_surplus


@dataclass(frozen=True)
class Mode:
    frequency_hz: float  # omega / 2 pi (0 for a real root)
    damping_per_s: float  # real part of the root: negative decays (the paper's nu)


@dataclass(frozen=True)
class LateralAnalysis:
    speed: float  # U [m/s]
    thrust: float  # T* [N]
    coefficients: tuple[float, float, float, float, float]  # A4, A3, A2, A1, A0
    hurwitz: float  # A1 (A3 A2 - A4 A1) - A3^2 A0
    stable: bool
    reason: str  # why not stable ('' when stable)
    modes: list[Mode] = field(default_factory=list)  # oscillatory modes by descending frequency, then real roots
    roots: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))


def coast_thrust(cfg: Mapping, speed: float) -> float:
    """Thrust surplus that holds `speed`: the drag q A_drag [N]."""
    return thrust_surplus(cfg, speed)


def quartic(cfg: Mapping, speed: float, thrust: float) -> tuple[float, float, float, float, float]:
    """The coefficients (A4, A3, A2, A1, A0) of the characteristic quartic."""
    kf, kr = cfg['slipper.front.stiffness'], cfg['slipper.rear.stiffness']
    l1, l2, l3 = cfg['lateral.l_front'], cfg['lateral.l_rear'], cfg['lateral.l_coupling']
    m, iz, d, rho = cfg['lateral.mass'], cfg['lateral.inertia_z'], cfg['lateral.gauge'], cfg['aero.rho']
    k, l_, m_ = kf + kr, kf * l1 - kr * l2, kf * l1**2 + kr * l2**2
    yb = rho / 2 * d**2 * cfg['aero.c_y_beta']
    nb = rho / 2 * d**3 * cfg['aero.c_n_beta']
    nr = rho / 2 * d**4 * cfg['aero.c_n_r']
    u, t = speed, thrust
    a4 = m * iz
    a3 = u * (yb * iz - m * nr)
    a2 = m * (2 * m_ - t * l3) + 2 * k * iz - u**2 * (m * nb + yb * nr)
    a1 = u * (yb * (2 * m_ - t * l3) - 2 * k * nr - 2 * l_ * nb)
    a0 = 2 * k * (2 * m_ - t * l3) - 4 * l_**2 + u**2 * (2 * l_ * yb - 2 * k * nb)
    return a4, a3, a2, a1, a0


def lateral_analysis(cfg: Mapping, speed: float, thrust: float | None = None) -> LateralAnalysis:
    """Routh-Hurwitz stability, natural frequencies and damping at `speed` [m/s] and
    `thrust` [N] (default: the coasting thrust surplus, i.e. the drag)."""
    if thrust is None:
        thrust = coast_thrust(cfg, speed)
    coeffs = quartic(cfg, speed, thrust)
    a4, a3, a2, a1, a0 = coeffs
    hurwitz = a1 * (a3 * a2 - a4 * a1) - a3**2 * a0
    names = ('A4', 'A3', 'A2', 'A1', 'A0')
    reason = next((f'{n} = {a:.4g} <= 0' for n, a in zip(names, coeffs) if a <= 0), '')
    if not reason and hurwitz <= 0:
        reason = f'A1 (A3 A2 - A4 A1) - A3^2 A0 = {hurwitz:.4g} <= 0'
    roots = np.roots(coeffs)
    oscillatory = sorted((r for r in roots if r.imag > 0), key=lambda r: -r.imag)
    real = sorted((r for r in roots if r.imag == 0), key=lambda r: -r.real)
    modes = [Mode(float(r.imag / (2 * np.pi)), float(r.real)) for r in oscillatory]
    modes += [Mode(0.0, float(r.real)) for r in real]
    return LateralAnalysis(float(speed), float(thrust), coeffs, hurwitz, not reason, reason, modes, roots)


def rigid_body_frequencies(cfg: Mapping) -> tuple[float, float]:
    """Natural frequencies [Hz] of the sled as a rigid body on its four slipper springs,
    no aerodynamics (paper: 15.9 cps for the Fig. 16 sled), descending."""
    kf, kr = cfg['slipper.front.stiffness'], cfg['slipper.rear.stiffness']
    l1, l2 = cfg['lateral.l_front'], cfg['lateral.l_rear']
    stiffness = 2 * np.array([[kf + kr, kf * l1 - kr * l2], [kf * l1 - kr * l2, kf * l1**2 + kr * l2**2]])
    mass = np.diag([cfg['lateral.mass'], cfg['lateral.inertia_z']])
    w2 = np.linalg.eigvals(np.linalg.solve(mass, stiffness)).real
    f = np.sqrt(np.sort(w2)[::-1]) / (2 * np.pi)
    return float(f[0]), float(f[1])
