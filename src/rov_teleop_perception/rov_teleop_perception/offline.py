# SPDX-License-Identifier: Apache-2.0
"""perception_offline: the whole perception chain on a video, an image, or a folder of images.

One JSON line per frame or image: index, name (the file name for images, the frame number
for a video), stamp (s from the video's start; 0 for images), hand_found, handedness,
hand_score, label ('open'/'closed' from P(open) >= 0.5 alone, null without a hand),
probability (P(open)), openness (0 fist .. 1 flat, raw), hand_open (the decision the
gripper sees: the gesture node's debounced, geometry-vetoed state; null while undecided
or without a hand), vetoed (the network's evidence contradicted the geometry), face_found,
head_yaw, head_pitch, head_roll (rad, REP 103; null without a face).

A video is debounced frame to frame as gesture_node does, with the frames' stamps;
images are unrelated stills, so each one is decided alone (one frame of evidence, the same
veto). Runs without torch: the gesture weights are numpy arrays.
"""
import argparse
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
import json
import math
from pathlib import Path
import sys
from typing import Any, TextIO

from rov_teleop_perception.hands import (
    add_model_arguments,
    HAND_CHOICES,
    Perceiver,
    Perception,
    PerceptionConfig,
)
from rov_teleop_perception.hysteresis import HandState, HandStateTracker, HysteresisConfig
from rov_teleop_perception.sources import Frame, FrameSource, IMAGE_SUFFIXES, SourceError


def _round(value: float | None, digits: int = 5) -> float | None:
    return None if value is None or not math.isfinite(value) else round(float(value), digits)


def frame_record(index: int, name: str, stamp: float, perception: Perception,
                 classifier: Any, threshold: float = 0.5,
                 tracker: HandStateTracker | None = None) -> dict[str, Any]:
    """Build the JSON object written for one frame; tracker gives hand_open."""
    from rov_teleop_perception.openness import hand_openness
    rec: dict[str, Any] = {'index': index, 'name': name, 'stamp': round(stamp, 6),
                           'width': perception.width, 'height': perception.height,
                           'hand_found': perception.hand is not None, 'handedness': None,
                           'hand_score': None, 'label': None, 'probability': None,
                           'openness': None, 'hand_open': None, 'vetoed': False,
                           'face_found': perception.head is not None,
                           'head_yaw': None, 'head_pitch': None, 'head_roll': None}
    hand = perception.hand
    state: HandState | None = None
    if hand is not None:
        rec['handedness'] = hand.handedness
        rec['hand_score'] = _round(hand.score, 4)
        p_open = openness = None
        try:
            p_open = float(classifier.predict_proba_open(hand.landmarks[:, :2]))
            rec['probability'] = _round(p_open)
            rec['label'] = 'open' if p_open >= threshold else 'closed'
        except ValueError as exc:  # degenerate landmarks: report, do not guess
            rec['error'] = str(exc)
        try:
            openness = float(hand_openness(hand.landmarks))
            rec['openness'] = _round(openness)
        except ValueError:
            pass
        if tracker is not None and p_open is not None:
            state = tracker.hand(p_open, openness if openness is not None else math.nan,
                                 stamp)
    if tracker is not None:
        if state is None:
            tracker.no_hand(stamp)
        else:
            rec['hand_open'] = state.is_open
            rec['vetoed'] = state.vetoed
    head = perception.head
    if head is not None:
        rec['head_yaw'], rec['head_pitch'], rec['head_roll'] = (
            _round(head.yaw), _round(head.pitch), _round(head.roll))
    return rec


class SingleImage:
    """One image file as a source: one Frame named by the file, or a clear SourceError."""

    def __init__(self, path: Path) -> None:
        import cv2
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise SourceError(f'cannot read {path.name}: not an image OpenCV can decode')
        self.frame = Frame(0, path.name, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), 0.0)
        self.skipped: list[tuple[str, str]] = []
        self.is_folder = False

    def __iter__(self) -> Iterator[Frame]:
        yield self.frame


