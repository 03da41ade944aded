# SPDX-License-Identifier: Apache-2.0
"""Compare what a replayed session produced with its golden recording.

ROS-free: reads rosbag2 files with rov_bag_tools' BagReader. Each compared topic is turned into
named float signals; how it is compared depends on what determines it:

- commands carry the stamp of the camera frame (or gamepad message) that caused them, so
  they are aligned on that stamp (relative to the session's first input stamp): each
  golden command is compared with the run's newest command stamped at or before it. Which
  input was the newest when a timer fired varies from run to run, so the sets of stamps
  differ a little while the commands they carry do not;
- ground truth from the simulator depends on wall-clock scheduling, so it is resampled on
  a coarse grid of session time and compared within distance tolerances;
- discrete events (the object held in the jaws) must happen in the same order, at about
  the same time.

Session time is aligned on content, not on what a recorder happened to catch first: the
run's head pose messages are looked up in the golden by their values (replay restamps
only the header), so a run whose recorder missed the first inputs still lines up.
"""
import bisect
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any

from rov_bag_tools.bagio import BagReader, BagWriter
from rov_common.angles import yaw_from_quaternion

from rov_teleop_bringup.run_bag import RunBag

Signals = dict[str, float]


def _stamp(msg: Any) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _named(msg: Any, field_name: str = 'position') -> Signals:
    values = getattr(msg, field_name)
    return {name: float(values[i]) for i, name in enumerate(msg.name) if i < len(values)}


def _pose(msg: Any) -> Signals:
    p, o = msg.pose.position, msg.pose.orientation
    return {'px': p.x, 'py': p.y, 'pz': p.z, 'qx': o.x, 'qy': o.y, 'qz': o.z, 'qw': o.w}


def _yaw(q: Any) -> float:
    return yaw_from_quaternion(q.x, q.y, q.z, q.w)


# topic suffix -> (mode, extractor). Topics are matched by their last path elements, so a
# namespace or a node name in front does not matter.
EXTRACTORS: dict[str, tuple[str, Callable[[Any], Signals]]] = {
    'cmd_vel': ('stamped', lambda m: {
        'linear_x': m.twist.linear.x, 'linear_y': m.twist.linear.y,
        'angular_z': m.twist.angular.z}),
    'cmd_depth': ('stamped', lambda m: {'z': m.point.z}),
    'cmd_camera_tilt': ('stamped', lambda m: _named(m)),
    'cmd_gripper': ('stamped', lambda m: _named(m, 'velocity')),
    'hand/state': ('stamped', lambda m: _named(m)),
    'sim_node/odom': ('resampled', lambda m: {
        'x': m.pose.pose.position.x, 'y': m.pose.pose.position.y,
        'z': m.pose.pose.position.z, 'yaw': _yaw(m.pose.pose.orientation)}),
    'sim_node/joint_states': ('resampled', lambda m: _named(m)),
    'sim_node/grasped': ('events', lambda m: {'grasped': m.data}),
    'engaged': ('events', lambda m: {'engaged': bool(m.data)}),
    # The session's own input, played from the session bag: what the clocks align on.
    'head/pose': ('reference', _pose),
}
# The quantile of the reference messages' votes taken as the session's zero (session_zero).
ZERO_QUANTILE = 0.1
# How many of the run's first reference messages vote on the alignment.
ALIGN_VOTES = 50

# Absolute tolerance per signal; the default applies to the rest.
TOLERANCES: dict[str, float] = {
    'linear_x': 0.02, 'linear_y': 0.02, 'angular_z': 0.03, 'z': 0.05,
    'camera_tilt': 0.03, 'gripper': 0.05, 'hand_open': 0.0,
    'hand_open_probability': 0.02, 'hand_openness': 0.03,
    'x': 0.5, 'y': 0.5, 'yaw': 0.2,
}
DEFAULT_TOLERANCE = 0.05


