"""Live latency: a gaze sample published by the Pupil Capture stand-in at 200 Hz → decision.

Set-up (loopback ZMQ, the real protocol): the stand-in, in its own process like Capture, streams 200 Hz binocular
gaze and 30 fps 1280×720 JPEG world frames; :class:`gazeintent.adapters.sources.PupilCapture` receives
them (its frame decoder runs beside the receiver); the consumer feeds every gaze sample to
``GazeEMD.update`` with 5 tracked objects. Detection is asynchronous in the live loop and not
counted: the 5 boxes are fixed, so their hypothetic gaze is computed once (first frame) and
each sample costs window update + 5 EMDs.

Stages, each from the moment the stand-in hands the message to ZMQ:

* ``received`` — the sample comes out of ``PupilCapture.read()``;
* ``decision`` — ``GazeEMD.update`` has returned the Decision (only when the Rust kernels are
  built; otherwise the row says so and only ``received`` is measured).

Two streams: gaze only (``topics=("gaze.",)``, frame size given) and gaze + 30 fps world frames
(every frame decoded: ours in its decoder thread, the peer inline).

Peer, same run, same stand-in: the minimal client of Pupil's own helper scripts — one SUB
socket, ``recv_multipart`` + ``msgpack.unpackb`` in the consumer thread, frames decoded with
``cv2.imdecode`` in the same loop, no threads, no checks. Ratios are ours / peer. The target is
decision p99 ≤ 5 ms. The machine's 1-minute load average is recorded with every row: on a
shared 2-core machine the tails are set by the scheduler more than by the code.

    python benches/bench_latency.py [--quick]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

import msgpack
import numpy as np
import zmq

from gazeintent.adapters.sources import PupilCapture
from gazeintent.method.types import Detection, GazeSample

W, H = 1280, 720


def _gaze(t: float) -> tuple[float, float, float]:
    return 0.3 + 0.05 * math.sin(3 * t), 0.6 + 0.05 * math.cos(2 * t), 0.95


def _objects() -> list[Detection]:
    return [Detection(60 + 240 * i, 250, 220 + 240 * i, 470, f"obj{i}", 0.9, i, i) for i in range(5)]


KERNELS = "rust"


def _make_emd() -> Any | None:
    """GazeEMD if the kernels it needs are available, else None."""
    try:
        from gazeintent.method.intent import GazeEMD

        emd = GazeEMD()
        from gazeintent.adapters.sources.standin import card_image

        emd.update(card_image(W, H, 0), _objects(), [])
        return emd
    except Exception as e:  # missing extension kernels, or the pipeline not merged yet
        print(f"  (GazeEMD unavailable: {e}; measuring to 'sample received' only)", file=sys.stderr)
        return None


# The stand-in runs in its own process, as Pupil Capture does: it writes, per gaze sample, the
# CLOCK_MONOTONIC time just before handing it to ZMQ (shared by all processes on the machine).
_STANDIN = """
import json, math, sys, time
from gazeintent.adapters.sources import PupilCaptureStandIn, synthetic_timeline
duration, out, w, h = float(sys.argv[1]), sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
sent = {}
def stamp(topic, payload, t):
    sent[repr(payload["timestamp"])] = time.clock_gettime(time.CLOCK_MONOTONIC)
