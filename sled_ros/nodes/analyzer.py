"""sled_analyzer: frequencies of the streamed telemetry, and those the linear models predict.

Over sliding windows (`window_s` long, every `hop_s` of simulation time, by the samples'
stamps) it publishes on /sled/analysis one DiagnosticStatus per channel (front_beam,
rear_beam, front_left, ..., yaw, pitch, front_vertical, rear_vertical) with dominant_hz,
rms, peak, window_s and stamp; one named lateral_linear with n1_hz, n2_hz, nu1_per_s,
nu2_per_s and stable at the current speed and thrust surplus; one named vertical_modes with
f1_hz .. f4_hz; one per accelerometer station, imu_<station>, with peak_ and rms_ along,
lateral and vertical [m/s^2]; and, once the simulator's status has given it, one named
predictability with lyapunov_per_s, horizon_s, run_duration_s and predictability_method
(WARN past the horizon: from there the run is one draw of a spread). It follows sled_params
like the simulator does.

With `identify`, each run's station records are kept whole, and when the simulator's status
says the run finished, sled_ros.identify fits the slipper plays and stiffnesses to them (the
run's configuration as the nominal one), on a thread of its own; the result goes out on
/sled/identification (latched), one status per parameter (value, ci95_low, ci95_high,
nominal, unit) and one named `identification` (run_id, nrmse, seconds, evaluations, warnings).
"""

from __future__ import annotations

import collections
import threading

import numpy as np
from rcl_interfaces.msg import SetParametersResult

from ..telemetry import cdr, diagnostics as diag, topics
from ..analysis.linear import lateral_analysis
from ..analysis.modal import vertical_modes
from ..analysis.spectrum import channel_stats
from ..analysis.summary import ANALYSED, TRANSIENT_S, sample_rate
from ..model import predictability
from ..model.profile import thrust_surplus
from . import config_follower, spinner, wiring

STREAMS = (topics.SLIPPERS, topics.ODOM, topics.ACCEL)


