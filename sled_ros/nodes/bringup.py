"""bringup: sled_params, sled_simulator, sled_analyzer and sled_recorder in one process, for
users without `ros2 launch`. `--ros-args` apply to every node, as in any multi-node process
(`-p name:=value` sets that parameter on each node that has it)."""

from __future__ import annotations

from . import spinner


def node_factories():
    from .analyzer import AnalyzerNode
    from .params import ParamsNode
    from .recorder import RecorderNode
    from .simulator import SimulatorNode
    return [ParamsNode, SimulatorNode, AnalyzerNode, RecorderNode]


def main(args=None):
    return spinner.run(node_factories(), args)


if __name__ == '__main__':
    raise SystemExit(main())
