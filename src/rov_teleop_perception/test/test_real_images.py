# SPDX-License-Identifier: Apache-2.0
"""Real hand photos through the node (real rclpy) and the classifier: >= 90 % right."""
from pathlib import Path
import sys

import cv2
import numpy as np
import pytest

pytestmark = pytest.mark.unit

sys.path.insert(0, str(Path(__file__).resolve().parent))
from landmark_harness import Harness  # noqa: E402


@pytest.mark.node
@pytest.mark.shared_data
def test_hand_photos_found_and_classified(rclpy_init, spin, shared_data):
    from rov_teleop_perception.gesture_model import GestureClassifier
    clf = GestureClassifier.load()
    # Photos are unrelated stills: detect in each (static_image_mode) and give the palm
    # detector the documented ~25 % border so that tight fist crops are found.
    h = Harness(spin, static_image_mode=True, pad_fraction=0.25, enable_face=False,
                publish_debug_image=True)
    try:
        results = []
        sec = 1
        for label in ('open', 'closed'):
            files = sorted((shared_data / 'hand_images' / label).glob('*.jpg'))
            assert files, f'no photos in {label}'
            for path in files:
                bgr = cv2.imread(str(path))
                img = h.publish_rgb(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), sec=sec)
                msg = h.hand_for(sec, timeout=20.0, resend=img)
                assert msg is not None, f'no hand/landmarks answer for {path.name}'
                found = len(msg.poses) == 21
                predicted = None
                if found:
                    pixels = np.array([(p.position.x, p.position.y) for p in msg.poses])
                    assert np.all(pixels[:, 0] >= -0.5 * bgr.shape[1])
                    p_open = clf.predict_proba_open(pixels)
                    predicted = 'open' if p_open >= 0.5 else 'closed'
                results.append((path.name, label, found, predicted))
                sec += 1
        # The annotated image names the classifier's label for the followed hand.
        assert h.spin(lambda: len(h.debug) >= sec - 1, 20)
        last = h.debug[-1]
        assert (last.height, last.width) == bgr.shape[:2]
    finally:
        h.close()
    total = len(results)
    found = sum(r[2] for r in results)
    correct = sum(r[3] == r[1] for r in results)
    for label in ('open', 'closed'):
        rows = [r for r in results if r[1] == label]
        print(f'{label}: {sum(r[2] for r in rows)}/{len(rows)} found, '
              f'{sum(r[3] == label for r in rows)}/{len(rows)} classified right')
    print(f'all: {found}/{total} found, {correct}/{total} right')
    wrong = [r for r in results if r[3] != r[1]]
    assert correct >= 0.9 * total, f'only {correct}/{total} right; wrong: {wrong}'


@pytest.mark.shared_data
def test_handedness_is_the_operators_hand_with_or_without_mirror(shared_data):
    """MediaPipe labels as if the input were mirrored; unmirrored labels are swapped back."""
    from rov_teleop_perception.hands import Perceiver, PerceptionConfig
    common = dict(static_image_mode=True, pad_fraction=0.25, enable_face=False)
    agree = total = 0
    with Perceiver(PerceptionConfig(mirror=True, **common)) as mirrored, \
            Perceiver(PerceptionConfig(mirror=False, **common)) as plain:
        for path in sorted((shared_data / 'hand_images').glob('*/*.jpg')):
            rgb = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
            a, b = mirrored.process(rgb).hand, plain.process(rgb).hand
            if a is not None and b is not None:
                total += 1
                agree += a.handedness == b.handedness
                # Mirrored pixels are the unmirrored ones reflected: x' = W - x.
                np.testing.assert_allclose(a.landmarks[0, 0], rgb.shape[1] - b.landmarks[0, 0],
                                           atol=0.1 * rgb.shape[1])
    print(f'handedness agrees with and without mirroring in {agree}/{total} photos')
    assert total >= 20 and agree >= 0.9 * total