class AnalyzerNode(wiring.SledNode):
    def __init__(self, **kwargs):
        super().__init__(topics.ANALYZER, **kwargs)
        d = wiring.simple_descriptor
        self.declare_parameter('window_s', 2.0, d(float, 'length of the analysed window [s of simulation time]', 0.05, 60.0))
        self.declare_parameter('hop_s', 0.5, d(float, 'interval between analyses [s of simulation time]', 0.01, 60.0))
        self.declare_parameter('params_node', topics.PARAMS, d(str, 'the node whose parameters configure the sled '
                                                            '(at start-up)', read_only=True))
        self.declare_parameter('identify', False, d(bool, 'identify the play and stiffness of each finished run '
                                                    'from its station topics, on /sled/identification', read_only=True))
        self.add_on_set_parameters_callback(self._check_own)
        self._lock = threading.Lock()  # the analysis state, between the worker and the config callbacks
        self._inbox: dict[str, collections.deque] = {}  # topic -> serialized messages, appended by the executor
        self._data: dict[str, dict[str, np.ndarray]] = {}  # topic -> recent samples
        self._decoder = cdr.TelemetryDecoder()
        self._body_frames = True  # /sled/odom's twist and /sled/accel in body axes, as today's simulator sends them
        self._next_hop: int | None = None  # stamp [ns] of the next analysis
        self._run_start: int | None = None
        self.published = 0
        self._pub = wiring.publisher(self, topics.ANALYSIS)
        self._follower = config_follower.ConfigFollower(self, self._on_config_change, self.get_parameter('params_node').value)
        self._modes_msg = self._vertical_status()
        for topic in STREAMS:
            self._take(topic)
        self._stations: dict[str, str] = {}  # /sled/imu topic -> station name
        self._follow_stations()
        self.identification: dict | None = None  # the last run's, as `sled identify --json` prints it
        self._records: dict[str, list] = {}  # station -> the run's decoded samples, kept whole with `identify`
        self._identified: set[str] = set()  # run ids whose identification has begun
        self._predictability = None  # the current run's, from the simulator's status
        if self.get_parameter('identify').value:
            self._id_pub = wiring.publisher(self, topics.IDENTIFICATION)
        wiring.subscription(self, topics.DIAGNOSTICS, self._on_status)
        # The analysis runs on a thread of its own: the executor only keeps the bytes, so
        # the stream is taken at full speed while windows are analysed (in one process with
        # the simulator at time_scale 0, a slow callback would throttle the whole run).
        self._closing = threading.Event()
        self._worker = threading.Thread(target=self._work, name='sled_analyzer', daemon=True)
        self._worker.start()

    def _take(self, topic: str) -> None:
        """Subscribe to a telemetry topic: its serialized messages go to the inbox."""
        self._inbox[topic] = inbox = collections.deque()
        wiring.subscription(self, topic, lambda raw: inbox.append(raw), raw=True)  # rclpy reads its signature

    def _follow_stations(self) -> None:
        """Subscribe to each configured station's /sled/imu topic (on the executor thread)."""
        for topic in topics.station_topics(self.config):
            if topic not in self._inbox:
                self._stations[topic] = topics.station_of(topic)
                self._take(topic)

    def _check_own(self, parameters) -> SetParametersResult:
        for p in parameters:
            if p.name in ('window_s', 'hop_s') and not (p.value == p.value and p.value > 0):
                return SetParametersResult(successful=False, reason=f'{p.name} must be a positive number')
        return SetParametersResult(successful=True)

    def _work(self) -> None:
        while not self._closing.wait(0.05):
            try:
                self._process()
            except Exception as exc:  # noqa: BLE001 - keep analysing what comes next
                self.get_logger().error(f'analysis failed: {exc!r}', throttle_duration_sec=5.0)

    def close(self) -> None:
        self._closing.set()
        self._worker.join(timeout=5.0)

    def _on_config_change(self, changes: dict) -> None:
        with self._lock:
            self._modes_msg = self._vertical_status()
        self._follow_stations()

    @property
    def config(self) -> dict:
        return self._follower.config

    def _process(self) -> None:
        """Decode what arrived and publish an analysis for every hop it completes."""
        with self._lock:
            for topic, inbox in list(self._inbox.items()):
                raws = [inbox.popleft() for _ in range(len(inbox))]
                if raws:
                    fields = (cdr.decode_imu(raws, self._stations[topic]) if topic in self._stations
                              else self._decoder.decode(topic, raws))
                    self._append(topic, fields)
                    if topic in self._stations and self.get_parameter('identify').value:
                        self._keep(self._stations[topic], fields)
            window = int(self.get_parameter('window_s').value * 1e9)
            hop = int(self.get_parameter('hop_s').value * 1e9)
            slippers = self._data.get(topics.SLIPPERS)
            if slippers is None or not len(slippers['stamp']):
                return
            newest = int(slippers['stamp'][-1])
            if self._next_hop is None:
                self._next_hop = int(slippers['stamp'][0]) + window
            while self._next_hop <= newest:
                self._analyse(self._next_hop, window)
                self._next_hop += hop
            self._trim(newest - window - hop)

    def _append(self, topic: str, fields: dict[str, np.ndarray]) -> None:
        old = self._data.get(topic)
        if old is not None and len(old['stamp']) and len(fields['stamp']) and fields['stamp'][0] < old['stamp'][-1]:
            old = None  # the stamps went back: a new run; start the windows afresh
            self._data.clear()
            self._next_hop = None
        self._data[topic] = fields if old is None else {k: np.concatenate((old[k], fields[k])) for k in fields}

    def _trim(self, before: int) -> None:
        for topic, fields in self._data.items():
            keep = fields['stamp'] > before
            if not keep.all():
                self._data[topic] = {k: v[keep] for k, v in fields.items()}

    def _window(self, topic: str, end: int, length: int) -> dict[str, np.ndarray] | None:
        fields = self._data.get(topic)
        if fields is None:
            return None
        sel = (fields['stamp'] > end - length) & (fields['stamp'] <= end)
        return {k: v[sel] for k, v in fields.items()} if sel.sum() >= 4 else None

    def _analyse(self, end: int, window: int) -> None:
        statuses = []
        parts = {topic: self._window(topic, end, window) for topic in STREAMS}
        if parts[topics.SLIPPERS] is None:
            return
        sources, settled = {}, {}  # each field, and the mask of its samples after the start-up transient
        for topic in (topics.ACCEL, topics.ODOM, topics.SLIPPERS):  # the slippers' stamps last
            if parts[topic] is not None:
                sources.update(parts[topic])
                after = parts[topic]['stamp'] >= TRANSIENT_S * 1e9
                settled.update({key: after for key in parts[topic]})
        rate = sample_rate(sources['stamp'] / 1e9)
        for channel, key in ANALYSED.items():
            signal = sources.get(key)
            if signal is None:
                continue
            stats = channel_stats(signal, rate, settled[key])
            statuses.append(diag.status(channel, diag.OK, f'{window / 1e9:g} s window', {
                'dominant_hz': stats['dominant_hz'], 'rms': stats['rms'], 'peak': stats['peak'],
                'window_s': window / 1e9, 'stamp': end / 1e9}))
        for topic, name in list(self._stations.items()):  # a copy: the executor thread adds stations
            part = self._window(topic, end, window)
            if part is not None:
                statuses.append(self._station_status(name, part, end, window))
        statuses.append(self._lateral_status(sources, end))
        statuses.append(self._modes_msg)
        chaos = self._predictability
        if chaos is not None:
            beyond = end / 1e9 > chaos.horizon_s
            statuses.append(diag.status('predictability', diag.WARN if beyond else diag.OK,
                                        'beyond the horizon: one draw of a spread' if beyond else 'within the horizon',
                                        {**predictability.as_values(chaos), 'stamp': end / 1e9}))
        self._pub.publish(diag.diagnostic_array(end, statuses))
        self.published += 1

    # ---- identification of each finished run -------------------------------------------------
    def _keep(self, station: str, fields: dict) -> None:
        """A station's samples, kept whole for the run's identification (the lock is held)."""
        parts = self._records.setdefault(station, [])
        if parts and len(fields['stamp']) and fields['stamp'][0] < parts[-1]['stamp'][-1]:
            parts.clear()  # the stamps went back: a new run
        parts.append(fields)

    def _on_status(self, msg) -> None:
        """The simulator's status: its run's predictability; with `identify`, a finished run is
        identified (once), on a thread of its own."""
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            run_id = values.get('run_id', '')
            if status.name != self.peer_status(topics.SIMULATOR):
                continue
            if run_id:  # a run's status says which axes its twist is in (a played old bag's: track axes)
                self._body_frames = values.get(topics.FRAMES_KEY) == topics.FRAMES_BODY
            self._predictability = predictability.from_values(values) or self._predictability
            if (not self.get_parameter('identify').value or values.get('state') != 'finished'
                    or run_id in self._identified):
                continue
            self._identified.add(run_id)
            threading.Thread(target=self._identify_run, args=(run_id,), name='sled_identify', daemon=True).start()

    def _identify_run(self, run_id: str) -> None:
        from ..identify import identify
        self._closing.wait(1.0)  # the run's last samples, still on their way
        self._process()
        with self._lock:
            records = {station: (np.concatenate([p['stamp'] for p in parts]) / 1e9,
                                 np.column_stack([np.concatenate([p[k] for p in parts]) for k in ('ax', 'ay', 'az')]))
                       for station, parts in self._records.items() if parts}
            cfg = dict(self.config)
        try:
            # the simulator's rails are the ones its configuration generates: known, as a survey
            result = identify(records, cfg, rail_from_seed=True).as_dict()
        except Exception as exc:  # noqa: BLE001 - ConfigError (too little of the run), a pool that died
            self.get_logger().error(f'{run_id}: cannot identify the run: {exc}')
            result = {'parameters': {}, 'fit': {}, 'warnings': [f'cannot identify the run: {exc}']}
        result['run_id'] = run_id
        self.identification = result
        if self.context.ok():
            self._id_pub.publish(identification_array(result))
            self.get_logger().info(f'{run_id}: identified ({len(result["parameters"])} parameters)')

    @staticmethod
    def _station_status(name: str, part: dict, end: int, window: int):
        values = {'window_s': window / 1e9, 'stamp': end / 1e9}
        for axis, key in (('along', 'ax'), ('lateral', 'ay'), ('vertical', 'az')):
            signal = part[key]
            values[f'peak_{axis}'] = float(np.abs(signal).max())
            values[f'rms_{axis}'] = float(np.sqrt(np.mean(signal**2)))
        return diag.status(f'imu_{name}', diag.OK, f'station {name}, {window / 1e9:g} s window', values)

    def _lateral_status(self, sources: dict, end: int):
        cfg = self.config
        last = {key: value[-1:] for key, value in sources.items()}  # the window's last sample, in track axes
        track = cdr.recorded_axes(last, self._body_frames) if 'psi' in last and 'theta' in last else {}
        speed = float(track['u'][0]) if 'u' in track else cfg['profile.u0']
        accel = float(track['accel'][0]) if 'accel' in track else 0.0
        thrust = thrust_surplus(cfg, speed, accel)
        result = lateral_analysis(cfg, speed, thrust)
        modes = [m for m in result.modes if m.frequency_hz > 0] + [None, None]
        values = {'n1_hz': modes[0].frequency_hz if modes[0] else float('nan'),
                  'n2_hz': modes[1].frequency_hz if modes[1] else float('nan'),
                  'nu1_per_s': modes[0].damping_per_s if modes[0] else float('nan'),
                  'nu2_per_s': modes[1].damping_per_s if modes[1] else float('nan'),
                  'stable': result.stable, 'speed': speed, 'thrust': thrust, 'stamp': end / 1e9}
        level = diag.OK if result.stable else diag.WARN
        text = 'stable' if result.stable else f'unstable: {result.reason}'
        return diag.status('lateral_linear', level, text, values)

    def _vertical_status(self):
        modes = vertical_modes(self.config)
        return diag.status('vertical_modes', diag.OK, 'natural frequencies',
                           {f'f{i}_hz': m.frequency_hz for i, m in enumerate(modes, 1)})


