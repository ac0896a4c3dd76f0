"""The live loop on the real Neon clip: does ``gazeintent run`` keep every frame, and where do the
2 cores go?

Set-up, as ``gazeintent run --source pupil`` meets Pupil Capture: the project's Pupil Capture
stand-in runs in its own process (as Capture does) and streams the real Neon clip
(``neon_scene_phone_clip``: 144 frames of 1600×1200 at ~30 fps, 200 Hz gaze) in a loop over the
real protocol (ZMQ over loopback, msgpack; ``frame.world`` as JPEG). The frames are JPEG-encoded
once up front and published as they are, like the MJPEG a camera hands Capture's Frame Publisher
(``--reencode``: the stand-in encodes every frame at publish time instead, which costs the
stand-in process about half a core). This process runs :class:`gazeintent.adapters.sources.PupilCapture`
and :class:`gazeintent.apps.live.LiveLoop` with what ``run`` builds (``live.make_pipeline`` with the
default detector, YOLOv4-tiny 416 on onnxruntime (YOLOv3-tiny until 2026-12-22); the tracker; the default classifier; the
confidence gesture), and optionally the bag recorder (``--record h264|jpeg``).

Printed (over the measurement window, after ``--warmup`` seconds):

* frames sent by the stand-in / decoded by the source / tracked by the worker (tracker boxes for
  that frame, detected or carried) / with a detector result; the source's drops by reason;
* detector Hz, and for every decided gaze sample the frame whose boxes it was decided against,
  relative to the newest frame sent at or before the sample (0 = that frame, 1 = the one before);
* published → decision latency p50 / p99 / max (the stand-in stamps CLOCK_MONOTONIC right before
  handing each gaze message to ZMQ; the loop stamps after its step for that sample);
* the per-stage budget: calls, wall and CPU (calling thread) ms per call, and CPU ms per 33.3 ms
  frame period; then every thread's CPU share (from /proc, so the onnxruntime and ZMQ pool
  threads count too) and the stand-in process's;
* RSS over time and its slope; with ``--tracemalloc`` the allocation sites that grew most.

The machine's load average is printed with every figure: on a shared 2-core machine absolute
times move with the other jobs, fractions and ratios much less.

    python benches/bench_live_realclip.py --seconds 60
    python benches/bench_live_realclip.py --seconds 180 --record jpeg --rss-every 10   # memory
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

PERIOD_MS = 1000.0 / 30.0

# The stand-in in its own process. It prints its Pupil Remote port, streams until a line arrives on
# stdin, then writes what it sent (gaze timestamp → CLOCK_MONOTONIC send time; frame send times and
# timestamps) and its CPU time as JSON.
_STANDIN = r"""
import json, sys, time, resource
import cv2
from gazeintent.apps.realdata import NEON_CLIP, load_clip
from gazeintent.adapters.sources.standin import PupilCaptureStandIn, timeline_from_samples
data_dir, out, reencode, quality = sys.argv[1], sys.argv[2], sys.argv[3] == "1", int(sys.argv[4])
clip = load_clip(NEON_CLIP, data_dir)
frames = [clip.frame(i) for i in range(clip.n_frames)]
h, w = frames[0].shape[:2]
enc = [cv2.imencode(".jpg", f, [cv2.IMWRITE_JPEG_QUALITY, quality])[1].tobytes() for f in frames]
if not reencode:
    del frames
sent, frames_sent = {}, []
standin = None
def loader(i):
    def load():
        frames_sent.append((time.clock_gettime(time.CLOCK_MONOTONIC), standin._cycle, i))
        return frames[i] if reencode else enc[i]
    return load
def stamp(topic, payload, t):
    sent[repr(payload["timestamp"])] = time.clock_gettime(time.CLOCK_MONOTONIC)
ft = [float(t) for t in clip.frame_timestamps]
events = timeline_from_samples(clip.samples, (w, h), frames=[(t, loader(i)) for i, t in enumerate(ft)])
standin = PupilCaptureStandIn(events, port=0, loop=True, jpeg_quality=quality, wait_for_subscriber=True,
                              on_publish=stamp)
