# SPDX-License-Identifier: Apache-2.0
"""video_send: stream a video file as a BlueROV2 streams its camera (H.264, RTP, UDP).

    video_send FILE [--to HOST:PORT] [--fps N] [--loop] [--size WxH] ...

Frames are read with OpenCV, encoded with the low-latency H.264 encoder and sent as RTP
(payload 96) at the file's frame rate, so QGroundControl (UDP 5600), Cockpit or
video_node see it as they would see a vehicle. Each frame carries its send time (wall
clock) in the capture-time header extension unless --no-capture-time.
"""
from __future__ import annotations

import argparse
import sys
import time

import cv2

from rov_video.sender import DEFAULT_PORT, parse_endpoint, RtpH264Sender


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split('x'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not WIDTHxHEIGHT') from None
    if not (16 <= width <= 8192 and 16 <= height <= 8192):
        raise argparse.ArgumentTypeError(f'{text!r}: each side must be in [16, 8192]')
    return width, height


def _positive(text: str) -> float:
    value = float(text)
    if not 0.1 <= value <= 240:
        raise argparse.ArgumentTypeError(f'{text} must be in [0.1, 240]')
    return value


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='video_send', description=__doc__.split('\n\n')[0])
    p.add_argument('file', help='a video file OpenCV can read (mp4, mkv, avi, ...)')
    p.add_argument('--to', default=f'127.0.0.1:{DEFAULT_PORT}', metavar='HOST:PORT',
                   help=f'where to send (default 127.0.0.1:{DEFAULT_PORT}, where '
                   'QGroundControl listens)')
    p.add_argument('--fps', type=_positive, help="frame rate (default: the file's)")
    p.add_argument('--size', type=_size, metavar='WxH', help='resize every frame first')
    p.add_argument('--loop', action='store_true', help='start again at the end, forever')
    p.add_argument('--frames', type=int, default=0, help='stop after N frames (0: all)')
    p.add_argument('--keyframe-interval', type=int, help='frames between keyframes '
                   '(default: one second)')
    p.add_argument('--bitrate', type=int, default=0, metavar='KBPS',
                   help='cap the bitrate (default 0: constant quality)')
    p.add_argument('--mtu', type=int, default=1200, metavar='BYTES',
                   help='RTP payload bytes per packet (default 1200)')
    p.add_argument('--no-capture-time', action='store_true',
                   help='send no capture-time header extension (as BlueOS sends)')
    p.add_argument('--fast', action='store_true',
                   help='send as fast as the encoder goes instead of in real time')
    p.add_argument('--quiet', action='store_true', help='print nothing but errors')
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        host, port = parse_endpoint(args.to)
    except ValueError as exc:
        print(f'video_send: --to {exc}', file=sys.stderr)
        return 2
    capture = cv2.VideoCapture(args.file)
    if not capture.isOpened():
        print(f'video_send: cannot open {args.file!r} as a video', file=sys.stderr)
        return 2
    fps = args.fps or capture.get(cv2.CAP_PROP_FPS) or 30.0
    fps = min(max(fps, 0.1), 240.0)
    try:
        sender = RtpH264Sender(host, port, fps, keyframe_interval=args.keyframe_interval,
                               bitrate_kbps=args.bitrate, max_payload=args.mtu,
                               capture_time_extension=not args.no_capture_time)
    except (OSError, ValueError) as exc:
        print(f'video_send: {exc}', file=sys.stderr)
        return 2
    if not args.quiet:
        print(f'video_send: {args.file} at {fps:g} fps to {host}:{port} '
              f'(RTP H.264, payload 96, SSRC {sender.ssrc:#010x})', flush=True)
    period = 1.0 / fps
    start = time.monotonic()
    sent = 0
    try:
        while not args.frames or sent < args.frames:
            ok, frame = capture.read()
            if not ok:
                if args.loop and sent:
                    capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
                    continue
                break
            if args.size:
                frame = cv2.resize(frame, args.size, interpolation=cv2.INTER_AREA)
            if not args.fast:
                delay = start + sent * period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            sender.send(frame, time.time_ns())
            sent += 1
    except KeyboardInterrupt:
        pass
    finally:
        capture.release()
        stats = sender.stats
        sender.close()
    if not args.quiet:
        print(f'video_send: sent {stats.frames} frames ({stats.keyframes} keyframes), '
              f'{stats.packets} packets, {stats.bytes / 1e6:.2f} MB, '
              f'{stats.send_errors} send errors', flush=True)
    if sent == 0:
        print(f'video_send: {args.file!r} has no frame to send', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
