"""A second process for the discovery tests: publishes std_msgs/String on one topic at 50 Hz.

Discovery comes from this process's environment (what the tests vary), or ``--localhost``.
Prints one line ``ready <discovery>`` once the writer exists, then publishes ``<tag> <n>`` until
``--duration`` seconds have passed (a bound, in case the test dies without stopping it).
"""

from __future__ import annotations

import argparse
import sys
import threading

from gazeintent.adapters.robot import messages as m
from gazeintent.adapters.robot.dds_link import DdsNode


def main() -> int:
    """Publish until the duration is over or stdin closes (the test ended)."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--domain-id", type=int, default=None, help="default: $ROS_DOMAIN_ID")
    ap.add_argument("--topic", required=True)
    ap.add_argument("--tag", required=True)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--localhost", action="store_true")
    args = ap.parse_args()
    node = DdsNode(args.domain_id, localhost=args.localhost)
    stop = threading.Event()
    # The parent closing our stdin (or dying) ends the run early.
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    try:
        node.writer(args.topic, m.String)
        print(f"ready {node.discovery.describe()}", flush=True)
        n = 0
        while not stop.wait(0.02) and n < args.duration * 50:
            node.publish(args.topic, m.String(f"{args.tag} {n}"))
            n += 1
    finally:
        node.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
