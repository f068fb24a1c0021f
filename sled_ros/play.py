"""`sled play`: the player node in this process, on the user's ROS domain, with a progress line
and one line at the end (the node: sled_ros/nodes/player.py)."""

from __future__ import annotations

import sys
import time
from typing import Sequence

from . import ros_env
from .progress import Progress


def run_play(bag: str, rate: float, start: float, topics: Sequence[str], loop: bool, clock: bool,
             min_subscribers: int, faults: str = '') -> int:
    """Play `bag` until its end (forever with `loop`; Ctrl-C ends it). The bag is checked by
    the caller (sled_ros.bag.playback.Playback) before ROS starts."""
    ros_env.use_project_dds_profile()
    import rclpy
    from rclpy.context import Context
    from rclpy.logging import LoggingSeverity
    from rclpy.parameter import Parameter

    from .nodes.player import PlayerNode
    from .nodes.spinner import Spinner
    from .telemetry.topics import PLAYER

    context = Context()
    rclpy.init(context=context)
    rclpy.logging.get_logger(PLAYER).set_level(LoggingSeverity.WARN)  # the lines below say what matters
    node = spinner = None
    line = Progress()
    try:
        params = dict(bag=bag, rate=float(rate), start=float(start), topics=list(topics), loop=loop, clock=clock,
                      min_subscribers=min_subscribers, faults=faults)
        node = PlayerNode(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        spinner = Spinner(context, [node]).start()
        print(f'sled play: {bag} ({node.playback.duration_s:.3f} s, {len(node.played)} topics) at rate {rate:g}'
              f'{", looping" if loop else ""}; ROS_DOMAIN_ID {context.get_domain_id()}', file=sys.stderr, flush=True)
        while not node.finished.is_set() and context.ok():
            p = node.progress
            if p.state == 'waiting':
                line.show(f'  waiting for {min_subscribers} subscribing node(s)' if min_subscribers
                          else '  reading the bag')
            else:
                line.show(f'  {p.offset_s:7.2f} / {node.playback.duration_s:.2f} s {p.state}, {p.messages} messages'
                          + (f'; {node.stall}' if node.stall else ''))
            time.sleep(0.2)
    finally:
        line.end()
        if node is not None:
            node.close()
        if spinner is not None:
            spinner.shutdown()
        if node is not None:
            node.destroy_node()
        context.try_shutdown()
    if node.failure is not None:
        from .bag import BagError
        print(f'error: {node.summary}', file=sys.stderr)
        return 2 if isinstance(node.failure, BagError) else 1  # a damaged bag is the input's
    print(node.summary)
    return 0
