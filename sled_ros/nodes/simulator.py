"""sled_simulator: integrates the models and streams the telemetry.

Publishes /sled/odom, /sled/accel, /sled/slippers and /clock at `rate_hz` of simulation time
(sample k stamped k / rate_hz), and /diagnostics. `time_scale` 1 paces the run by the wall
clock (every deadline from one anchor, so no drift accumulates), 0.125 at the 1961 analog
computer's pace, 0 as fast as the subscribers take the data: blocks of samples, each one
acknowledged by every reliable subscriber before the next is sent, so nothing is lost.

The configuration follows sled_params: the whole configuration from /sled/config (latched,
so it arrives at start and again after sled_params restarts) and each change from
/parameter_events. A change reaches the integrator before its next step, the state carrying
on (profile, rail and initial state apply at the next run). Without sled_params the
reference configuration is used, and the log says so.

Services: ~/start (begin, or resume after a stop), ~/stop (pause), ~/reset (end the run;
with autostart a new one begins at t = 0 with a new run id, else at the next ~/start).

At time_scale 0 a run that waits `stall_s` for an acknowledgement is reported as stalled
(the log, and ERROR on /diagnostics naming the topic and its subscriptions) until it moves.
Threads and locks follow the model at the top of sled_ros/nodes/spinner.py.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from std_srvs.srv import Trigger

from ..telemetry import cdr, diagnostics as diag, topics
from ..model import predictability
from ..model.parameters import ConfigError, defaults
from ..model.profile import STOPPED
from ..model.simulation import Simulation
from ..telemetry.qos import TOPIC_QOS
from ..telemetry.stream import Chunk, TelemetryStream
from . import config_follower, spinner, wiring
from .simulator_run import (IDLE, SIMULATOR_PARAMETERS, Lookahead, Outlet, Pace, RunProgress, run_settings_problem,
                            status_between_runs, warm_up)
from .flow_control import FlowControl, StartGate

WAIT_WARNING_S = 2.0  # a first sample shut out by the start gate this long is reported [s]


class SimulatorNode(wiring.SledNode):
    def __init__(self, **kwargs):
        super().__init__(topics.SIMULATOR, **kwargs)
        for name, default, kind, description, *limits in SIMULATOR_PARAMETERS:
            self.declare_parameter(name, default, wiring.simple_descriptor(kind, description, *limits))
        problem = run_settings_problem({name: self.get_parameter(name).value for name in ('rate_hz', 'time_scale', 'model')})
        if problem:
            raise ValueError(f'{topics.SIMULATOR}: {problem}')
        self.add_on_set_parameters_callback(self._check_own)

        self._cond = threading.Condition()  # guards everything below that the run loop reads
        self._cfg: dict[str, Any] = defaults()
        self.config_source = 'reference'  # or sled_params, once it has been heard
        self._pending: dict[str, Any] = {}  # configuration changes for the next step
        self._running = False
        self._closing = False
        self._parked = threading.Event()  # the run loop waits for a start (publishes nothing)
        # the current run: replaced under the lock, used by the run loop alone while it runs
        self._sim: Simulation | None = None
        self._stream: TelemetryStream | None = None
        self._ahead: Lookahead | None = None
        self.progress = IDLE  # for every other thread (the concurrency model of spinner.py)
        self._flow = FlowControl(self, lambda: self.get_parameter('stall_s').value)
        self._waited_since: float | None = None  # the gate shut a run's first sample out since then
        self._awaited_said = False  # the log said what autostart waits for
        self._pace = Pace()
        self._reanchor = True
        self._autostart = bool(self.get_parameter('autostart').value)
        # config_wait_s counts from when the node can first receive (its executor spins), not
        # from here: on a busy machine the warm-up below alone can outlast it
        self._wait_until = float('inf')
        self._run_source = ''  # config_source when the current run was made

        self._pubs = {t: wiring.publisher(self, t) for t in topics.SAMPLE_TOPICS}
        self._static = self._live_transforms()
        self._made = dict(self._pubs)  # the node's own publishers (wrap_publisher may stand in for one)
        self._station_publishers(self._cfg)
        # flow control at time_scale 0 waits on these (a best-effort writer is never acknowledged)
        self._reliable = [self._pubs[t] for t in topics.SAMPLE_TOPICS if TOPIC_QOS[t].reliable]
        # the first sample waits for the subscribers already running; at time_scale 0 for one at least
        self._gate = StartGate(lambda: [self._made[t] for t in self._made if TOPIC_QOS[t].reliable],
                               lambda: int(self.get_parameter('time_scale').value <= 0))
        self._diag = wiring.publisher(self, topics.DIAGNOSTICS)
        self._outlet = Outlet(self._pubs, self._diag, wiring.publisher(self, topics.FAULTS), self.get_logger(),
                              self.context.ok)  # (/sled/faults: their ground truth)
        self._follower = config_follower.ConfigFollower(self, self._on_config_change, self.get_parameter('params_node').value)
        self.create_service(Trigger, '~/start', self._srv_start)
        self.create_service(Trigger, '~/stop', self._srv_stop)
        self.create_service(Trigger, '~/reset', self._srv_reset)
        self.create_timer(1.0, self._idle_status)
        self._first_spin_timer = self.create_timer(0.0, self._first_spin)
        self._warmed_up = threading.Event()
        # the warm-up is the worker's first task, so that the node answers (SIGINT included) while
        # it lasts: a fraction of a second with the ahead-of-time build, a minute's compile without
        self._thread = threading.Thread(target=self._work, name='sled_simulator', daemon=True)
        self._thread.start()

    def _work(self) -> None:
        self._warm_up()
        self._warmed_up.set()
        self._loop()

    def _warm_up(self) -> None:
        """Load the integrator now, not at the first sample (simulator_run.warm_up)."""
        warm_up(self.get_logger())

    def _first_spin(self) -> None:
        """The executor spins: from now on sled_params can be heard, so config_wait_s starts."""
        self._first_spin_timer.cancel()
        with self._cond:
            self._wait_until = time.monotonic() + self.get_parameter('config_wait_s').value
            self._cond.notify_all()

    # ---- configuration -----------------------------------------------------------------
    def _check_own(self, parameters) -> SetParametersResult:
        new = {p.name: p.value for p in parameters}
        current = {name: self.get_parameter(name).value for name in ('rate_hz', 'time_scale', 'model')}
        reason = run_settings_problem({**current, **new})
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        if 'time_scale' in new:
            with self._cond:
                self._reanchor = True  # pace from the next sample at the new scale
        return SetParametersResult(successful=True)

    def _on_config_change(self, changes: dict) -> None:
        """sled_params spoke: keep its changes for the next step and the next run."""
        with self._cond:
            self._cfg.update(changes)
            self._pending.update(changes)
            self._station_publishers(self._cfg)
            self.config_source = topics.PARAMS
            self._cond.notify_all()
        self._publish_static(self._cfg)

    def _live_transforms(self):
        """/tf (each sample's, from the stream) and /tf_static, live, where this Python has
        tf2_msgs (a ROS install; it has no PyPI wheel): the /tf_static publisher, else None."""
        try:
            tf, static = (wiring.message_type(t) for t in (topics.TF, topics.TF_STATIC))
        except ImportError:
            return None
        self._pubs[topics.TF] = wiring.publisher(self, topics.TF, cls=tf)
        return wiring.publisher(self, topics.TF_STATIC, cls=static)

    def _publish_static(self, cfg) -> None:
        """/tf_static of a configuration (latched: the last one is what a late subscriber gets)."""
        if self._static is not None:
            self._static.publish(cdr.static_transforms(cfg))

    def _station_publishers(self, cfg) -> list[str]:
        """The /sled/imu topics of the configured stations, each with its publisher, made as
        soon as the configuration names it, so that subscribers can be there from the start
        (publishers of stations dropped later are kept: they cost nothing while silent)."""
        stations = topics.station_topics(cfg)
        for topic in stations:
            if topic not in self._pubs:
                self._pubs[topic] = self._made[topic] = wiring.publisher(self, topic)
        return stations

    def _subscribed(self) -> bool:
        """min_subscribers on /sled/slippers, min_station_subscribers on every station's topic
        (said once in the log, when either is asked for)."""
        wanted, stations = (self.get_parameter(name).value for name in ('min_subscribers', 'min_station_subscribers'))
        met = (self._made[topics.SLIPPERS].get_subscription_count() >= wanted
               and all(self._made[topics.imu_topic(name)].get_subscription_count() >= stations
                       for name in self._cfg['instruments.stations']))
        if (wanted or stations) and not self._awaited_said:
            self._awaited_said = True
            self.get_logger().info(f'autostart waits for {wanted} subscribers of {self._made[topics.SLIPPERS].topic_name} '
                                   f'and {stations} of each station\'s topic (min_subscribers, min_station_subscribers)')
        return met

    # ---- services ----------------------------------------------------------------------
    def _srv_start(self, request, response):
        with self._cond:
            response.success, response.message = self._start()
        return response

    def _srv_stop(self, request, response):
        with self._cond:
            response.success = self._running
            response.message = f'{self._stream.run_id} stopped at t = {self.position_s:.3f} s' if self._running else 'not running'
            self._running = False
            self._cond.notify_all()
        self._publish_status()
        return response

    def _srv_reset(self, request, response):
        """End the current run (its last status says `reset`, so a recorder closes its bag at
        once) and, with autostart, begin a new one at t = 0 (else at the next ~/start)."""
        with self._cond:
            sim, stream, progress = self._sim, self._stream, self.progress
            self._running = False
            self._sim = self._stream = self._ahead = None
            self.progress = IDLE
            if stream is not None:
                k = progress.next_k
                self._diag.publish(stream.status(int(sim.stamp_ns(k)), k, STOPPED, False, 'reset'))
            if self.get_parameter('autostart').value:
                response.success, started = self._start()
                response.message = f'reset: {started}'
            else:
                response.success, response.message = True, 'reset: ~/start begins a new run at t = 0'
            self._cond.notify_all()
        if not self._running:
            self._publish_status()
        return response

    def _autostarted(self) -> bool:
        """Start the run autostart waited for (the lock is held); a configuration that cannot run
        is reported (the log, ERROR on /diagnostics) and the node waits for ~/start."""
        started, message = self._start()
        if not started:
            self.get_logger().error(message)
            self._diag.publish(diag.diagnostic_array(0, [diag.status(
                self.status_name, diag.ERROR, message, {'run_id': '', 'state': 'idle', **self._node_values()})]))
        return started

    def _start(self) -> tuple[bool, str]:
        """Begin or resume a run (the lock is held)."""
        if self._running:
            return False, f'{self._stream.run_id} is already running'
        if self._sim is None or self.progress.done:
            try:
                self._new_run()
            except (ConfigError, ValueError) as exc:
                return False, f'cannot start: {exc}'
        self._running = self._reanchor = True
        self._cond.notify_all()
        return True, f'{self._stream.run_id} started at t = {self.position_s:.3f} s'

    def _new_run(self) -> None:
        run_id = topics.new_run_id()
        sim = Simulation(self._cfg, model=self.get_parameter('model').value, rate_hz=self.get_parameter('rate_hz').value)
        # the run's predictability, as configured at its start (live changes are not in it):
        # the run and its twin integrated here, before the first sample (bench/stream.py)
        chaos = predictability.as_values(predictability.predictability(sim.cfg, sim.model, sim.rate_hz))
        stream = TelemetryStream(sim, run_id, extra_values=lambda: {**self._node_values(), **chaos},  # checks the sensors
                                 status_name=self.status_name)
        self._sim, self._stream, self._ahead = sim, stream, Lookahead(stream)
        self._outlet.new_run()
        self._run_source = self.config_source
        self._publish_static(sim.cfg)
        published = (*topics.SAMPLE_TOPICS, *self._station_publishers(self._sim.cfg))
        self._reliable = [self._pubs[t] for t in published if TOPIC_QOS[t].reliable]
        self.progress = RunProgress(run_id, 0, self._sim.n_samples, self._sim.rate_hz, self._sim.status, False)
        self._pace.late_max_s = 0.0
        self._pending.clear()
        self.get_logger().info(f'{run_id}: model {self._sim.model}, {self._sim.rate_hz:g} Hz, {self._sim.n_samples} '
                               f'samples, time_scale {self.get_parameter("time_scale").value:g}, '
                               f'configuration from {self.config_source}')

    # what other threads read: one snapshot each, so a reset in between cannot tear them
    @property
    def finished(self) -> bool:
        """The current run has published its last sample (finished or diverged)."""
        return self.progress.done

    @property
    def run_duration_s(self) -> float:
        """Simulated length of the current run [s] (0 before the first start or after reset)."""
        progress = self.progress
        return progress.n_samples / progress.rate_hz

    @property
    def run_status(self) -> str:
        """running, finished or diverged of the current run; idle with none."""
        return self.progress.status

    def wrap_publisher(self, topic: str, wrap) -> None:
        """A test hook: publish `topic` through `wrap(publisher)` (an object with `publish`),
        to make a publisher fail or stall as a fault test needs."""
        self._pubs[topic] = wrap(self._pubs[topic])

    def wait_parked(self, timeout: float) -> bool:
        """Wait until the run loop has stopped publishing (after ~/stop, at the end of a run, or
        before the first start); True if it has within `timeout` [s]."""
        return self._parked.wait(timeout)

    @property
    def run_id(self) -> str:
        """The current run's id ('' with none)."""
        return self.progress.run_id

    @property
    def running(self) -> bool:
        """A run is going (started and not paused, stopped or reset)."""
        return self._running

    @property
    def samples_published(self) -> int:
        """Samples of the current run published so far."""
        return self.progress.next_k

    @property
    def run_config(self) -> dict:
        """The configuration the current run integrates now (a copy; {} with no run)."""
        sim = self._sim
        return dict(sim.cfg) if sim is not None else {}

    @property
    def position_s(self) -> float:
        """Simulation time of the next sample to publish [s]."""
        progress = self.progress
        return progress.next_k / progress.rate_hz

    # ---- the run loop, on its own thread --------------------------------------------------
    def _loop(self) -> None:
        while self.context.ok():
            with self._cond:
                while not self._running and not self._closing:
                    self._parked.set()
                    if self._autostart and self._subscribed():
                        if self.config_source == topics.PARAMS:
                            self._autostart = False
                            if self._autostarted():
                                break
                        elif time.monotonic() >= self._wait_until:
                            self._autostart = False
                            self.get_logger().warning(f'no {topics.PARAMS} within config_wait_s: running the reference '
                                                      'configuration (config/holloman_1961.yaml)')
                            if self._autostarted():
                                break
                    self._cond.wait(timeout=0.05)
                self._parked.clear()
                if self._closing:
                    return
                if self._sim is not None and self._ahead.next_k == 0 and self._run_source != self.config_source:
                    # sled_params spoke after the deadline but before the run's first sample:
                    # the run it configures, not the reference (profile and rails included)
                    try:
                        self._new_run()
                        self.get_logger().info(f'{topics.PARAMS} spoke before the first sample: the run takes its '
                                               'configuration')
                    except (ConfigError, ValueError) as exc:
                        self._run_source = self.config_source
                        self.get_logger().error(f'cannot run the configuration of {topics.PARAMS}: {exc}')
                if not self._gate_open():
                    self._cond.wait(timeout=0.01)
                    continue
                sim, stream, ahead = self._sim, self._stream, self._ahead
                scale = self.get_parameter('time_scale').value
                if self._pending:
                    changes, self._pending = self._pending, {}
                    ahead.rollback()
                    try:
                        sim.set_parameters(changes)
                    except ValueError as exc:
                        self.get_logger().error(f'refused a configuration change: {exc}')
                if self._reanchor or scale <= 0:
                    ahead.rollback()  # fast runs and new paces start from what was published
                if self._reanchor:
                    self._pace.anchor, self._reanchor = (time.monotonic(), ahead.next_k), False
            if scale > 0:
                self._pace.step(ahead, scale, self._outlet, self.get_logger())
            else:
                chunk = stream.next(self.get_parameter('block_samples').value)
                if self._outlet.publish(stream, chunk):  # then every reliable subscriber acknowledges it
                    self._wait_for_acknowledgements(stream, chunk)
            with self._cond:
                if sim is not self._sim:
                    continue  # reset meanwhile: that run is gone
                self.progress = RunProgress(stream.run_id, ahead.next_k, sim.n_samples, sim.rate_hz, sim.status,
                                            ahead.done)
                if ahead.done:
                    self._running = False
            if ahead.done:
                self._outlet.deliver_late(lambda: self._closing)
                self.get_logger().info(f'{stream.run_id}: {sim.status}' + (f': {sim.reason}' if sim.reason else ''))

    def _gate_open(self) -> bool:
        """The node's first sample waits at the start gate (flow_control.StartGate), and is
        paced from when it opens (the lock is held)."""
        if self._gate.opened_at is not None:
            return True
        now = time.monotonic()
        self._waited_since = self._waited_since or now
        if self._gate.open():
            self._reanchor = True
            self.get_logger().info(f'{self._stream.run_id}: first sample: {self._gate.said()}')
            return True
        if (now - self._waited_since > WAIT_WARNING_S and self.get_parameter('time_scale').value <= 0
                and not self._gate.matched):
            self.get_logger().warning('time_scale 0 and no subscriber of the telemetry: the run waits for one (it goes '
                                      'as fast as its subscribers take it); start a recorder, or set time_scale > 0',
                                      throttle_duration_sec=10.0)
        return False

    def _wait_for_acknowledgements(self, stream: TelemetryStream, chunk: Chunk) -> None:
        """Until every reliable subscriber has acknowledged the chunk, or the run is stopped;
        a stall is reported (flow_control.py) and, at least once a wall second, published as an
        ERROR on /diagnostics, until the run moves again."""
        self._flow.wait(self._reliable, lambda: not self._closing and self._running and self.context.ok(),
                        lambda reason: self._outlet.status_when_due(stream, chunk, reason), prefix=f'{stream.run_id}: ')

    @property
    def dropped(self) -> int:
        """Samples not published whole because publish() failed."""
        return self._outlet.dropped

    @property
    def stall(self) -> str:
        """Why the run makes no progress (empty while it does)."""
        return self._flow.stall

    # ---- status --------------------------------------------------------------------------
    def _node_values(self) -> dict:
        values = {'config_source': self.config_source, 'time_scale': self.get_parameter('time_scale').value,
                  'dropped': self.dropped, 'late_ms': round(self._pace.late_s * 1e3, 3),
                  'late_max_ms': round(self._pace.late_max_s * 1e3, 3)}
        scale, sim = self.get_parameter('time_scale').value, self._sim
        if scale > 0 and sim is not None:  # wall clock (epoch ns) at which sample 0 was due
            values['wall_start_ns'] = self._pace.wall_start_ns(sim.rate_hz * scale)
        return values

    def _idle_status(self) -> None:
        if not self._running:
            self._publish_status()

    def _publish_status(self) -> None:
        with self._cond:
            stream, running, progress = self._stream, self._running, self.progress
        self._diag.publish(status_between_runs(stream, progress, running, self.status_name, self.config_source))

    def close(self) -> None:
        """Stop the run loop; called before the node is destroyed."""
        with self._cond:
            self._closing = True
            self._running = False
            self._cond.notify_all()
        # a compile cannot be interrupted: the process does not wait for it (the thread is a daemon)
        self._thread.join(timeout=5.0 if self._warmed_up.is_set() else 0.5)


def main(args=None):
    return spinner.run([SimulatorNode], args)


if __name__ == '__main__':
    raise SystemExit(main())
