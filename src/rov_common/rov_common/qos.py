"""The suite's QoS profiles, chosen once (docs/interfaces.md explains each choice).

- COMMANDS: what the operator wants now. Reliable, so a command is not lost on an idle
  link, but keep-last 1: a slow subscriber gets the newest command, never a queue of
  stale ones to work through.
- LATCHED: state a late subscriber needs at once (engaged, grasped, vehicle state).
  Reliable and transient-local, keep-last 1: it is published on change, and a subscriber
  that joins later gets the last value without waiting for a republish. A subscriber
  that wants the latched value must use LATCHED too (a volatile subscriber still
  connects, but only sees what comes after it joined).
- SENSOR: camera frames, landmarks, head pose, telemetry streams: the sensor-data
  profile (best effort, small depth). A lost sample is replaced by the next one.
- EVENTS: discrete records where each one matters to a person (the vehicle's STATUSTEXT
  log): reliable with room for a burst.
"""
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    qos_profile_sensor_data,
    QoSProfile,
    ReliabilityPolicy,
)

COMMANDS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
SENSOR = qos_profile_sensor_data
EVENTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
