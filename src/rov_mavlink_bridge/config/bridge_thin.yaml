# Low-bandwidth profile for acoustic / optical modems and long thin tethers (1,200 bit/s,
# about 150 B/s each way). Budget towards the vehicle: at most 120 B/s from the control
# loop plus a 0.25 Hz GCS HEARTBEAT (21 B / 4 s), under the 125 B/s the link allows for
# commands.
# - MANUAL_CONTROL at 5 Hz (23 B), no immediate send, an unchanged command only every
#   0.6 s as a keepalive, never a tick late (the budget is kept for it); FS_PILOT_TIMEOUT is
#   set to 3 s (ArduSub's maximum). At 2 s one keepalive lost to the link left 4.2 s and
#   the thin main job disarmed; at 1 s a keepalive 0.6 s late plus one lost still reached
#   3 s. At 0.6 s one lost leaves about 1.3 s at the vehicle, two lost about 2 s
#   (docs/tether.md); the bridge refuses 2 x keepalive_period + a tick >= pilot_timeout.
# - ArduSub counts MANUAL_CONTROL from its GCS as GCS presence (GCS failsafe), so the
#   HEARTBEAT can be rare while sticks flow; the 1 s keepalive stays under FS_GCS_TIMEOUT.
# - command_budget: one message per tick, depth / tilt / gripper folded into the 5 Hz
#   ticks (on change, tilt from 2 degrees of change; a moving gripper's PWM re-sent each
#   second on the aux turns: one lost to the 5 % loss once left the jaws moving the old
#   way for 3 s and the sample short of the drop zone).
# - all vehicle streams stopped on connect, then only what the topics need, about 110 B/s
#   with the vehicle's heartbeat; checked on the vehicle's own stream and re-requested.
# - ack_timeout allows for a modem queue of 2.7 s each way.
mavlink_bridge:
  ros__parameters:
    connection: tcp:127.0.0.1:5760
    heartbeat_rate: 0.25
    heartbeat_timeout: 5.0
    control_rate: 5.0
    send_immediately: false
    suppress_unchanged: true
    keepalive_period: 0.6
    pilot_timeout: 3.0  # FS_PILOT_TIMEOUT: above 2 x keepalive_period + a tick
    stale_timeout: 1.0
    depth_rate: 0.5
    gripper_refresh: 1.0
    command_budget: 120.0
    aux_max_wait: 1.0
    tilt_min_change: 0.035
    ack_timeout: 8.0
    stop_other_streams: true
    stream_check_window: 10.0
    stream_rates:
      - ATTITUDE:1
      - VFR_HUD:1
      - SYS_STATUS:0.1
      - SERVO_OUTPUT_RAW:0.2
      - NAMED_VALUE_FLOAT:0.2
