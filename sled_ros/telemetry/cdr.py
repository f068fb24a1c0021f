"""The telemetry as serialized CDR, without rclpy: templates built once, patched per sample.

Every telemetry message of one topic has the same layout (same frame ids, same joint names,
fixed-size arrays), so each topic has a template (template.py): a block of samples is
encoded by copying it and writing the columns at the fields' offsets. The same bytes are
published live (rclpy publishes raw bytes) and written to bags by `sled run`, so both are
identical. Also: the IMU codec, the orientation quaternion and `deserialize` for any
project topic.
"""

from __future__ import annotations

import struct
from typing import Mapping, Sequence

import numpy as np

from ..model import frames
from ..model.channels import JOINT_FIELDS, joints_for
from ..model.dynamics import CH
from ..model.instruments import EXACT_VARIANCE
from .topics import ACCEL, CLOCK, IMU_TYPE, ODOM, SLED_FRAME, SLIPPERS, TF, TF_TYPE, TOPIC_TYPES, TRACK_FRAME, imu_topic
from .template import Slots, Template
from .typestore import TYPESTORE, for_type

T = TYPESTORE.types


def _stamp(v: Slots):
    return T['builtin_interfaces/msg/Time'](sec=v.i32('sec'), nanosec=v.u32('nanosec'))


def _header(v: Slots, frame: str):
    return T['std_msgs/msg/Header'](stamp=_stamp(v), frame_id=frame)


def _vector(cls: str, v: Slots, names: tuple[str, str, str]):
    return T[cls](x=v.f64(names[0]), y=v.f64(names[1]), z=v.f64(names[2]))


def _odometry(v: Slots):
    point = T['geometry_msgs/msg/Point'](x=v.f64('x'), y=v.f64('y'), z=v.f64('z'))
    quat = T['geometry_msgs/msg/Quaternion'](x=v.f64('qx'), y=v.f64('qy'), z=v.f64('qz'), w=v.f64('qw'))
    twist = T['geometry_msgs/msg/Twist'](linear=_vector('geometry_msgs/msg/Vector3', v, frames.TWIST[:3]),
                                         angular=_vector('geometry_msgs/msg/Vector3', v, frames.TWIST[3:]))
    return T['nav_msgs/msg/Odometry'](
        header=_header(v, TRACK_FRAME), child_frame_id=SLED_FRAME,
        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=T['geometry_msgs/msg/Pose'](position=point, orientation=quat),
                                                        covariance=EXACT_COVARIANCE),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](twist=twist, covariance=EXACT_COVARIANCE))


# the odometry is the simulated truth: exact, which a covariance of zeros would not say to every
# consumer (robot_localization takes zeros as a mistake); the roll (no degree of freedom) too
EXACT_COVARIANCE = np.diag([EXACT_VARIANCE] * 6).ravel()


def _accel(v: Slots):
    accel = T['geometry_msgs/msg/Accel'](linear=_vector('geometry_msgs/msg/Vector3', v, frames.ACCEL[:3]),
                                         angular=_vector('geometry_msgs/msg/Vector3', v, frames.ACCEL[3:]))
    return T['geometry_msgs/msg/AccelStamped'](header=_header(v, SLED_FRAME), accel=accel)


def _joint_state(names: Sequence[str]):
    def build(v: Slots):
        columns = [np.array([v.f64(f'{joint}.{kind}') for joint in names]) for kind in JOINT_FIELDS]
        return T['sensor_msgs/msg/JointState'](header=_header(v, SLED_FRAME), name=list(names),
                                               position=columns[0], velocity=columns[1], effort=columns[2])
    return build


POSE = ('sec', 'nanosec', 'x', 'y', 'z', 'qx', 'qy', 'qz', 'qw')  # the fields /sled/odom and /tf share


def _tf(v: Slots):
    """/tf at a sample: the one transform track -> sled, the pose of /sled/odom."""
    translation = _vector('geometry_msgs/msg/Vector3', v, ('x', 'y', 'z'))
    rotation = T['geometry_msgs/msg/Quaternion'](x=v.f64('qx'), y=v.f64('qy'), z=v.f64('qz'), w=v.f64('qw'))
    transform = T['geometry_msgs/msg/TransformStamped'](
        header=_header(v, TRACK_FRAME), child_frame_id=SLED_FRAME,
        transform=T['geometry_msgs/msg/Transform'](translation=translation, rotation=rotation))
    return T[TF_TYPE](transforms=[transform])