@dataclass
class Series:
    """One topic's messages: receive time (s), header stamp (s or None), signals."""

    mode: str
    times: list[float] = field(default_factory=list)
    stamps: list[float | None] = field(default_factory=list)
    values: list[Signals] = field(default_factory=list)


@dataclass
class TopicResult:
    topic: str
    mode: str
    passed: bool
    compared: int
    detail: str
    failures: list[str] = field(default_factory=list)


@dataclass
class Tolerances:
    """What counts as the same behaviour."""

    values: dict[str, float] = field(default_factory=lambda: dict(TOLERANCES))
    default: float = DEFAULT_TOLERANCE
    # Fraction of golden stamps that must have a run command stamped at most stamp_window
    # before them (a run that stops commanding fails it), and fraction of compared
    # samples allowed outside tolerance (a command that changes between two frames can
    # land on either side of the change). The window is the timing tolerance: a run
    # composed in one busy process stamps fewer of the joy's messages, all within it.
    min_matched: float = 0.95
    stamp_window: float = 0.25
    max_outliers: float = 0.02
    # Timing tolerance: a golden value is met if the run shows it (within the value
    # tolerance) this close in stamp (commands) or session time (ground truth). Filters
    # and the simulator run on arrival time, so a busy machine shifts transients a little.
    stamp_band: float = 0.25
    time_band: float = 0.5
    resample_period: float = 1.0
    event_time: float = 2.0

    def of(self, name: str) -> float:
        return self.values.get(name, self.default)


def _topic_key(topic: str) -> str | None:
    for key in EXTRACTORS:
        if topic.rstrip('/').endswith(key):
            return key
    return None


def session_zero(receipts: list[tuple[float, float]]) -> float:
    """Return the receive time (s) at which the session started, from (receive, stamp) pairs.

    Every reference message says where the session's zero lies: its receive time minus
    its stamp's offset from the first stamp. A loaded machine delivers some late, never
    early, so a low quantile of those votes is the zero, not the first message's receive
    time. (In one run of two at once under load 16, the player fell 1.8 s behind at the
    start and then caught up: timed from its first message, all of its ground truth
    seemed 1.8 s early.)
    """
    stamp0 = receipts[0][1]
    votes = sorted(receive - (stamp - stamp0) for receive, stamp in receipts)
    return votes[int(ZERO_QUANTILE * (len(votes) - 1))]


def load_series(bag: Path | RunBag, reference_topic: str = 'head/pose'
                ) -> dict[str, Series]:
    """Read the compared topics of a bag; times are relative to the session's start.

    The reference is an input of the session (played from the session bag), so a run and
    its golden share the same zero even though they were recorded at different times:
    the receive time of its first message, as the stamps of all of them place it
    (session_zero).
    """
    series: dict[str, Series] = {}
    receipts: list[tuple[float, float]] = []
    read = RunBag.of(bag)
    merged: set[str] = set()   # keys fed by more than one topic
    for topic in read.topics:
        topic_is_reference = topic.rstrip('/').endswith(reference_topic)
        key = _topic_key(topic)
        if key is None and not topic_is_reference:
            continue
        if key in series:
            merged.add(key)
        for timestamp, msg in read.decoded(topic):
            if topic_is_reference:
                receipts.append((timestamp, _stamp(msg)))
            if key is None:
                continue
            mode, extract = EXTRACTORS[key]
            entry = series.setdefault(key, Series(mode))
            entry.times.append(timestamp)
            entry.stamps.append(_stamp(msg) if hasattr(msg, 'header') else None)
            entry.values.append(extract(msg))
    for key in merged:      # in receive order, as one topic's messages are
        entry = series[key]
        order = sorted(range(len(entry.times)), key=entry.times.__getitem__)
        entry.times, entry.stamps, entry.values = (
            [column[i] for i in order] for column in (entry.times, entry.stamps, entry.values))
    if not receipts:
        raise ValueError(f'{read.path}: no {reference_topic!r} message, so no session start '
                         'to align on (was the session played while recording?)')
    receipts.sort(key=lambda receipt: receipt[0])
    stamp0 = receipts[0][1]
    t0 = session_zero(receipts)
    for entry in series.values():
        entry.times = [t - t0 for t in entry.times]
        entry.stamps = [None if s is None else round(s - stamp0, 6) for s in entry.stamps]
    return series


