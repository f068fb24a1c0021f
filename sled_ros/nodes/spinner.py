"""The executor thread of every node (`Spinner`) and the body of every executable (`run`).

The concurrency model of the node layer (every node follows it)
--------------------------------------------------------------
Threads.
- The executor thread (`Spinner`) runs every ROS callback of every node in the process, one at
  a time: subscriptions, services, timers, parameter callbacks. Callbacks are short: a
  subscription only hands the message's bytes to its node.
- A node with long work has one worker thread of its own: the simulator's run loop
  (integrates and publishes), the recorder's writer (writes bags), the analyzer's worker
  (analyses windows). Only the worker touches its work state.
- The caller's thread (main, a test, `sled demo`) creates the nodes, starts and stops the
  Spinner and reads the nodes' progress.

Handing work over.
- Executor to worker: a `collections.deque` per node; the executor thread appends, the
  worker pops, under the node's lock, so that a service (on the executor thread) that takes
  the same lock sees every message either still queued or already handled, never in between.
- Worker to ROS: `publish()` from the worker (rclpy publishers are thread-safe). A worker
  never calls into the executor and never waits for it, except the simulator's flow control,
  which polls (below).
- Worker to callers: plain attributes holding immutable values (`SimulatorNode.progress`, a
  tuple replaced whole), so a reader on another thread never sees half an update.

Locks. `SimulatorNode`'s condition guards run control (running, closing, pending configuration,
which run is current); `RecorderNode`'s lock the bag and the routing state; `AnalyzerNode`'s lock
the analysis state; the `Spinner`'s lock the executor thread's start and stop. No lock is held
while waiting for anything but its own Condition, and no code takes two of them.

Shutdown order. `close()` of every node, newest first (its worker finishes: the recorder
writes what it holds and closes its bag), then `Spinner.shutdown()` (the executor thread
ends), then `destroy_node()`, then the context.

Lost wake-ups. rclpy's EventsExecutor wakes a subscription once for each message the
middleware counted and takes exactly that many; a wake-up can be lost (a callback that raises
forfeits the rest of its batch, and a message arriving while the subscription is being
registered is not counted), and the messages behind it would wait for the next one. So the
Spinner drains: each time the executor has been idle for DRAIN_PERIOD_S it takes, on its own
thread, whatever every subscription still holds.

Flow control at time_scale 0 is DDS reliability itself: the simulator publishes a block and
waits until every reliable reader has acknowledged it. A reader acknowledges a sample when it
enters the reader's history, not when the executor takes it, so the history of a slow
subscriber fills to its resource limit and then refuses samples; DDS repairs refused samples
once there is room, but only on the transport path, never on Fast DDS's intraprocess path,
which the project's profile therefore turns off (sled_ros/dds/fastdds.xml; docs/flow-control.md). Should a
run still make no progress, the simulator's stall detector says which topic and which
subscriptions it waits for.
"""

from __future__ import annotations

import gc
import os
import signal
import sys
import threading
import traceback
from typing import Callable, Sequence

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from .. import ros_env

DRAIN_PERIOD_S = 0.1  # the executor idle this long: take what every subscription still holds
JOIN_TIMEOUT_S = 10.0  # a callback that blocks the executor thread longer than this is reported


class Spinner:
    """An executor spinning nodes on a thread of its own.

    rclpy's EventsExecutor takes a fast stream whole (docs/flow-control.md); its spin() does not return on
    shutdown here, so it is driven by spin_until_future_complete with a timeout, and between
    two calls every subscription is drained (the module's "Lost wake-ups"). Each spin has a
    stop Future of its own, made by start() before the thread exists, so a pause() right after
    a start() always reaches it. Nodes are added and removed while the thread is paused.
    """

    def __init__(self, context, nodes: Sequence[Node] = ()):
        self.context = context
        self.executor = EventsExecutor(context=context)
        for node in nodes:
            self.executor.add_node(node)
        self._lock = threading.RLock()  # start, pause, add and remove, from any thread
        self._thread: threading.Thread | None = None
        self._stop: Future | None = None
        self.drained = 0  # messages the drain took (each one a wake-up the executor lost)

    def _spin(self, stop: Future) -> None:
        while not stop.done() and self.context.ok():
            try:
                # spin_once takes one message per wake-up and leaves the rest of a burst
                # queued; this takes the queue as it fills
                self.executor.spin_until_future_complete(stop, timeout_sec=DRAIN_PERIOD_S)
                self.drain()
            except ExternalShutdownException:
                return
            except Exception:  # noqa: BLE001 - a failing callback must not stop every node
                if self.context.ok():
                    traceback.print_exc()

    def drain(self) -> int:
        """Take and hand to its callback every message still held by a subscription of the
        executor's nodes; on the executor's thread, between two spins. Returns the count."""
        taken = 0
        for node in self.executor.get_nodes():
            for sub in list(node.subscriptions):
                while True:
                    try:
                        with sub.handle:
                            msg_info = sub.handle.take_message(sub.msg_type, sub.raw)
                    except Exception:  # noqa: BLE001 - a subscription destroyed meanwhile
                        break
                    if msg_info is None:
                        break
                    taken += 1
                    try:
                        if sub._callback_type is sub.CallbackType.MessageOnly:
                            sub.callback(msg_info[0])
                        else:
                            sub.callback(*msg_info)
                    except Exception:  # noqa: BLE001 - as in the executor: report, go on
                        traceback.print_exc()
        self.drained += taken
        return taken

    def start(self) -> 'Spinner':
        with self._lock:
            if self._thread is None:
                self._stop = stop = Future()
                self._thread = threading.Thread(target=self._spin, args=(stop,), name='sled_ros-executor', daemon=True)
                self._thread.start()
        return self

    def pause(self) -> None:
        """Stop the thread and wait for it: after this, no callback runs until start()."""
        with self._lock:
            if self._stop is not None and not self._stop.done():
                self._stop.set_result(True)  # its done-callback stops the executor's queue
            if self._thread is None:
                return
            if self._thread is threading.current_thread():
                raise RuntimeError('a callback cannot pause the executor that runs it')
            self._thread.join(timeout=JOIN_TIMEOUT_S)
            if self._thread.is_alive():  # kept: start() must not add a second thread
                raise RuntimeError(f'the executor thread did not stop within {JOIN_TIMEOUT_S:g} s: '
                                   'a callback is blocked')
            self._thread = None

    def add(self, node: Node) -> None:
        self._while_paused(self.executor.add_node, node)

    def remove(self, node: Node) -> None:
        self._while_paused(self.executor.remove_node, node)

    def _while_paused(self, change: Callable[[Node], object], node: Node) -> None:
        """Change the executor's nodes while it is not spinning, then spin on if it was."""
        with self._lock:
            resume = self._thread is not None
            self.pause()
            change(node)
            if resume:
                self.start()

    def shutdown(self) -> None:
        self.pause()
        self.executor.shutdown()


