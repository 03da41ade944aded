# No impairment: the relay only forwards and counts (a baseline for the other profiles).
name: clean
description: forwards every packet at once, counting it
seed: 1
