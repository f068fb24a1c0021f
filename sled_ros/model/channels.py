"""The simulation's output channels under their public names, and the models and sample
rates a run may have (imports nothing).

The slippers' JointState entries of /sled/slippers and the channels the analysis reports
(/sled/analysis, `sled run`, `sled sweep`) are named here once, each with the simulation
channel (`dynamics.CHANNELS`) behind it, so that the stream, the recorded-run loader and the
sweep read the same names.
"""

from __future__ import annotations

JOINT_FIELDS = ('position', 'velocity', 'effort')
STATION_AXES = ('along', 'lateral', 'vertical')  # a station's record, in body axes (REP-103 x, y, z)
MOVED_AXES = {'lateral': ('lateral',), 'vertical': ('vertical',), 'both': ('lateral', 'vertical')}  # a model's motion

# JointState entry -> its (position, velocity, effort) simulation channels
LATERAL_JOINTS = {
    'front_left': ('e1', 'e1_rate', 's1'), 'front_right': ('e2', 'e2_rate', 's2'),
    'rear_left': ('e3', 'e3_rate', 's3'), 'rear_right': ('e4', 'e4_rate', 's4'),
    'front_beam': ('y_front', 'y_front_rate', 's_front'), 'rear_beam': ('y_rear', 'y_rear_rate', 's_rear'),
}
VERTICAL_JOINTS = {
    'front_vertical': ('gap1', 'gap1_rate', 'contact1'), 'rear_vertical': ('gap2', 'gap2_rate', 'contact2'),
}

# analysed channel -> telemetry key ('<joint>.<field>' or a state channel), by model part
ANALYSED = {
    'lateral': {'front_beam': 'front_beam.effort', 'rear_beam': 'rear_beam.effort',
                'front_left': 'front_left.effort', 'front_right': 'front_right.effort',
                'rear_left': 'rear_left.effort', 'rear_right': 'rear_right.effort', 'yaw': 'psi'},
    'vertical': {'front_vertical': 'front_vertical.effort', 'rear_vertical': 'rear_vertical.effort',
                 'pitch': 'theta'},
}
MODELS = ('lateral', 'vertical', 'both')
DEFAULT_MODEL = 'both'  # every command and node runs both models unless told otherwise
DEFAULT_RATE_HZ = 1000.0  # samples per simulated second, unless told otherwise [Hz]
MAX_RATE_HZ = 20000.0  # the fastest sample rate of a run [Hz]: 20 samples per cycle of the 1-kHz slipper modes


def parts(model: str) -> tuple[str, ...]:
    """The model parts a model runs: ('lateral',), ('vertical',) or both."""
    if model not in MODELS:
        raise ValueError(f'model must be one of {", ".join(MODELS)}, not {model!r}')
    return ('lateral', 'vertical') if model == 'both' else (model,)


def joints_for(model: str) -> dict[str, tuple[str, str, str]]:
    """The JointState entries published for a model ('lateral', 'vertical' or 'both')."""
    joints = {}
    for part in parts(model):
        joints.update(LATERAL_JOINTS if part == 'lateral' else VERTICAL_JOINTS)
    return joints


def analysed_for(model: str) -> dict[str, str]:
    """{analysed channel: telemetry key} of a model."""
    out = {}
    for part in parts(model):
        out.update(ANALYSED[part])
    return out


def simulation_channel(key: str) -> str:
    """The simulation channel (`dynamics.CHANNELS`) behind a telemetry key: 'front_beam.effort'
    -> 's_front'; a state channel ('psi') is its own."""
    joint, _, field = key.partition('.')
    if field:
        return {**LATERAL_JOINTS, **VERTICAL_JOINTS}[joint][JOINT_FIELDS.index(field)]
    return key
