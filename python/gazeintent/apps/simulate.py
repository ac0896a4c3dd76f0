"""A participant simulator: head-mounted gaze over a scene, with the paper's noise sources.

A *script* of segments says what the participant does (observe object 2 for 8 s, look away
close to it for 3 s, close the eyes for a gesture, …); :func:`simulate` turns it into 200 Hz
gaze samples and 30 fps detector boxes with per-sample ground truth.

Noise sources modelled (all seeded, all per participant unless stated):

* **saccades across the object while observing it** — fixations on salient parts of the object
  connected by saccades. "Salient" here is an *independent* cue (smoothed gradient energy of the
  photo plus a central bias), not the VSF saliency the classifier uses, so the simulator does
  not hand the method its own hypothesis. Fixation durations ~ Gamma (mean ≈ 280 ms); saccades
  follow the main sequence (duration 2.2 ms/° + 21 ms, minimum-jerk profile) and are flagged.
* **fixational noise** — tremor (white, std ``fix_noise_deg`` ∈ [0.1°, 0.3°]) plus drift (a random
  walk inside each fixation).
* **calibration offset** (constant, ~N(0, 1°) per axis — Pupil Core reaches ~0.6° right after a
  good calibration, 1.5–2.5° is common in the field) and **slow drift** (random walk,
  0.08°/√s).
* **a shift of the glasses** — with probability 0.5 a sudden offset of 1–2.5° at a random time.
* **detector box-size jitter** — every frame each box edge moves by N(0, 4 % of the box size).
* **look-away periods**, far (anywhere on the table ≥ one box diagonal from the object) and
  **close** (just outside the box: 10–45 px beyond an edge).
* **blinks** (~0.25/s, 100–300 ms): samples get confidence 0 and a garbage position; blink
  onset/offset :class:`~gazeintent.method.types.EyeEvent` are emitted. Plus rare tracking drop-outs
  (low confidence) and NaN samples.
* **imprecise gesture durations** — a ``close`` segment's duration is drawn ~N(0.5, 0.15) s.

Units: gaze and boxes in frame pixels; ``PX_PER_DEG`` = 13 at the image centre, i.e. a
1280×720 pinhole world camera with fx ≈ 745 px (≈ 81° horizontal field of view, between Pupil
Core's narrow and wide lenses); :func:`camera` returns it (the fixation baseline needs it).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

from gazeintent._extras import needs
from gazeintent.apps.scene import HEIGHT, WIDTH, Scene, SceneObject
from gazeintent.method.camera import CameraIntrinsics
from gazeintent.method.types import Detection, EyeEvent, EyeEventKind, Frame, GazeSample

if TYPE_CHECKING:
    from gazeintent.method.pipeline import TrackedFrame

__all__ = [
    "GAZE_HZ",
    "FRAME_HZ",
    "PX_PER_DEG",
    "Segment",
    "Participant",
    "Recording",
    "make_participant",
    "simulate",
    "observing_script",
    "interaction_script",
    "object_attention_map",
    "camera",
]

GAZE_HZ = 200.0
FRAME_HZ = 30.0
PX_PER_DEG = 13.0
NONE_LABEL = -1

SegmentKind = Literal["observe", "away_far", "away_close", "close"]


@dataclass(frozen=True, slots=True)
class Segment:
    """One step of a script. ``object_id`` is the object observed (``observe``), the object the
    gaze stays near (``away_close``), or the object being selected (``close``, the gesture)."""

    kind: SegmentKind
    duration: float
    object_id: int | None = None


@dataclass(frozen=True, slots=True)
class Participant:
    """Per-participant noise parameters (pixels unless stated)."""

    seed: int
    fix_noise_px: float
    drift_px_per_sqrt_s: float
    calib_offset: tuple[float, float]
    shift_time: float | None  # seconds from the start, or None (no glasses shift)
    shift: tuple[float, float]
    box_jitter: float  # std of each edge, fraction of the box size
    blink_rate: float  # per second
    dropout_rate: float  # fraction of samples with a tracking drop-out (low confidence)
    nan_rate: float  # fraction of NaN samples
    fixation_mean_s: float


def make_participant(seed: int, duration_hint: float = 60.0) -> Participant:
    """Draw a participant's noise parameters from ``seed``."""
    rng = np.random.default_rng([seed, 17])
    shifted = rng.random() < 0.5
    ang = rng.uniform(0, 2 * math.pi)
    mag = rng.uniform(1.0, 2.5) * PX_PER_DEG
    return Participant(
        seed=seed,
        fix_noise_px=rng.uniform(0.1, 0.3) * PX_PER_DEG,
        drift_px_per_sqrt_s=0.08 * PX_PER_DEG,
        calib_offset=(float(rng.normal(0, 1.0) * PX_PER_DEG), float(rng.normal(0, 1.0) * PX_PER_DEG)),
        shift_time=float(rng.uniform(0.2, 0.8) * duration_hint) if shifted else None,
        shift=(mag * math.cos(ang), mag * math.sin(ang)) if shifted else (0.0, 0.0),
        box_jitter=0.04,
        blink_rate=0.25,
        dropout_rate=0.01,
        nan_rate=0.002,
        fixation_mean_s=0.28,
    )


