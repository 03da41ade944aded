# A long Ethernet-over-powerline tether on a bad day: 200 +- 50 ms one way, 5 % loss.
name: lossy
description: 200 +- 50 ms one way (uniform jitter), 5 % independent loss, both directions
seed: 12
delay_ms: 200
jitter_ms: 50
jitter: uniform
loss: 0.05
