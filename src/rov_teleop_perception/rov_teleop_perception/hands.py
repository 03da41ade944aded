# SPDX-License-Identifier: Apache-2.0
"""MediaPipe's hand and face models behind one ROS-free class: RGB frame in, pixels out.

The models ship in the mediapipe 0.10.14 wheel, so nothing is downloaded at run time.
Hands run through HandTracker (the palm detector off the critical path), the face through
FaceTracker (Face Mesh's rules); both run their landmark models directly on LiteRT
(landmark_models.py); only the face detector, which runs when the face is lost, runs in
MediaPipe's graph.
"""
import argparse
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
import time

import cv2
import numpy as np

from rov_teleop_perception.head_pose import head_pose_from_face, HeadPose
from rov_teleop_perception.images import pad_image
from rov_teleop_perception.threads import helper_pool

HAND_CHOICES = ('largest', 'most_confident', 'left', 'right')
NUM_HAND_LANDMARKS = 21


@dataclass
class PerceptionConfig:
    """Everything that changes what the models see or which hand is followed."""

    hand_choice: str = 'largest'
    mirror: bool = True
    model_complexity: int = 1       # the palm detector: 0 lite, 1 full
    # The hand landmark model, every frame: the lite one found as many hands and states
    # as the full one on the labelled video and the 24 photos, in half the time.
    landmark_complexity: int = 0
    min_detection_confidence: float = 0.5
    min_tracking_confidence: float = 0.5
    static_image_mode: bool = False
    max_num_hands: int = 2
    hand_search_interval: int = 5
    hand_search_niceness: int = 10
    enable_hands: bool = True
    enable_face: bool = True
    pad_fraction: float = 0.0
    focal_length_px: float = 0.0
    # Run Face Mesh (and the head pose) on every this many frames; the frames between
    # give no head pose (the last one stands, with its own frame's stamp).
    face_interval: int = 1

    def validate(self) -> None:
        """Raise ValueError with the reason when a field is out of its range."""
        if self.hand_choice not in HAND_CHOICES:
            raise ValueError(f'hand_choice must be one of {HAND_CHOICES}, '
                             f'not {self.hand_choice!r}')
        for name in ('model_complexity', 'landmark_complexity'):
            if getattr(self, name) not in (0, 1):
                raise ValueError(f'{name} must be 0 (lite) or 1 (full)')
        for name in ('min_detection_confidence', 'min_tracking_confidence'):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f'{name} must be in [0, 1], not {value}')
        if not 1 <= self.max_num_hands <= 4:
            raise ValueError('max_num_hands must be in [1, 4]')
        if not 1 <= self.hand_search_interval <= 300:
            raise ValueError('hand_search_interval must be in [1, 300] frames')
        if not 0 <= self.hand_search_niceness <= 19:
            raise ValueError('hand_search_niceness must be in [0, 19]')
        if not 0.0 <= self.pad_fraction <= 1.0:
            raise ValueError('pad_fraction must be in [0, 1]')
        if self.focal_length_px < 0.0:
            raise ValueError('focal_length_px must be >= 0 (0: use the image width)')
        if not 1 <= self.face_interval <= 30:
            raise ValueError('face_interval must be in [1, 30] frames')


@dataclass
class Hand:
    """One detected hand in pixels of the processed (mirrored when mirror) image."""

    landmarks: np.ndarray       # (21, 3): x, y pixels; z MediaPipe depth * width
    handedness: str             # 'left' or 'right': the operator's own hand
    score: float                # handedness confidence 0..1

    @property
    def area(self) -> float:
        span = self.landmarks[:, :2].max(axis=0) - self.landmarks[:, :2].min(axis=0)
        return float(span[0] * span[1])


@dataclass
class Perception:
    """What one frame gave."""

    width: int
    height: int
    hands: list[Hand] = field(default_factory=list)
    hand: Hand | None = None    # the one followed (hand_choice)
    face: np.ndarray | None = None  # (468, 3) pixels of the processed image
    head: HeadPose | None = None
    hands_ms: float = 0.0
    face_ms: float = 0.0
    face_ran: bool = False      # Face Mesh ran on this frame (face_interval)


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """Offer the two model sizes on a program's command line, PerceptionConfig's defaults."""
    d = PerceptionConfig()
    parser.add_argument('--model-complexity', type=int, default=d.model_complexity,
                        choices=(0, 1), help='palm detector: 0 lite, 1 full')
    parser.add_argument('--landmark-complexity', type=int, default=d.landmark_complexity,
                        choices=(0, 1), help='hand landmark model: 0 lite, 1 full')


def to_pixels(points: np.ndarray, geometry: tuple) -> np.ndarray:
    """Points normalised to the padded frame -> pixels of the processed (unpadded) image."""
    pw, ph, off_x, off_y = geometry[:4]
    return points * (pw, ph, pw) - (off_x, off_y, 0.0)


