# SPDX-License-Identifier: Apache-2.0
"""Hand tracking with the palm detector off the critical path (docs/perception.md).

MediaPipe's legacy Hands graph runs its palm detector on every frame while it tracks fewer
hands than `max_num_hands`. The operator shows one hand and keeps the other on the
gamepad, so with the default of two hands the detector ran on every frame and doubled the
cost. This tracker uses the same models, region rules and thresholds as the legacy graph,
driven from Python instead:

- every frame, the hand landmark model runs on the region of each tracked hand, taken
  from that hand's landmarks in the previous frame;
- when no hand is tracked, or every tracked hand was just lost, the palm detector runs
  on the frame itself before the landmarks, as the legacy graph does, so a hand is found
  in the first frame it shows (or again in the frame its track was lost);
- while at least one but fewer than `max_num_hands` hands are tracked, the lite palm
  detector runs on a background thread on every `search_interval`-th frame. A palm it
  finds where no hand is tracked is checked there too, with the landmark model (a false
  palm, e.g. in a face, is dropped off the critical path), and a confirmed hand joins the
  tracking in the next frame. So a second hand (the one on the gamepad) is tracked, and
  `hand_choice` can choose between the two, at most `search_interval` frames plus one
  detection later than in the legacy graph. That thread runs `search_niceness` steps
  nicer than the caller: on two cores the search then takes a core only when the frame's
  own models leave it free, instead of slowing the frame that overlaps it.

Both models run directly on LiteRT (landmark_models.py, palm_detection.py), one thread
each, without MediaPipe's graph around them.
"""
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np

from rov_teleop_perception.landmark_models import HandLandmarkModel, Landmarks, Rect
from rov_teleop_perception.palm_detection import PalmDetector
from rov_teleop_perception.threads import helper_pool

# The legacy graph's AssociationNormRectCalculator treats rectangles that overlap this
# much (intersection over union) as the same hand (min_similarity_threshold 0.5).
SAME_HAND_IOU = 0.5
# A palm found by the search is a tracked hand when its region covers more than this
# share of the smaller box: palm regions are drawn larger than landmark regions, so
# IoU alone let about one search in fifteen add the tracked hand a second time.
SAME_HAND_COVER = 0.5


def rect_iou(a: Any, b: Any, width: int, height: int) -> float:
    """Intersection over union of two NormalizedRects' upright boxes, in pixels."""
    inter, aa, ba = _overlap(a, b, width, height)
    union = aa + ba - inter
    return inter / union if union > 0.0 else 0.0


def rect_cover(a: Any, b: Any, width: int, height: int) -> float:
    """Intersection of two NormalizedRects' upright boxes over the smaller box's area."""
    inter, aa, ba = _overlap(a, b, width, height)
    smaller = min(aa, ba)
    return inter / smaller if smaller > 0.0 else 0.0


def _overlap(a: Any, b: Any, width: int, height: int) -> tuple[float, float, float]:
    boxes = []
    for r in (a, b):
        w, h = r.width * width, r.height * height
        cx, cy = r.x_center * width, r.y_center * height
        boxes.append((cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2, w * h))
    (ax0, ay0, ax1, ay1, aa), (bx0, by0, bx1, by1, ba) = boxes
    iw = max(0.0, min(ax1, bx1) - max(ax0, bx0))
    ih = max(0.0, min(ay1, by1) - max(ay0, by0))
    return iw * ih, aa, ba


