"""A fixed-layout message type as a template: a message serialized once by rosbags with a
distinct sentinel in every numeric field, the byte offset of each field read from it, then
columns of values written at those offsets (and read back). No rclpy; the layouts are cdr.py's."""

from __future__ import annotations

from typing import Callable, Mapping, Sequence

import numpy as np

from .typestore import serialized


class Slots:
    """Hands out unique sentinel values while a template message is built."""

    def __init__(self):
        self.names: list[tuple[str, str]] = []  # (slot name, numpy dtype)

    def f64(self, name: str) -> float:
        self.names.append((name, '<f8'))
        return float(np.array([0x7FE0DEAD00000000 + len(self.names)], dtype='<u8').view('<f8')[0])

    def i32(self, name: str) -> int:
        self.names.append((name, '<i4'))
        return 0x5A5A0000 + len(self.names)

    def u32(self, name: str) -> int:
        self.names.append((name, '<u4'))
        return 0x5A5A0000 + len(self.names)


class Template:
    """A fixed-layout message type: encode columns of values into serialized messages, and
    decode them back."""

    def __init__(self, msgtype: str, build: Callable[[Slots], object]):
        self.msgtype = msgtype
        slots = Slots()
        msg = build(slots)
        self.data = np.frombuffer(serialized(msg, msgtype), dtype=np.uint8).copy()
        raw = self.data.tobytes()
        self.fields: dict[str, tuple[int, str]] = {}
        probe = Slots()
        for name, dtype in slots.names:
            value = getattr(probe, {'<f8': 'f64', '<i4': 'i32', '<u4': 'u32'}[dtype])(name)
            pattern = np.array([value], dtype=dtype).tobytes()
            offset = raw.find(pattern)
            if offset < 0 or raw.find(pattern, offset + 1) >= 0:
                raise RuntimeError(f'{msgtype}: cannot locate field {name}')  # layout assumption broken
            self.fields[name] = (offset, dtype)
        for name, (offset, dtype) in self.fields.items():  # the template itself holds zeros
            self.data[offset:offset + np.dtype(dtype).itemsize] = 0

    @property
    def size(self) -> int:
        return len(self.data)

    def encode(self, values: Mapping[str, np.ndarray], n: int) -> np.ndarray:
        """n serialized messages as an (n, size) uint8 array; values: field -> array of n
        (fields not given keep the template's zeros)."""
        out = np.tile(self.data, (n, 1))
        for names, dtype, start, stop in self._runs(tuple(name for name in self.fields if name in values)):
            columns = np.empty((n, len(names)), dtype=dtype)
            for i, name in enumerate(names):
                columns[:, i] = values[name]
            out[:, start:stop] = columns.view(np.uint8)
        return out

    def _runs(self, names: tuple[str, ...]):
        """The fields as runs of neighbours of one dtype: (names, dtype, first byte, end), so
        that a block is written with one slice a run, not a scatter a byte (cached for each
        set of names)."""
        cache = self.__dict__.setdefault('_run_cache', {})
        if names not in cache:
            runs: list[tuple[list, str, int, int]] = []
            for name in sorted(names, key=lambda n: self.fields[n][0]):
                offset, dtype = self.fields[name]
                if runs and runs[-1][1] == dtype and runs[-1][3] == offset:
                    runs[-1][0].append(name)
                    runs[-1] = (runs[-1][0], dtype, runs[-1][2], offset + np.dtype(dtype).itemsize)
                else:
                    runs.append(([name], dtype, offset, offset + np.dtype(dtype).itemsize))
            cache[names] = runs
        return cache[names]

    def matches(self, raw: bytes | memoryview | np.ndarray) -> bool:
        """True if `raw` (bytes, or a uint8 row of Bag.arrays) has this template's layout (same
        length and same fixed bytes)."""
        view = memoryview(raw)
        return len(view) == self.size and all(view[a:b] == want for a, b, want in self._fixed_spans())

    def _fixed_spans(self) -> list[tuple[int, int, bytes]]:
        """(start, end, bytes) of each run of the bytes no field sets (a message's own header
        and lengths): compared as slices, a message a microsecond."""
        if not hasattr(self, '_spans'):
            fixed = np.ones(self.size, bool)
            for offset, dtype in self.fields.values():
                fixed[offset:offset + np.dtype(dtype).itemsize] = False
            edges = np.flatnonzero(np.diff(np.concatenate([[0], fixed.astype(np.int8), [0]])))
            data = self.data.tobytes()
            self._spans = [(int(a), int(b), data[a:b]) for a, b in zip(edges[::2], edges[1::2])]
        return self._spans

    def decode(self, messages: Sequence[bytes] | np.ndarray) -> dict[str, np.ndarray]:
        """Field arrays from messages of this layout (check with `matches` first): bytes, or an
        (n, size) uint8 array (Bag.arrays)."""
        if isinstance(messages, np.ndarray):
            buf = messages
        else:
            buf = np.frombuffer(b''.join(messages), dtype=np.uint8).reshape(len(messages), self.size)
        return {name: buf[:, offset:offset + np.dtype(dtype).itemsize].copy().view(dtype).ravel()
                for name, (offset, dtype) in self.fields.items()}
