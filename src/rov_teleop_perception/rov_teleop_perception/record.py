# SPDX-License-Identifier: Apache-2.0
"""record_landmarks: labelled hand samples in the training CSV format, for your own hands.

Rows are `class, x0, y0, ..., x20, y20` (class 0 open, 1 closed; 42 values made as in
../shared/data/README.md by preprocess_landmarks), appended to the output file.
Sources: camera:N, a video file, a folder of images (MediaPipe runs here), or a rosbag2
folder/file (sqlite3 or mcap) whose hand/landmarks PoseArray messages are read directly.
"""
import argparse
from collections.abc import Iterator
from pathlib import Path
import sys

import numpy as np

from rov_teleop_perception.hands import add_model_arguments, Perceiver, PerceptionConfig
from rov_teleop_perception.sources import FrameSource, SourceError

LABELS = {'0': 0, 'open': 0, '1': 1, 'closed': 1, 'close': 1, 'fist': 1}


def parse_label(text: str) -> int:
    """'open'/'0' -> 0, 'closed'/'1' -> 1; ValueError otherwise."""
    try:
        return LABELS[text.strip().lower()]
    except KeyError:
        raise ValueError(f'label must be open/0 or closed/1, not {text!r}') from None


def csv_row(label: int, pixels: np.ndarray) -> str:
    """One CSV line (no newline) from (21, 2+) landmark pixels; raises LandmarkError."""
    from rov_teleop_perception.preprocess import preprocess_landmarks
    features = preprocess_landmarks(np.asarray(pixels, dtype=np.float64)[:, :2])
    return ','.join([str(label), *(repr(float(v)) for v in features)])


def is_bag(path: Path) -> bool:
    """Tell whether a path is a rosbag2 folder (metadata.yaml) or a .mcap/.db3 file."""
    return (path.is_dir() and (path / 'metadata.yaml').is_file()) or \
        path.suffix in ('.mcap', '.db3')


def bag_landmarks(path: Path, topic: str = 'hand/landmarks') -> Iterator[np.ndarray]:
    """Yield (21, 3) landmark pixels from PoseArray messages on `topic` in a bag.

    Messages with no poses (no hand) are skipped; any other pose count is reported on
    stderr and skipped. The topic matches with or without a namespace prefix.
    """
    from rov_bag_tools.bagio import BagError, BagReader
    want = '/' + topic.strip('/')
    try:
        reader = BagReader(path)
    except BagError as exc:
        raise SourceError(f'cannot read the bag {path}: {exc}') from None
    try:
        names = [name for name in reader.topics if name == want or name.endswith(want)]
        if not names:
            raise SourceError(f'no topic {want} in {path} (topics: '
                              f'{", ".join(sorted(reader.topics))})')
        for name in names:
            if reader.topics[name].msgtype != 'geometry_msgs/msg/PoseArray':
                raise SourceError(f'{name} holds {reader.topics[name].msgtype}, not PoseArray')
        for raw in reader.messages(names):
            msg = reader.decode(raw)
            if not msg.poses:
                continue
            if len(msg.poses) != 21:
                print(f'record_landmarks: skipped a message with {len(msg.poses)} poses',
                      file=sys.stderr)
                continue
            yield np.array([(p.position.x, p.position.y, p.position.z) for p in msg.poses])
    except BagError as exc:
        raise SourceError(f'cannot read the bag {path}: {exc}') from None
    finally:
        reader.close()


def frame_landmarks(source: str, config: PerceptionConfig,
                    every: int = 1) -> Iterator[np.ndarray]:
    """Yield the followed hand's landmarks from frames where MediaPipe finds one."""
    with FrameSource(source) as frames, Perceiver(config) as perceiver:
        for frame in frames:
            if frame.index % every:
                continue
            hand = perceiver.process(frame.rgb).hand
            if hand is not None:
                yield hand.landmarks


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='record_landmarks',
        description='Append labelled hand samples (class, 42 values) to a CSV for '
                    'train_gesture, from a camera, a video, a folder of images or a bag.')
    p.add_argument('source', help='camera:N, video file, folder of images, or a rosbag2 '
                   'folder / .mcap / .db3 file')
    p.add_argument('-l', '--label', required=True, help='open (0) or closed (1)')
    p.add_argument('-o', '--output', required=True, help='CSV file (appended to)')
    p.add_argument('--topic', default='hand/landmarks', help='PoseArray topic in a bag')
    p.add_argument('--max-samples', type=int, default=0, help='stop after N rows (0: all)')
    p.add_argument('--every', type=int, default=1, help='use every Nth frame (video/camera)')
    p.add_argument('--no-mirror', dest='mirror', action='store_false',
                   help='do not mirror frames before MediaPipe (training data is mirrored)')
    p.add_argument('--hand-choice', default='largest',
                   choices=('largest', 'most_confident', 'left', 'right'))
    add_model_arguments(p)
    p.add_argument('--pad-fraction', type=float, default=0.0,
                   help='black border per side for tight crops (fraction, 0..1)')
    return p


def main(args: list[str] | None = None) -> int:
    from rov_common.entry import user_args  # rclpy: only where run as a program
    argv = user_args(args if args is not None else sys.argv, 'record_landmarks')
    opts = build_parser().parse_args(argv)
    try:
        label = parse_label(opts.label)
        if opts.every < 1 or opts.max_samples < 0:
            raise ValueError('--every must be >= 1 and --max-samples >= 0')
        config = PerceptionConfig(mirror=opts.mirror, hand_choice=opts.hand_choice,
                                  model_complexity=opts.model_complexity,
                                  landmark_complexity=opts.landmark_complexity,
                                  pad_fraction=opts.pad_fraction, enable_face=False,
                                  static_image_mode=Path(opts.source).is_dir()
                                  and not is_bag(Path(opts.source)))
        config.validate()
    except ValueError as exc:
        print(f'record_landmarks: {exc}', file=sys.stderr)
        return 2
    from rov_teleop_perception.preprocess import LandmarkError
    path = Path(opts.source)
    rows = skipped = 0
    try:
        samples = (bag_landmarks(path, opts.topic) if is_bag(path)
                   else frame_landmarks(opts.source, config, opts.every))
        with open(opts.output, 'a', encoding='utf-8') as out:
            for pixels in samples:
                try:
                    line = csv_row(label, pixels)
                except LandmarkError as exc:
                    skipped += 1
                    print(f'record_landmarks: skipped a sample: {exc}', file=sys.stderr)
                    continue
                out.write(line + '\n')
                rows += 1
                if opts.max_samples and rows >= opts.max_samples:
                    break
    except (SourceError, OSError) as exc:
        print(f'record_landmarks: {exc}', file=sys.stderr)
        return 1
    print(f'record_landmarks: wrote {rows} rows of class {label} to {opts.output}'
          + (f' ({skipped} skipped)' if skipped else ''), file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
