"""Long use: twenty runs back to back in one process, with start and reset, leak nothing."""

import gc
import os
import threading

from std_srvs.srv import Trigger

from sled_ros.bag import Bag
from sled_ros.model import resolve
from sled_ros.model.parameter_files import to_parameter_yaml
from sled_ros.nodes.analyzer import AnalyzerNode
from sled_ros.nodes.params import ParamsNode
from sled_ros.nodes.recorder import RecorderNode
from sled_ros.nodes.simulator import SimulatorNode

RUNS = 20


def footprint():
    """(resident memory [kB], threads, open file descriptors) of this process."""
    gc.collect()
    with open('/proc/self/status') as f:
        rss = next(int(line.split()[1]) for line in f if line.startswith('VmRSS'))
    return rss, threading.active_count(), len(os.listdir('/proc/self/fd'))


def test_twenty_runs_back_to_back_grow_no_memory_threads_or_files(ros, tmp_path):
    config = tmp_path / 'short.yaml'
    config.write_text(to_parameter_yaml(resolve({'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 1.0})))
    ros.start(ParamsNode, config_file=str(config))
    recorder = ros.start(RecorderNode, root=str(tmp_path / 'bags'))
    analyzer = ros.start(AnalyzerNode, window_s=0.5, hop_s=0.25)
    sim = ros.start(SimulatorNode, time_scale=0.0, autostart=False, min_subscribers=2)
    ros.wait_for(lambda: sim.config_source == 'sled_params', 10, 'the simulator to hear sled_params')
    after_first = None
    for run in range(RUNS):
        assert ros.call('/sled_simulator/reset', Trigger).success
        assert ros.call('/sled_simulator/start', Trigger).success
        ros.wait_for(lambda: sim.finished and len(recorder.closed) == run + 1, 30, f'run {run + 1}')
        if run == 0:
            after_first = footprint()
    last = footprint()
    assert len(recorder.closed) == RUNS
    assert len({p.name for p in recorder.closed}) == RUNS  # a bag per run
    kept = {p.name: (Bag(p).complete, Bag(p).topics['/sled/slippers'].count) for p in recorder.closed}
    assert all(kept_ == (True, 1001) for kept_ in kept.values()), kept  # (complete, samples) of each bag
    assert analyzer.published >= RUNS * 2
    rss0, threads0, files0 = after_first
    rss, threads, files = last
    assert rss <= 1.10 * rss0, f'memory grew from {rss0} kB to {rss} kB'
    assert threads <= threads0, f'threads: {threads0} after the first run, {threads} after {RUNS}'
    assert files <= files0, f'open files: {files0} after the first run, {files} after {RUNS}'
