"""What sled_recorder writes and where, without rclpy: a run's bag path (never an existing one),
how long it holds and waits for messages, what it derives from a message it records (/tf,
/clock, /tf_static, /robot_description), and a gap in a run's samples as a log line."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Callable

from ..bag import BagError, BagWriter
from ..model.parameters import ConfigError
from ..model.parameter_files import from_parameter_yaml
from ..model.urdf import robot_description
from ..telemetry import cdr, completeness, diagnostics as diag, topics

# A sample topic's message (topics.is_sample_topic) says by its stamp which run it belongs to.
MAX_PENDING = 200_000  # messages kept while no bag is open (about 3 minutes of telemetry)
PENDING_KEEP_S = 5.0  # before a run, messages other than samples are kept this long [s]
END_GRACE_S = 1.0  # after a run's end, its last samples are waited for this long (and 0.5 s of quiet) at most [s]
# and its /sled/config this long, when the simulator says sled_params configured the run: a
# recorder on another host may discover sled_params seconds after the simulator [s]
CONFIG_GRACE_S = 10.0
SAFE_NAME = re.compile(r'[^A-Za-z0-9._-]')


def safe_name(run_id: str) -> str:
    """A run id as a single, harmless path component."""
    name = SAFE_NAME.sub('_', run_id).lstrip('.')
    return name or 'run'


def bag_path(root: str | Path, output: str, run_id: str) -> Path:
    """Where a bag goes: `output` if given (relative paths under root, which they may not
    leave; absolute paths as given), else root/<run id>; a counter is added while the path
    exists, for a bag is never overwritten."""
    root = Path(root)
    if output:
        path = Path(output)
        if not path.is_absolute():
            path = root / path
            if not path.resolve().is_relative_to(root.resolve()):
                raise BagError(f'{output}: a relative output must stay inside {root}/ (give an absolute path to leave it)')
    else:
        path = root / safe_name(run_id)
    candidate, i = path, 1
    while candidate.exists():
        candidate, i = path.with_name(f'{path.name}_{i}'), i + 1
    return candidate


class Derived:
    """The topics a recorder writes from others, those of them it was asked to record: /tf and
    /clock with each odometry sample (its pose is the transform track -> sled), /tf_static and
    /robot_description with each configuration."""

    def __init__(self, reference: Callable[[], dict], logger):
        self.topics: set[str] = set()
        self._reference, self._logger = reference, logger  # the configuration without sled_params
        self._tf_of_odometry = cdr.TransformsOfOdometry()

    def write(self, bag: BagWriter, topic: str, t: int, raw: bytes) -> None:
        """The message into the bag, with what it implies."""
        bag.write(topic, t, raw)
        if topic == topics.ODOM and topics.TF in self.topics:
            bag.write(topics.TF, t, self._tf_of_odometry(raw))
        if topic == topics.ODOM and topics.CLOCK in self.topics:
            bag.write(topics.CLOCK, t, cdr.clock_of_odometry(raw))
        elif topic == topics.CONFIG:
            self.write_static(bag, t, raw)

    def write_static(self, bag: BagWriter, t: int, config_raw: bytes | None) -> None:
        """/tf_static and /robot_description (those of them derived) of a configuration (None: the
        reference's, as the simulator runs it without sled_params)."""
        if not self.topics & {topics.TF_STATIC, topics.ROBOT_DESCRIPTION}:
            return
        try:
            cfg = (from_parameter_yaml(cdr.deserialize(config_raw, topics.CONFIG).data, topics.CONFIG)
                   if config_raw is not None else self._reference())
        except ConfigError as exc:
            self._logger.warning(f'no /tf_static from a configuration it cannot read: {exc}', throttle_duration_sec=60.0)
            return
        if topics.TF_STATIC in self.topics:
            bag.write(topics.TF_STATIC, t, cdr.static_transforms(cfg))
        if topics.ROBOT_DESCRIPTION in self.topics:
            bag.write(topics.ROBOT_DESCRIPTION, t, diag.string_message(robot_description(cfg)))


def gap_said(complete: completeness.Completeness, topic: str, gap: tuple[int, int], run_id: str) -> str:
    """A gap before a sample that goes into the bag, as the log says it."""
    rate = complete.rate_hz
    if gap[0] == 0 and complete.topics[topic].received == 1:
        return (f'{topic} begins at {gap[1] / rate:.3f} s of {run_id}: the samples before it are not in the bag '
                '(a recorder started late?)')
    return (f'{gap[1]} samples of {topic} never came ({gap[0] / rate:.3f} to {(gap[0] + gap[1] - 1) / rate:.3f} s '
            f'of {run_id}): a subscriber of this recorder fell too far behind; the bag records the gap')