@dataclass(slots=True)
class Recording:
    """Simulated gaze (200 Hz) and boxes (30 fps) with ground truth.

    Per sample: ``t``, measured ``x``/``y`` (NaN for NaN samples), ``confidence``, ``label``
    (object id the person attends, or -1), ``saccade`` / ``fixation`` / ``blink`` flags, the
    true (noise-free) gaze ``true_x``/``true_y`` and ``segment`` index. Per frame: ``frame_t``
    and ``boxes[f]`` (object id → jittered box). ``eye_events``: blink and gesture-closure
    onsets/offsets. ``closures``: (start, end, object_id) of each gesture closure.
    """

    scene: Scene = field(repr=False)
    participant: Participant
    segments: list[Segment]
    t: npt.NDArray[np.float64]
    x: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64]
    confidence: npt.NDArray[np.float64]
    label: npt.NDArray[np.int64]
    saccade: npt.NDArray[np.bool_]
    fixation: npt.NDArray[np.bool_]
    blink: npt.NDArray[np.bool_]
    true_x: npt.NDArray[np.float64]
    true_y: npt.NDArray[np.float64]
    segment: npt.NDArray[np.int64]
    frame_t: npt.NDArray[np.float64]
    boxes: list[dict[int, tuple[float, float, float, float]]]
    eye_events: list[EyeEvent]
    closures: list[tuple[float, float, int | None]]

    def __len__(self) -> int:
        return int(self.t.size)

    def samples(self, start: int = 0, stop: int | None = None) -> list[GazeSample]:
        """Gaze samples ``start:stop`` as :class:`GazeSample` objects."""
        stop = len(self) if stop is None else stop
        return [
            GazeSample(float(self.t[i]), float(self.x[i]), float(self.y[i]), float(self.confidence[i]))
            for i in range(start, stop)
        ]

    def frame_index(self, i: int) -> int:
        """Index of the latest frame at or before sample ``i``."""
        return min(int(self.t[i] * FRAME_HZ), len(self.frame_t) - 1)

    def detections(self, f: int) -> list[Detection]:
        """The (jittered) detector boxes of frame ``f`` as detections with track ids."""
        out = []
        for oid, (x0, y0, x1, y1) in self.boxes[f].items():
            out.append(Detection(x0, y0, x1, y1, self.scene.by_id(oid).label, 1.0, -1, oid))
        return out

    def items(self) -> Iterator[TrackedFrame | EyeEvent | GazeSample]:
        """The recording as the pipeline's input, in time order: each world frame with its
        jittered boxes (a :class:`~gazeintent.method.pipeline.TrackedFrame` at the first gaze sample of
        that frame), the eye events up to each sample, then the sample itself (NaN coordinates
        for tracking loss, as measured)."""
        from gazeintent.method.pipeline import TrackedFrame

        ev, ev_i, last_f = self.eye_events, 0, -1
        image = self.scene.image
        for i in range(len(self.t)):
            f = self.frame_index(i)
            if f != last_f:
                last_f = f
                yield TrackedFrame(Frame(float(self.frame_t[f]), f, image), tuple(self.detections(f)))
            t = float(self.t[i])
            while ev_i < len(ev) and ev[ev_i].timestamp <= t:
                yield ev[ev_i]
                ev_i += 1
            yield GazeSample(t, float(self.x[i]), float(self.y[i]), float(self.confidence[i]))

    def inside_box(self, i: int) -> bool:
        """Whether sample ``i``'s measured gaze lies inside its attended object's box (this
        frame's jittered box) — the paper's test for a gaze intention error."""
        oid = int(self.label[i])
        if oid < 0 or not math.isfinite(self.x[i]):
            return False
        b = self.boxes[self.frame_index(i)].get(oid)
        return b is not None and b[0] <= self.x[i] <= b[2] and b[1] <= self.y[i] <= b[3]