standin.start()
print(standin.remote_port, sum(map(len, enc)) / len(enc), flush=True)
sys.stdin.readline()
standin.stop()
span = standin._span
ru = resource.getrusage(resource.RUSAGE_SELF)
json.dump({"gaze": sent, "frames": [(t, c * span + ft[i]) for t, c, i in frames_sent],
           "cpu_s": ru.ru_utime + ru.ru_stime}, open(out, "w"))
"""


def _load() -> str:
    a, b, c = os.getloadavg()
    return f"load {a:.2f} {b:.2f} {c:.2f}"


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def _proc_cpu(pid: int | str = "self") -> dict[int, tuple[str, float]]:
    """Per thread of a process: (name, user+system CPU seconds)."""
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[int, tuple[str, float]] = {}
    base = Path(f"/proc/{pid}/task")
    for d in base.iterdir():
        try:
            stat = (d / "stat").read_text()
            comm = (d / "comm").read_text().strip()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        out[int(d.name)] = (comm, (int(fields[11]) + int(fields[12])) / tick)
    return out


class Stages:
    """Wall and calling-thread CPU time per named stage, counted only while ``active``."""

    def __init__(self) -> None:
        self.active = False
        self.data: dict[str, list[float]] = {}
        self._lock = threading.Lock()

    def wrap(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        """``fn`` timed under ``name``."""
        perf, cpu = time.perf_counter_ns, time.thread_time_ns

        def timed(*a: Any, **k: Any) -> Any:
            if not self.active:
                return fn(*a, **k)
            w0, c0 = perf(), cpu()
            try:
                return fn(*a, **k)
            finally:
                dw, dc = perf() - w0, cpu() - c0
                with self._lock:
                    d = self.data.setdefault(name, [0, 0.0, 0.0, []])
                    d[0] += 1
                    d[1] += dw
                    d[2] += dc
                    d[3].append(dw)
        return timed


class _TimedSocket:
    """A ZMQ socket whose ``recv_multipart`` is timed; compares equal to the socket it wraps, so a
    poller's result still finds it."""

    def __init__(self, sock: Any, timed_recv: Callable[..., Any]) -> None:
        self._s = sock
        self.recv_multipart = timed_recv

    def __getattr__(self, name: str) -> Any:
        return getattr(self._s, name)

    def __hash__(self) -> int:
        return hash(self._s)

    def __eq__(self, other: object) -> bool:
        return other is self._s or other is self


def instrument(stages: Stages, source: Any, pipeline: Any, writer: Any | None) -> Callable[[], None]:
    """Time every stage of the loop in place; returns a function undoing the module patches."""
    from gazeintent.adapters.detection import yolo
    from gazeintent.adapters.sources import pupil_capture
    from gazeintent.method import tracking

    undo: list[Callable[[], None]] = []

    def patch_module(mod: Any, name: str, new: Any) -> None:
        old = getattr(mod, name)
        setattr(mod, name, new)
        undo.append(lambda: setattr(mod, name, old))

    source._sub = _TimedSocket(source._sub, stages.wrap("receive (recv_multipart)", source._sub.recv_multipart))
    import msgpack

    patch_module(pupil_capture, "msgpack", types.SimpleNamespace(unpackb=stages.wrap("msgpack unpack", msgpack.unpackb)))
    for name in ("decode_frame", "decode_frame_reduced"):
        if hasattr(pupil_capture, name):
            patch_module(pupil_capture, name, stages.wrap("JPEG decode", getattr(pupil_capture, name)))
    det = pipeline.detector
    if hasattr(yolo, "letterbox"):
        patch_module(yolo, "letterbox", stages.wrap("detector preprocessing (letterbox)", yolo.letterbox))
    if hasattr(det, "infer"):
        det.infer = stages.wrap("onnxruntime (network)", det.infer)
        det.decode = stages.wrap("detector decode + NMS", det.decode)
        det.postprocess = stages.wrap("detector decode + NMS", det.postprocess)
    patch_module(tracking, "merge_duplicates", stages.wrap("merge + tracker", tracking.merge_duplicates))
    # on the class, not the instance: the worker deep-copies the tracker (a detector run's ticket),
    # and a copy must not call back into the original's bound methods
    patch_module(tracking.ObjectTracker, "update", stages.wrap("merge + tracker", tracking.ObjectTracker.update))
    patch_module(tracking.ObjectTracker, "predict", stages.wrap("merge + tracker", tracking.ObjectTracker.predict))
    if pipeline._prepare is not None:
        pipeline._prepare = stages.wrap("saliency prepare", pipeline._prepare)
    pipeline.classifier.update = stages.wrap("gaze updates (classifier)", pipeline.classifier.update)
    if writer is not None:
        writer.write = stages.wrap("bag write", writer.write)

    def restore() -> None:
        for u in reversed(undo):
            u()
    return restore


