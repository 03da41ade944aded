# Default profile: what QGroundControl / Cockpit do on a tether (Ethernet, no rate limits).
# Every parameter is listed in docs/rov_mavlink_bridge.md.
mavlink_bridge:
  ros__parameters:
    connection: tcp:127.0.0.1:5760
    system_id: 255
    target_system: 0
    heartbeat_rate: 1.0
    heartbeat_timeout: 3.0
    # MANUAL_CONTROL: QGroundControl and Cockpit send 25 Hz (QGC Joystick axis frequency
    # default, Cockpit's 40 ms loop); ArduSub applies each one as it comes and only times
    # out after FS_PILOT_TIMEOUT. 30 Hz lets each command of a 30 fps camera leave at once;
    # at most 30 per second over any window, repeated at 30 Hz when commands stop.
    control_rate: 30.0
    send_immediately: true
    suppress_unchanged: false
    stale_timeout: 0.5
    max_forward_speed: 0.95
    max_lateral_speed: 0.7
    max_vertical_speed: 0.67
    max_yaw_rate: 1.41
    depth_rate: 2.0
    depth_tolerance: 0.1
    depth_source: vfr_hud
    tilt_method: mount_control
    gripper_mode: servo
    gripper_channel: 11
    gripper_open_sign: -1   # below 1500 us opens (GRIP_RELEASE 1100), above closes
    gripper_refresh: 1.0
    stop_other_streams: false
    pilot_timeout: 1.0      # FS_PILOT_TIMEOUT set on the vehicle on connect (s)
