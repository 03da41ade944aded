# Low-bandwidth profile for acoustic / optical modems and long thin tethers.
# - MANUAL_CONTROL at 5 Hz, no immediate send, and an unchanged command only every
#   2 s as a keepalive; FS_PILOT_TIMEOUT is set to 3 s, above that keepalive.
# - depth target re-sent at 0.5 Hz, a moving gripper PWM never refreshed.
# - all vehicle streams stopped on connect, then only what the topics need requested.
mavlink_bridge:
  ros__parameters:
    connection: tcp:127.0.0.1:5760
    heartbeat_rate: 1.0
    heartbeat_timeout: 5.0
    control_rate: 5.0
    send_immediately: false
    suppress_unchanged: true
    keepalive_period: 2.0
    pilot_timeout: 3.0  # FS_PILOT_TIMEOUT: above the keepalive period
    stale_timeout: 1.0
    depth_rate: 0.5
    gripper_refresh: 0.0
    stop_other_streams: true
    stream_rates:
      - ATTITUDE:2
      - VFR_HUD:1
      - SYS_STATUS:0.2
      - SERVO_OUTPUT_RAW:0.5
      - NAMED_VALUE_FLOAT:0.5