STAGE_ORDER = ["receive (recv_multipart)", "msgpack unpack", "JPEG decode", "detector preprocessing (letterbox)",
               "onnxruntime (network)", "detector decode + NMS", "merge + tracker", "saliency prepare",
               "gaze updates (classifier)", "bag write"]


def budget_table(stages: Stages, window_s: float) -> list[dict[str, Any]]:
    """One row per stage: calls, ms per call (wall mean / p99, CPU), CPU ms per 33.3 ms period."""
    periods = window_s * 1000.0 / PERIOD_MS
    rows = []
    for name in STAGE_ORDER + sorted(set(stages.data) - set(STAGE_ORDER)):
        if name not in stages.data:
            continue
        n, wall, cpu, walls = stages.data[name]
        rows.append({"stage": name, "calls": int(n), "calls_per_s": n / window_s,
                     "wall_ms_per_call": wall / n / 1e6, "wall_p99_ms": float(np.percentile(walls, 99)) / 1e6,
                     "cpu_ms_per_call": cpu / n / 1e6, "wall_ms_per_period": wall / 1e6 / periods,
                     "cpu_ms_per_period": cpu / 1e6 / periods})
    return rows


def thread_table(before: dict[int, tuple[str, float]], after: dict[int, tuple[str, float]],
                 names: dict[int, str], window_s: float) -> list[tuple[str, float]]:
    """CPU share of a core per thread group over the window."""
    groups: dict[str, float] = {}
    for tid, (comm, cpu) in after.items():
        c0 = before.get(tid, (comm, 0.0))[1]
        name = names.get(tid) or comm
        if name.startswith("python") or name == comm and tid == os.getpid():
            name = "main (loop)" if tid == os.getpid() else name
        groups[name] = groups.get(name, 0.0) + (cpu - c0) / window_s
    return sorted(groups.items(), key=lambda kv: -kv[1])


def _fmt_row(r: dict[str, Any]) -> str:
    return (f"  {r['stage']:<36} {r['calls']:>7} {r['calls_per_s']:>7.1f}/s  wall {r['wall_ms_per_call']:7.3f} ms "
            f"(p99 {r['wall_p99_ms']:7.3f})  cpu {r['cpu_ms_per_call']:7.3f} ms  "
            f"per period: wall {r['wall_ms_per_period']:6.2f} cpu {r['cpu_ms_per_period']:6.2f} ms")


