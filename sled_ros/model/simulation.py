"""A run of the sled: configuration, prescribed motion, rails, state, stepped in blocks.

    sim = Simulation(load_config('config/holloman_1961.yaml'), model='both', rate_hz=1000)
    block = sim.advance(100)       # samples x channels (dynamics.CHANNELS)
    sim.set_parameters({'slipper.play_inner': 1e-3, 'slipper.play_outer': 1e-3})
    rest = sim.run()                # to the end of the profile, or until it diverges

The simulator node, `sled run`, the sweeps and the benchmarks all drive this class.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from . import channels
from . import dynamics as dyn
from .parameters import resolve, spec_of, updated
from .profile import PHASE_NAMES, STOPPED, VelocityProfile
from .rail import RailProfile

MODELS = dict(zip(channels.MODELS, (dyn.LATERAL, dyn.VERTICAL, dyn.LATERAL | dyn.VERTICAL)))  # model -> its parts
RAIL_MARGIN = 5.0  # m of rail generated beyond the slippers' travel


class Status:
    RUNNING = 'running'
    FINISHED = 'finished'  # reached the end of the profile
    DIVERGED = 'diverged'  # stopped: a limit was passed or a value was not finite


@dataclass
class Block:
    """Consecutive samples: data[i, CH[name]], sample indices k0 .. k0 + len - 1."""
    k0: int
    data: np.ndarray

    def __len__(self):
        return len(self.data)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, dyn.CH[name]]


class Simulation:
    def __init__(self, cfg: Mapping[str, Any] | None = None, model: str = channels.DEFAULT_MODEL,
                 rate_hz: float = channels.DEFAULT_RATE_HZ, contact_blur: tuple[float, float] = (0.0, 0.0)):
        if model not in MODELS:
            raise ValueError(f'model must be one of {", ".join(MODELS)}, not {model!r}')
        if not (math.isfinite(rate_hz) and 0 < rate_hz <= channels.MAX_RATE_HZ):
            raise ValueError(f'rate_hz must be in (0, {channels.MAX_RATE_HZ:g}] Hz, not {rate_hz!r}')
        self.cfg = resolve(cfg)
        self.model = model
        self.rate_hz = float(rate_hz)
        # the identifier's model of rails it does not know: each slipper's force averaged over its
        # rail's offset, normal with these standard deviations (left, right) [m]; 0, 0: sharp
        self.contact_blur = tuple(float(s) for s in contact_blur)
        self.profile = VelocityProfile.from_config(self.cfg)
        reach = max(self.cfg['lateral.l_front'], self.cfg['lateral.l_rear'],
                    abs(self.cfg['vertical.a1'] - self.cfg['vertical.e1']),
                    abs(self.cfg['vertical.a2'] - self.cfg['vertical.e2'])) + RAIL_MARGIN
        self.rail = RailProfile.from_config(self.cfg, -reach, self.profile.length + reach)
        self.segs = np.vstack([self.profile.t, self.profile.x, self.profile.u,
                               np.append(self.profile.accel, 0.0),
                               np.append(self.profile.phases, STOPPED).astype(float)])
        self.rails = np.ascontiguousarray(np.vstack([self.rail.left, self.rail.right, self.rail.vertical]))
        self._pack()
        x0 = float(self.profile.at(0.0)[0])
        self.lateral_state, self.vertical_state = dyn.initial_state(
            self.cfg, float(self.rail.sample('vertical', x0 + self.p[dyn.P_VL1])),
            float(self.rail.sample('vertical', x0 - self.p[dyn.P_VL2])))
        self.k = 0  # index of the next sample
        self.counts = np.zeros(3, dtype=np.int64)  # located contact changes, accepted and rejected lateral steps
        # the lateral step controller: the next step to try, the peak |y|, |psi|, |ydot|, |psidot|
        self.control = np.concatenate(([self.cfg['integration.step']], np.abs(self.lateral_state)))
        self.n_samples = int(math.floor(self.profile.duration * self.rate_hz + 1e-9)) + 1
        self.status = Status.RUNNING
        self.reason = ''

    def _pack(self):
        """Derive what the kernels read from self.cfg (again after a live change)."""
        self.p = dyn.pack_parameters(self.cfg, MODELS[self.model], self.rails, self.rail.x0, self.rail.dx, self.segs,
                                     self.contact_blur)
        interval = 1.0 / self.rate_hz
        self.n_vsub = max(1, math.ceil(interval / self.cfg['integration.vertical_step'] - 1e-9))
        self.transition = dyn.vertical_transition(self.cfg, interval / self.n_vsub)
        self.state_space = dyn.vertical_state_space(self.cfg)

    @property
    def t(self) -> float:
        """Time of the next sample [s]."""
        return self.k / self.rate_hz

    @property
    def contact_changes(self) -> int:
        """Slipper contact changes located by the integrator so far."""
        return int(self.counts[0])

    @property
    def done(self) -> bool:
        return self.status != Status.RUNNING

    def stamp_ns(self, k) -> np.ndarray:
        """Stamps of samples k: t0 + k / rate_hz in integer nanoseconds (t0 = 0)."""
        return np.rint(np.asarray(k, dtype=np.float64) * (1e9 / self.rate_hz)).astype(np.int64)

    def phase_name(self, t: float | None = None) -> str:
        if self.status == Status.DIVERGED:
            return 'stopped'
        return PHASE_NAMES[int(self.profile.phase(self.t if t is None else t))]

    def advance(self, n: int | None = None, out: np.ndarray | None = None) -> Block:
        """The next n samples (all remaining if None); fewer at the end or on divergence.

        `out`: a zeroed (n, len(CHANNELS)) buffer to record into (the block is a view of it).
        """
        remaining = self.n_samples - self.k if self.status == Status.RUNNING else 0
        n = remaining if n is None else max(0, min(n, remaining))
        out = np.zeros((n, len(dyn.CHANNELS))) if out is None else out[:n]
        done, code = dyn.advance(self.lateral_state, self.vertical_state, self.k, n, self.rate_hz, self.n_vsub, self.p,
                                 self.segs, self.rails, self.transition, *self.state_space, out, self.counts, self.control)
        block = Block(self.k, out[:done])
        self.k += done
        if code != dyn.OK:
            self.status = Status.DIVERGED
            self.reason = self._divergence_reason(code)
        elif self.k >= self.n_samples:
            self.status = Status.FINISHED
        return block

    def run(self) -> Block:
        return self.advance(None)

    def run_channels(self, names: tuple[str, ...], chunk: int = 2048,
                     each_block: Callable[[Block], None] | None = None) -> dict[str, np.ndarray]:
        """Run to the end keeping only some channels: what a sweep needs, through a small
        reused buffer instead of the whole run's samples x channels; `each_block(block)` sees
        every block of `chunk` samples whole before the buffer is reused."""
        columns = [dyn.CH[name] for name in names]
        buffer = np.zeros((chunk, len(dyn.CHANNELS)))
        parts = []
        while not self.done:
            block = self.advance(chunk, buffer)
            parts.append(block.data[:, columns].copy())
            if each_block is not None:
                each_block(block)
            buffer[:len(block)] = 0.0
        data = np.concatenate(parts) if parts else np.zeros((0, len(columns)))
        return {name: data[:, i] for i, name in enumerate(names)}

    def _divergence_reason(self, code: int) -> str:
        lat, q, cfg, at = self.lateral_state, self.vertical_state, self.cfg, f'at t = {self.t:.4f} s'
        if code == dyn.NON_FINITE:
            return f'non-finite state {at}'
        checks = [('|psi|', lat[1], 'limits.max_angle', 'rad'), ('|theta|', q[1], 'limits.max_angle', 'rad'),
                  ('|y|', lat[0], 'limits.max_displacement', 'm'), ('|z|', q[0], 'limits.max_displacement', 'm'),
                  ('|z_w1|', q[2], 'limits.max_displacement', 'm'), ('|z_w2|', q[3], 'limits.max_displacement', 'm')]
        for label, value, limit, unit in checks:
            if abs(value) > cfg[limit]:
                return f'diverged {at}: {label} = {abs(value):.4g} {unit} > {limit} = {cfg[limit]:g} {unit}'
        return f'diverged {at}'

    def snapshot(self) -> tuple:
        """Everything that advance() changes, to return to later with restore()."""
        return (self.lateral_state.copy(), self.vertical_state.copy(), self.k, self.counts.copy(),
                self.control.copy(), self.status, self.reason)

    def restore(self, snapshot: tuple) -> None:
        lateral, vertical, self.k, counts, control, self.status, self.reason = snapshot
        self.lateral_state[:], self.vertical_state[:], self.counts[:], self.control[:] = lateral, vertical, counts, control

    def set_parameters(self, changes: Mapping[str, Any]) -> list[str]:
        """Apply parameter changes at the next integration step, the state carrying on.

        Returns the names that only take effect at the next run (profile, rail, initial
        state). Raises ValueError, changing nothing, if any value or the result is invalid.
        """
        candidate = updated(self.cfg, changes)
        deferred = [name for name in changes if not spec_of(name).live]
        for name in changes:
            if spec_of(name).live:
                self.cfg[name] = candidate[name]
        self._pack()
        return deferred