def camera() -> CameraIntrinsics:
    """The simulated world camera: an ideal pinhole with ``PX_PER_DEG`` pixels per degree at the
    centre of the 1280×720 image."""
    f = PX_PER_DEG * 180.0 / math.pi
    return CameraIntrinsics(fx=f, fy=f, cx=WIDTH / 2.0, cy=HEIGHT / 2.0, width=WIDTH, height=HEIGHT, name="simulated")


# ---------------------------------------------------------------------------------- scripts
def observing_script(object_id: int, rng: np.random.Generator, observe_s: float = 10.0, away_s: float = 8.0) -> list[Segment]:
    """The "Observing Objects" protocol: observe one object, then look away (far and close,
    shuffled in a few chunks)."""
    segs = [Segment("away_far", 0.6), Segment("observe", observe_s, object_id)]
    n = 4
    kinds: list[SegmentKind] = ["away_far", "away_close"] * (n // 2)
    rng.shuffle(kinds)
    for kd in kinds:
        segs.append(Segment(kd, away_s / n, object_id if kd == "away_close" else None))
    return segs


def interaction_script(object_ids: list[int], attempts: int, rng: np.random.Generator) -> tuple[list[Segment], list[int]]:
    """The "Interaction" protocol: per attempt look at a random object for 1.5–3 s, close the
    eyes ~N(0.5, 0.15) s (the gesture), then look elsewhere. Returns the script and the
    intended object of each attempt."""
    segs: list[Segment] = [Segment("away_far", 0.8)]
    intended = []
    for _ in range(attempts):
        oid = int(rng.choice(object_ids))
        intended.append(oid)
        segs.append(Segment("observe", float(rng.uniform(1.5, 3.0)), oid))
        segs.append(Segment("close", float(max(0.05, rng.normal(0.5, 0.15))), oid))
        segs.append(Segment("observe", float(rng.uniform(0.2, 0.5)), oid))  # eyes open, still on it
        segs.append(Segment("away_far", float(rng.uniform(1.0, 2.0))))
    return segs, intended


# ------------------------------------------------------------------------------ attention map
_ATTN_CACHE: dict[tuple[int, tuple[float, ...]], tuple[np.ndarray, np.ndarray]] = {}


def object_attention_map(scene: Scene, obj: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    """Where a person fixates inside ``obj``: a probability over the box's pixels from smoothed
    gradient energy (edges, texture) times a central bias. Returns (cumulative probabilities,
    (n, 2) pixel coordinates) for inverse-CDF sampling."""
    key = (id(scene.image), obj.box)
    if key in _ATTN_CACHE:
        return _ATTN_CACHE[key]
    with needs("the participant simulator"):
        import cv2

    x0, y0, x1, y1 = (int(v) for v in obj.box)
    patch = cv2.cvtColor(scene.image[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY).astype(np.float32)
    gx = cv2.Sobel(patch, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(patch, cv2.CV_32F, 0, 1, ksize=3)
    energy = cv2.GaussianBlur(np.sqrt(gx * gx + gy * gy), (0, 0), max(3.0, 0.06 * min(patch.shape)))
    h, w = patch.shape
    yy, xx = np.mgrid[0:h, 0:w]
    bias = np.exp(-0.5 * (((xx - w / 2) / (0.3 * w)) ** 2 + ((yy - h / 2) / (0.3 * h)) ** 2))
    p = (energy / (energy.max() + 1e-9)) ** 2 * bias + 1e-4
    # Keep fixation targets off the outermost 5 % rim (people look at the object, not its edge).
    m = max(1, int(0.05 * min(w, h)))
    p[:m, :] = p[-m:, :] = 0
    p[:, :m] = p[:, -m:] = 0
    cdf = np.cumsum(p.ravel())
    cdf /= cdf[-1]
    coords = np.stack([xx.ravel() + x0, yy.ravel() + y0], axis=1).astype(np.float64)
    _ATTN_CACHE[key] = (cdf, coords)
    return cdf, coords


def _segment_object(scene: Scene, seg: Segment) -> SceneObject:
    if seg.object_id is None:
        raise ValueError(f"a {seg.kind!r} segment needs the object_id of the object it is about")
    return scene.by_id(int(seg.object_id))


def _target(scene: Scene, seg: Segment, rng: np.random.Generator) -> tuple[float, float]:
    if seg.kind in ("observe", "close"):
        obj = _segment_object(scene, seg)
        cdf, coords = object_attention_map(scene, obj)
        j = int(np.searchsorted(cdf, rng.random()))
        return float(coords[j, 0] + rng.uniform(-0.5, 0.5)), float(coords[j, 1] + rng.uniform(-0.5, 0.5))
    if seg.kind == "away_close":
        x0, y0, x1, y1 = _segment_object(scene, seg).box
        d = rng.uniform(10.0, 45.0)
        side = int(rng.integers(4))
        if side == 0:
            return float(rng.uniform(x0, x1)), y0 - d
        if side == 1:
            return float(rng.uniform(x0, x1)), y1 + d
        if side == 2:
            return x0 - d, float(rng.uniform(y0, y1))
        return x1 + d, float(rng.uniform(y0, y1))
    # far: anywhere on the table at least one diagonal away from every object's box
    for _ in range(200):
        px, py = float(rng.uniform(20, WIDTH - 20)), float(rng.uniform(20, HEIGHT - 20))
        ok = True
        for o in scene.objects:
            bx0, by0, bx1, by1 = o.box
            dx = max(bx0 - px, 0.0, px - bx1)
            dy = max(by0 - py, 0.0, py - by1)
            if math.hypot(dx, dy) < 0.6 * o.diagonal:
                ok = False
                break
        if ok:
            return px, py
    return float(WIDTH - 30), float(HEIGHT - 30)


def _min_jerk(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n + 1)[1:]
    return 10 * s**3 - 15 * s**4 + 6 * s**5


# ---------------------------------------------------------------------------------- simulate
def simulate(scene: Scene, segments: list[Segment], participant: Participant) -> Recording:
    """Turn a script into a :class:`Recording` (see the module docstring for the noise)."""
    rng = np.random.default_rng([participant.seed, 99])
    dt = 1.0 / GAZE_HZ
    tx: list[float] = []
    ty: list[float] = []
    lab: list[int] = []
    sac: list[bool] = []
    fix: list[bool] = []
    closed: list[bool] = []
    segi: list[int] = []
    closures: list[tuple[float, float, int | None]] = []
    eye_events: list[EyeEvent] = []

    def push(x: float, y: float, label: int, *, saccade: bool, fixation: bool, eyes_closed: bool, segment: int) -> None:
        """One gaze sample's true position and ground truth."""
        tx.append(x)
        ty.append(y)
        lab.append(label)
        sac.append(saccade)
        fix.append(fixation)
        closed.append(eyes_closed)
        segi.append(segment)

    cur = _target(scene, Segment("away_far", 1.0), rng)
    for si, seg in enumerate(segments):
        n_seg = max(1, int(round(seg.duration * GAZE_HZ)))
        label = int(seg.object_id) if seg.kind in ("observe", "close") and seg.object_id is not None else NONE_LABEL
        if seg.kind == "close":
            t0 = len(tx) * dt
            closures.append((t0, t0 + n_seg * dt, seg.object_id))
            eye_events.append(EyeEvent(t0, EyeEventKind.BLINK_ONSET, 0.9))
            eye_events.append(EyeEvent(t0 + n_seg * dt, EyeEventKind.BLINK_OFFSET, 0.9))
            for _ in range(n_seg):
                push(cur[0], cur[1], label, saccade=False, fixation=False, eyes_closed=True, segment=si)
            continue
        left = n_seg
        while left > 0:
            nxt = _target(scene, seg, rng)
            amp_deg = math.hypot(nxt[0] - cur[0], nxt[1] - cur[1]) / PX_PER_DEG
            n_sac = int(round((0.0022 * amp_deg + 0.021) * GAZE_HZ)) if amp_deg > 0.3 else 0
            n_sac = min(n_sac, left)
            if n_sac > 0:
                prof = _min_jerk(n_sac)
                for s in prof:
                    push(cur[0] + s * (nxt[0] - cur[0]), cur[1] + s * (nxt[1] - cur[1]), label,
                         saccade=True, fixation=False, eyes_closed=False, segment=si)
                left -= n_sac
            cur = nxt
            n_fix = min(left, max(8, int(rng.gamma(4.0, participant.fixation_mean_s / 4.0) * GAZE_HZ)))
            # Fixational drift: a slow random walk around the fixation target.
            drift = np.cumsum(rng.normal(0, 0.05 * participant.fix_noise_px, (n_fix, 2)), axis=0)
            for j in range(n_fix):
                push(cur[0] + drift[j, 0], cur[1] + drift[j, 1], label,
                     saccade=False, fixation=True, eyes_closed=False, segment=si)
            left -= n_fix
    n = len(tx)
    t = np.arange(n, dtype=np.float64) * dt
    true_x, true_y = np.array(tx), np.array(ty)
    # Measured gaze = true + calibration offset + slow drift + glasses shift + tremor.
    walk = np.cumsum(rng.normal(0, participant.drift_px_per_sqrt_s * math.sqrt(dt), (n, 2)), axis=0)
    shift = np.zeros((n, 2))
    if participant.shift_time is not None:
        shift[t >= participant.shift_time] = participant.shift
    tremor = rng.normal(0, participant.fix_noise_px, (n, 2))
    mx = true_x + participant.calib_offset[0] + walk[:, 0] + shift[:, 0] + tremor[:, 0]
    my = true_y + participant.calib_offset[1] + walk[:, 1] + shift[:, 1] + tremor[:, 1]
    conf = rng.uniform(0.8, 1.0, n)
    blink = np.array(closed, dtype=bool)
    # Spontaneous blinks (not during a gesture closure).
    i = int(rng.exponential(1.0 / participant.blink_rate) * GAZE_HZ)
    while i < n:
        length = int(rng.uniform(0.1, 0.3) * GAZE_HZ)
        j = min(n, i + length)
        if not blink[max(0, i - 40) : min(n, j + 40)].any():
            blink[i:j] = True
            eye_events.append(EyeEvent(float(t[i]), EyeEventKind.BLINK_ONSET, 0.8))
            eye_events.append(EyeEvent(float(t[j - 1] + dt), EyeEventKind.BLINK_OFFSET, 0.8))
        i = j + int(rng.exponential(1.0 / participant.blink_rate) * GAZE_HZ)
    eye_events.sort(key=lambda e: e.timestamp)
    # Closed eyes: confidence 0, the pupil detector's position is garbage.
    conf[blink] = 0.0
    nb = int(blink.sum())
    mx[blink] = rng.uniform(0, WIDTH, nb)
    my[blink] = rng.uniform(0, HEIGHT, nb)
    drop = (rng.random(n) < participant.dropout_rate) & ~blink
    conf[drop] = rng.uniform(0.0, 0.5, int(drop.sum()))
    nan = (rng.random(n) < participant.nan_rate) & ~blink
    mx[nan] = np.nan
    my[nan] = np.nan
    # Detector boxes at 30 fps with per-frame edge jitter.
    n_frames = int(math.ceil(n * dt * FRAME_HZ)) + 1
    frame_t = np.arange(n_frames) / FRAME_HZ
    boxes: list[dict[int, tuple[float, float, float, float]]] = []
    for _ in range(n_frames):
        fb = {}
        for o in scene.objects:
            x0, y0, x1, y1 = o.box
            w, h = x1 - x0, y1 - y0
            e = rng.normal(0, participant.box_jitter, 4) * np.array([w, h, w, h])
            fb[o.object_id] = (x0 + e[0], y0 + e[1], x1 + e[2], y1 + e[3])
        boxes.append(fb)
    return Recording(
        scene=scene,
        participant=participant,
        segments=list(segments),
        t=t,
        x=mx,
        y=my,
        confidence=conf,
        label=np.array(lab, dtype=np.int64),
        saccade=np.array(sac, dtype=bool) & ~blink,
        fixation=np.array(fix, dtype=bool) & ~blink,
        blink=blink,
        true_x=true_x,
        true_y=true_y,
        segment=np.array(segi, dtype=np.int64),
        frame_t=frame_t,
        boxes=boxes,
        eye_events=eye_events,
        closures=closures,
    )
