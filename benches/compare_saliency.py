"""VSF saliency: ``gazeintent.saliency_vsf`` against ``cv2.saliency.StaticSaliencyFineGrained``.

One process, the same inputs (``skimage.data.coffee()`` resized to 64², 256², 640×480 and
1280×720, BGR). Each repeat runs the implementations in turn, each in a short batch of
back-to-back calls (OpenCV 2 calls, ours 10 calls on 1 thread, then 10 on 2 threads), so all of
them see the same machine load. Two figures per implementation:

* **steady state** (the headline, as timeit or criterion measure it): every call of a batch but
  its first; median and min as ns/pixel and as the ratios OpenCV / ours of the medians and of
  the minima (the latter is steadier on a loaded machine);
* **first call** of each batch, i.e. right after the other implementation ran: its caches (and
  those the hypervisor's other tenants share) are cold, which costs ours about 0.3–0.5 ms and
  OpenCV, at 40+ ms a call, nothing measurable. A pipeline that calls the saliency once per
  frame between other work sees something between the two.

``cv2.setNumThreads(1)`` during the run: OpenCV's saliency loop is scalar and single-threaded
anyway, the setting keeps its cvtColor/GaussianBlur/integral from using a second core, so the
1-thread comparison is fair. Every output is also checked for 0 differing pixels.

Usage::

    python benches/compare_saliency.py            # 30 repeats per size
    python benches/compare_saliency.py --quick    # 5 repeats
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np
from tqdm import tqdm

import gazeintent

SIZES: list[tuple[int, int]] = [(64, 64), (256, 256), (480, 640), (720, 1280)]  # (H, W)


def test_image(h: int, w: int) -> np.ndarray:
    """``skimage.data.coffee()`` as BGR, resized to H×W (area interpolation), C-contiguous."""
    import cv2
    from skimage import data

    bgr = np.ascontiguousarray(data.coffee()[..., ::-1])
    return np.ascontiguousarray(cv2.resize(bgr, (w, h), interpolation=cv2.INTER_AREA))


def _time(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def run(quick: bool = False) -> list[dict]:
    """Time both implementations at every size; returns one row per (size, implementation)."""
    import cv2

    if not hasattr(cv2, "saliency"):
        print("cv2.saliency missing (needs opencv-contrib-python-headless): no peer to compare with")
        return []
    repeats = 5 if quick else 30
    peer = cv2.saliency.StaticSaliencyFineGrained_create()
    old_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    rows: list[dict] = []
    try:
        for h, w in tqdm(SIZES, desc="saliency sizes", leave=False):
            img = test_image(h, w)
            impls: dict[str, Callable[[], object]] = {
                "cv2.saliency (1 thread)": lambda: peer.computeSaliency(img),
                "gazeintent (1 thread)": lambda: gazeintent.saliency_vsf(img, threads=1),
                "gazeintent (2 threads)": lambda: gazeintent.saliency_vsf(img, threads=2),
            }
            ref = peer.computeSaliency(img)[1]
            identical = all(
                np.array_equal(gazeintent.saliency_vsf(img, threads=t), ref) for t in (1, 2)
            )
            for fn in impls.values():  # warm-up (workspace allocation, page faults)
                fn()
            batch = {name: (2 if name.startswith("cv2") else 10) for name in impls}
            steady: dict[str, list[float]] = {name: [] for name in impls}
            first: dict[str, list[float]] = {name: [] for name in impls}
            for _ in range(repeats):
                for name, fn in impls.items():
                    ts = [_time(fn) for _ in range(batch[name])]
                    first[name].append(ts[0])
                    # OpenCV's batch is 2 calls of 40+ ms: its first call is not measurably
                    # colder, and both count.
                    steady[name].extend(ts if name.startswith("cv2") else ts[1:])
            peer_name = "cv2.saliency (1 thread)"
            peer_median, peer_min = statistics.median(steady[peer_name]), min(steady[peer_name])
            for name, ts in steady.items():
                med = statistics.median(ts)
                first_med = statistics.median(first[name])
                rows.append(
                    {
                        "benchmark": "saliency_vsf",
                        "size": f"{w}x{h}",
                        "impl": name,
                        "median_ms": med * 1e3,
                        "min_ms": min(ts) * 1e3,
                        "ns_per_px": med * 1e9 / (h * w),
                        "speedup_vs_cv2": peer_median / med,
                        # Ratio of the minima: less sensitive to load spikes on a shared machine.
                        "speedup_vs_cv2_min": peer_min / min(ts),
                        "first_call_ms": first_med * 1e3,
                        "speedup_vs_cv2_first_call": peer_median / first_med,
                        "identical_to_cv2": identical,
                        "repeats": repeats,
                    }
                )
    finally:
        cv2.setNumThreads(old_threads)
    print_table(rows)
    return rows


def print_table(rows: list[dict]) -> None:
    """A Markdown table of the rows."""
    print(
        "| size | implementation | median ms | min ms | ns/pixel (median) | cv2 / this (medians) "
        "| cv2 / this (minima) | first call ms | cv2 / first call | identical |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['size']} | {r['impl']} | {r['median_ms']:.3f} | {r['min_ms']:.3f} | "
            f"{r['ns_per_px']:.2f} | {r['speedup_vs_cv2']:.1f}× | {r['speedup_vs_cv2_min']:.1f}× | "
            f"{r['first_call_ms']:.3f} | {r['speedup_vs_cv2_first_call']:.1f}× | {r['identical_to_cv2']} |"
        )


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: run and print."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="5 repeats instead of 30 (noisier)")
    args = parser.parse_args(argv)
    run(quick=args.quick)
    return 0


if __name__ == "__main__":
    sys.exit(main())
