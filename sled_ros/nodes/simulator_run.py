"""A simulator run on its way out: the node's parameters and their check, the warm-up, the
progress other threads read, the look-ahead and the pace of paced runs, and the outlet that
publishes a chunk (late delivery included).
Imports the telemetry and the model, no rclpy (the node hands in its publishers)."""

from __future__ import annotations

import time
from typing import NamedTuple

from ..model.channels import DEFAULT_MODEL, DEFAULT_RATE_HZ, MAX_RATE_HZ
from ..model.dynamics import built_ahead_of_time
from ..model.simulation import MODELS, Simulation
from ..model.profile import STOPPED
from ..telemetry import diagnostics as diag, topics
from ..telemetry.faults import Latency
from ..telemetry.stream import Chunk, TelemetryStream

# Paced runs publish each sample at its time: past this many samples per wall second this
# machine's simulator no longer keeps up (bench/stream.py: 20 % of a core at 1000 /s), and
# rather than fall behind it refuses. time_scale 0 has no such limit (flow control).
MAX_PACED_SAMPLES_PER_S = 4000.0
LOOKAHEAD = 20  # samples computed ahead of their publication in paced runs
CATCH_UP = 1000  # samples published at once when a paced run has fallen behind
LATE_WARNING_S = 0.1  # a paced sample published this late is reported
STATUS_PERIOD_S = 1.0  # /diagnostics at least this often during a run [s of wall time]


# the node's own parameters: name, default, type, description, then low and high, or the choices
SIMULATOR_PARAMETERS = (
    ('rate_hz', DEFAULT_RATE_HZ, float, 'samples per simulated second [Hz] (next run)', 0.0, MAX_RATE_HZ),
    ('time_scale', 1.0, float, 'simulated seconds per wall second: 1 real time, 0.125 the analog computer, 0 as fast '
     'as subscribers take it', 0.0, 1000.0),
    ('model', DEFAULT_MODEL, str, 'lateral, vertical or both (next run)', None, None, tuple(MODELS)),
    ('autostart', True, bool, 'start a run once the configuration is known'),
    ('params_node', topics.PARAMS, str, 'the node whose parameters configure the sled (at start-up)', None, None, (),
     True),
    ('config_wait_s', 2.0, float, 'wait for sled_params this long before using the reference configuration [s]',
     0.0, 60.0),
    ('block_samples', 250, int, 'samples per acknowledged block at time_scale 0', 1, 1000),
    ('min_subscribers', 0, int, 'autostart waits until /sled/slippers has this many subscribers (so that they miss '
     'nothing)', 0, 100),
    ('min_station_subscribers', 0, int, "autostart waits until every station's /sled/imu topic has this many "
     'subscribers', 0, 100),
    ('stall_s', 10.0, float, 'at time_scale 0, a run that waits this long for an acknowledgement is reported as '
     'stalled (ERROR) [s]', 0.1, 3600.0),
)


def warm_up(logger) -> None:
    """Load the compiled integrator now (a fraction of a second), not at the first sample, and
    say so when it is the long warm-up (numba compiling)."""
    start = time.monotonic()
    compiling = not built_ahead_of_time()
    if compiling:
        logger.warning('compiling the integrator (no ahead-of-time build of this version here; '
                       '`ros2 run sled_ros warmup` makes one): about a minute, runs start after it')
    TelemetryStream(Simulation({'profile.hold_s': 0.01, 'profile.u_max': 100.0, 'profile.u0': 100.0}), 'warm-up').next()
    if compiling:
        logger.info(f'integrator compiled in {time.monotonic() - start:.1f} s')


class RunProgress(NamedTuple):
    """Where the current run stands, for other threads: replaced whole, never changed."""
    run_id: str = ''
    next_k: int = 0  # the next sample to publish
    n_samples: int = 0
    rate_hz: float = 1.0
    status: str = 'idle'  # running, finished or diverged; idle with no run
    done: bool = False  # the last sample is published


IDLE = RunProgress()


