"""Which samples of a run a recording holds: each sample topic's stamps checked against the run's
stamp grid (sample k at k / rate_hz, from 0), the missing ones counted and located, and whether
the recording ended before its run did (no rclpy).

One check for every reader: the recorder as messages come, `sled bag info` and `sled analyze`
over a bag's stamps. /clock is not checked: it is best effort by design (docs/interface.md).
A recording that ends before its run (Ctrl-C, SIGTERM, a full disk) is complete as a bag and
says so in its metadata (topics.INTERRUPTED_KEY), or readers would take it for the whole run.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import json

import numpy as np

from . import topics

MAX_GAPS = 100  # gaps located per topic; past that they are only counted
WHOLE = 'every sample of every topic'  # a recording's verdict when nothing is missing


def checked(topic: str) -> bool:
    """A topic whose every sample a recording should hold: the reliable sample topics."""
    return topics.is_sample_topic(topic) and topic != topics.CLOCK


@dataclass
class TopicGaps:
    """One topic's samples against the grid: `received` of them, the next one due (`next_k`),
    the gaps as (first missing k, count)."""
    rate_hz: float
    received: int = 0
    next_k: int = 0
    gaps: list[tuple[int, int]] = field(default_factory=list)
    missing: int = 0

    @classmethod
    def of_stamps(cls, stamps_ns: np.ndarray, rate_hz: float, last_k: int | None = None) -> 'TopicGaps':
        """The check of a whole recorded topic at once (as if each stamp came in order, then
        end(last_k) if given)."""
        k = np.rint(np.asarray(stamps_ns, dtype=np.float64) * (rate_hz / 1e9)).astype(np.int64)
        if not np.all(k[1:] > k[:-1]):  # (np.unique of a recorded topic, in order already, costs numpy.ma's import)
            k = np.unique(k)
        gaps = cls(rate_hz, received=len(stamps_ns))
        if len(k):
            edges = np.concatenate([[-1], k])
            for i in np.nonzero(np.diff(edges) > 1)[0]:
                gaps._note((int(edges[i] + 1), int(edges[i + 1] - edges[i] - 1)))
            gaps.next_k = int(k[-1]) + 1
        if last_k is not None:
            gaps.end(last_k)
        return gaps

    def add(self, stamp_ns: int) -> tuple[int, int] | None:
        """A sample came; returns the gap it closes, (first missing k, count), if any."""
        k = round(stamp_ns * self.rate_hz / 1e9)
        self.received += 1
        if k < self.next_k:  # a repeat or a late one: it closes nothing new
            return None
        gap = (self.next_k, k - self.next_k) if k > self.next_k else None
        self.next_k = k + 1
        if gap:
            self._note(gap)
        return gap

    def end(self, last_k: int) -> tuple[int, int] | None:
        """The run's last sample is `last_k`: the samples after the last one that came are missing."""
        if last_k < self.next_k:
            return None
        gap = (self.next_k, last_k + 1 - self.next_k)
        self.next_k = last_k + 1
        self._note(gap)
        return gap

    def _note(self, gap: tuple[int, int]) -> None:
        self.missing += gap[1]
        if len(self.gaps) < MAX_GAPS:
            self.gaps.append(gap)

    def as_dict(self) -> dict:
        """JSON-able: the count missing and where, in seconds of the run ([from, to] of each gap)."""
        return {'missing': self.missing, 'received': self.received,
                'gaps': [[k / self.rate_hz, (k + n - 1) / self.rate_hz] for k, n in self.gaps]}