def _by_stamp(s: Series) -> dict[float, Signals]:
    # The last message per stamp is the settled one; earlier ones share the stamp only
    # because a timer republished before a newer input arrived. Commands stamped before
    # the session's first input were caused by no input (the node clock stamped them
    # while the chain started), so only session time is compared.
    return {st: v for st, v in zip(s.stamps, s.values) if st is not None and st >= 0.0}


def _error(got: Signals, name: str, value: float, continuous: bool = False) -> float:
    """Return got minus value for one signal (NaN where absent); headings wrap."""
    e = got.get(name, math.nan) - value
    return math.remainder(e, math.tau) if continuous and name == 'yaw' else e


def _misses(want: Signals, held: Signals, window: list[Signals], tol: Tolerances,
            continuous: bool = False, want_is_golden: bool = True) -> list[str]:
    """Name each wanted signal that no value in the timing window matches.

    `held` is the other side's value at the same stamp or time, shown in the message.
    For a continuous physical signal (ground truth) the run also meets a value it passes
    through between two samples of the window.
    """
    out = []
    for name, value in want.items():
        errors = [_error(got, name, value, continuous) for got in window]
        if any(abs(e) <= tol.of(name) for e in errors):
            continue
        finite = [e for e in errors if math.isfinite(e)]
        crossed = continuous and name != 'yaw' and finite and min(finite) < 0 < max(finite)
        if crossed:
            continue
        other = held.get(name, math.nan)
        run_value, golden_value = (other, value) if want_is_golden else (value, other)
        out.append(f'{name} {run_value:+.4f} vs golden {golden_value:+.4f}')
    return out


def _one_way(want: dict[float, Signals], have: dict[float, Signals], tol: Tolerances,
             label: str) -> tuple[int, int, list[str]]:
    """Check each stamped value of `want` against `have` near the same stamp.

    Returns (compared, not met, first failures). A stamp counts as compared where `have`
    holds a command stamped at most stamp_window before it.
    """
    stamps = sorted(have)
    compared = outliers = 0
    failures: list[str] = []
    for stamp, values in sorted(want.items()):
        at = bisect.bisect_right(stamps, stamp + 1e-6) - 1
        if at < 0 or stamp - stamps[at] > tol.stamp_window:
            continue
        lo = bisect.bisect_left(stamps, stamp - tol.stamp_band)
        hi = bisect.bisect_right(stamps, stamp + tol.stamp_band)
        compared += 1
        bad = _misses(values, have[stamps[at]], [have[t] for t in stamps[lo:hi]], tol,
                      want_is_golden=label == 'golden')
        if bad:
            outliers += 1
            if len(failures) < 5:
                failures.append(f'{label} stamp +{stamp:.3f} s: ' + ', '.join(bad))
    return compared, outliers, failures


def _compare_stamped(golden: Series, run: Series, tol: Tolerances) -> TopicResult:
    # Both ways: every golden command must show up in the run, and every run command in
    # the golden, so neither a missing reaction nor a spurious spike hides in the band.
    g, r = _by_stamp(golden), _by_stamp(run)
    compared, outliers, failures = _one_way(g, r, tol, 'golden')
    names = {name for values in g.values() for name in values}
    back, back_outliers, back_failures = _one_way(
        {k: {n: v for n, v in val.items() if n in names} for k, val in r.items()}, g,
        tol, 'run')
    failures += back_failures[:max(0, 5 - len(failures))]
    matched = compared / max(len(g), 1)
    share = max(outliers / max(compared, 1), back_outliers / max(back, 1))
    passed = matched >= tol.min_matched and share <= tol.max_outliers
    detail = (f'{compared}/{len(g)} golden stamps have a run command within '
              f'{tol.stamp_window * 1e3:.0f} ms ({matched:.0%}, need {tol.min_matched:.0%}); '
              f'not met within +-{tol.stamp_band:.2f} s: {outliers} golden, {back_outliers} '
              f'run ({share:.1%}, allowed {tol.max_outliers:.0%})')
    return TopicResult('', 'stamped', passed, compared, detail, failures)