def static_transforms(cfg: Mapping) -> bytes:
    """/tf_static of a configuration: sled -> each of its frames.fixed_frames, translation only,
    stamp 0 (a static transform holds at every time)."""
    stamp = T['builtin_interfaces/msg/Time'](sec=0, nanosec=0)
    identity = T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)
    transforms = [T['geometry_msgs/msg/TransformStamped'](
        header=T['std_msgs/msg/Header'](stamp=stamp, frame_id=SLED_FRAME), child_frame_id=child,
        transform=T['geometry_msgs/msg/Transform'](translation=T['geometry_msgs/msg/Vector3'](x=x, y=y, z=z),
                                                   rotation=identity))
        for child, (x, y, z) in frames.fixed_frames(cfg).items()]
    return bytes(for_type(TF_TYPE).serialize_cdr(T[TF_TYPE](transforms=transforms), TF_TYPE))


def _clock(v: Slots):
    return T['rosgraph_msgs/msg/Clock'](clock=_stamp(v))


def _diagonal(v: Slots, name: str) -> np.ndarray:
    """A 3 x 3 covariance (row-major) with a slot on each diagonal entry."""
    out = np.zeros(9)
    out[[0, 4, 8]] = [v.f64(f'{name}_{axis}') for axis in 'xyz']
    return out


def _imu(frame: str):
    """sensor_msgs/Imu of a station (REP-145): the orientation as on /sled/odom, but not an
    estimate of the sensor's (covariance[0] = -1); the gyros' body rates and the specific force,
    each with its sensor model's error variance on the diagonal (sample by sample: a bias walk
    grows)."""
    def build(v: Slots):
        quat = T['geometry_msgs/msg/Quaternion'](x=v.f64('qx'), y=v.f64('qy'), z=v.f64('qz'), w=v.f64('qw'))
        not_estimated = np.zeros(9)
        not_estimated[0] = -1.0
        return T[IMU_TYPE](header=_header(v, frame), orientation=quat, orientation_covariance=not_estimated,
                           angular_velocity=_vector('geometry_msgs/msg/Vector3', v, ('roll_rate', 'theta_rate', 'psi_rate')),
                           angular_velocity_covariance=_diagonal(v, 'gyro_var'),
                           linear_acceleration=_vector('geometry_msgs/msg/Vector3', v, ('ax', 'ay', 'az')),
                           linear_acceleration_covariance=_diagonal(v, 'accel_var'))
    return build


def decode_imu(raws: Sequence[bytes], station: str) -> dict[str, np.ndarray]:
    """stamp [ns] and ax, ay, az [m/s^2] (body axes) of a station's sensor_msgs/Imu messages:
    by the layout ImuEncoder writes when they have it, else one by one."""
    if station not in _imu_layouts:
        _imu_layouts[station] = ImuEncoder(station).template
    template = _imu_layouts[station]
    if len(raws) and one_size(raws, template.size):
        f = template.decode(raws)  # the covariance may differ: only the layout matters here
        return {'stamp': f['sec'].astype(np.int64) * 1_000_000_000 + f['nanosec'], 'ax': f['ax'], 'ay': f['ay'],
                'az': f['az']}
    decoded = [deserialize(bytes(r), IMU_TYPE) for r in raws]
    return {'stamp': np.array([d.header.stamp.sec * 1_000_000_000 + d.header.stamp.nanosec for d in decoded],
                              dtype=np.int64),
            **{key: np.array([getattr(d.linear_acceleration, key[1]) for d in decoded], dtype=float)
               for key in ('ax', 'ay', 'az')}}


_imu_layouts: dict[str, Template] = {}


