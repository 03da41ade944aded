# SPDX-License-Identifier: Apache-2.0
"""Image-level sessions from a video: frames as JPEG on the camera topic, a gamepad beside."""
from pathlib import Path

import cv2
import numpy as np
import pytest
from rov_bag_tools.bagio import BagError, BagReader, jazzy_typestore
from rov_teleop_bringup.video_session import IMAGE_TOPIC, write_video_session

pytestmark = pytest.mark.unit


def make_video(path: Path, frames: int = 45, fps: float = 15.0, size=(320, 800)) -> Path:
    """Write a small synthetic portrait clip: a bright square moving over grey."""
    width, height = size
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), fps, (width, height))
    assert writer.isOpened()
    for i in range(frames):
        frame = np.full((height, width, 3), 80, np.uint8)
        frame[100:160, 10 + 2 * i:70 + 2 * i] = 250
        writer.write(frame)
    writer.release()
    return path


def decoded(bag: Path) -> dict[str, list]:
    store = jazzy_typestore()
    out: dict[str, list] = {}
    with BagReader(bag) as reader:
        for msg in reader.messages():
            cls = reader.topics[msg.topic].msgtype
            out.setdefault(msg.topic, []).append(
                (msg.stamp_ns, store.deserialize_cdr(msg.data, cls)))
    return out


def test_frames_become_jpeg_images_at_the_video_times_beside_a_gamepad(tmp_path):
    video = make_video(tmp_path / 'clip.avi', frames=90)   # 6 s
    counts = write_video_session(video, tmp_path / 'session')
    assert counts[IMAGE_TOPIC] == 90
    topics = decoded(tmp_path / 'session')
    images = topics[IMAGE_TOPIC]
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in images]
    assert np.allclose(np.diff(stamps), 1e9 / 15.0, atol=1)
    first = cv2.imdecode(np.asarray(images[0][1].data, np.uint8), cv2.IMREAD_COLOR)
    assert images[0][1].format == 'jpeg'
    assert first.shape == (640, 256, 3)   # the longer side scaled to 640
    # The dead-man is held after the idle start; the stick pushes forward in the middle.
    joys = [m for _, m in topics['/joy']]
    assert joys[0].buttons[4] == 0 and joys[-1].buttons[4] == 1
    assert max(j.axes[1] for j in joys) == pytest.approx(0.3, abs=0.01)
    # Receive times are in order, as a recorder writes them.
    with BagReader(tmp_path / 'session') as reader:
        times = [m.stamp_ns for m in reader.messages()]
    assert times == sorted(times)


def test_the_gamepad_alone_is_the_full_sessions_gamepad(tmp_path):
    # For `run.sh --video FILE --session BAG`: the landmark node reads the video itself.
    video = make_video(tmp_path / 'clip.avi', frames=90)
    full = write_video_session(video, tmp_path / 'full')
    assert write_video_session(video, tmp_path / 'gamepad', images=False) == {
        '/joy': full['/joy']}
    with BagReader(tmp_path / 'gamepad') as reader:
        assert set(reader.topics) == {'/joy'}
        joys = [(m.stamp_ns, m.data) for m in reader.messages()]
    with BagReader(tmp_path / 'full') as reader:
        assert joys == [(m.stamp_ns, m.data) for m in reader.messages(['/joy'])]


def test_bad_inputs_are_named(tmp_path):
    with pytest.raises(BagError, match='no video at'):
        write_video_session(tmp_path / 'absent.mp4', tmp_path / 'out')
    (tmp_path / 'junk.mp4').write_bytes(b'not a video at all' * 10)
    with pytest.raises(BagError, match='cannot open video|no readable frame|no frame rate'):
        write_video_session(tmp_path / 'junk.mp4', tmp_path / 'junk_out')
    video = make_video(tmp_path / 'clip.avi', frames=5)
    write_video_session(video, tmp_path / 'session')
    with pytest.raises(BagError, match='pass --force'):
        write_video_session(video, tmp_path / 'session')
    assert write_video_session(video, tmp_path / 'session', force=True)[IMAGE_TOPIC] == 5
    with pytest.raises(BagError, match='JPEG quality'):
        write_video_session(video, tmp_path / 'other', quality=0)
