"""Diagnostics and plain messages as serialized CDR: status levels, diagnostic arrays, strings.

/diagnostics, /sled/analysis and /sled/config are rare messages, serialized by rosbags
directly (no templates).
"""

from __future__ import annotations

from typing import Mapping, Sequence

from .cdr import TYPESTORE, T


def _time(ns: int):
    return T['builtin_interfaces/msg/Time'](sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


OK, WARN, ERROR, STALE = 0, 1, 2, 3  # diagnostic_msgs/DiagnosticStatus levels


def status(name: str, level: int, message: str, values: Mapping[str, object], hardware_id: str = 'sled'):
    kv = [T['diagnostic_msgs/msg/KeyValue'](key=str(k), value=_format(v)) for k, v in values.items()]
    return T['diagnostic_msgs/msg/DiagnosticStatus'](level=level, name=name, message=message,
                                                     hardware_id=hardware_id, values=kv)


def _format(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def diagnostic_array(stamp: int, statuses: Sequence) -> bytes:
    """A serialized diagnostic_msgs/DiagnosticArray."""
    msg = T['diagnostic_msgs/msg/DiagnosticArray'](header=T['std_msgs/msg/Header'](stamp=_time(stamp), frame_id=''),
                                                   status=list(statuses))
    return bytes(TYPESTORE.serialize_cdr(msg, 'diagnostic_msgs/msg/DiagnosticArray'))


def string_message(text: str) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(T['std_msgs/msg/String'](data=text), 'std_msgs/msg/String'))