MAX_PARAMS_FILE_BYTES = 4_000_000  # a parameter file is a few kB; a bigger one is not one


def params_file_problem(argv: Sequence[str]) -> str | None:
    """Why a `--params-file FILE` of the arguments' ROS part cannot be read as rcl reads it (a
    mapping of node names to a mapping with `ros__parameters`), or None."""
    import yaml

    from ..model.parameters import ConfigError
    from ..model.parameter_files import read_text
    ros = argv[argv.index('--ros-args') + 1:] if '--ros-args' in argv else []
    files = [ros[i + 1] for i, arg in enumerate(ros) if arg == '--params-file' and i + 1 < len(ros)]
    for name in files:
        try:
            document = yaml.safe_load(read_text(name, MAX_PARAMS_FILE_BYTES))
        except ConfigError as exc:  # missing, not a regular file, too large, unreadable
            return f'--params-file {exc}'
        except yaml.YAMLError as exc:
            mark = getattr(exc, 'problem_mark', None)
            where = f' at line {mark.line + 1}' if mark else ''
            return f'--params-file {name}: not valid YAML{where} ({getattr(exc, "problem", None) or exc})'
        if not isinstance(document, dict) or not all(
                isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict)
                for section in document.values()):
            return (f'--params-file {name}: expected node names, each with ros__parameters: (as '
                    'config/holloman_1961.yaml)')
    return None


def run(node_factories: Sequence[Callable[[], Node]], args=None,
        done: Callable[[Sequence[Node]], bool] = lambda nodes: False,
        status: Callable[[Sequence[Node]], int] = lambda nodes: 0) -> int:
    """The body of every executable: create the nodes and spin until SIGINT, SIGTERM or
    done(nodes) (the player at the end of its bag; its exit status: status(nodes)), then
    shut down in the order of the module's model while the context is still valid (so that
    the nodes' last log lines still reach /rosout): close every node (a recorder closes its
    bag), stop the executor, destroy the nodes, end the context. A second signal while that
    runs ends the process at once."""
    problem = params_file_problem(sys.argv[1:] if args is None else list(args))
    if problem:  # rcl would refuse it at init with a traceback
        print(f'error: {problem}', flush=True)
        return 2
    ros_env.use_project_dds_profile()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rclpy's RCLError: arguments rcl cannot parse
        print(f'error: {str(exc).splitlines()[0]}', flush=True)
        return 2
    context = rclpy.get_default_context()
    quit_ = threading.Event()

    def on_signal(signum, frame):
        if quit_.is_set():  # the second one: no more waiting
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
        quit_.set()

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, on_signal)
    nodes: list[Node] = []
    spinner = None
    try:
        nodes = [factory() for factory in node_factories]
        gc.freeze()  # the start-up's objects are never collected: fewer, shorter pauses while streaming
        spinner = Spinner(context, nodes).start()
        while context.ok() and not quit_.wait(0.1) and not done(nodes):
            pass
    except (ValueError, RuntimeError, ParameterException) as exc:  # refused start-up parameters
        print(f'error: {exc}', flush=True)
        return 2
    finally:
        for node in reversed(nodes):
            close = getattr(node, 'close', None)
            if close:
                close()
        if spinner:
            spinner.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return status(nodes)