g = lambda t: (0.3 + 0.05 * math.sin(3 * t), 0.6 + 0.05 * math.cos(2 * t), 0.95)
tl = synthetic_timeline(duration, g, frame_size=(w, h), gaze_rate=200.0, frame_rate=30.0)
s = PupilCaptureStandIn(tl, wait_for_subscriber=True, on_publish=stamp).start()
print(s.remote_port, flush=True)
s.finished.wait(duration + 30)
time.sleep(0.5)
s.stop()
json.dump(sent, open(out, "w"))
"""


class _StandInProcess:
    """The stand-in in a subprocess; ``sent`` maps gaze timestamp → monotonic send time after exit."""

    def __init__(self, duration: float) -> None:
        import subprocess
        import tempfile

        self._out = tempfile.NamedTemporaryFile(suffix=".json", delete=False).name
        self.proc = subprocess.Popen([sys.executable, "-c", _STANDIN, str(duration), self._out, str(W), str(H)],
                                     stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        self.port = int(self.proc.stdout.readline())
        self.sent: dict[float, float] = {}

    def finish(self) -> None:
        """Wait for the stand-in to exit and load its send times."""
        import json
        import os

        self.proc.wait(timeout=60)
        with open(self._out) as f:
            self.sent = {float(k): v for k, v in json.load(f).items()}
        os.unlink(self._out)


def _now() -> float:
    return time.clock_gettime(time.CLOCK_MONOTONIC)


def _ours(duration: float, frames: bool) -> dict[str, list[float]]:
    import gc

    from gazeintent.apps.live import tune_for_latency

    emd = _make_emd()
    switch = sys.getswitchinterval()
    tune_for_latency()  # what LiveLoop.run does before its loop (gc.freeze, GIL switch interval)
    pauses: list[float] = []
    t_gc = [0.0]

    def gc_cb(phase: str, info: dict[str, Any]) -> None:
        if phase == "start":
            t_gc[0] = time.perf_counter()
        else:
            pauses.append(time.perf_counter() - t_gc[0])

    gc.callbacks.append(gc_cb)
    got: list[tuple[float, float, float | None]] = []  # (gaze timestamp, received, decided)
    standin = _StandInProcess(duration)
    opts: dict[str, Any] = {} if frames else {"topics": ("gaze.",), "frame_size": (W, H)}
    with PupilCapture(port=standin.port, **opts) as src:
        end = time.monotonic() + duration + 10.0
        idle = 0
        while time.monotonic() < end and idle < 20:  # stop 1 s after the stream ends
            item = src.read(0.05)
            if item is None:
                idle += 1 if got else 0
                continue
            idle = 0
            if isinstance(item, GazeSample):
                t_recv = _now()
                t_dec = None
                if emd is not None:
                    emd.update(None, None, [item])
                    t_dec = _now()
                got.append((item.timestamp, t_recv, t_dec))
            # frames: the live loop hands them to the detector thread; not on this path
    gc.callbacks.remove(gc_cb)
    gc.unfreeze()  # the peer measured next runs untuned, as the script it stands for would
    sys.setswitchinterval(switch)
    standin.finish()
    recv = [r - standin.sent[t] for t, r, _ in got if t in standin.sent]
    dec = [d - standin.sent[t] for t, _, d in got if t in standin.sent and d is not None]
    update = [d - r for _, r, d in got if d is not None]
    return {"received": recv, "decision": dec, "update": update, "lost": [len(standin.sent) - len(recv)],
            "gc": [len(pauses), max(pauses, default=0.0) * 1e3]}


def _peer(duration: float, frames: bool) -> dict[str, list[float]]:
    import cv2

    got: list[tuple[float, float]] = []
    ctx = zmq.Context.instance()
    standin = _StandInProcess(duration)
    req = ctx.socket(zmq.REQ)
    req.connect(f"tcp://127.0.0.1:{standin.port}")
    req.send_string("SUB_PORT")
    sub_port = req.recv_string()
    req.close(0)
    sub = ctx.socket(zmq.SUB)
    sub.connect(f"tcp://127.0.0.1:{sub_port}")
    sub.setsockopt(zmq.SUBSCRIBE, b"gaze.")
    if frames:
        sub.setsockopt(zmq.SUBSCRIBE, b"frame.world")
    end = time.monotonic() + duration + 10.0
    idle = 0
    while time.monotonic() < end and idle < 20:
        if not sub.poll(50):
            idle += 1 if got else 0
            continue
        idle = 0
        parts = sub.recv_multipart()
        payload = msgpack.unpackb(parts[1])
        if parts[0].startswith(b"gaze."):
            got.append((payload["timestamp"], _now()))
        elif parts[0] == b"frame.world":  # as Pupil's frame example does: decode in the loop
            cv2.imdecode(np.frombuffer(parts[2], np.uint8), cv2.IMREAD_COLOR)
    sub.close(0)
    standin.finish()
    return {"received": [r - standin.sent[t] for t, r in got if t in standin.sent]}


def _row(case: str, xs: list[float], peer: list[float] | None, note: str = "") -> dict[str, Any]:
    a = np.array(xs) * 1e3
    row: dict[str, Any] = {"case": case, "n": int(a.size)}
    if a.size:
        row.update(p50_ms=float(np.percentile(a, 50)), p99_ms=float(np.percentile(a, 99)), max_ms=float(a.max()))
    if peer and a.size:
        b = np.array(peer) * 1e3
        row.update(ratio_p50=row["p50_ms"] / float(np.percentile(b, 50)),
                   ratio_p99=row["p99_ms"] / float(np.percentile(b, 99)))
    if note:
        row["note"] = note
    return row


RAW: dict[str, list[float]] = {}  # latencies (s) of the last run, for the plot


def plot(path: str) -> None:
    """Cumulative distributions of the last run's latencies (log time axis)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, stream in zip(axes, ("gaze only", "gaze + 30 fps 1280x720 JPEG frames")):
        for name, xs in RAW.items():
            if name.startswith(stream + ":") and xs:
                a = np.sort(np.array(xs) * 1e3)
                ax.plot(a, np.arange(1, a.size + 1) / a.size, label=name.split(": ", 1)[1])
        ax.set_xscale("log")
        ax.axvline(5.0, color="0.6", ls="--", lw=0.8)
        ax.set_title(stream)
        ax.set_xlabel("published → available (ms)")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    axes[0].set_ylabel("fraction of samples")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(quick: bool = False) -> list[dict]:
    """Measure; one row per (stream, client, stage); ratios are ours / the bare client's."""
    import os

    duration = 3.0 if quick else 10.0
    load = os.getloadavg()[0]
    rows = []
    RAW.clear()
    for frames in (False, True):
        stream = "gaze + 30 fps 1280x720 JPEG frames" if frames else "gaze only"
        peer = _peer(duration, frames)["received"]
        ours = _ours(duration, frames)
        peer_name = "bare pyzmq client, frames decoded inline" if frames else "bare pyzmq client"
        rows.append(_row(f"{stream} | {peer_name} (peer): published → received", peer, None))
        RAW[f"{stream}: peer, received"] = peer
        RAW[f"{stream}: PupilCapture, received"] = ours["received"]
        if ours["decision"]:
            RAW[f"{stream}: PupilCapture + GazeEMD, decision"] = ours["decision"]
        rows.append(_row(f"{stream} | PupilCapture: published → received", ours["received"], peer,
                         note=f"{ours['lost'][0]} published samples not matched; gc {ours['gc'][0]}×, "
                              f"longest {ours['gc'][1]:.2f} ms"))
        if ours["decision"]:
            rows.append(_row(f"{stream} | PupilCapture + GazeEMD (5 objects): published → decision",
                             ours["decision"], peer, note=f"kernels: {KERNELS}"))
            rows.append(_row(f"{stream} | GazeEMD.update alone (5 objects): received → decision",
                             ours["update"], None, note=f"kernels: {KERNELS}"))
        else:
            rows.append({"case": f"{stream} | published → decision", "n": 0,
                         "note": "GazeEMD unavailable in this install: decision latency not measured"})
    for r in rows:
        r["load_avg_1min_at_start"] = load
        print("  " + ", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items()))
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="3 s per case instead of 10 s")
    ap.add_argument("--plot", metavar="PNG", default=None, help="save the latency distributions")
    ns = ap.parse_args()
    run(quick=ns.quick)
    if ns.plot:
        plot(ns.plot)
        print(f"plot written to {ns.plot}")
