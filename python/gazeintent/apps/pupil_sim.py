"""``gazeintent pupil-sim``: the Pupil Capture stand-in
(:class:`gazeintent.adapters.sources.standin.PupilCaptureStandIn`) as a server, streaming a Pupil
Player export or synthetic gaze over ZMQ + msgpack until a duration elapses or Ctrl-C."""

from __future__ import annotations

import argparse
import math
import time

from gazeintent._extras import needs
from gazeintent.adapters.sources.standin import PupilCaptureStandIn, synthetic_timeline, timeline_from_recording
from gazeintent.apps.cli_args import existing_dir, frame_dim, port_or_zero, positive_float

# -- command line (gazeintent pupil-sim) ---------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gazeintent pupil-sim``."""
    parser.add_argument("--recording", type=existing_dir, default=None,
                        help="Pupil Player export folder to stream (default: synthetic gaze circling the frame)")
    parser.add_argument("--port", type=port_or_zero, default=50020, help="Pupil Remote port (default 50020; 0 = any free port)")
    parser.add_argument("--host", default="127.0.0.1", help="interface to bind (default 127.0.0.1)")
    parser.add_argument("--duration", type=positive_float, default=None,
                        help="stop after this many seconds (default: run until Ctrl-C)")
    parser.add_argument("--speed", type=positive_float, default=1.0, help="playback speed factor (default 1)")
    parser.add_argument("--frame-size", type=frame_dim, nargs=2, default=(1280, 720), metavar=("W", "H"),
                        help="world frame size for synthetic frames (default 1280 720)")
    parser.add_argument("--format", dest="frame_format", default="jpeg", choices=("jpeg", "bgr", "gray"),
                        help="frame.world format (default jpeg)")
    parser.add_argument("--no-loop", action="store_true", help="stop streaming at the end of the recording")


def _circle(t: float) -> tuple[float, float, float]:
    return 0.5 + 0.3 * math.cos(0.5 * t), 0.5 + 0.3 * math.sin(0.5 * t), 0.95


def main(args: argparse.Namespace) -> int:
    """Run the stand-in until ``--duration`` elapses or Ctrl-C."""
    from rich.console import Console
    from rich.markup import escape

    with needs("gazeintent pupil-sim"):
        import zmq

    console = Console(stderr=True)
    size = tuple(args.frame_size)
    if args.recording is not None:
        timeline = timeline_from_recording(args.recording, frame_size=size)
    else:
        timeline = synthetic_timeline(60.0, _circle, frame_size=size,
                                      blinks=[(20.0, 20.6), (45.0, 45.15)])
    standin = PupilCaptureStandIn(timeline, host=args.host, port=args.port, speed=args.speed,
                                  loop=not args.no_loop, frame_format=args.frame_format)
    try:
        standin.start()
    except zmq.ZMQError as e:
        console.print(f"[red]cannot bind tcp://{escape(args.host)}:{args.port}: {escape(str(e))}[/red]")
        return 1
    console.print(f"Pupil Capture stand-in: Pupil Remote tcp://{args.host}:{standin.remote_port} "
                  f"(SUB_PORT {standin.sub_port}, PUB_PORT {standin.pub_port}); Ctrl-C to stop")
    t_end = None if args.duration is None else time.monotonic() + args.duration
    try:
        while t_end is None or time.monotonic() < t_end:
            if standin.finished.wait(0.5):
                break
    except KeyboardInterrupt:
        pass
    finally:
        standin.stop()
    console.print(f"published: {standin.stats.published}")
    return 0
