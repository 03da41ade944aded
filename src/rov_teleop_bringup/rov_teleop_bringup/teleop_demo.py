# SPDX-License-Identifier: Apache-2.0
"""The main job: the whole teleoperation chain on a recorded operator session.

Starts the simulator (or connects to another MAVLink vehicle), the bridge, the mapping
and gesture nodes (and the landmark node for a video or a camera), arms the vehicle,
replays the operator session through the chain, then prints what the vehicle did and
writes plots of the run. With --console the operator console (rov_teleop_console) runs
in the run's graph for the whole run, and its URL is printed before the session starts.
SIGUSR1 ends the replay where it is: the run then ends as at the session's end (the tail
recorded, the summary and plots written), for a caller that has seen what it needed.

SIGINT (Ctrl-C), SIGTERM and SIGHUP stop the run one way (ChainRun.interrupt): the
operator input first, the commands neutral, every process of the run ended, the tether's
namespaces removed, the run bag closed; one line says where in the session it stopped,
and the exit code is 128 + the signal's number.

Each run is its own ROS graph: a free ROS domain leased for the run (ROS_DOMAIN_ID, where
the user set it, wins), printed in the summary. Inputs are checked before any node
starts (the session read to its end, a video or camera opened); a bad one ends the run
with one line and exit code 1.
"""
import argparse
import faulthandler
import json
from pathlib import Path
import signal
import sys

from rov_common.entry import exit_now

from rov_teleop_bringup.chain import (
    ChainConfig,
    ChainError,
    ChainRun,
    ChainStoppedError,
    default_session,
    session_position,
    stderr_progress,
)
from rov_teleop_bringup.run_bag import RunBag
from rov_teleop_bringup.session_report import plot, summarise, World


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='teleop_demo',
        description='Drive the ROV through the whole chain from a recorded operator session '
                    '(default: the bundled session), then print a summary and '
                    'write plots.')
    parser.add_argument('--session', type=Path, default=None,
                        help='operator session bag (default: the bundled operator_session)')
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--video', help='take the operator from a video file through the '
                        'landmark node (the gamepad still comes from the session)')
    source.add_argument('--camera', type=int, help='take the operator from a local camera '
                        '(OpenCV index) through the landmark node')
    parser.add_argument('--connection', help='MAVLink URL of a real vehicle or ArduSub SITL '
                        '(e.g. tcp:127.0.0.1:5760, udpin:0.0.0.0:14550); default: start rov_sim')
    parser.add_argument('--composed', action='store_true',
                        help='run all nodes in one process on one executor')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='run R times faster than real time on simulated time: the '
                        "simulator at speed R is every node's clock (default 1: real time; "
                        'not with --connection, --tether, --video or --camera)')
    parser.add_argument('--out', type=Path, default=Path('out/teleop_demo'),
                        help='folder for the run bag, logs, summary and plots')
    parser.add_argument('--tether', metavar='PROFILE',
                        help='put the vehicle behind an impaired tether: a preset (clean, '
                        'lossy, outage, thin, radio) or a profile file (docs/tether.md)')
    parser.add_argument('--no-arm', action='store_true',
                        help='do not arm the vehicle (commands then move nothing)')
    parser.add_argument('--console', action='store_true',
                        help='run the operator console beside the chain and print its URL')
    parser.add_argument('--console-port', type=int, default=8080,
                        help='TCP port of the console (default 8080; 0: any free port)')
    parser.add_argument('--no-rov-camera', action='store_true',
                        help='with --console: leave the ROV camera out (by default the '
                        'simulator streams it as RTP/H.264 and video_node receives it)')
    return parser.parse_args(argv)


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
# s without a progress line while the run starts after which the runner writes where each
# of its threads is to stderr, and goes on: every wait of the start has its own deadline
# (60 s at most), so a runner this quiet is stuck below Python, in a DDS call (seen twice
# in CI, the cause not yet found).
STALL_DUMP = 150.0


class Progress:
    """Say what the run does on stderr (the console's URL on stdout too); watch the start."""

    def __init__(self) -> None:
        self.playing = False

    def __call__(self, text: str) -> None:
        if text.startswith('operator console: '):
            print(text, flush=True)
        stderr_progress(text)
        if self.playing:
            return
        if text.startswith('playing '):
            self.playing = True
            faulthandler.cancel_dump_traceback_later()
        else:
            faulthandler.dump_traceback_later(STALL_DUMP)


