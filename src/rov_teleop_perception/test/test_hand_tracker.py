# SPDX-License-Identifier: Apache-2.0
"""HandTracker on real frames: one hand tracked, a second one found by the search, as before.

The safety property it keeps (docs/perception.md): with `max_num_hands` 2 the operator's
second hand (the one on the gamepad) is tracked too, so `hand_choice` can choose; the
tracker finds it within `search_interval` frames plus one detection, and on the very
first frame when both are there at once.
"""
from pathlib import Path

import cv2
import numpy as np
import pytest

pytestmark = [pytest.mark.unit, pytest.mark.shared_data, pytest.mark.timeout(240)]

OPEN_FRAME = 200        # an open hand, seen from the palm side (test_video.py)


@pytest.fixture
def halves(shared_data):
    """Give a real open hand (320x480) and its mirror image: a right and a left hand."""
    cap = cv2.VideoCapture(str(shared_data / 'hand_videos' / 'coderenko007_hand.mp4'))
    cap.set(cv2.CAP_PROP_POS_FRAMES, OPEN_FRAME)
    ok, bgr = cap.read()
    cap.release()
    assert ok, 'cannot read the hand video'
    hand = cv2.resize(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), (320, 480))
    return hand, np.ascontiguousarray(hand[:, ::-1])


def frame(left: np.ndarray | None, right: np.ndarray | None) -> np.ndarray:
    canvas = np.full((480, 640, 3), 90, np.uint8)
    if left is not None:
        canvas[:, :320] = left
    if right is not None:
        canvas[:, 320:] = right
    return canvas


def test_both_hands_found_in_the_first_frame(halves):
    from rov_teleop_perception.hand_tracker import HandTracker
    one, other = halves
    tracker = HandTracker(max_num_hands=2)
    try:
        found = tracker.process(frame(one, other))
        assert len(found) == 2, 'the inline detection must find both hands at once'
        labels = {h.handedness for h in found}
        assert labels == {'Left', 'Right'}
        assert tracker.tracked == 2
        for _ in range(5):      # tracked from then on, no detection needed
            assert len(tracker.process(frame(one, other))) == 2
        assert tracker.detections_inline == 1 and tracker.searches == 0
    finally:
        tracker.close()


@pytest.mark.parametrize('interval', [1, 5])
def test_second_hand_joins_within_the_search_interval(halves, interval):
    from rov_teleop_perception.hand_tracker import HandTracker
    one, other = halves
    tracker = HandTracker(max_num_hands=2, search_interval=interval)
    try:
        for _ in range(4):
            assert len(tracker.process(frame(one, None))) == 1
        joined_after = None
        # The search runs on a background thread: allow for it finishing a frame late
        # on a loaded machine (it is waited for, not timed).
        for i in range(interval + 30):
            if len(tracker.process(frame(one, other))) == 2:
                joined_after = i
                break
            if tracker._pending is not None:
                tracker._pending.result(timeout=30)
        assert joined_after is not None, 'the second hand was never tracked'
        assert joined_after <= interval + 1, f'joined only after {joined_after} frames'
        assert tracker.hands_joined == 1 and tracker.detections_inline == 1
        assert len(tracker.process(frame(one, other))) == 2
    finally:
        tracker.close()


def test_one_hand_allowed_never_searches(halves):
    from rov_teleop_perception.hand_tracker import HandTracker
    one, other = halves
    tracker = HandTracker(max_num_hands=1)
    try:
        for _ in range(8):
            assert len(tracker.process(frame(one, other))) == 1
        assert tracker.searches == 0 and tracker.detections_inline == 1
    finally:
        tracker.close()


def test_a_lost_hand_is_detected_again_in_the_frame_it_returns(halves):
    from rov_teleop_perception.hand_tracker import HandTracker
    one, _ = halves
    tracker = HandTracker(max_num_hands=2)
    try:
        assert len(tracker.process(frame(one, None))) == 1
        assert tracker.process(frame(None, None)) == []
        assert tracker.tracked == 0
        assert len(tracker.process(frame(None, one))) == 1, 'found again at once'
        assert tracker.detections_inline == 3, 'lost (detected again at once), then found'
    finally:
        tracker.close()


@pytest.mark.parametrize('choice', ['left', 'right'])
def test_hand_choice_follows_the_operators_own_hand_once_both_are_tracked(halves, choice):
    from rov_teleop_perception.hands import Perceiver, PerceptionConfig
    one, other = halves
    config = PerceptionConfig(hand_choice=choice, enable_face=False, mirror=False)
    with Perceiver(config) as perceiver:
        out = perceiver.process(frame(one, other))
    assert len(out.hands) == 2
    assert out.hand is not None and out.hand.handedness == choice
    assert {h.handedness for h in out.hands} == {'left', 'right'}


def _thread_niceness() -> dict[int, tuple[str, int]]:
    from pathlib import Path
    out = {}
    for task in Path('/proc/self/task').iterdir():
        try:
            fields = (task / 'stat').read_text().rsplit(')', 1)[1].split()
            out[int(task.name)] = ((task / 'comm').read_text().strip(), int(fields[16]))
        except OSError:
            continue        # a thread that ended meanwhile
    return out


def test_the_search_runs_nicer_than_the_frame(halves):
    """The background search yields a shared core to the frame's own models."""
    import os
    import threading

    from rov_teleop_perception.hand_tracker import HandTracker
    from rov_teleop_perception.threads import lower_thread_priority
    if not os.path.isdir('/proc/self/task'):
        pytest.skip('per-thread niceness is read from Linux /proc')
    base = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    want = min(19, base + 7)
    tracker = HandTracker(max_num_hands=2, search_niceness=7, search_interval=1)
    try:
        one, other = halves
        for _ in range(3):
            tracker.process(frame(one, None))
        assert tracker.searches >= 1
        search_tid = tracker._pool.submit(threading.get_native_id).result(timeout=30)
        niceness = _thread_niceness()
        assert niceness[search_tid][1] == want, f'search thread niceness {niceness[search_tid]}'
        comm = Path(f'/proc/self/task/{search_tid}/comm').read_text().strip()
        assert comm == 'palm_search', 'the OS sees which thread searches'
        me = threading.get_native_id()
        assert niceness[me][1] == base, "the frame's own thread keeps the caller's priority"
    finally:
        tracker.close()
    done = []

    def probe() -> None:
        lower_thread_priority(0)
        done.append(os.getpriority(os.PRIO_PROCESS, threading.get_native_id()))
    thread = threading.Thread(target=probe)
    thread.start()
    thread.join(timeout=10)
    assert done == [base], 'niceness 0 leaves the thread as it was'
