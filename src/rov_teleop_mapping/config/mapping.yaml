# Parameters of mapping_node (docs/mapping.md explains each one and its units).
mapping_node:
  ros__parameters:
    # Each command topic goes out at least at rate. A new head pose (cmd_vel, tilt) or
    # hand state (gripper) goes out at once, each topic at most one per min_interval on
    # average (a token bucket with half an interval of slack): just under one frame of a
    # 30 fps camera, so every frame's command leaves at once, an early one after a late
    # one too. A neutral command never waits.
    rate: 25.0
    min_interval: 0.03
    twist_stamped: true
    base_frame: base_link
    depth_frame: odom
    # u = sat_U(G clip_A(a)). Rows u: tilt rad, yaw rate rad/s, forward m/s, vertical m/s
    # (+ up), gripper speed. Columns a: head pitch rad (+ up), head yaw rad (+ left),
    # forward stick, depth stick, hand openness - 0.5. The paper's intuitive map: diagonal,
    # each operator box onto its robot box (the identity in normalised coordinates).
    gain: [1.5707963267948966, 0.0, 0.0, 0.0, 0.0,
           0.0, 1.0, 0.0, 0.0, 0.0,
           0.0, 0.0, 0.5, 0.0, 0.0,
           0.0, 0.0, 0.0, 0.3, 0.0,
           0.0, 0.0, 0.0, 0.0, 2.0]
    a_min: [-0.5, -0.6, -1.0, -1.0, -0.5]
    a_max: [0.5, 0.6, 1.0, 1.0, 0.5]
    u_min: [-0.7853981633974483, -0.6, -0.5, -0.3, -1.0]
    u_max: [0.7853981633974483, 0.6, 0.5, 0.3, 1.0]
    dead_band: [0.05, 0.08, 0.05, 0.05, 0.15]
    tau: [0.15, 0.2, 0.3, 0.3, 0.3]
    rate_limit: [1.5, 1.5, 0.5, 0.6, 2.0]
    head_timeout: 0.5
    hand_timeout: 0.5
    joy_timeout: 0.5
    odom_timeout: 0.5
    depth_timeout: 1.0
    # Xbox-style pad on joy_node: left stick vertical drives forward, right stick
    # vertical the vertical rate, LB is the deadman, Y recalibrates, X toggles yaw mode.
    axis_forward: 1
    axis_depth: 4
    scale_forward: 1.0
    scale_depth: 1.0
    enable_button: 4
    recalibrate_button: 3
    mode_button: 2
    yaw_mode: rate
    heading_kp: 1.0
    heading_scale: 1.0
    max_depth: 100.0
    initial_depth: 0.0
    wait_for_depth: true
    quaternion_tolerance: 0.1
    max_dt: 0.2
