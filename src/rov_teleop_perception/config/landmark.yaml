# landmark_node parameters (docs/perception.md lists units and ranges).
landmark_node:
  ros__parameters:
    source: ''                  # '' = image_raw topics; camera:N; or a video file path
    source_rate: 0.0            # Hz, 0 = the video's own rate / the camera's
    source_loop: false
    frame_id: camera
    hand_choice: largest        # largest | most_confident | left | right
    mirror: true                # the gesture training data was mirrored (selfie view)
    model_complexity: 1         # palm detector: 0 lite, 1 full
    landmark_complexity: 0      # hand landmark model (every frame): 0 lite, 1 full
    min_detection_confidence: 0.5
    min_tracking_confidence: 0.5
    static_image_mode: false    # true for unrelated photos, false for a video stream
    max_num_hands: 2
    hand_search_interval: 5     # frames between background searches for more hands
    hand_search_niceness: 10    # the search runs this much nicer than the frame's models
    enable_hands: true
    enable_face: true
    pad_fraction: 0.0           # ~0.25 for tightly cropped hand images
    focal_length_px: 0.0        # 0 = image width
    source_image_rate: 0.0      # Hz: republish a source's frames on image_raw/compressed
    face_interval: 1            # frames: Face Mesh and head/pose on every this many
    adapt_to_budget: true       # degrade (face rate, then lite hands) instead of dropping
    budget_window: 30           # frames per judgement of the frame budget
    publish_debug_image: false
    cpu_wakeup_latency: 0       # us; 0: CPUs poll between frames (needs root); -1: no request
    diagnostics_period: 1.0     # s