def _sample(s: Series, t: float) -> Signals | None:
    """Return the newest value at session time t (zero-order hold), None before any."""
    at = bisect.bisect_right(s.times, t) - 1
    return s.values[at] if at >= 0 else None


def _compare_resampled(golden: Series, run: Series, tol: Tolerances) -> TopicResult:
    if not golden.times:
        return TopicResult('', 'resampled', True, 0, 'golden has no samples')
    end = min(golden.times[-1], run.times[-1] if run.times else 0.0)
    failures = []
    compared = 0
    t = max(golden.times[0], run.times[0] if run.times else 0.0)
    worst: dict[str, float] = {}
    while t <= end:
        want, got = _sample(golden, t), _sample(run, t)
        if want is not None and got is not None:
            compared += 1
            lo = bisect.bisect_left(run.times, t - tol.time_band)
            hi = bisect.bisect_right(run.times, t + tol.time_band)
            window = run.values[lo:hi] or [got]
            for name, value in want.items():
                err = abs(_error(got, name, value, continuous=True))
                worst[name] = max(worst.get(name, 0.0), err) if err == err else math.inf
            for miss in _misses(want, got, window, tol, continuous=True):
                if len(failures) < 5:
                    failures.append(f't={t:.1f} s: {miss} (not within +-{tol.time_band} s)')
        t += tol.resample_period
    coverage = end - golden.times[0]
    enough = coverage >= 0.9 * (golden.times[-1] - golden.times[0])
    passed = not failures and compared > 0 and enough
    worst_text = ', '.join(f'{k} {v:.3f}' for k, v in sorted(worst.items()))
    detail = (f'{compared} samples every {tol.resample_period:.1f} s over {coverage:.1f} s'
              f'{"" if enough else " (run ended early)"}; worst error at the same time '
              f'(before the +-{tol.time_band} s timing tolerance): {worst_text}')
    return TopicResult('', 'resampled', passed, compared, detail, failures)


def _events(s: Series) -> list[tuple[float, Any]]:
    out: list[tuple[float, Any]] = []
    for time, value in zip(s.times, s.values):
        item = next(iter(value.values()))
        if not out or out[-1][1] != item:
            out.append((time, item))
    return out


def _compare_events(golden: Series, run: Series, tol: Tolerances) -> TopicResult:
    g, r = _events(golden), _events(run)
    failures = []
    if [v for _, v in g] != [v for _, v in r]:
        failures.append(f'sequence {[v for _, v in r]} vs golden {[v for _, v in g]}')
    else:
        for (tg, v), (tr, _) in zip(g, r):
            # A value already there before the session started was there at start-up,
            # whenever that was: only what the session caused has a time to match.
            if tg < 0 and tr < 0:
                continue
            if abs(tg - tr) > tol.event_time:
                failures.append(f'{v!r} at {tr:.1f} s vs golden {tg:.1f} s '
                                f'(tolerance {tol.event_time} s)')
    detail = 'events: ' + ', '.join(f'{v!r}@{t:.1f}s' for t, v in r)
    return TopicResult('', 'events', not failures, len(r), detail, failures)


COMPARERS = {'stamped': _compare_stamped, 'resampled': _compare_resampled,
             'events': _compare_events}


def _content(values: Signals) -> tuple[tuple[str, float], ...]:
    return tuple(sorted(values.items()))