def run_settings_problem(settings: dict) -> str | None:
    """Why rate_hz, time_scale and model cannot run together (None when they can)."""
    rate, scale, model = settings['rate_hz'], settings['time_scale'], settings['model']
    if model not in MODELS:
        return f'model must be one of {", ".join(MODELS)}, not {model!r}'
    if rate != rate or scale != scale:
        return 'rate_hz and time_scale must be numbers, not NaN'
    if not 0 < rate <= MAX_RATE_HZ:
        return f'rate_hz must be in (0, {MAX_RATE_HZ:g}] Hz'
    if scale > 0 and rate * scale > MAX_PACED_SAMPLES_PER_S:
        return (f'rate_hz x time_scale = {rate * scale:g} samples per wall second is more than this simulator '
                f'sustains ({MAX_PACED_SAMPLES_PER_S:g}); use time_scale 0 to run as fast as the subscribers take it')
    return None


class Lookahead:
    """Samples of a paced run computed a few at a time, ahead of being published: integrating
    and serializing twenty samples costs little more than one. A configuration change rolls
    the run back to the first sample not yet published, so that the change still takes
    effect at the very next integration step."""

    def __init__(self, stream: TelemetryStream, size: int = LOOKAHEAD):
        self.stream, self.size = stream, size
        self._chunk: Chunk | None = None
        self._used = 0
        self._snapshot = None

    @property
    def next_k(self) -> int:
        """Index of the next sample to publish."""
        return self.stream.sim.k - (len(self._chunk) - self._used if self._chunk is not None else 0)

    @property
    def done(self) -> bool:
        return self.stream.sim.done and (self._chunk is None or self._used == len(self._chunk))

    def take(self, n: int) -> Chunk:
        if self._chunk is None or self._used == len(self._chunk):
            self._snapshot = self.stream.snapshot()
            self._chunk, self._used = self.stream.next(max(n, self.size)), 0
        part = self._chunk.part(self._used, self._used + n)
        self._used += len(part)
        return part

    def rollback(self) -> None:
        """Forget the samples not yet published; the run continues from the next one."""
        if self._chunk is not None and self._used < len(self._chunk):
            self.stream.restore(self._snapshot)
            if self._used:
                self.stream.next(self._used)  # the same samples again, already published
        self._chunk = None


def chunk_status(stream: TelemetryStream, chunk: Chunk, problem: str = '') -> bytes:
    """/diagnostics at the chunk's last sample."""
    i, data = len(chunk) - 1, chunk.samples
    return stream.status(int(chunk.stamps[i]), data.k0 + i, int(data['phase'][i]),
                         bool(data['small_angle'][i] > 0), problem=problem)


class Outlet:
    """A run's messages onto their publishers (`pubs`, shared with the node): the late ones
    (faults.latency.*) held to their delivery time, the fault events and statuses on theirs."""

    def __init__(self, pubs: dict, diag, faults, logger, ok):
        self.pubs, self._diag, self._faults, self._logger, self._ok = pubs, diag, faults, logger, ok
        self.dropped = 0  # samples not published whole because publish() failed
        self.status_wall = 0.0  # monotonic time of the last /diagnostics during a run
        self._late: Latency | None = None
        self._late_key = None

    def new_run(self) -> None:
        """A reset drops what was held: _latency makes it anew."""
        self._late, self._late_key = None, None

    def publish(self, stream: TelemetryStream, chunk: Chunk) -> bool:
        """Every message of the chunk, sample by sample; False when publishing failed (the samples
        not out are counted in `dropped`). /diagnostics comes at least once a wall second (a
        run's own statuses come once a simulated second, 8 s apart at the analog pace), so that
        a recorder that missed the first status, or started late, soon learns the run id."""
        # (/tf only where tf2_msgs is installed: _live_transforms)
        pubs = [(self.pubs[topic], rows, chunk.kept.get(topic), topic) for topic, rows in chunk.messages.items()
                if topic in self.pubs]
        late = self._latency(stream)
        i = 0
        try:
            if late.topics:  # some topics delivered late (faults.latency.*)
                now = time.monotonic()
                for i in range(len(chunk.samples)):
                    for pub, rows, keep, topic in pubs:
                        if (keep is None or keep[i]) and not late.hold(topic, (pub, rows[i].tobytes()), now):
                            pub.publish(rows[i].tobytes())
                for pub, raw in late.due(time.monotonic()):
                    pub.publish(raw)
            else:
                for i in range(len(chunk.samples)):
                    for pub, rows, keep, _ in pubs:
                        if keep is None or keep[i]:  # (a dropout's sample is not sent)
                            pub.publish(rows[i].tobytes())
            for topic, _, raw in chunk.events:
                (self._faults if topic == topics.FAULTS else self._diag).publish(raw)
            if chunk.events:
                self.status_wall = time.monotonic()
            elif len(chunk):
                self.status_when_due(stream, chunk)
        except Exception as exc:  # noqa: BLE001 - rclpy's RCLError; anything at shutdown
            if self._ok():
                self.dropped += len(chunk) - i  # this sample and the rest of the chunk are not (all) out
                self._logger.warning(f'publishing failed, {len(chunk) - i} samples lost: {exc}',
                                     throttle_duration_sec=1.0)
            return False
        return True

    def status_when_due(self, stream: TelemetryStream, chunk: Chunk, problem: str = '') -> None:
        """/diagnostics at the chunk's last sample, if none went out for STATUS_PERIOD_S."""
        now = time.monotonic()
        if now - self.status_wall >= STATUS_PERIOD_S:
            self._diag.publish(chunk_status(stream, chunk, problem))
            self.status_wall = now

    def _latency(self, stream: TelemetryStream) -> Latency:
        """The run's late delivery (faults.latency.*), anew when the stream planned its faults
        anew (a faults.* parameter changed)."""
        if self._late is None or stream.fault_key != self._late_key:
            held, self._late = self._late, Latency(stream.sim.cfg, stream.sim.cfg['instruments.stations'])
            self._late_key = stream.fault_key
            for pub, raw in held.due(float('inf')) if held is not None else ():  # what was held goes out now
                pub.publish(raw)
        return self._late

    def deliver_late(self, closing) -> None:
        """At the run's end: what is still held, each at its delivery time."""
        while not closing() and self._late is not None and self._late.next_due is not None:
            time.sleep(max(0.0, min(0.05, self._late.next_due - time.monotonic())))
            for pub, raw in self._late.due(time.monotonic()):
                pub.publish(raw)


