"""A configuration's modes as `sled modes` reports them: the lateral/yaw quartic's modes and
stability at a speed and thrust (linear.py), the vertical/pitch modes (modal.py). No ROS."""

from __future__ import annotations

import math
from typing import Any, Mapping

from ..model.parameters import spec_of
from ..model.units import ConfigError
from .linear import coast_thrust, lateral_analysis, rigid_body_frequencies
from .modal import vertical_modes

MAX_THRUST_N = 1e10  # |T*| at most: a 1000-t sled at 1000 g


def modes_report(cfg: Mapping[str, Any], speed: float | None = None, thrust: float | None = None) -> dict[str, Any]:
    """`sled_ros.modes` of a resolved configuration (its parameters and result); a speed or a
    thrust it cannot take raises ConfigError."""
    speed = cfg['profile.u_max'] if speed is None else speed
    fastest = spec_of('profile.u_max').high  # what a sled's profile may reach
    if not (math.isfinite(speed) and 0 <= speed <= fastest):
        raise ConfigError(f'speed must be from 0 to {fastest:g} m/s, not {speed:g}')
    if thrust is not None and not (math.isfinite(thrust) and abs(thrust) <= MAX_THRUST_N):
        raise ConfigError(f'thrust must be a number within +-{MAX_THRUST_N:g} N, not {thrust:g}')
    thrust = coast_thrust(cfg, speed) if thrust is None else thrust
    lat = lateral_analysis(cfg, speed, thrust)
    return {
        'lateral': {'speed': speed, 'thrust': thrust, 'stable': lat.stable, 'reason': lat.reason,
                    'coefficients': dict(zip(('A4', 'A3', 'A2', 'A1', 'A0'), lat.coefficients)),
                    'hurwitz': lat.hurwitz,
                    'modes': [{'frequency_hz': m.frequency_hz, 'damping_per_s': m.damping_per_s} for m in lat.modes],
                    'rigid_body_hz': list(rigid_body_frequencies(cfg))},
        'vertical': {'modes': [{'frequency_hz': m.frequency_hz, 'shape': list(m.shape),
                                'damped_frequency_hz': m.damped_frequency_hz, 'damping_ratio': m.damping_ratio}
                               for m in vertical_modes(cfg)]},
    }
