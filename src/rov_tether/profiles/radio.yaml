# A radio telemetry link (SiK-like, 115,200 bit/s air rate): short bursts of loss.
name: radio
description: 30 +- 10 ms, 115,200 bit/s, bursty loss (Gilbert-Elliott, about 2 %)
seed: 7
delay_ms: 30
jitter_ms: 10
bandwidth_bps: 115200
queue_bytes: 8192
burst:
  p_enter: 0.005
  p_leave: 0.25
  loss_good: 0.0
  loss_bad: 1.0