def main(args: list[str] | None = None) -> None:
    opts = parse_args(sys.argv[1:] if args is None else args)
    session = opts.session or default_session()
    video = opts.video or (f'camera:{opts.camera}' if opts.camera is not None else None)
    config = ChainConfig(session=session, out_dir=opts.out, composed=opts.composed,
                         connection=opts.connection, rate=opts.rate, arm=not opts.no_arm,
                         video=video, quiet=False, tether=opts.tether,
                         play_topics=['/joy'] if video else None,
                         # the console shows the camera of a --video or --camera run
                         publish_camera=opts.console,
                         # started by the run, in its graph (its ROS domain)
                         console_port=opts.console_port if opts.console else None,
                         # and the ROV's camera, streamed as a BlueROV2 streams it
                         rov_camera=opts.console and not opts.no_rov_camera)
    if opts.tether and opts.console:
        config.tether_loopback = ("the console serves on this host's loopback, outside "
                                  'a topside namespace')
    run = ChainRun(config, progress=Progress())
    for sig in STOP_SIGNALS:
        signal.signal(sig, lambda signum, _: run.interrupt(signal.Signals(signum).name))
    signal.signal(signal.SIGUSR1, lambda *_: run.end_session())
    try:
        bag = run.run()
    except ChainStoppedError:
        stopped(run)
    except ChainError as err:
        sys.exit(f'teleop_demo: {err}')
    if run.stopped_by:  # a signal while the run was ending: stopped all the same
        stopped(run)
    world = World.from_params(*run.sim_param_files())
    recorded = RunBag(bag)   # read once for the summary, the plots and the camera strip
    summary, series = summarise(recorded, world)
    summary.domain_id, summary.domain_source = run.domain_id, run.domain_source
    summary.bridge_respawns = run.bridge_respawns
    strip = camera_strip(recorded, world) if summary.ground_truth else None
    png = plot(series, opts.out / 'run.png', title=f'teleoperation run: {session.name}',
               world=world, strip=strip)
    report = dict(summary.__dict__)
    if run.tether_counters is not None:
        report['tether'] = run.tether_counters
    (opts.out / 'summary.json').write_text(json.dumps(report, indent=2))
    print('\n== run summary ==')
    print(summary.text())
    if run.tether_counters is not None:
        print(tether_text(run.tether_counters))
    print(f'\nplots: {png}\nrun bag: {bag}\nlogs: {opts.out / "logs"}')


def stopped(run: ChainRun) -> None:
    """Say in one line where the session was stopped, and exit 128 + the signal's number."""
    at, length = session_position(run.config.session, run.bag_path)
    where = (f'at {at:.1f} s of the {length:.1f} s session' if at is not None
             else 'before the session started')
    bag = run.bag_path if (run.bag_path / 'metadata.yaml').is_file() else 'none'
    print(f'teleop_demo: interrupted by {run.stopped_by} {where} '
          f'({run.config.session.name}); every process of the run stopped; run bag: {bag}',
          file=sys.stderr, flush=True)
    # Every process of the run has ended and the runner's own ROS client is closed.
    exit_now(128 + signal.Signals[run.stopped_by].value)


def camera_strip(bag: Path | RunBag, world: World) -> list | None:
    """Return the ROV camera frames for run.png, or None (with a line) where they fail."""
    from rov_teleop_bringup.camera_strip import strip_frames
    try:
        return strip_frames(bag, world.params) or None
    except (ValueError, ImportError) as err:   # a world rov_sim refuses, no rov_sim
        print(f'teleop_demo: no ROV camera strip in run.png: {err}', file=sys.stderr)
        return None



def tether_text(stats: dict) -> str:
    """Say where the run went and what the relay did to each direction, for the summary."""
    if stats.get('mode') == 'namespaces':
        where = 'across namespaces ' + ' / '.join(stats.get('namespaces', []))
    else:
        where = f"on loopback: {stats.get('loopback_reason') or 'not asked for'}"
    lines = [f"tether {stats['profile']['name']} {where}:"]
    for name, d in stats['directions'].items():
        lines.append(
            f"  {name}: {d['received']} packets, {d['forwarded']} forwarded, dropped "
            f"{d['dropped_loss']} loss / {d['dropped_burst']} burst / {d['dropped_outage']} "
            f"outage / {d['dropped_queue']} queue, {d['duplicated']} duplicated, "
            f"{d['reordered']} reordered; delay p50 {d['delay_ms_p50']} ms; "
            f"{d['bytes_per_s_in']:.0f} B/s in")
    for outage in stats.get('outages', []):
        lines.append(f"  outage {outage['end'] - outage['start']:.1f} s")
    return '\n'.join(lines)


if __name__ == '__main__':
    main()
