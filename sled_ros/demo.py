"""`sled demo`, the main job: every node in one process, on this machine's loopback, on a
domain id of its own; the reference run (as fast as it goes, or in real time), recorded to a
bag, analysed, plotted."""

from __future__ import annotations

import json
import sys
import time

from . import ros_env
from .outputs import json_safe
from .progress import Progress


START_GRACE_S = 20.0  # beyond config_wait_s, for the nodes to find each other and start [s]
CLOSE_WAIT_S = 30.0  # after the run, for the recorder to close its bag [s]
FOXGLOVE_WAIT_S = 30.0  # with --foxglove, for a client to connect before the run starts [s]
IDENTIFY_WAIT_S = 600.0  # with --identify, for the analyzer's identification of the run [s]
ENSEMBLE_RUNS = 64  # the small ensemble the run's peaks are set beside (on every core, once the nodes are gone)


def watch(sim, recorder, start_wait_s: float) -> str:
    """Show the run's progress until its bag is closed; '' then, else why it cannot go on
    (a stall the simulator reports, a run that never starts, a bag that is never closed, a
    recorder that stopped on an error), so that the demo never waits forever."""
    line = Progress()
    began = time.monotonic()
    ended: float | None = None
    try:
        while not (sim.finished and recorder.closed):
            now = time.monotonic()
            if not sim.context.ok():
                return 'interrupted'
            if sim.stall:
                return sim.stall
            if recorder.error:
                return f'recording stopped: {recorder.error}'
            if sim.finished:
                ended = ended or now
                if now - ended > CLOSE_WAIT_S:
                    return f'the run ended but the recorder did not close its bag within {CLOSE_WAIT_S:g} s'
                line.show(f'  run {sim.run_status}; closing the bag', final=True)
            elif sim.run_duration_s:
                line.show(f'  run {sim.position_s:6.2f} / {sim.run_duration_s:.2f} s simulated')
            elif now - began > start_wait_s:
                return f'the run did not start within {start_wait_s:g} s (the nodes did not find each other)'
            time.sleep(0.2)
        return ''
    finally:
        line.end()


def wait_identification(analyzer) -> str:
    """Wait for the analyzer's identification of the run; '' then, else why not."""
    line = Progress()
    began = time.monotonic()
    try:
        while analyzer.identification is None:
            if not analyzer.context.ok():
                return 'interrupted'
            if time.monotonic() - began > IDENTIFY_WAIT_S:
                return f'the analyzer did not identify the run within {IDENTIFY_WAIT_S:g} s'
            line.show(f'  identifying the run from its stations, {time.monotonic() - began:.0f} s')
            time.sleep(0.5)
        return ''
    finally:
        line.end()


def format_identification(result: dict) -> str:
    """The identification as `sled identify` prints it, shorter."""
    lines = [f'identification of the run from its stations (/sled/identification, {result["fit"].get("seconds", 0):.1f} s):']
    for name, p in [*result['parameters'].items(), *result.get('derived', {}).items()]:
        lines.append(f'  {name:<26} {p["value"]:.5g} {p["unit"]} (95 % {p["ci95"][0]:.5g} to {p["ci95"][1]:.5g}; '
                     f'nominal {p["nominal"]:.5g})')
    lines += [f'  warning: {w}' for w in result['warnings']]
    return '\n'.join(lines)


def run_demo(config: str, real_time: bool = False, root: str = 'bags', json_out: bool = False,
             foxglove_port: int | None = None, identify: bool = False) -> int:
    """foxglove_port: also serve the run to the Foxglove app (0: a free port); the run then goes
    in real time, and starts once a client subscribes (or after FOXGLOVE_WAIT_S). identify: the
    analyzer identifies the run's plays and stiffnesses from its stations (/sled/identification),
    shown at the end."""
    ros_env.keep_dds_local()
    ros_env.use_project_dds_profile()
    real_time = real_time or foxglove_port is not None  # at time_scale 0 the 27-s run is over in 2 s: nothing to watch
    say = (lambda *a, **k: print(*a, **k, file=sys.stderr)) if json_out else print
    with ros_env.DomainLease() as domain:
        say(f'sled demo: {config}, {"real time" if real_time else "as fast as it goes"}; DDS on loopback, '
            f'domain {domain}')
        ran = _run_nodes(domain, config, root, _simulator_parameters(config, real_time), foxglove_port, identify, say)
    if ran is None:  # no viewer on that port
        return 2
    if ran.interrupted is not None:
        kept = ran.recorder.closed if ran.recorder else []
        if kept:
            print(f'sled demo: the run so far is in {kept[-1]}, marked as interrupted (sled bag info, sled analyze '
                  'read it)', file=sys.stderr)
        raise ran.interrupted
    if ran.failure:
        print(f'error: {ran.failure}', file=sys.stderr)
        return 1
    if not ran.recorder.closed:
        print('error: nothing was recorded', file=sys.stderr)
        return 1
    return _report(ran, identify, json_out)


