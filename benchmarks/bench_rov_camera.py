# SPDX-License-Identifier: Apache-2.0
"""Does the control chain pay for the ROV camera? The main job with and without it.

Run: . tools/env.sh && python benchmarks/bench_rov_camera.py [--order off,on,on@15] [--fps 30]

Each run is the main job as `./run.sh --console` makes it (rov_teleop_bringup.chain on the
bundled session, every node its own process) with the operator console and one headless
Chromium showing it. `on`: the simulator renders its camera at --fps (640x480) and streams
it as RTP/H.264 to video_node, which publishes camera/* for the console (the default of
`--console`); `off`: the same without the ROV camera (`--no-rov-camera`). It prints the
command latency the main job's summary reports (input stamp -> MAVLink send, the bridge's
command_latency topics) for each run, the change from off to on (goal: within 10 %), what
the camera delivered, each process's CPU share over 10 s of the session (a figure the
machine's load moves less than a latency), and the machine, the date and the load.
Alternate the order (off,on,on,off) where the machine's load drifts.
"""
import argparse
import datetime
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))
# The console's browser support is test support, in its test folder (not installed).
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / 'rov_teleop_console'
                       / 'test'))
from bench_perception import cpu_seconds, load, machine


def camera_fps(domain: int, seconds: float = 5.0) -> float:
    """Count camera/camera_info messages for a few seconds in the run's domain."""
    probe = (
        'import time, rclpy\n'
        'from sensor_msgs.msg import CameraInfo\n'
        'from rov_common.qos import SENSOR\n'
        'rclpy.init(); n = rclpy.create_node("rov_camera_probe"); c = []\n'
        'n.create_subscription(CameraInfo, "/camera/camera_info", c.append, SENSOR)\n'
        'end = time.monotonic() + 2\n'
        'while time.monotonic() < end: rclpy.spin_once(n, timeout_sec=0.1)\n'
        f'c.clear(); end = time.monotonic() + {seconds}\n'
        'while time.monotonic() < end: rclpy.spin_once(n, timeout_sec=0.1)\n'
        f'print(len(c) / {seconds})\n')
    out = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                         timeout=120, env={**os.environ, 'ROS_DOMAIN_ID': str(domain)})
    try:
        return float(out.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return float('nan')


def cpu_shares(pids: dict[str, int], seconds: float) -> dict[str, float]:
    """Return each process's share of one core (%) over the next `seconds`."""
    before = {name: cpu_seconds(pid) for name, pid in pids.items()}
    time.sleep(seconds)
    return {name: (cpu_seconds(pid) - before[name]) / seconds * 100.0
            for name, pid in pids.items()}


def one_run(rov_camera: bool, fps: float, out: Path) -> tuple[dict, float, dict]:
    """Run the main job with the console and a browser: (latency, camera fps, CPU %)."""
    import threading

    from console_testing.browser import open_chromium, wait_for
    from rov_common.domains import isolated_domain
    from rov_common.processes import free_port
    from rov_teleop_bringup.chain import ChainConfig, ChainRun, default_session, SIM
    from rov_teleop_bringup.session_report import summarise
    out.mkdir(parents=True, exist_ok=True)
    domain, lease = isolated_domain()
    driver, _ = open_chromium()
    seen: list[float] = []
    shares: dict[str, float] = {}
    try:
        # The run starts the console in its own graph, as ./run.sh --console does.
        config = ChainConfig(session=default_session(), out_dir=out, domain_id=domain,
                             publish_camera=True, rov_camera=rov_camera,
                             console_port=free_port(),
                             extra_params={SIM: {'camera_fps': fps}})
        run = ChainRun(config)

        def probe() -> None:
            wait_for(lambda: run.console_url is not None, 120, 'the console')
            driver.get(run.console_url)
            wait_for(lambda: driver.execute_script('return document.readyState') ==
                     'complete', 30, 'the page')
            time.sleep(20)   # the session playing
            pids = {p.name: p.pid for p in run.processes if p.name != 'bag_record'}
            shares.update(cpu_shares(pids, 10.0))
            seen.append(camera_fps(domain))
        thread = threading.Thread(target=probe, daemon=True)
        thread.start()
        bag = run.run()
        thread.join(60)
    finally:
        driver.quit()
        if lease is not None:
            lease.close()
    return summarise(bag)[0].latency_ms, (seen[0] if seen else float('nan')), shares


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--order', default='off,on',
                        help='runs, comma-separated: off, on (at --fps) or on@FPS (e.g. '
                        'off,on,on@15,off)')
    parser.add_argument('--fps', type=float, default=30.0,
                        help='ROV camera rate of the "on" runs (default 30, the default)')
    args = parser.parse_args()
    out = Path(tempfile.mkdtemp(prefix='bench_rov_camera_'))
    print(f'machine: {machine()}; '
          f'{datetime.datetime.now().astimezone():%Y-%m-%d %H:%M %Z}; shared machine')
    results: dict[str, list[dict]] = {}
    for n, kind in enumerate(args.order.split(',')):
        on, _, rate = kind.partition('@')
        if on not in ('on', 'off'):
            parser.error(f'--order: {kind!r} is not on, on@FPS or off')
        fps_asked = float(rate) if rate else args.fps
        key = f'on@{fps_asked:g}' if on == 'on' else 'off'
        before = load()
        figures, fps, shares = one_run(on == 'on', fps_asked, out / f'{n}_{key}')
        results.setdefault(key, []).append(figures)
        camera = (f'ROV camera {fps_asked:g} fps asked, {fps:.1f} fps on camera/camera_info'
                  if on == 'on' else 'no ROV camera')
        print(f'{key:6s}: command latency p50 {figures["p50"]:6.2f} ms, p99 '
              f'{figures["p99"]:6.2f} ms, max {figures["max"]:7.2f} ms (n={figures["n"]:.0f});'
              f' {camera}; {before} -> {load()}', flush=True)
        print('        CPU, % of one core over 10 s of the session: ' + ', '.join(
            f'{name} {share:.0f}' for name, share in sorted(shares.items())), flush=True)
    off = results.get('off')
    for key, runs in results.items():
        if key == 'off' or not off:
            continue
        for q in ('p50', 'p99'):
            with_it = sum(f[q] for f in runs) / len(runs)
            without = sum(f[q] for f in off) / len(off)
            print(f'{q}: with the ROV camera ({key}) {with_it:.2f} ms against {without:.2f} '
                  f'ms without: {(with_it - without) / without * 100:+.1f} % (goal: within '
                  '10 %)')
    print(f'runs in {out}')


if __name__ == '__main__':
    main()