class HandTracker:
    """Hand landmarks per frame, palm detection only to find hands; one thread calls it."""

    def __init__(self, max_num_hands: int = 2, model_complexity: int = 1,
                 landmark_complexity: int = 1,
                 min_detection_confidence: float = 0.5, min_tracking_confidence: float = 0.5,
                 static_image_mode: bool = False, search_interval: int = 5,
                 search_niceness: int = 10) -> None:
        self.max_num_hands = max_num_hands
        self.static_image_mode = static_image_mode
        self.search_interval = max(1, int(search_interval))
        self.min_tracking_confidence = float(min_tracking_confidence)
        self._landmarks = HandLandmarkModel(landmark_complexity)
        self._detect = PalmDetector(model_complexity, min_detection_confidence, max_num_hands)
        self._search: PalmDetector | None = None
        self._search_landmarks: HandLandmarkModel | None = None
        self._pool: ThreadPoolExecutor | None = None
        if not static_image_mode and max_num_hands > 1:
            # Its own models, since it may run while the frame itself needs a detection
            # (every tracked hand lost); the lite palm model: it only has to find a hand,
            # the landmark model then tracks it.
            self._pool = helper_pool('palm_search', search_niceness)
            self._search = PalmDetector(0, min_detection_confidence, max_num_hands)
            self._search_landmarks = HandLandmarkModel(landmark_complexity)
        self._rois: list[Rect] = []
        self._pending: Future | None = None
        self._frames_since_search = 0
        self.detections_inline = 0      # frames whose detection was on the critical path
        self.detections_now = False     # this frame's detection ran inline
        self.searches = 0               # background searches started
        self.hands_joined = 0           # hands the background search added

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    @property
    def tracked(self) -> int:
        """Hands tracked into the next frame."""
        return len(self._rois)

    def process(self, image: np.ndarray, search: bool = True) -> list[Landmarks]:
        """Return the landmarks of each hand in an RGB frame (normalised to the frame).

        They are normalised as the legacy Hands solution gives them, with its handedness.
        With `search` false the background search is left to the caller (`search`), to
        start once the frame's results are out.
        """
        size = image.shape[1], image.shape[0]
        self.detections_now = False
        if self.static_image_mode:
            rois = self._detect_now(image)
        else:
            rois = list(self._rois)
            rois += self._joined(rois, size)
            if not rois:
                rois = self._detect_now(image)
        found, next_rois = self._track(image, rois)
        if not found and rois and not self.static_image_mode and not self.detections_now:
            # Every tracked hand lost (a fast move): look for it in this very frame.
            found, next_rois = self._track(image, self._detect_now(image))
        if not self.static_image_mode:
            self._rois = next_rois[:self.max_num_hands]
            if search:
                self.search(image)
        return found[:self.max_num_hands]

    def _track(self, image: np.ndarray, rois: list[Rect]
               ) -> tuple[list[Landmarks], list[Rect]]:
        """Landmarks in each region, and the next frame's regions."""
        size = image.shape[1], image.shape[0]
        found: list[Landmarks] = []
        next_rois: list[Rect] = []
        for roi in rois:
            out = self._landmarks.process(image, roi)
            if not out.presence >= self.min_tracking_confidence:
                continue            # lost (a NaN from the model counts as lost too)
            # Two regions that converged on one hand: keep the first (the older track).
            if any(rect_iou(out.next_roi, r, *size) > SAME_HAND_IOU for r in next_rois):
                continue
            found.append(out)
            next_rois.append(out.next_roi)
        return found, next_rois

    def _detect_now(self, image: np.ndarray) -> list[Rect]:
        self.detections_now = True
        self.detections_inline += 1
        self._frames_since_search = 0
        return self._detect.process(image)

    def _joined(self, tracked: list[Rect], size: tuple[int, int]) -> list[Rect]:
        """Return new hands from a finished background search that no tracked one covers."""
        if self._pending is None or not self._pending.done():
            return []
        future, self._pending = self._pending, None
        new = []
        for roi in future.result():
            if len(tracked) + len(new) >= self.max_num_hands:
                break
            if all(rect_cover(roi, r, *size) <= SAME_HAND_COVER for r in tracked + new):
                new.append(roi)
        self.hands_joined += len(new)
        return new

    def search(self, image: np.ndarray) -> None:
        """Start a background search for more hands in this frame, when one is due."""
        self._frames_since_search += 1
        if (self._pool is None or self._pending is not None or not self._rois
                or len(self._rois) >= self.max_num_hands
                or self._frames_since_search < self.search_interval):
            return
        self._frames_since_search = 0
        self.searches += 1
        self._pending = self._pool.submit(self._run_search, image, list(self._rois))

    def _run_search(self, image: np.ndarray, tracked: list[Rect]) -> list[Rect]:
        """Palms not yet tracked, confirmed by the landmark model: their next regions."""
        size = image.shape[1], image.shape[0]
        confirmed: list[Rect] = []
        for roi in self._search.process(image):
            if any(rect_cover(roi, r, *size) > SAME_HAND_COVER for r in tracked + confirmed):
                continue
            out = self._search_landmarks.process(image, roi)
            if out.presence >= self.min_tracking_confidence:
                confirmed.append(out.next_roi)
        return confirmed
