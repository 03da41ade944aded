# An acoustic-like modem: lossy, and 1,200 bit/s each way. The cap counts MAVLink bytes
# only (a modem frames its own payload); queue_bytes is its buffer: about 2.7 s at the cap.
extends: lossy
name: thin
description: lossy (200 +- 50 ms, 5 % loss) under a 1,200 bit/s cap each way
bandwidth_bps: 1200
queue_bytes: 400
