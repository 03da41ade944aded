# lossy, and the tether goes dark once for 10 s, 30 s after the schedule starts (the relay's
# start, or its SIGUSR1 / RelayHandle.restart_schedule()).
extends: lossy
name: outage
description: lossy (200 +- 50 ms, 5 % loss) plus one 10 s outage at 30 s
outages:
  - {start_s: 30, duration_s: 10}
