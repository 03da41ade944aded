# SPDX-License-Identifier: Apache-2.0
"""An image-level operator session built from a video: camera frames and a gamepad.

Each frame of the video becomes a sensor_msgs/CompressedImage (JPEG) on
`/image_raw/compressed`, the topic a camera driver with image_transport's compressed
plugin publishes, stamped at the video's own frame times. Beside it, `/joy` holds the
dead-man button for the whole clip (after a short idle start) and pushes the forward stick
gently in its middle, so the vehicle moves while the hand drives the gripper. Played
through the chain, the landmark node turns the frames into landmarks and head pose, as
it would live.

Sessions like this are built at test time from the real video in ../shared/data and are
never committed (docs/bags.md). ROS-free: OpenCV encodes, rosbags serializes.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from rov_bag_tools.bagio import BagError, BagWriter, SENSOR_QOS

from rov_teleop_bringup.session import (
    clear_output,
    EPOCH_NS,
    pulse,
    SessionConfig,
    SessionGenerator,
)

IMAGE_TOPIC = '/image_raw/compressed'
TOPICS = {IMAGE_TOPIC: 'sensor_msgs/msg/CompressedImage', '/joy': 'sensor_msgs/msg/Joy'}
IDLE_S = 0.5          # enable released at the start, as an operator settling in
FORWARD = 0.3         # stick deflection of the gentle approach


def _frames(video: Path, max_side: int | None):
    """Yield (time s, BGR frame) of a video, scaled so its longer side is <= max_side.

    max_side None: as decoded (for the frame times alone).
    """
    import cv2
    cap = cv2.VideoCapture(str(video))
    if not cap.isOpened():
        raise BagError(f'cannot open video {video}')
    fps = cap.get(cv2.CAP_PROP_FPS)
    if not (fps and np.isfinite(fps) and fps > 0):
        cap.release()
        raise BagError(f'{video} reports no frame rate')
    index = 0
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            scale = 1.0 if max_side is None else max_side / max(frame.shape[:2])
            if scale < 1.0:
                frame = cv2.resize(frame, None, fx=scale, fy=scale,
                                   interpolation=cv2.INTER_AREA)
            yield index / fps, frame
            index += 1
    finally:
        cap.release()
    if index == 0:
        raise BagError(f'{video} holds no readable frame')


def write_video_session(video: str | Path, out: str | Path, *, quality: int = 85,
                        max_side: int = 640, config: SessionConfig | None = None,
                        force: bool = False, images: bool = True) -> dict[str, int]:
    """Write the image-level session bag; returns the message count per topic.

    images=False writes the gamepad alone, as long as the video: the session to play
    beside a run that reads the video itself (`run.sh --video FILE --session BAG`).
    """
    import cv2
    video, out = Path(video), Path(out)
    config = config or SessionConfig()
    if not video.is_file():
        raise BagError(f'no video at {video}')
    if not 1 <= quality <= 100:
        raise BagError(f'JPEG quality must be within 1..100, got {quality}')
    clear_output(out, force)
    gen = SessionGenerator(config)
    compressed_image = gen.store.types['sensor_msgs/msg/CompressedImage']
    writer = BagWriter(out, storage='mcap', compress=False, flush_interval=3600.0)
    try:
        for name, msgtype in TOPICS.items():
            if images or name != IMAGE_TOPIC:
                writer.add_topic(name, msgtype, [SENSOR_QOS])
        writer.set_custom_data('rov_sim.session', f'image-level, from {video.name}' if images
                               else f'the gamepad for {video.name}')
        messages = []   # (receive ns, topic, CDR), written in time order as recorded
        duration = 0.0
        for t, frame in _frames(video, max_side if images else None):
            duration = t
            if not images:
                continue
            ok, jpeg = cv2.imencode('.jpg', frame, [cv2.IMWRITE_JPEG_QUALITY, quality])
            if not ok:
                raise BagError(f'JPEG encoding failed at {t:.3f} s of {video}')
            stamp = EPOCH_NS + round(t * 1e9)
            msg = compressed_image(header=gen.header(stamp, config.frame_id), format='jpeg',
                                   data=np.frombuffer(jpeg.tobytes(), dtype=np.uint8))
            messages.append((stamp, IMAGE_TOPIC, gen.serialize(msg)))
        for k in range(int(duration * config.joy_rate) + 1):
            t = k / config.joy_rate
            topic, received, data = gen.joy_at(
                t, FORWARD * pulse(t, 2.0, duration - 2.0, 1.0), 0.0, t >= IDLE_S)
            messages.append((received, topic, data))
        for stamp, topic, data in sorted(messages, key=lambda m: (m[0], m[1])):
            writer.write(topic, stamp, data)
    finally:
        writer.close()
    return dict(writer.counts)
