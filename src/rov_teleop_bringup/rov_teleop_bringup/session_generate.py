# SPDX-License-Identifier: Apache-2.0
"""session_generate: write the scripted operator session, or one from a video.

The landmark-level session is session.py's; `--from-video` writes an image-level one
(video_session.py). This module is the program around both, so that neither imports the
other.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys

from rov_bag_tools.bagio import BagError

from rov_teleop_bringup.session import mapping_defaults, SessionConfig, write_session
from rov_teleop_bringup.video_session import write_video_session


def parse_args(argv: list[str]) -> argparse.Namespace:
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument('--mapping-config', default=None)
    known, _ = pre.parse_known_args(argv)
    try:
        defaults = SessionConfig(**mapping_defaults(known.mapping_config))
    except BagError as err:
        print(f'session_generate: error: {err}', file=sys.stderr)
        sys.exit(2)
    parser = argparse.ArgumentParser(
        prog='session_generate',
        description='Write the scripted operator session bag (deterministic for a seed), '
                    'or with --from-video an image-level session from a video.')
    parser.add_argument('--out', default='bags/operator_session', help='bag folder to write')
    parser.add_argument('--from-video', default=None, metavar='FILE',
                        help='write an image-level session instead: every frame of FILE as '
                        'JPEG on /image_raw/compressed beside a /joy script (not for '
                        'committing: built at test time from ../shared/data)')
    parser.add_argument('--gamepad-only', action='store_true',
                        help='with --from-video: write only the /joy script, as long as the '
                        'video, to play beside `run.sh --video FILE --session BAG`')
    parser.add_argument('--jpeg-quality', type=int, default=85,
                        help='JPEG quality of --from-video frames (1-100)')
    parser.add_argument('--max-side', type=int, default=640,
                        help='--from-video frames are scaled so their longer side is at '
                        'most this (pixels)')
    parser.add_argument('--force', action='store_true', help='replace an existing bag')
    parser.add_argument('--mapping-config', default=None, metavar='YAML',
                        help='take the Joy index defaults from this mapping.yaml (default: '
                        "rov_teleop_mapping's installed one, when present)")
    parser.add_argument('--seed', type=int, default=defaults.seed, help='noise seed')
    parser.add_argument('--forward-axis', type=int, default=defaults.forward_axis,
                        help='Joy axis of the forward stick (+ forward)')
    parser.add_argument('--depth-axis', type=int, default=defaults.depth_axis,
                        help='Joy axis of the depth stick (+ up: shallower)')
    parser.add_argument('--enable-button', type=int, default=defaults.enable_button,
                        help='Joy button held as the enable deadman')
    parser.add_argument('--joy-rate', type=float, default=defaults.joy_rate,
                        help='Joy messages per second (20-50)')
    args = parser.parse_args(argv)
    if not 20.0 <= args.joy_rate <= 50.0:
        parser.error('--joy-rate must be within 20..50 Hz')
    for name in ('forward_axis', 'depth_axis'):
        if not 0 <= getattr(args, name) < defaults.num_axes:
            parser.error(f'--{name.replace("_", "-")} must be within 0..{defaults.num_axes - 1}')
    if args.forward_axis == args.depth_axis or args.forward_axis in (2, 5) or \
            args.depth_axis in (2, 5):
        parser.error('forward and depth axes must differ and not be the triggers (2, 5)')
    if not 0 <= args.enable_button < defaults.num_buttons:
        parser.error(f'--enable-button must be within 0..{defaults.num_buttons - 1}')
    if args.gamepad_only and not args.from_video:
        parser.error('--gamepad-only needs --from-video (the video sets its length)')
    if not 1 <= args.jpeg_quality <= 100 or args.max_side < 32:
        parser.error('--jpeg-quality must be within 1..100 and --max-side at least 32')
    return args


def main(args: list[str] | None = None) -> int:
    from rov_common.entry import user_args  # rclpy: only where run as a program
    argv = user_args(sys.argv if args is None else args, 'session_generate')
    cli = parse_args(argv)
    config = SessionConfig(seed=cli.seed, forward_axis=cli.forward_axis,
                           depth_axis=cli.depth_axis, enable_button=cli.enable_button,
                           joy_rate=cli.joy_rate)
    try:
        if cli.from_video:
            counts = write_video_session(cli.from_video, cli.out, quality=cli.jpeg_quality,
                                         max_side=cli.max_side, config=config,
                                         force=cli.force, images=not cli.gamepad_only)
        else:
            counts = write_session(cli.out, config, force=cli.force)
    except BagError as err:
        print(f'session_generate: error: {err}', file=sys.stderr)
        return 2
    size = sum(f.stat().st_size for f in Path(cli.out).iterdir())
    print(f'session_generate: wrote {cli.out} ({size / 1e6:.2f} MB): ' + ', '.join(
        f'{topic} {count}' for topic, count in sorted(counts.items())))
    return 0


if __name__ == '__main__':
    sys.exit(main())