def run(args: argparse.Namespace) -> dict[str, Any] | None:
    """One measurement; returns the summary, or None when skipped."""
    from gazeintent.apps.data_paths import shared_data_dir

    data_dir = Path(args.data) if args.data else shared_data_dir()
    if data_dir is None or not (data_dir / "neon_scene_phone_clip").is_dir():
        print("SKIP: the real Neon clip is not available (../shared/data/neon_scene_phone_clip, or "
              "$GAZEINTENT_SHARED_DATA / --data): nothing measured")
        return None
    from gazeintent.adapters.detection.models import ModelUnavailableError, load_default_detector
    from gazeintent.apps import live as live_mod

    det_kw: dict[str, Any] = dict(getattr(live_mod, "LIVE_DETECTOR_OPTIONS", {}))  # what run uses
    if args.ort_threads is not None:
        det_kw["threads"] = args.ort_threads
    if args.ort_spin is not None:
        det_kw["spinning"] = args.ort_spin == "on"
    try:
        detector = load_default_detector(model=args.detector_model, **det_kw)
    except ModelUnavailableError as e:
        print(f"SKIP: the default detector is not installed ('gazeintent fetch-model'): {e}")
        return None
    from gazeintent.adapters.sources.pupil_capture import PupilCapture
    from gazeintent.apps.live import LiveLoop, make_pipeline
    from gazeintent.method.pipeline import TrackedFrame
    from gazeintent.method.types import Frame, GazeSample

    print(f"[setup] {_load()}; starting the stand-in (real Neon clip, JPEG q{args.quality}, "
          f"{'re-encoded per frame' if args.reencode else 'pre-encoded'})", flush=True)
    out = tempfile.NamedTemporaryFile(suffix=".json", delete=False).name
    env = dict(os.environ)
    if args.standin_path:
        env["PYTHONPATH"] = args.standin_path
    proc = subprocess.Popen([sys.executable, "-c", _STANDIN, str(data_dir), out, "1" if args.reencode else "0",
                             str(args.quality)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
    assert proc.stdout is not None and proc.stdin is not None
    port_s, jpeg_bytes = proc.stdout.readline().split()
    print(f"[setup] stand-in pid {proc.pid} on port {port_s}; mean JPEG {float(jpeg_bytes) / 1e3:.0f} kB", flush=True)

    stages = Stages()
    source = PupilCapture(port=int(port_s))
    pipeline = make_pipeline(detector)  # what 'run --source pupil' builds (camera: nominal of the frame size)
    writer = None
    bag_dir = None
    if args.record != "none":
        from gazeintent.adapters.recording import BagWriter

        bag_dir = Path(tempfile.mkdtemp(prefix="bench_live_bag_")) / "session"
        writer = BagWriter(bag_dir, video=args.record)
    restore = instrument(stages, source, pipeline, writer) if not args.memory else (lambda: None)
    import inspect

    kw = {"detect_hz": args.detect_hz} if "detect_hz" in inspect.signature(LiveLoop).parameters else {}
    loop = LiveLoop(source, pipeline, recorder=writer, **kw)
    gc_pauses: list[tuple[int, float]] = []
    gc_t0 = [0.0]

    def gc_cb(phase: str, info: dict[str, Any]) -> None:
        if phase == "start":
            gc_t0[0] = time.perf_counter()
        elif stages.active:
            gc_pauses.append((info["generation"], (time.perf_counter() - gc_t0[0]) * 1e3))

    import gc

    gc.callbacks.append(gc_cb)

    decided: list[tuple[float, float, float]] = []  # (gaze ts, monotonic after the step, frame ts in force)
    in_force = [float("nan")]
    tracked_ts: list[float] = []
    decoded_ts: list[float] = []
    # the worker's per-frame call: Pipeline.track (older versions: the worker's own .track)
    track_owner = loop.worker if loop.worker is not None and hasattr(loop.worker, "track") else pipeline
    orig_step, orig_feed, orig_track = loop.step, pipeline.feed, track_owner.track
    mono = time.monotonic

    def step(item: Any, received: float | None = None) -> Any:
        r = orig_step(item, received)
        if stages.active and not args.memory:
            if isinstance(item, GazeSample):
                decided.append((item.timestamp, mono(), in_force[0]))
            elif isinstance(item, Frame):
                decoded_ts.append(item.timestamp)
        return r

    def feed(item: Any) -> Any:
        if isinstance(item, TrackedFrame):
            in_force[0] = item.frame.timestamp
        return orig_feed(item)

    def track(frame: Any, *a: Any, **k: Any) -> Any:
        r = orig_track(frame, *a, **k)
        if stages.active and not args.memory and (not tracked_ts or tracked_ts[-1] != frame.timestamp):
            tracked_ts.append(frame.timestamp)  # once per frame (a detector frame may be tracked twice)
        return r

    loop.step, pipeline.feed = step, feed  # type: ignore[method-assign]
    track_owner.track = track  # type: ignore[method-assign]

    stop = threading.Event()
    marks: dict[str, Any] = {}
    rss: list[tuple[float, float]] = []
    snapshots: list[Any] = []
    counts: list[dict[str, int]] = []

    def monitor() -> None:
        t0 = time.monotonic()
        if stop.wait(args.warmup):
            return
        if args.tracemalloc:
            import tracemalloc

            tracemalloc.start(args.tracemalloc_frames)
            snapshots.append(tracemalloc.take_snapshot())
        marks["cpu0"], marks["standin_cpu0"] = _proc_cpu(), _proc_cpu(proc.pid)
        marks["t0"] = time.monotonic()
        marks["skipped0"] = loop.worker.skipped if loop.worker else 0
        marks["dropped0"] = getattr(loop.worker, "dropped", 0)
        marks["drops0"] = dict(source.status.dropped)
        marks["load0"] = os.getloadavg()
        stages.active = True
        if args.memory:
            counts.append(_type_counts())
        next_print = marks["t0"]
        while True:
            now = time.monotonic()
            el = now - marks["t0"]
            if now >= next_print:
                rss.append((el, _rss_mb()))
                st = loop.status()
                print(f"[{el:6.1f} s] rss {rss[-1][1]:7.1f} MB | frames decoded {len(decoded_ts)} tracked "
                      f"{len(tracked_ts)} | det {st.detect_hz:4.1f} Hz | loop p99 {st.latency_p99_ms:5.2f} ms | "
                      f"{_load()}", flush=True)
                if args.memory and el > 0 and int(el) % 60 < args.rss_every:
                    counts.append(_type_counts())
                if args.tracemalloc and el > 0:
                    import tracemalloc

                    snapshots.append(tracemalloc.take_snapshot())
                next_print += args.rss_every
            if el >= args.seconds:
                break
            stop.wait(min(0.5, max(0.0, next_print - time.monotonic())))
        stages.active = False
        marks["t1"] = time.monotonic()
        marks["cpu1"], marks["standin_cpu1"] = _proc_cpu(), _proc_cpu(proc.pid)
        marks["skipped1"] = loop.worker.skipped if loop.worker else 0
        marks["dropped1"] = getattr(loop.worker, "dropped", 0)
        marks["drops1"] = dict(source.status.dropped)
        marks["load1"] = os.getloadavg()
        stop.set()
        del t0

    mon = threading.Thread(target=monitor, name="bench-monitor", daemon=True)
    mon.start()
    names = {}
    try:
        loop.run(stop=stop, duration=args.warmup + args.seconds + 60)
    finally:
        stop.set()
        mon.join(5)
        names = {t.native_id: t.name for t in threading.enumerate() if t.native_id}
        names[os.getpid()] = "main (loop)"
        proc.stdin.write("stop\n")
        proc.stdin.flush()
        proc.wait(timeout=60)
        loop.close()
        restore()
    with open(out) as f:
        sent = json.load(f)
    os.unlink(out)
    if "t1" not in marks:
        print("the loop ended before the measurement window closed")
        return None
    t0, t1 = marks["t0"], marks["t1"]
    win = t1 - t0
    gaze_sent = {float(k): v for k, v in sent["gaze"].items()}
    frames_all = sorted(sent["frames"])
    frame_ts_sent = np.array(sorted(ts for t, ts in frames_all))
    frames_in_window = [ts for t, ts in frames_all if t0 <= t < t1]

    lat = np.array([(d - gaze_sent[g]) * 1e3 for g, d, _ in decided if g in gaze_sent])
    lag = []
    for g, _, f in decided:
        newest = np.searchsorted(frame_ts_sent, g + 1e-9, side="right") - 1
        if newest < 0 or not np.isfinite(f):
            continue
        held = np.searchsorted(frame_ts_sent, f - 1e-9, side="left")
        lag.append(int(newest - held))
    lag_a = np.array(lag)
    drops = {k: v - marks["drops0"].get(k, 0) for k, v in marks["drops1"].items() if v - marks["drops0"].get(k, 0)}
    detector_runs = stages.data.get("onnxruntime (network)", [0])[0]
    summary: dict[str, Any] = {
        "window_s": win, "load_start": marks["load0"], "load_end": marks["load1"],
        "record": args.record, "reencode": args.reencode,
        "frames_sent": len(frames_in_window), "frames_decoded": len(decoded_ts), "frames_tracked": len(tracked_ts),
        "frames_with_detector_result": detector_runs, "detector_hz": detector_runs / win,
        "worker_skipped": marks["skipped1"] - marks["skipped0"],
        "worker_dropped": marks["dropped1"] - marks["dropped0"], "source_drops": drops,
        "gaze_decided": len(decided),
        "latency_ms": {"n": int(lat.size), "p50": float(np.percentile(lat, 50)), "p99": float(np.percentile(lat, 99)),
                       "max": float(lat.max())} if lat.size else {},
        "frame_lag": {str(k): float(np.mean(lag_a == k)) for k in range(0, 3)} | {"3+": float(np.mean(lag_a >= 3))}
        if lag_a.size else {},
        "stages": budget_table(stages, win),
        "threads": thread_table(marks["cpu0"], marks["cpu1"], names, win),
        "standin_cpu_cores": sum(c for _, c in marks["standin_cpu1"].values()) / win
        - sum(c for _, c in marks["standin_cpu0"].values()) / win,
        "rss_mb": rss,
        "gc": {f"gen{g}": {"n": sum(1 for q, _ in gc_pauses if q == g),
                            "max_ms": max((p for q, p in gc_pauses if q == g), default=0.0),
                            "total_ms": sum(p for q, p in gc_pauses if q == g)} for g in range(3)},
    }
    if len(rss) >= 3:
        x, y = np.array(rss).T
        summary["rss_slope_kb_per_s"] = float(np.polyfit(x, y, 1)[0] * 1024)
    _print_summary(summary)
    if args.memory and len(counts) >= 2:
        _print_counts(counts)
    if args.tracemalloc and len(snapshots) >= 2:
        _print_tracemalloc(snapshots, args.tracemalloc_top)
    if bag_dir is not None:
        size = sum(p.stat().st_size for p in bag_dir.rglob("*") if p.is_file())
        print(f"bag: {size / 1e6:.1f} MB ({size / 1e6 / (win / 60):.0f} MB/min of window; removed)")
        import shutil

        shutil.rmtree(bag_dir.parent, ignore_errors=True)
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=1))
        print(f"summary written to {args.json}")
    return summary