def identification_array(result: dict) -> bytes:
    """/sled/identification: one status per parameter and one for the fit, as /sled/analysis."""
    warned = ' '.join(result['warnings'])
    statuses = [diag.status(name, diag.WARN if name in warned else diag.OK,
                            'identified' + (' (see the warnings)' if name in warned else ''),
                            {'value': p['value'], 'ci95_low': p['ci95'][0], 'ci95_high': p['ci95'][1],
                             'nominal': p['nominal'], 'unit': p['unit']})
                for name, p in [*result['parameters'].items(), *result.get('derived', {}).items()]]
    fit = result['fit']
    explains = fit.get('explains', True)
    statuses.append(diag.status('identification', diag.ERROR if not explains else diag.WARN if result['warnings'] else diag.OK,
                                ('the fit does not explain the record: no estimates' if not explains else
                                 '; '.join(result['warnings']) or 'fitted'),
                                {'run_id': result['run_id'], 'nrmse': fit.get('nrmse', float('nan')),
                                 'seconds': fit.get('seconds', float('nan')), 'evaluations': fit.get('evaluations', 0)}))
    return diag.diagnostic_array(0, statuses)


def main(args=None):
    return spinner.run([AnalyzerNode], args)


if __name__ == '__main__':
    raise SystemExit(main())
