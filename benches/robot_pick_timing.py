"""Pick timing over real DDS (loopback) against ``gazeintent robot-sim`` in a subprocess.

Prints (1) how much longer than scheduled a completed pick takes (DDS latency + the 100 Hz joint
state period + the executor's 10 ms poll), (2) how long after the robot process is SIGKILLed the
running pick is aborted (should be ≈ ``timeout_s``). Usage: ``python benches/robot_pick_timing.py``.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import statistics
import subprocess
import sys
import time

from gazeintent.adapters.robot import UR_JOINT_NAMES, PickExecutor, PickStatus, make_link, parse_pick_config, use_loopback
from gazeintent.method.types import Selection

HOME = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]


def start_sim(env: dict[str, str]) -> subprocess.Popen[str]:
    """robot-sim in a subprocess, returned once it is ready."""
    p = subprocess.Popen([sys.executable, "-m", "gazeintent.apps.cli", "robot-sim", "--rate", "100", "--duration", "120"],
                         env=env, stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None and "ready" in p.stdout.readline()
    return p


def main() -> int:
    """Run the measurement and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--picks", type=int, default=5)
    ap.add_argument("--kills", type=int, default=3)
    ap.add_argument("--timeout-s", type=float, default=0.5)
    args = ap.parse_args()
    use_loopback()
    domain = random.randint(50, 190)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    cfg = parse_pick_config({
        "dry_run": False, "timeout_s": args.timeout_s, "cooldown_s": 0.0,
        "limits": {n: {"min": -3.2, "max": 3.2} for n in UR_JOINT_NAMES},
        "objects": {"cup": {"grasp": 0.8, "grasp_time_s": 0.2,
                            "approach": [{"positions": [0.2, -1.4, 1.5, -1.5, -1.57, 0.1], "time_from_start": 0.8}],
                            "retreat": [{"positions": HOME, "time_from_start": 0.5}]}},
    })
    sim = start_sim(env)
    link = make_link("dds", domain_id=domain)
    try:
        link.wait_for_trajectory_subscriber(10)
        ex = PickExecutor(cfg, link)
        time.sleep(0.5)
        overhead = []
        for i in range(args.picks):
            r = ex.submit(Selection(1.0, i, "cup", 0.9, 0.5, 0.9)).result(timeout=20)
            assert r.status is PickStatus.COMPLETED, r
            overhead.append(r.duration_s - r.planned_s)
        print(f"{args.picks} completed picks, planned {r.planned_s:.2f} s each: overhead median "
              f"{statistics.median(overhead) * 1e3:.1f} ms, max {max(overhead) * 1e3:.1f} ms")
        aborts = []
        for _ in range(args.kills):
            future = ex.submit(Selection(1.0, 9, "cup", 0.9, 0.5, 0.9))
            time.sleep(0.3)
            sim.kill()
            t = time.monotonic()
            r = future.result(timeout=10)
            aborts.append(time.monotonic() - t)
            assert r.status is PickStatus.ABORTED, r
            sim.wait()
            sim = start_sim(env)
            link.wait_for_trajectory_subscriber(10)
            time.sleep(0.5)
        print(f"abort after SIGKILL of the robot (timeout_s {args.timeout_s}): "
              + ", ".join(f"{a:.3f} s" for a in aborts))
    finally:
        sim.send_signal(signal.SIGINT)
        sim.wait(10)
        link.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