def is_image_file(spec: str) -> bool:
    path = Path(spec)
    return path.suffix.lower() in IMAGE_SUFFIXES and path.is_file()


def is_still(spec: str) -> bool:
    """Tell whether a spec is stills (a folder of images or one image), decided one by one."""
    return Path(spec).is_dir() or is_image_file(spec)


@contextmanager
def open_frames(spec: str) -> Iterator[Any]:
    """Open the frames of a spec: one image file, a folder of images, a video or a camera."""
    if is_image_file(spec):
        yield SingleImage(Path(spec))
        return
    with FrameSource(spec) as frames:
        yield frames


def run(source: str, config: PerceptionConfig, classifier: Any, out: TextIO,
        max_frames: int = 0, every: int = 1,
        hysteresis: HysteresisConfig | None = None) -> Iterator[dict[str, Any]]:
    """Process a source, write JSON lines to `out`, and yield each record too.

    Raises SourceError when the source gives no frame at all (a file OpenCV opened but
    cannot decode): zero frames is never a success.
    """
    still = is_still(source)
    base = hysteresis or HysteresisConfig()
    # Stills are decided one by one: a fresh tracker each, one frame of evidence.
    single = replace(base, min_dwell_frames=1, min_dwell_time=0.0)
    with open_frames(source) as frames, Perceiver(config) as perceiver:
        count = 0
        tracker = HandStateTracker(base, tau=0.0)
        for frame in frames:
            if frame.index % every:
                continue
            if still:
                tracker = HandStateTracker(single, tau=0.0)
            rec = frame_record(frame.index, frame.name, frame.time_s,
                               perceiver.process(frame.rgb), classifier, tracker=tracker)
            out.write(json.dumps(rec) + '\n')
            yield rec
            count += 1
            if max_frames and count >= max_frames:
                break
        for name, reason in frames.skipped:
            print(f'perception_offline: skipped {name}: {reason}', file=sys.stderr)
        if count == 0:
            raise SourceError(f'no frame could be decoded from {source!r}')


def read_labels(path: str | Path) -> dict[int, str]:
    """Frame labels of a video (CSV ``frame,label``; label open, closed or other)."""
    import csv
    with open(path, newline='', encoding='utf-8') as handle:
        rows = list(csv.DictReader(handle))
    labels = {int(r['frame']): r['label'].strip() for r in rows}
    unknown = set(labels.values()) - {'open', 'closed', 'other'}
    if unknown:
        raise ValueError(f'{path}: unknown labels {sorted(unknown)}')
    return labels


def check_labels(records: list[dict[str, Any]], labels: dict[int, str],
                 key: str = 'hand_open') -> dict[str, Any]:
    """Score per-frame decisions against labels by eye.

    Only frames labelled open or closed count. One is right when ``key`` (hand_open: the
    debounced decision; or label: the network alone) says the labelled state. A frame with
    no hand, or with the state still undecided, is wrong: the gripper has no right answer
    from it. A wrong run is consecutive labelled frames that are wrong; a frame labelled
    other ends it, since any state is acceptable there.
    """
    by_index = {r['index']: r for r in records}
    right = total = run = longest = 0
    wrong: list[int] = []
    for index in sorted(labels):
        label = labels[index]
        if label == 'other':
            run = 0
            continue
        total += 1
        rec = by_index.get(index, {})
        value = rec.get(key)
        said = (value is True or value == 'open') if value is not None else None
        if said is not None and said == (label == 'open'):
            right += 1
            run = 0
        else:
            wrong.append(index)
            run += 1
            longest = max(longest, run)
    return {'frames': total, 'right': right, 'accuracy': right / total if total else 0.0,
            'wrong_frames': wrong, 'longest_wrong_run': longest,
            'no_hand': [i for i in wrong if not by_index.get(i, {}).get('hand_found')]}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='perception_offline',
        description='Run hand landmarks, the open/closed classifier and head pose on a video '
                    'file, an image or a folder of images; write one JSON line per '
                    'frame/image.')
    p.add_argument('source', help='video file, image file, folder of images, or camera:N')
    p.add_argument('-o', '--output', default='-', help='JSON-lines file (default: stdout)')
    p.add_argument('--model', default=None, help='gesture model: a shipped one by name, paper '
                   '(default) or distances, or a model file (.npz)')
    p.add_argument('--no-mirror', dest='mirror', action='store_false',
                   help='do not mirror frames (the training data was mirrored)')
    p.add_argument('--hand-choice', default='largest', choices=HAND_CHOICES)
    add_model_arguments(p)
    p.add_argument('--min-detection-confidence', type=float, default=0.5)
    p.add_argument('--min-tracking-confidence', type=float, default=0.5)
    p.add_argument('--static-image-mode', choices=('auto', 'on', 'off'), default='auto',
                   help='detect per image; auto: on for images, off for videos')
    p.add_argument('--pad-fraction', type=float, default=0.0,
                   help='black border per side, fraction of the image size (0..1); ~0.25 '
                        'for tight hand crops')
    p.add_argument('--no-veto', dest='veto', action='store_false',
                   help='let the network flip hand_open against the geometric openness')
    p.add_argument('--no-face', dest='face', action='store_false', help='skip head pose')
    p.add_argument('--max-frames', type=int, default=0, help='stop after N frames (0: all)')
    p.add_argument('--every', type=int, default=1, help='process every Nth frame')
    return p


