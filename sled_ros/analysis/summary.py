"""Per-channel summaries of a run: dominant frequency, peak and RMS, overall and per phase.

A run's telemetry is a dict of equally long arrays: 't' [s], 'u' [m/s], 'psi', 'theta'
[rad], ... and '<joint>.position|velocity|effort' for the JointState entries of
/sled/slippers. It comes from a simulation block (`telemetry_from_block`) or from a bag
(`sled_ros.analysis.recorded.read_run`), so both are analysed by the same code.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from ..model.channels import JOINT_FIELDS, analysed_for, joints_for
from ..model.profile import PHASE_NAMES
from .spectrum import channel_stats

ANALYSED = analysed_for('both')  # analysed channel -> telemetry key (the /sled/analysis names)
# A run's first half second is its start-up transient (the sled settling from its initial
# state onto the rails): dominant frequencies leave it out, peaks and RMS keep it.
TRANSIENT_S = 0.5
KINEMATICS = {
    'common': ('x', 'u', 'accel'),
    'lateral': ('y', 'y_rate', 'y_accel', 'psi', 'psi_rate', 'psi_accel'),
    'vertical': ('z', 'z_rate', 'z_accel', 'theta', 'theta_rate', 'theta_accel'),
}


def telemetry_from_block(block, model: str) -> dict[str, np.ndarray]:
    """Telemetry of a simulation Block, as the messages of the run carry it."""
    tel = {'t': block['t'], 'phase': block['phase'].astype(int)}  # views into the block
    groups = ['common'] + (['lateral', 'vertical'] if model == 'both' else [model])
    for group in groups:
        for key in KINEMATICS[group]:
            tel[key] = block[key]
    for joint, sources in joints_for(model).items():
        for kind, channel in zip(JOINT_FIELDS, sources):
            tel[f'{joint}.{kind}'] = block[channel]
    return tel


def sample_rate(t: np.ndarray) -> float:
    """Sample rate [Hz] from the stamps (median spacing; by np.partition, since np.median loads
    numpy.ma, a command's 10 ms)."""
    if len(t) < 2:
        return float('nan')
    spacing = np.diff(t)
    half = len(spacing) // 2
    middle = np.partition(spacing, [half - 1, half] if len(spacing) % 2 == 0 else [half])
    return float(1.0 / (middle[half] if len(spacing) % 2 else 0.5 * (middle[half - 1] + middle[half])))


def summarize(tel: Mapping[str, np.ndarray], rate_hz: float | None = None,
              mask: np.ndarray | None = None) -> dict[str, dict[str, float]]:
    """{channel: {dominant_hz, peak, rms}} for the analysed channels present in `tel`,
    over the samples selected by `mask` (all by default); dominant_hz after TRANSIENT_S."""
    rate_hz = sample_rate(tel['t']) if rate_hz is None else rate_hz
    t = tel['t'] if mask is None else tel['t'][mask]
    settled = t >= TRANSIENT_S
    out = {}
    for channel, key in ANALYSED.items():
        if key in tel:
            signal = tel[key] if mask is None else tel[key][mask]
            out[channel] = channel_stats(signal, rate_hz, settled)
    return out


def summarize_by_phase(tel: Mapping[str, np.ndarray], phase: np.ndarray,
                       rate_hz: float | None = None) -> dict[str, dict[str, dict[str, float]]]:
    """{phase name: summary} for the phases present (accelerate, coast, brake)."""
    rate_hz = sample_rate(tel['t']) if rate_hz is None else rate_hz
    out = {}
    for code, name in enumerate(PHASE_NAMES[:3]):
        mask = phase == code
        if mask.sum() >= 4:
            out[name] = summarize(tel, rate_hz, mask)
    return out