class Pace:
    """The wall clock of a paced run: every deadline from one anchor, so that no drift
    accumulates, and how late the samples went out."""

    def __init__(self):
        self.anchor = (0.0, 0)  # (monotonic wall time [s], sample) where pacing was anchored
        self.late_s = 0.0  # how long after its due time the last paced sample was published
        self.late_max_s = 0.0  # the most any paced sample of the run was late

    def step(self, ahead: Lookahead, scale: float, outlet: Outlet, logger) -> None:
        """Publish every sample that is due, then sleep until the next one is."""
        wall0, k0 = self.anchor
        period = 1.0 / (ahead.stream.sim.rate_hz * scale)
        due = int((time.monotonic() - wall0) / period) + k0 + 1 - ahead.next_k
        if due > 0:
            outlet.publish(ahead.stream, ahead.take(min(due, CATCH_UP)))
            self.late_s = time.monotonic() - (wall0 + (ahead.next_k - 1 - k0) * period)  # after its due time
            self.late_max_s = max(self.late_max_s, self.late_s)
            if self.late_s > LATE_WARNING_S:
                logger.warning(f'{1e3 * self.late_s:.0f} ms behind the pace (a busy machine?); it catches up '
                               'when it can; lower time_scale or rate_hz if this persists', throttle_duration_sec=5.0)
        wait = wall0 + (ahead.next_k - k0) * period - time.monotonic()
        if wait > 0 and not ahead.done:
            time.sleep(wait)

    def wall_start_ns(self, samples_per_s: float) -> int:
        """The wall clock (epoch ns) at which sample 0 was due."""
        wall0, k0 = self.anchor
        return int((time.time() - (time.monotonic() - wall0) - k0 / samples_per_s) * 1e9)


def status_between_runs(stream: TelemetryStream | None, progress: RunProgress, running: bool, status_name: str,
                        config_source: str) -> bytes:
    """/diagnostics of a node whose run is not publishing: idle with no run, else paused,
    finished or diverged (running at a start)."""
    if stream is None:
        values = {'run_id': '', 'phase': 'stopped', 'state': 'idle', 'config_source': config_source}
        return diag.diagnostic_array(0, [diag.status(status_name, diag.OK, 'idle: no run', values)])
    sim, k = stream.sim, progress.next_k
    state = 'running' if running else ('paused' if not progress.done else progress.status)
    phase = STOPPED if not running else int(sim.profile.phase(k / sim.rate_hz))
    return stream.status(int(sim.stamp_ns(k)), k, phase, False, state)