def main(args: list[str] | None = None) -> int:
    import os
    # FFmpeg's own messages about a file it cannot demux ("moov atom not found") carry no
    # more than the one line below says; read when the first capture opens.
    os.environ.setdefault('OPENCV_FFMPEG_LOGLEVEL', '-8')
    from rov_common.entry import user_args  # rclpy: only where run as a program
    argv = user_args(args if args is not None else sys.argv, 'perception_offline')
    opts = build_parser().parse_args(argv)
    still = is_still(opts.source)
    static = still if opts.static_image_mode == 'auto' else opts.static_image_mode == 'on'
    config = PerceptionConfig(
        hand_choice=opts.hand_choice, mirror=opts.mirror,
        model_complexity=opts.model_complexity, landmark_complexity=opts.landmark_complexity,
        min_detection_confidence=opts.min_detection_confidence,
        min_tracking_confidence=opts.min_tracking_confidence, static_image_mode=static,
        enable_face=opts.face, pad_fraction=opts.pad_fraction)
    try:
        config.validate()
        if opts.every < 1 or opts.max_frames < 0:
            raise ValueError('--every must be >= 1 and --max-frames >= 0')
    except ValueError as exc:
        print(f'perception_offline: {exc}', file=sys.stderr)
        return 2
    if not opts.source.startswith('camera:'):
        try:    # fail fast on a bad path, before MediaPipe loads
            with open_frames(opts.source):
                pass
        except SourceError as exc:
            print(f'perception_offline: {exc}', file=sys.stderr)
            return 1
    from rov_teleop_perception.gesture_model import GestureClassifier, ModelError
    try:
        classifier = GestureClassifier.load(opts.model)
    except (FileNotFoundError, ModelError) as exc:
        print(f'perception_offline: cannot load the gesture model: {exc}', file=sys.stderr)
        return 1
    hysteresis = replace(HysteresisConfig(), openness_veto=opts.veto)
    n = hands = faces = 0
    try:
        out = sys.stdout if opts.output == '-' else open(opts.output, 'w', encoding='utf-8')
    except OSError as exc:
        print(f'perception_offline: cannot write {opts.output}: {exc.strerror}',
              file=sys.stderr)
        return 1
    try:
        for rec in run(opts.source, config, classifier, out, opts.max_frames, opts.every,
                       hysteresis):
            n += 1
            hands += rec['hand_found']
            faces += rec['face_found']
    except SourceError as exc:
        print(f'perception_offline: {exc}', file=sys.stderr)
        return 1
    finally:
        if out is not sys.stdout:
            out.close()
    print(f'perception_offline: {n} frames, hand in {hands}, face in {faces}',
          file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
