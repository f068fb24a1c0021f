"""Modal analysis of the 4-DOF vertical/pitch monorail sled (docs/model.md part B)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ..model.dynamics import vertical_matrices, vertical_state_space

DOF = ('z_b', 'theta_b', 'z_w1', 'z_w2')


@dataclass(frozen=True)
class VerticalMode:
    frequency_hz: float  # undamped natural frequency
    shape: tuple[float, float, float, float]  # (z_b [m], theta_b [rad], z_w1, z_w2), unit norm
    damped_frequency_hz: float  # imaginary part of the damped eigenvalue / 2 pi
    damping_ratio: float  # -Re(lambda) / |lambda|
    eigenvalue: complex  # damped eigenvalue lambda [1/s] of the state-space model


def vertical_modes(cfg: Mapping) -> list[VerticalMode]:
    """Undamped modes (K phi = omega^2 M phi) by ascending frequency, each paired with the
    damped complex eigenvalue of the same rank in |lambda|. Shapes are normalized to unit
    length with the largest component positive (the paper's normalization, up to sign)."""
    mass, _, stiffness = vertical_matrices(cfg)
    # K phi = w^2 M phi as a symmetric standard problem through M = L L^T (numpy's eigh: scipy's
    # generalized one would cost `sled modes` scipy.linalg's import, more than the command)
    inv_l = np.linalg.inv(np.linalg.cholesky(mass))
    w2, standard = np.linalg.eigh(inv_l @ stiffness @ inv_l.T)  # ascending
    shapes = inv_l.T @ standard
    a, _ = vertical_state_space(cfg)
    # the upper halves of the conjugate pairs; with heavy damping some modes turn real (NaN here)
    damped = sorted((z for z in np.linalg.eigvals(a) if z.imag > 1e-9 * abs(z)), key=abs)
    if len(damped) != len(w2):
        damped = [complex(np.nan, np.nan)] * len(w2)
    modes = []
    for i in range(len(w2)):
        omega = float(np.sqrt(w2[i]))
        shape = shapes[:, i] / np.linalg.norm(shapes[:, i])
        shape = shape * np.sign(shape[np.argmax(np.abs(shape))])
        lam = damped[i]
        modes.append(VerticalMode(omega / (2 * np.pi), tuple(float(v) for v in shape),
                                  float(lam.imag / (2 * np.pi)), float(-lam.real / abs(lam)), complex(lam)))
    return modes