class Completeness:
    """Every checked topic of one run at `rate_hz` [Hz]."""

    def __init__(self, rate_hz: float):
        self.rate_hz = rate_hz
        self.topics: dict[str, TopicGaps] = {}

    def add(self, topic: str, stamp_ns: int) -> tuple[int, int] | None:
        """A sample of `topic` came (other topics are ignored); returns the gap it closes, if any."""
        if not checked(topic):
            return None
        if topic not in self.topics:
            self.topics[topic] = TopicGaps(self.rate_hz)
        return self.topics[topic].add(stamp_ns)

    def end(self, last_t_s: float) -> None:
        """The run ended with its sample at last_t_s [s]: what did not come after it is missing too."""
        last_k = round(last_t_s * self.rate_hz)
        for gaps in self.topics.values():
            gaps.end(last_k)

    @property
    def missing(self) -> int:
        return sum(g.missing for g in list(self.topics.values()))  # (a copy: read from another thread)

    def as_dict(self) -> dict:
        """{topic: TopicGaps.as_dict()} for every checked topic that came (the bag's GAPS_KEY)."""
        return {topic: gaps.as_dict() for topic, gaps in sorted(self.topics.items())}


def grid(stamps: dict[str, np.ndarray], rate_hz: float) -> tuple[int, int] | None:
    """(first k, last k) of the grid k / rate_hz that every stamp [ns] of every topic sits on
    (within a tenth of a period: the simulator's are on it to the nanosecond), or None if they
    do not (a recording not made by this project, say)."""
    if not rate_hz > 0 or not any(len(s) for s in stamps.values()):
        return None
    ks = []
    for values in stamps.values():
        exact = np.asarray(values, dtype=np.float64) * (rate_hz / 1e9)
        k = np.rint(exact)
        if len(k) and np.max(np.abs(exact - k)) > 0.1:
            return None
        ks.append(k.astype(np.int64))
    every = np.concatenate(ks)
    return int(every.min()), int(every.max())


def grid_gaps(stamps: dict[str, np.ndarray], rate_hz: float) -> dict:
    """Completeness.as_dict() of a whole recording: each checked topic's stamps [ns] against the
    grid from sample 0 to the last sample of any topic; {} when the stamps are off any grid."""
    span = grid(stamps, rate_hz)
    if span is None:
        return {}
    return {topic: TopicGaps.of_stamps(values, rate_hz, span[1]).as_dict()
            for topic, values in sorted(stamps.items()) if checked(topic)}


def describe(report: dict) -> list[str]:
    """One line per topic with missing samples: 'N samples missing on T (first at ... s)'."""
    lines = []
    for topic, entry in sorted(report.items()):
        if entry['missing']:
            where = ', '.join(f'{a:.3f}-{b:.3f} s' for a, b in entry['gaps'][:3])
            more = len(entry['gaps']) - 3
            lines.append(f'{entry["missing"]} samples missing on {topic} ({len(entry["gaps"])}'
                         f'{"+" if len(entry["gaps"]) >= MAX_GAPS else ""} gaps: {where}{f", {more} more" if more > 0 else ""})')
    return lines


def verdict(report: dict) -> str:
    """A recording's completeness in one clause, the same wherever it is said (the recorder's
    closing line, sled run, sled play, the demo): 'every sample of every topic', or 'INCOMPLETE:
    ' and describe()'s lines; 'completeness not checked' without a report."""
    if not report:
        return 'completeness not checked (no stamp grid: no run named its rate)'
    lines = describe(report)
    return '; '.join(['INCOMPLETE: ' + lines[0], *lines[1:]]) if lines else WHOLE


def interruption(why: str, last_t_s: float | None) -> str:
    """The INTERRUPTED_KEY entry: why the recording ended before the run, and the run time of
    its last sample [s] (None: no sample)."""
    return json.dumps({'why': why, 'last_t_s': last_t_s})


def describe_interruption(entry: dict, run_s: float | None = None) -> str:
    """'interrupted: the recording ends at 10.00 s of a 27.43-s run (why)'; run_s: the run's
    planned length [s], where the reader knows it."""
    last = entry.get('last_t_s')
    at = 'before its first sample' if last is None else f'at {last:.2f} s'
    of = f' of a {run_s:.2f}-s run' if run_s else ' of the run'
    return f'interrupted: the recording ends {at}{of} ({entry.get("why", "no reason recorded")})'
