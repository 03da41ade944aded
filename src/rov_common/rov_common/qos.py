# SPDX-License-Identifier: Apache-2.0
"""The suite's QoS profiles, chosen once (docs/interfaces.md explains each choice).

- COMMANDS: what the operator wants now. Reliable, so a command is not lost on an idle
  link, but keep-last 1: a slow subscriber gets the newest command, never a queue of
  stale ones to work through.
- COMMANDS_SUBSCRIBER: the subscription side of a command topic (the bridge's). Best
  effort, keep-last 1, volatile. It matches a COMMANDS (reliable) publisher, so nothing
  changes on one host; across a lossy tether it stops paying for repairs: the next
  command (40 ms later) replaces a lost one sooner than a NACK round trip repairs it, and a
  repaired command is stale anyway (measured in docs/tether.md: reliable made commands
  staler, p99 486 vs 351 ms, with 5 % loss and 200 ms delay).
- LATCHED: state a late subscriber needs at once (engaged, grasped, vehicle state).
  Reliable and transient-local, keep-last 1: it is published on change, and a subscriber
  that joins later gets the last value without waiting for a republish. A subscriber
  that wants the latched value must use LATCHED too (a volatile subscriber still
  connects, but only sees what comes after it joined).
- SENSOR: camera frames, landmarks, head pose, telemetry streams: the sensor-data
  profile (best effort, small depth). A lost sample is replaced by the next one.
- EVENTS: discrete records where each one matters to a person: reliable with room for a
  burst.
- LOG: a log a person reads, where one who starts reading later wants the recent lines
  too (the vehicle's STATUSTEXT on vehicle/status_text): EVENTS made transient local,
  like /rosout. A subscriber that wants the history must use LOG too.
"""
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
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
COMMANDS_SUBSCRIBER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                 reliability=ReliabilityPolicy.BEST_EFFORT,
                                 durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
SENSOR = qos_profile_sensor_data
EVENTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
LOG = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                 reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)

# rclpy gives every publisher and subscription two QoS-event handlers by default (the
# incompatible-QoS and incompatible-type warnings). Each is a Python waitable that the
# executor walks on every wake-up: with 18 of them a callback cost 0.09-0.14 ms of CPU
# instead of 0.25-0.27 ms (docs/benchmarks.md). The nodes on the camera-to-MAVLink path
# (and the console) create theirs without; the DDS layer still refuses mismatched QoS
# and types, only the warning in that node's log is gone.
QUIET_SUBSCRIPTION = SubscriptionEventCallbacks(use_default_callbacks=False)
QUIET_PUBLISHER = PublisherEventCallbacks(use_default_callbacks=False)