def session_shift(golden: Series, run: Series) -> tuple[float | None, int]:
    """Return the seconds to add to the run's session clock, and how many messages agreed.

    Each of the run's first reference messages is found in the golden by its values; the
    shift most of them agree on (to the millisecond) wins. None when none is found.
    """
    first_stamp: dict[tuple, float] = {}
    for stamp, values in zip(golden.stamps, golden.values):
        if stamp is not None:
            first_stamp.setdefault(_content(values), stamp)
    votes: Counter[float] = Counter()
    for stamp, values in zip(run.stamps, run.values):
        at = first_stamp.get(_content(values))
        if at is not None and stamp is not None:
            votes[round(at - stamp, 3)] += 1
            if sum(votes.values()) >= ALIGN_VOTES:
                break
    if not votes:
        return None, 0
    shift, count = votes.most_common(1)[0]
    return shift, count


def _shifted(series: dict[str, Series], shift: float) -> dict[str, Series]:
    return {key: Series(s.mode, [t + shift for t in s.times],
                        [None if st is None else round(st + shift, 6) for st in s.stamps],
                        s.values) for key, s in series.items()}


def _align(golden: dict[str, Series], run: dict[str, Series]
           ) -> tuple[dict[str, Series], TopicResult | None]:
    """Put the run on the golden's session clock; the result says how it was done."""
    keys = [k for k, s in golden.items() if s.mode == 'reference' and k in run]
    if not keys:
        return run, None
    key = keys[0]
    shift, agreed = session_shift(golden[key], run[key])
    if shift is None:
        return run, TopicResult(key, 'reference', False, 0, "none of the run's messages "
                                'is in the golden: not the same session, or not recorded')
    detail = f'aligned on {agreed} input messages found in the golden: '
    if abs(shift) < 1e-3:
        detail += 'the session clocks agree'
    else:
        detail += (f'run clock shifted by {shift:+.3f} s (its first recorded input is '
                   "not the session's first)")
    return _shifted(run, shift), TopicResult(key, 'reference', True, agreed, detail)


def compare(golden: dict[str, Series], run: dict[str, Series],
            tol: Tolerances | None = None) -> list[TopicResult]:
    """Compare every topic of the golden recording with the run."""
    tol = tol or Tolerances()
    run, alignment = _align(golden, run)
    results = [alignment] if alignment else []
    for key, want in sorted(golden.items()):
        if want.mode == 'reference':
            continue
        got = run.get(key)
        if got is None or not got.values:
            results.append(TopicResult(key, want.mode, False, 0,
                                       'missing from the run (no message recorded)'))
            continue
        result = COMPARERS[want.mode](want, got, tol)
        result.topic = key
        results.append(result)
    return results


def report(results: Iterable[TopicResult]) -> str:
    """Format a readable table: one line per topic, then the first failing samples."""
    lines = []
    for r in results:
        lines.append(f'{"PASS" if r.passed else "FAIL"}  {r.topic:<24} {r.mode:<9} {r.detail}')
        lines.extend(f'        - {f}' for f in r.failures)
    return '\n'.join(lines)


def write_golden(run_bag: Path, golden: Path, reference_topic: str = 'head/pose') -> int:
    """Bless a run: copy its compared topics (and the reference) into a compressed bag.

    Telemetry that is recorded for the run summary but never compared stays out, which
    keeps the committed golden small. Returns the number of messages written.
    """
    import shutil

    if golden.exists():
        shutil.rmtree(golden)
    written = 0
    with BagReader(run_bag) as reader, BagWriter(golden, compress=True) as writer:
        keep = [t for t in sorted(reader.topics)
                if _topic_key(t) or t.rstrip('/').endswith(reference_topic)]
        for name in keep:
            info = reader.topics[name]
            writer.add_topic(name, info.msgtype, info.qos)
        writer.set_custom_data('rov_sim.golden', f'blessed from {run_bag.name}')
        for msg in reader.messages(keep):
            writer.write(msg.topic, msg.stamp_ns, msg.data)
            written += 1
    return written
