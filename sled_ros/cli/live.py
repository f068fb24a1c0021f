"""`sled play` and `sled demo`: the commands that start ROS nodes in this process, each
command's options beside its checks of the input before any node starts (docs/interface.md)."""

from __future__ import annotations

from .common import UsageError, bad_input


def add_play(sub) -> None:
    play = sub.add_parser('play', help='play a bag back onto its topics (the player node, in this process)')
    play.add_argument('bag', help='a rosbag2 bag (mcap or sqlite3; a cut-short one plays to where it is whole)')
    play.add_argument('--rate', type=float, default=1.0,
                      help='bag seconds per wall second: 1 (default) the recorded pace, 0.125 the analog computer, '
                           '0 as fast as every reliable subscriber takes it')
    play.add_argument('--start', type=float, default=0.0, help="begin this long after the bag's first message [s]")
    play.add_argument('--topics', nargs='+', metavar='T', help='play only these (a trailing * takes in every topic '
                      'below it; default: all)')
    play.add_argument('--loop', action='store_true', help='at the end, play again from --start (Ctrl-C ends it)')
    play.add_argument('--no-clock', action='store_true', help="no /clock (default: the bag's own, else made from "
                      'the recorded time)')
    play.add_argument('--clock', action='store_false', dest='no_clock', help='/clock (the default)')
    play.add_argument('--faults', metavar='FILE', help='play it with telemetry faults: a YAML file of faults.* '
                      'parameters (dropout.rate: 0.05, ...), their ground truth on /sled/faults')
    play.add_argument('--min-subscribers', type=int, default=0, metavar='N',
                      help='begin once N nodes subscribe to the played topics, so that they miss nothing')
    play.set_defaults(func=cmd_play)


def cmd_play(args) -> int:
    from ..bag import BagError
    from ..bag.playback import ALL, MAX_RATE, MAX_SUBSCRIBERS, Playback
    if not (args.rate == args.rate and 0 <= args.rate <= MAX_RATE):
        raise UsageError(f'sled play: --rate {args.rate!r}: must be 0 (as fast as the subscribers take it) to '
                         f'{MAX_RATE:g}')
    if not 0 <= args.min_subscribers <= MAX_SUBSCRIBERS:
        raise UsageError(f'sled play: --min-subscribers {args.min_subscribers}: must be 0 to {MAX_SUBSCRIBERS}')
    topics = args.topics or list(ALL)
    try:
        playback = Playback(args.bag, topics, args.start)  # a bad bag, topic or start: one line, before ROS starts
        if args.faults:  # a bad faults file, or faults the run cannot have, too
            from ..telemetry.faults import read_faults, replay_of
            with bad_input():
                replay_of(playback.bag, read_faults(args.faults))
    except BagError as exc:
        raise UsageError(str(exc)) from None
    from ..play import run_play
    try:
        return run_play(args.bag, args.rate, args.start, topics, args.loop, not args.no_clock, args.min_subscribers,
                        args.faults or '')
    except ValueError as exc:  # what only the node finds: nothing it can publish
        raise UsageError(str(exc)) from None


def add_demo(sub) -> None:
    demo = sub.add_parser('demo', help='the main job: every node in one process, the reference run recorded, '
                          'analysed and plotted')
    demo.add_argument('--config', default=None, help='default: config/holloman_1961.yaml of the installation')
    demo.add_argument('--real-time', action='store_true', help='pace the run by the wall clock (27.43 s) to watch it')
    demo.add_argument('--out-dir', default='bags', help='where the bag and the plot go (default: bags/)')
    demo.add_argument('--json', action='store_true', help='print the analysis as one JSON object')
    demo.add_argument('--foxglove', action='store_true',
                      help='watch it in the Foxglove app: a Foxglove WebSocket server on 127.0.0.1; the run '
                           'in real time, from when a client subscribes')
    demo.add_argument('--port', type=int, help='the Foxglove server\'s port (default 8765; 0: a free one)')
    demo.add_argument('--identify', action='store_true', help="at the end, the analyzer identifies the run's plays "
                      'and stiffnesses from its stations (/sled/identification) and the demo shows them')
    demo.set_defaults(func=cmd_demo)


def cmd_demo(args) -> int:
    from .. import ros_env
    from ..demo import run_demo
    config = args.config or ros_env.config_file()
    if config is None:
        raise UsageError('sled demo: config/holloman_1961.yaml not found; give --config FILE')
    from ..model.instruments import sensor_problem
    with bad_input():  # refuse a bad file before starting any node
        from ..runs import configuration, simulator_settings
        problem = sensor_problem(configuration(config), simulator_settings(config)[1])
    if problem:
        raise UsageError(f'{config}: {problem}')
    if args.port is not None and not args.foxglove:
        raise UsageError('sled demo: --port is the Foxglove server\'s: give --foxglove too')
    if args.port is not None and not 0 <= args.port <= 65535:
        raise UsageError(f'sled demo: --port {args.port}: must be 0 to 65535 (0: a free port)')
    port = (8765 if args.port is None else args.port) if args.foxglove else None
    return run_demo(str(config), real_time=args.real_time, root=args.out_dir, json_out=args.json, foxglove_port=port,
                    identify=args.identify)