class ImuEncoder:
    """Serializes a station's accelerometer output, sample by sample, as sensor_msgs/Imu."""

    def __init__(self, station: str):
        self.topic = imu_topic(station)
        self.template = Template(IMU_TYPE, _imu(station))

    def encode(self, accel: np.ndarray, rates: np.ndarray, data: np.ndarray, stamps_ns: np.ndarray,
               accel_var: np.ndarray, gyro_var: np.ndarray) -> np.ndarray:
        """(n, size) messages: accel (n, 3) specific force and rates (n, 3) body rates, both in
        body axes, with each sample's error variance (n,) of each; data: the samples' CHANNELS
        (for the orientation)."""
        return self._encode(stamps_ns, orientation(data[:, CH['psi']], data[:, CH['theta']]), rates, accel, accel_var,
                            gyro_var)

    def encode_measured(self, accel: np.ndarray, stamps_ns: np.ndarray) -> np.ndarray:
        """(n, size) messages of a measured accelerometer: specific force (n, 3) in body axes and
        nothing else known (REP-145: orientation and angular velocity covariance[0] -1; the
        acceleration's covariance 0, unknown)."""
        n = len(stamps_ns)
        zero = np.zeros(n)
        return self._encode(stamps_ns, (zero, zero, zero, np.ones(n)), np.zeros((n, 3)), accel, zero,
                            np.full(n, -1.0))

    def _encode(self, stamps_ns, quaternion, rates, accel, accel_var, gyro_var) -> np.ndarray:
        stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
        qx, qy, qz, qw = quaternion
        values = dict(sec=stamps_ns // 1_000_000_000, nanosec=stamps_ns % 1_000_000_000, qx=qx, qy=qy, qz=qz, qw=qw,
                      roll_rate=rates[:, 0], theta_rate=rates[:, 1], psi_rate=rates[:, 2],
                      ax=accel[:, 0], ay=accel[:, 1], az=accel[:, 2],
                      **{f'{name}_{axis}': var for name, var in (('accel_var', accel_var), ('gyro_var', gyro_var))
                         for axis in 'xyz'})
        return self.template.encode(values, len(stamps_ns))


def orientation(psi: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, ...]:
    """Quaternion (x, y, z, w) of yaw psi about z, then pitch theta about y, no roll."""
    cy, sy, cp, sp = np.cos(psi / 2), np.sin(psi / 2), np.cos(theta / 2), np.sin(theta / 2)
    return -sy * sp, cy * sp, sy * cp, cy * cp