def choose_hand(hands: list[Hand], choice: str) -> Hand | None:
    """Pick the hand to follow; 'left'/'right' follow only that hand (never the other)."""
    if not hands:
        return None
    if choice == 'largest':
        return max(hands, key=lambda h: h.area)
    if choice == 'most_confident':
        return max(hands, key=lambda h: h.score)
    same = [h for h in hands if h.handedness == choice]
    return max(same, key=lambda h: h.score) if same else None


class Perceiver:
    """Runs Hands and Face Mesh on RGB frames; not thread-safe (one thread owns it)."""

    def __init__(self, config: PerceptionConfig | None = None) -> None:
        from rov_teleop_perception.face_tracker import FaceTracker
        from rov_teleop_perception.hand_tracker import HandTracker
        self.config = config or PerceptionConfig()
        self.config.validate()
        c = self.config
        self._hands = None
        self._face = None
        self._frames = 0
        if c.enable_hands:
            self._hands = HandTracker(
                max_num_hands=c.max_num_hands, model_complexity=c.model_complexity,
                landmark_complexity=c.landmark_complexity,
                min_detection_confidence=c.min_detection_confidence,
                min_tracking_confidence=c.min_tracking_confidence,
                static_image_mode=c.static_image_mode, search_interval=c.hand_search_interval,
                search_niceness=c.hand_search_niceness)
        self._pool: ThreadPoolExecutor | None = None
        if c.enable_face:
            self._face = FaceTracker(
                min_detection_confidence=c.min_detection_confidence,
                min_tracking_confidence=c.min_tracking_confidence,
                static_image_mode=c.static_image_mode)
        if self._hands is not None and self._face is not None:
            # LiteRT releases the GIL while a model runs: the face on a second thread
            # overlaps with the hands (camera -> MAVLink p99 11.3 ms against 12.4 ms with
            # the face after the hands on one thread, bench_chain.py, 2026-12-24).
            self._pool = helper_pool('face_mesh')

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        for model in (self._hands, self._face):
            if model is not None:
                model.close()
        self._hands = self._face = None

    def __enter__(self) -> 'Perceiver':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def prepare(self, rgb: np.ndarray) -> np.ndarray:
        """Return the processed image: mirrored when configured (what pixels refer to)."""
        # cv2.flip: numpy's reversed-stride copy took 8-12 ms per 640x480 frame here.
        return cv2.flip(rgb, 1) if self.config.mirror else rgb

    def process(self, rgb: np.ndarray,
                hands_done: Callable[[Perception], None] | None = None,
                face_done: Callable[[Perception], None] | None = None) -> Perception:
        """Run the models on one RGB uint8 frame (H, W, 3) of the camera, unmirrored.

        `hands_done` is called with the frame's hands as soon as they are known, before
        the face is waited for: the gripper's path does not wait for the head's.
        `face_done` is called once the face has run on this frame (`face_interval`). The
        background search for more hands starts only after both, so that it never
        competes with this frame's results on their way out.
        """
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f'expected an (H, W, 3) uint8 RGB image, got {rgb.shape} '
                             f'{rgb.dtype}')
        c = self.config
        image = self.prepare(rgb)
        height, width = image.shape[:2]
        padded, off_x, off_y = pad_image(image, c.pad_fraction)
        ph, pw = padded.shape[:2]
        padded.flags.writeable = False
        out = Perception(width=width, height=height)
        face_job = None
        run_face = self._face is not None and (
            c.static_image_mode or self._frames % c.face_interval == 0)
        self._frames += 1
        geometry = (pw, ph, off_x, off_y, width, height)
        if run_face and self._pool is not None:
            face_job = self._pool.submit(self._run_face, padded, geometry)
        if self._hands is not None:
            t0 = time.perf_counter()
            found = self._hands.process(padded, search=False)
            out.hands_ms = (time.perf_counter() - t0) * 1e3
            for lms in found:
                label = lms.handedness.lower()
                # MediaPipe labels hands as if the input were a mirrored selfie view.
                if not c.mirror:
                    label = 'left' if label == 'right' else 'right'
                out.hands.append(Hand(landmarks=to_pixels(lms.points, geometry),
                                      handedness=label, score=lms.handedness_score))
            out.hand = choose_hand(out.hands, c.hand_choice)
        if hands_done is not None:
            hands_done(out)
        if run_face:
            out.face_ran = True
            out.face, out.head, out.face_ms = face_job.result() if face_job is not None \
                else self._run_face(padded, geometry)
            if face_done is not None:
                face_done(out)
        if self._hands is not None:
            self._hands.search(padded)
        return out

    def _run_face(self, padded: np.ndarray, geometry: tuple
                  ) -> tuple[np.ndarray | None, HeadPose | None, float]:
        """Face Mesh, its points in pixels and the head pose, all on the face's thread.

        The conversion of the 468 points and the solver (2-3 ms here) used to run after
        the hands, on the frame's critical path; here they overlap with the hand models.
        """
        t0 = time.perf_counter()
        c = self.config
        width, height = geometry[4:]
        result = self._face.process(padded)
        face = head = None
        if result is not None:
            face = to_pixels(result.points, geometry)
            head = head_pose_from_face(face, width, height, c.mirror, c.focal_length_px)
        return face, head, (time.perf_counter() - t0) * 1e3
