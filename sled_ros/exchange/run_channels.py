"""A run's odometry, acceleration and slipper states as channels of a recording, and back into
their messages: what `sled export` writes of a run of this emulator beside its stations, and
what `sled import` of that file makes /sled/odom, /sled/accel and /sled/slippers of again, so
that `sled analyze` reads the round trip as the run (no ROS).

Channels (group `run`), the messages' fields as they are sent: `run.x`, `run.y`, `run.z` [m],
`run.psi`, `run.theta` [rad] (the orientation; roll is 0), `run.vx` ... `run.wz` (the twist in
body axes, m/s and rad/s), `run.accel_x` ... `run.accel_z` [m/s^2] and `run.alpha_x` ...
`run.alpha_z` [rad/s^2] (/sled/accel), `run.<joint>.position`, `.velocity`, `.effort` (each
slipper and beam: m, m/s, N).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from ..model import frames
from ..model.channels import JOINT_FIELDS
from ..model.units import ConfigError
from ..telemetry import topics
from .series import Series

GROUP = 'run'
ODOM_FIELDS = {'x': 'm', 'y': 'm', 'z': 'm', 'psi': 'rad', 'theta': 'rad', 'vx': 'm/s', 'vy': 'm/s', 'vz': 'm/s',
               'wx': 'rad/s', 'wy': 'rad/s', 'wz': 'rad/s'}
ACCEL_CHANNELS = {'ax': 'accel_x', 'ay': 'accel_y', 'az': 'accel_z', 'alpha_x': 'alpha_x', 'alpha_y': 'alpha_y',
                  'alpha_z': 'alpha_z'}  # /sled/accel's fields (frames.ACCEL) by their channel
ACCEL_UNITS = {'ax': 'm/s^2', 'ay': 'm/s^2', 'az': 'm/s^2', 'alpha_x': 'rad/s^2', 'alpha_y': 'rad/s^2',
               'alpha_z': 'rad/s^2'}
JOINT_UNITS = {'position': 'm', 'velocity': 'm/s', 'effort': 'N'}
RUN_TOPICS = (topics.ODOM, topics.ACCEL, topics.SLIPPERS)


def channels_of_run(bag, wanted) -> dict[str, dict[str, Series]]:
    """{topic: its `run.*` channels} of a bag's /sled/odom, /sled/accel and /sled/slippers (those
    in `wanted` it has), in stamp order."""
    from ..analysis.recorded import decoding
    from ..telemetry.cdr import TelemetryDecoder
    decoder = TelemetryDecoder()
    present = [topic for topic in RUN_TOPICS if topic in wanted and topic in bag.topics]
    found = bag.arrays(present)
    out: dict[str, dict[str, Series]] = {}
    with decoding(bag.path):
        for topic in present:
            if topic not in found:
                continue
            fields = decoder.decode(topic, found[topic][1])
            order = np.argsort(fields['stamp'], kind='stable')
            t = fields['stamp'][order] / 1e9
            if topic == topics.ODOM:
                names = {key: (key, unit) for key, unit in ODOM_FIELDS.items()}
            elif topic == topics.ACCEL:
                names = {key: (ACCEL_CHANNELS[key], ACCEL_UNITS[key]) for key in frames.ACCEL}
            else:
                names = {f'{joint}.{kind}': (f'{joint}.{kind}', JOINT_UNITS[kind])
                         for joint in decoder.joints for kind in JOINT_FIELDS}
            out[topic] = {f'{GROUP}.{name}': Series(t, np.asarray(fields[key], dtype=float)[order], unit)
                          for key, (name, unit) in names.items()}
    return out


def messages_of_run(channels: Mapping[str, Series], source, offset_ns: int = 0,
                    problems: list | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{topic: (stamps [ns], messages)} of the `run.*` channels of a recording: /sled/odom where
    every odometry field is there, /sled/accel where every acceleration is, /sled/slippers from
    the joints that have position, velocity and effort (in the file's order); a topic some of
    whose channels are missing is left out, and said in `problems`. ConfigError where a group's
    channels are not sampled together."""
    from ..telemetry.cdr import encode_fields
    run = {}  # by field; a channel's name without the group a format puts it in (HDF5 run_odom/run.x)
    for name, series in channels.items():
        base = name.rsplit('/', 1)[-1]
        if base.startswith(f'{GROUP}.'):
            run[base[len(GROUP) + 1:]] = series
    out = {}
    joints = list(dict.fromkeys(name.rsplit('.', 1)[0] for name in run if name.rsplit('.', 1)[-1] in JOINT_FIELDS
                                and '.' in name))
    joints = [j for j in joints if all(f'{j}.{kind}' in run for kind in JOINT_FIELDS)]
    wanted = {topics.ODOM: {key: key for key in ODOM_FIELDS}, topics.ACCEL: {key: ACCEL_CHANNELS[key] for key in frames.ACCEL},
              topics.SLIPPERS: {f'{j}.{kind}': f'{j}.{kind}' for j in joints for kind in JOINT_FIELDS}}
    half_joints = sorted({name.rsplit('.', 1)[0] for name in run if name.rsplit('.', 1)[-1] in JOINT_FIELDS}
                         - set(joints))
    if half_joints and problems is not None:
        problems.append(f'the run\'s {topics.SLIPPERS}: {", ".join(half_joints)} left out (not position, velocity and '
                        'effort all there)')
    for topic, fields in wanted.items():
        missing = [name for name in fields.values() if name not in run]
        if missing and len(missing) < len(fields) and problems is not None:
            problems.append(f'the run\'s {topic} not imported: no channel {GROUP}.{missing[0]}')
        if not fields or missing:
            continue
        first = run[next(iter(fields.values()))]
        for name in fields.values():
            if len(run[name].t) != len(first.t) or not np.array_equal(run[name].t, first.t):
                raise ConfigError(f'{source}: {GROUP}.{name}: not sampled with {GROUP}.{next(iter(fields.values()))} '
                                  f'(the channels of {topic} go together)')
        stamps = np.rint(first.t * 1e9).astype(np.int64) + offset_ns
        values = {'stamp': stamps, **{key: run[name].values for key, name in fields.items()}}
        out[topic] = (stamps, encode_fields(topic, values, joints))
    return out