class TelemetryEncoder:
    """Serializes blocks of simulation samples into the messages of SAMPLE_TOPICS."""

    def __init__(self, model: str):
        self.model = model
        self.joints = joints_for(model)
        self.templates = {
            ODOM: Template(TOPIC_TYPES[ODOM], _odometry),
            ACCEL: Template(TOPIC_TYPES[ACCEL], _accel),
            SLIPPERS: Template(TOPIC_TYPES[SLIPPERS], _joint_state(list(self.joints))),
            CLOCK: Template(TOPIC_TYPES[CLOCK], _clock),
            TF: Template(TF_TYPE, _tf),
        }

    def encode(self, data: np.ndarray, stamps_ns: np.ndarray) -> dict[str, np.ndarray]:
        """Per topic an (n, size) uint8 array of serialized messages for n samples.

        data: samples x dynamics.CHANNELS; stamps_ns: the stamp of each sample."""
        n = len(data)
        col = {name: data[:, i] for name, i in CH.items()}
        stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
        time = {'sec': stamps_ns // 1_000_000_000, 'nanosec': stamps_ns % 1_000_000_000}
        qx, qy, qz, qw = orientation(col['psi'], col['theta'])
        body = frames.body_motion(col)  # the twist in the child frame (REP-103; docs/interface.md)
        odom = dict(time, x=col['x'], y=col['y'], z=col['z'], qx=qx, qy=qy, qz=qz, qw=qw,
                    **{key: body[key] for key in frames.TWIST})
        accel = dict(time, **{key: body[key] for key in frames.ACCEL})
        slippers = dict(time)
        for joint, channels in self.joints.items():
            for kind, channel in zip(JOINT_FIELDS, channels):
                slippers[f'{joint}.{kind}'] = col[channel]
        pose = {key: odom[key] for key in POSE}
        return {ODOM: self.templates[ODOM].encode(odom, n), ACCEL: self.templates[ACCEL].encode(accel, n),
                SLIPPERS: self.templates[SLIPPERS].encode(slippers, n), CLOCK: self.templates[CLOCK].encode(time, n),
                TF: self.templates[TF].encode(pose, n)}


def encode_fields(topic: str, fields: Mapping[str, np.ndarray], joints: Sequence[str] = ()) -> np.ndarray:
    """/sled/odom, /sled/accel or /sled/slippers messages ((n, size) uint8) from the fields
    TelemetryDecoder.decode gives back ('stamp' [ns]; the odometry's psi and theta for its
    orientation; `joints` the slippers' names in order): the decoder's inverse."""
    stamps = np.asarray(fields['stamp'], dtype=np.int64)
    values = {**fields, 'sec': stamps // 1_000_000_000, 'nanosec': stamps % 1_000_000_000}
    if topic == ODOM:
        values['qx'], values['qy'], values['qz'], values['qw'] = orientation(fields['psi'], fields['theta'])
        template = Template(TOPIC_TYPES[ODOM], _odometry)
    elif topic == ACCEL:
        template = Template(TOPIC_TYPES[ACCEL], _accel)
    else:
        template = Template(TOPIC_TYPES[SLIPPERS], _joint_state(list(joints)))
    return template.encode(values, len(stamps))


def clock_of_odometry(raw: bytes) -> bytes:
    """The /clock message of a /sled/odom sample: its stamp. A serialized Odometry begins with the
    CDR header and its header's stamp (sec, nanosec), which is the whole of a serialized Clock."""
    return bytes(raw[:12])


class TransformsOfOdometry:
    """/tf messages made from /sled/odom messages (the pose is the transform track -> sled), for a
    recorder or a view that has the odometry and not /tf (no tf2_msgs in this Python)."""

    def __init__(self):
        self.odom, self.tf = Template(TOPIC_TYPES[ODOM], _odometry), Template(TF_TYPE, _tf)
        # (offset in /tf, offset in /sled/odom, length) of each pose field: the bytes are copied
        self._copies = [(self.tf.fields[k][0], self.odom.fields[k][0], np.dtype(self.tf.fields[k][1]).itemsize)
                        for k in POSE]

    def __call__(self, raw: bytes) -> bytes:
        if self.odom.matches(raw):
            out = bytearray(self.tf.data.tobytes())
            for to, source, size in self._copies:
                out[to:to + size] = raw[source:source + size]
            return bytes(out)
        msg = deserialize(bytes(raw), ODOM)  # another publisher's layout
        p, o, stamp = msg.pose.pose.position, msg.pose.pose.orientation, msg.header.stamp
        values = dict(zip(POSE, (stamp.sec, stamp.nanosec, p.x, p.y, p.z, o.x, o.y, o.z, o.w)))
        return self.tf.encode({k: np.array([v]) for k, v in values.items()}, 1)[0].tobytes()


def yaw_pitch(qx, qy, qz, qw) -> tuple[np.ndarray, np.ndarray]:
    """Yaw psi and pitch theta [rad] of quaternions (z-y-x Euler angles)."""
    psi = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy**2 + qz**2))
    theta = np.arcsin(np.clip(2 * (qw * qy - qz * qx), -1.0, 1.0))
    return psi, theta