def _simulator_parameters(config: str, real_time: bool) -> dict:
    """The simulator's parameters: the file's `sled_simulator` section, at real time or as fast
    as it goes, waiting for the recorder and the analyzer on /sled/slippers and every station's
    /sled/imu topic (not for a viewer, which takes only the topics its client watches)."""
    from .model.parameter_files import read_parameter_file
    from .model.parameters import ConfigError
    try:
        simulator = read_parameter_file(config, 'sled_simulator')
    except ConfigError:
        simulator = {}
    simulator.update(time_scale=1.0 if real_time else 0.0, min_subscribers=2, min_station_subscribers=2,
                     config_wait_s=10.0)
    return {k: v for k, v in simulator.items() if k != 'use_sim_time'}


class _Ran:
    """What the nodes left: the recorder, analyzer and simulator, why the run could not go on
    ('' if it could), and a Ctrl-C or SIGTERM that stopped it (None)."""
    recorder = analyzer = sim = interrupted = None
    failure = ''


def _run_nodes(domain: int, config: str, root: str, simulator: dict, foxglove_port: int | None, identify: bool,
               say) -> _Ran | None:
    """The demo's nodes in this process until the bag is closed (and the identification is in);
    every node closed and destroyed, whatever stopped them. None: the viewer's port is taken."""
    import rclpy
    from rclpy.context import Context
    from rclpy.logging import LoggingSeverity
    from rclpy.parameter import Parameter

    from .nodes.analyzer import AnalyzerNode
    from .nodes.foxglove import FoxgloveNode
    from .nodes.params import ParamsNode
    from .nodes.recorder import RecorderNode
    from .nodes.simulator import SimulatorNode
    from .nodes.spinner import Spinner
    from .telemetry import topics

    context = Context()
    rclpy.init(context=context, domain_id=domain)
    for name in (topics.PARAMS, topics.RECORDER, topics.ANALYZER, topics.SIMULATOR, topics.FOXGLOVE):
        # the summary at the end says what matters; warnings and errors still show
        rclpy.logging.get_logger(name).set_level(LoggingSeverity.WARN)
    nodes, ran, spinner = [], _Ran(), None

    def start(cls, **params):
        node = cls(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        nodes.append(node)
        return node
    try:
        start(ParamsNode, config_file=config)
        ran.recorder = start(RecorderNode, root=root)
        ran.analyzer = start(AnalyzerNode, identify=identify)
        spinner = Spinner(context, nodes).start()
        if foxglove_port is not None:
            try:
                viewer = start(FoxgloveNode, port=foxglove_port)
            except RuntimeError as exc:  # the port is taken, say: no demo without its viewer
                print(f'error: {exc}', file=sys.stderr)
                return None
            spinner.add(viewer)
            say(f'  Foxglove: {viewer.url} (in the Foxglove app: Open connection, Foxglove WebSocket; layout '
                f"{ros_env.config_file('foxglove_layout.json')}); the run starts when a client "
                f'subscribes, or in {FOXGLOVE_WAIT_S:g} s', flush=True)
            deadline = time.monotonic() + FOXGLOVE_WAIT_S
            while not viewer.client_subscriptions and time.monotonic() < deadline and context.ok():
                time.sleep(0.1)
        ran.sim = start(SimulatorNode, **simulator)
        spinner.add(ran.sim)
        ran.failure = watch(ran.sim, ran.recorder, start_wait_s=simulator['config_wait_s'] + START_GRACE_S)
        if identify and not ran.failure:
            ran.failure = wait_identification(ran.analyzer)
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM: said once the nodes have closed the bag
        ran.interrupted = exc
    finally:
        for node in reversed(nodes):
            if hasattr(node, 'close'):
                node.close()
        if spinner is not None:
            spinner.shutdown()
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()
    return ran


def _report(ran: _Ran, identify: bool, json_out: bool) -> int:
    """The recorded run analysed beside a small ensemble, plotted and printed; 0 if the run
    finished and the bag holds every sample."""
    from . import api
    from .analysis.recorded import read_gaps
    from .analysis.report import format_report
    from .bag import Bag, add_custom_data
    from .telemetry import topics
    from .telemetry.completeness import verdict

    bag = ran.recorder.closed[-1]
    gaps, _ = read_gaps(Bag(bag))
    whole, missing = verdict(gaps), sum(entry['missing'] for entry in gaps.values())
    print(f'  {ENSEMBLE_RUNS} perturbed runs of the configuration to set it beside (sled ensemble)', file=sys.stderr)
    report = api.analyze(bag, bag.with_suffix('.png'), ensemble=ENSEMBLE_RUNS)  # (on every core: the nodes are gone)
    add_custom_data(bag, {topics.ENSEMBLE_KEY: json.dumps(json_safe(report['ensemble']))})
    if identify:
        report['identification'] = ran.analyzer.identification
    if json_out:
        print(json.dumps(json_safe(report), default=float))
    else:
        print(format_report(report))
        if identify:
            print(format_identification(ran.analyzer.identification))
        print(f'bag:  {bag}')
        print(f'plot: {report["plot"]}')
    if missing:
        print(f'error: {bag}: {whole}', file=sys.stderr)
    return 0 if ran.sim.run_status == 'finished' and not missing else 1
