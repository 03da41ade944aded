# gesture_node parameters (docs/gesture.md lists units and ranges).
gesture_node:
  ros__parameters:
    model: paper                  # shipped model: paper (1,092 parameters) or distances
    model_path: ''                # a model file (.npz); empty: the shipped `model`
    open_threshold: 0.7           # P(open) >= this: evidence for open
    close_threshold: 0.3          # P(open) <= this: evidence for closed
    min_dwell_frames: 3           # consecutive frames of evidence to switch
    min_dwell_time: 0.0           # s the evidence must last to switch (source stamps)
    forget_after: 0.5             # s without a hand before the state is forgotten
    openness_veto: true           # the geometry vetoes network evidence against it
    veto_threshold: 0.7           # openness >= this vetoes "closed"; <= 1 - this, "open"
    openness_time_constant: 0.15  # s, low-pass on hand_openness (0: raw)
    diagnostics_period: 1.0       # s between /diagnostics reports
