"""The rails an identification fits on: the run's (surveyed, or this emulator's own generated
one), or straight rails with the slipper forces blurred by the nominal rails' RMS (no ROS)."""

from __future__ import annotations

import math
from typing import Any, Mapping


def straight(cfg: Mapping[str, Any]) -> bool:
    return cfg['rail.amplitude'] == 0 and not cfg['rail.file']


def rail_unknown(cfg: Mapping[str, Any], rail_from_seed: bool = False) -> bool:
    """Whether the nominal file's rails are a generated realisation that is not the run's."""
    return not rail_from_seed and not cfg['rail.file'] and cfg['rail.amplitude'] > 0


def rail_blur(cfg: Mapping[str, Any]) -> tuple[float, float]:
    """The standard deviations of the left and right rails' offsets under a slipper, from the
    nominal file's statistics (each generated rail is scaled to its RMS: rail.amplitude, and
    right_ratio times it on the right) [m]: on rails it does not know, the model's slipper
    forces are those expected over that distribution (Simulation's contact_blur)."""
    return cfg['rail.amplitude'], cfg['rail.amplitude'] * cfg['rail.right_ratio']


def gauge_variation(blur: tuple[float, float]) -> float:
    """The RMS of the gauge's variation (the right rail's offset less the left's) of rails drawn
    independently with the RMS offsets `blur` (rail_blur) [m]: a constant gauge offset is
    exactly a shift of the plays' split, so on rails not known the split is not told apart
    from a gauge that varies this much."""
    return math.hypot(*blur)