class TelemetryDecoder:
    """Serialized telemetry back into arrays: the inverse of TelemetryEncoder, for messages
    from the simulator or a bag. Messages of another layout (another publisher) are
    deserialized one by one.

    decode(topic, raws) -> {'stamp': int64 ns, ...}: /sled/odom gives x, y, z, psi, theta and
    the twist as sent (frames.TWIST: vx, vy, vz, wx, wy, wz); /sled/accel frames.ACCEL (ax, ay,
    az, alpha_x, alpha_y, alpha_z); /sled/slippers '<joint>.position|velocity|effort'. Which
    axes the twist and acceleration are in depends on the recording (`frames.track_channels`
    and `recorded_axes` turn them into the model's track-axis channels).
    """

    def __init__(self):
        self.templates = {ODOM: Template(TOPIC_TYPES[ODOM], _odometry), ACCEL: Template(TOPIC_TYPES[ACCEL], _accel),
                          CLOCK: Template(TOPIC_TYPES[CLOCK], _clock)}
        self.joints: list[str] | None = None

    def decode(self, topic: str, raws: Sequence[bytes]) -> dict[str, np.ndarray]:
        if not len(raws):
            return {'stamp': np.zeros(0, np.int64)}
        if topic == SLIPPERS and SLIPPERS not in self.templates:
            self.joints = list(deserialize(bytes(raws[0]), SLIPPERS).name)
            self.templates[SLIPPERS] = Template(TOPIC_TYPES[SLIPPERS], _joint_state(self.joints))
        template = self.templates[topic]
        if one_size(raws, template.size) and template.matches(raws[0]) and template.matches(raws[-1]):
            fields = template.decode(raws)
        else:
            fields = self._slow(topic, raws)
        out = {'stamp': fields.pop('sec').astype(np.int64) * 1_000_000_000 + fields.pop('nanosec').astype(np.int64)}
        if topic == ODOM:
            out['psi'], out['theta'] = yaw_pitch(fields.pop('qx'), fields.pop('qy'), fields.pop('qz'), fields.pop('qw'))
        out.update(fields)
        return out

    def _slow(self, topic: str, raws: Sequence[bytes]) -> dict[str, np.ndarray]:
        """Field by field, through rosbags, for messages not of our own layout."""
        names = [name for name, _ in self.templates[topic].fields.items()]
        rows = {name: [] for name in names}
        for raw in raws:
            msg = deserialize(bytes(raw), topic)
            stamp = msg.clock if topic == CLOCK else msg.header.stamp
            values = {'sec': stamp.sec, 'nanosec': stamp.nanosec}
            if topic == ODOM:
                p, o, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
                values.update(x=p.x, y=p.y, z=p.z, qx=o.x, qy=o.y, qz=o.z, qw=o.w,
                              **dict(zip(frames.TWIST, (tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x,
                                                        tw.angular.y, tw.angular.z))))
            elif topic == ACCEL:
                lin, ang = msg.accel.linear, msg.accel.angular
                values.update(zip(frames.ACCEL, (lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)))
            elif topic == SLIPPERS:
                for kind in JOINT_FIELDS:
                    data = dict(zip(msg.name, getattr(msg, kind)))
                    values.update({f'{joint}.{kind}': data.get(joint, np.nan) for joint in self.joints})
            for name in names:
                rows[name].append(values[name])
        return {name: np.array(v) for name, v in rows.items()}


def recorded_axes(fields: Mapping[str, np.ndarray], body: bool) -> dict[str, np.ndarray]:
    """The track-axis channels (frames.TRACK_RATES and TRACK_ACCELS) of decoded /sled/odom and
    /sled/accel fields, aligned by stamp: from the body-axis twist and acceleration (`body`,
    today's messages, REP-103), or as sent by a recording made before them (the twist and
    acceleration in track axes, the angular parts the Euler angles' rates and accelerations):
    its simulator statuses lack topics.FRAMES_KEY."""
    if body:
        return frames.track_channels(fields)
    track = dict(zip(frames.TRACK_RATES, ('vx', 'vy', 'vz', 'wy', 'wz')))
    track.update(zip(frames.TRACK_ACCELS, ('ax', 'ay', 'az', 'alpha_y', 'alpha_z')))
    return {name: fields[key] for name, key in track.items() if key in fields}


def one_size(raws: Sequence[bytes] | np.ndarray, size: int) -> bool:
    """Whether every message of `raws` (bytes, or rows of an array) is `size` bytes long."""
    return raws.shape[1] == size if isinstance(raws, np.ndarray) else set(map(len, raws)) == {size}


def header_stamp(raw: bytes) -> int:
    """The first stamp of a serialized message [ns]: its header's (or a /clock message's), which
    follows the 4-byte CDR encapsulation header in every sample topic's type."""
    sec, nanosec = struct.unpack_from('<iI', raw, 4)
    return sec * 1_000_000_000 + nanosec


def header_stamps(raws: Sequence[bytes] | np.ndarray) -> np.ndarray:
    """header_stamp of each message (bytes, or rows of a uint8 array) [ns]."""
    if isinstance(raws, np.ndarray):
        sec = raws[:, 4:8].copy().view('<i4')[:, 0].astype(np.int64)
        return sec * 1_000_000_000 + raws[:, 8:12].copy().view('<u4')[:, 0]
    return np.array([header_stamp(raw) for raw in raws], dtype=np.int64)


def stamp_ns(stamp) -> int:
    """A builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def deserialize(raw: bytes, topic_or_type: str):
    """A message of a project topic (or of a 'pkg/msg/Type'), deserialized by rosbags."""
    msgtype = TOPIC_TYPES.get(topic_or_type, topic_or_type)
    return for_type(msgtype).deserialize_cdr(raw, msgtype)