def _print_summary(s: dict[str, Any]) -> None:
    l0, l1 = s["load_start"], s["load_end"]
    print(f"\n== live loop on the real Neon clip: {s['window_s']:.1f} s window, load {l0[0]:.2f}→{l1[0]:.2f} "
          f"(5 min {l1[1]:.2f}); record={s['record']}; stand-in {'re-encodes' if s['reencode'] else 'pre-encoded'}")
    print(f"frames sent {s['frames_sent']} | decoded {s['frames_decoded']} | tracked {s['frames_tracked']} | "
          f"with a detector result {s['frames_with_detector_result']} | detector {s['detector_hz']:.1f} Hz | "
          f"worker skipped {s['worker_skipped']} dropped {s['worker_dropped']} | source drops {s['source_drops'] or 'none'}")
    lat = s["latency_ms"]
    if lat:
        print(f"gaze decided {s['gaze_decided']}; published → decision p50 {lat['p50']:.2f} ms, p99 {lat['p99']:.2f} ms, "
              f"max {lat['max']:.1f} ms (n {lat['n']})")
    if s["frame_lag"]:
        print("decided against the boxes of: " + ", ".join(
            f"{'the newest frame' if k == '0' else k + ' frame(s) older'} {v * 100:.1f} %" for k, v in s["frame_lag"].items()))
    print("per-stage budget (frame period 33.3 ms; CPU is the calling thread's):")
    for r in s["stages"]:
        print(_fmt_row(r))
    print("CPU by thread (cores):  " + ", ".join(f"{n} {c:.2f}" for n, c in s["threads"] if c >= 0.005)
          + f" | total {sum(c for _, c in s['threads']):.2f}; stand-in process {s['standin_cpu_cores']:.2f}")
    print("gc pauses (all threads stop): " + ", ".join(
        f"{g} {v['n']}× max {v['max_ms']:.2f} ms" for g, v in s["gc"].items()))
    if "rss_slope_kb_per_s" in s:
        r = s["rss_mb"]
        print(f"RSS {r[0][1]:.1f} → {r[-1][1]:.1f} MB over {r[-1][0]:.0f} s: slope {s['rss_slope_kb_per_s']:.1f} KB/s")


def _type_counts() -> dict[str, int]:
    """Live objects the collector tracks, by type (objgraph's count, without objgraph)."""
    import gc
    from collections import Counter

    return dict(Counter(type(o).__qualname__ for o in gc.get_objects()))


def _print_counts(counts: list[dict[str, int]]) -> None:
    first, last = counts[0], counts[-1]
    grew = sorted(((last.get(k, 0) - first.get(k, 0), k) for k in set(first) | set(last)), reverse=True)
    print(f"\nobjects by type, {len(counts)} counts a minute apart: most grown (first → each count)")
    for d, k in grew[:12]:
        print(f"  {k:<28} {d:+7d}  " + " ".join(str(c.get(k, 0)) for c in counts))


def _print_tracemalloc(snaps: list[Any], top: int) -> None:
    import tracemalloc

    # This script's own records (latencies, stage times: one entry per sample and call) grow by
    # design; they are counted apart from the loop's allocations.
    own = [tracemalloc.Filter(True, __file__)]
    mine = (snaps[-1].filter_traces(own).statistics("filename")[:1] or [None])[0]
    mine0 = (snaps[0].filter_traces(own).statistics("filename")[:1] or [None])[0]
    grow_mine = (mine.size if mine else 0) - (mine0.size if mine0 else 0)
    print(f"\ntracemalloc: this benchmark's own records grew {grow_mine / 1024:+.1f} KiB (not the loop's)")
    skip = [tracemalloc.Filter(False, __file__), tracemalloc.Filter(False, tracemalloc.__file__)]
    snaps = [sn.filter_traces(skip) for sn in snaps]
    total = [sum(st.size for st in sn.statistics("filename")) for sn in snaps]
    print("traced heap without them (MiB): " + " ".join(f"{t / 2**20:.2f}" for t in total))
    first, mid, last = snaps[0], snaps[len(snaps) // 2], snaps[-1]
    print(f"\ntracemalloc: {len(snaps)} snapshots; growth first→last by traceback (top {top}), with the "
          "second half's growth beside it (a bounded buffer grows in the first half only):")
    half = {st.traceback: st.size_diff for st in last.compare_to(mid, "traceback")}
    for st in last.compare_to(first, "traceback")[:top]:
        print(f"  {st.size_diff / 1024:+9.1f} KiB ({st.count_diff:+6d} blocks), second half "
              f"{half.get(st.traceback, 0) / 1024:+8.1f} KiB")
        for fr in st.traceback.format()[-8:]:
            print("      " + fr)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=30.0, help="measurement window (default 30 s)")
    ap.add_argument("--warmup", type=float, default=5.0, help="seconds before the window opens (default 5)")
    ap.add_argument("--record", default="none", choices=("none", "h264", "jpeg"),
                    help="also record a bag as 'run --record' does (default none)")
    ap.add_argument("--reencode", action="store_true",
                    help="the stand-in JPEG-encodes every frame at publish time (default: encoded once up front)")
    from gazeintent.adapters.detection.models import DEFAULT_MODEL, MODELS

    ap.add_argument("--detector-model", default=DEFAULT_MODEL, choices=tuple(MODELS),
                    help=f"detector (default {DEFAULT_MODEL}, run's default)")
    ap.add_argument("--detect-hz", type=float, default=15.0, help="LiveLoop(detect_hz=) (default 15, run's default)")
    ap.add_argument("--ort-threads", type=int, default=None, help="onnxruntime intra-op threads (default: run's)")
    ap.add_argument("--ort-spin", choices=("on", "off"), default=None, help="onnxruntime thread spinning (default: run's)")
    ap.add_argument("--quality", type=int, default=80, help="JPEG quality of the streamed frames (default 80)")
    ap.add_argument("--rss-every", type=float, default=5.0, help="progress / RSS sample interval (default 5 s)")
    ap.add_argument("--memory", action="store_true",
                    help="memory run: no per-call timing or per-sample records (they grow by design), live objects "
                         "counted by type every minute")
    ap.add_argument("--tracemalloc", action="store_true", help="trace allocations and print what grew")
    ap.add_argument("--tracemalloc-frames", type=int, default=12, help="traceback depth (default 12)")
    ap.add_argument("--tracemalloc-top", type=int, default=12, help="allocation sites shown (default 12)")
    ap.add_argument("--data", default=None, help="folder holding neon_scene_phone_clip (default ../shared/data)")
    ap.add_argument("--standin-path", default=None, metavar="DIR",
                    help="PYTHONPATH of the stand-in process (A/B runs of two client versions against one stand-in)")
    ap.add_argument("--json", default=None, metavar="PATH", help="write the summary as JSON")
    args = ap.parse_args()
    run(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
