"""``gazeintent.saliency_vsf``: pixel-for-pixel equality with OpenCV's VSF saliency, input
handling (gray/BGR, strided crops, threads) and robustness against garbage input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import gazeintent

cv2 = pytest.importorskip("cv2", reason="OpenCV (cv2) is not installed")

HAS_SALIENCY = hasattr(cv2, "saliency")
needs_cv2_saliency = pytest.mark.skipif(
    not HAS_SALIENCY,
    reason="cv2.saliency missing: the OpenCV cross-check needs opencv-contrib-python-headless",
)


def opencv_vsf(image: np.ndarray) -> np.ndarray:
    """OpenCV's fine-grained static saliency (the reference)."""
    ok, sal = cv2.saliency.StaticSaliencyFineGrained_create().computeSaliency(image)
    assert ok
    return sal


def assert_identical(image: np.ndarray, threads: int = 1) -> None:
    """0 differing pixels between gazeintent and OpenCV (reports the count otherwise)."""
    ours = gazeintent.saliency_vsf(image, threads=threads)
    ref = opencv_vsf(np.ascontiguousarray(image))
    assert ours.dtype == np.float32
    assert ours.shape == ref.shape == image.shape[:2]
    diff = np.count_nonzero(ours != ref)
    assert diff == 0, f"{diff} of {ref.size} pixels differ for shape {image.shape}"


def skimage_bgr(name: str) -> np.ndarray:
    data = pytest.importorskip("skimage.data", reason="scikit-image is not installed")
    rgb = getattr(data, name)()
    return np.ascontiguousarray(rgb[..., ::-1])


@needs_cv2_saliency
@pytest.mark.parametrize("name", ["coffee", "astronaut", "chelsea"])
def test_identical_to_opencv_on_photographs(name: str) -> None:
    img = skimage_bgr(name)
    assert_identical(img)
    assert_identical(img, threads=2)
    assert_identical(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))


@needs_cv2_saliency
def test_identical_to_opencv_on_neon_scene_frame(shared_data: Path) -> None:
    video = shared_data / "neon_scene_phone_clip" / "raw" / "Neon Scene Camera v1 ps1.mp4"
    if not video.exists():
        pytest.skip(f"{video} not found in the data folder")
    cap = cv2.VideoCapture(str(video))
    try:
        frames = []
        for _ in range(41):
            ok, frame = cap.read()
            if not ok:
                break
            frames.append(frame)
    finally:
        cap.release()
    if not frames:
        pytest.skip(f"{video} could not be decoded by this OpenCV build")
    for frame in (frames[0], frames[-1]):
        assert frame.shape == (1200, 1600, 3)
        assert_identical(frame)
        # A detection-sized crop, read in place.
        assert_identical(frame[400:700, 500:900])


@needs_cv2_saliency
@pytest.mark.parametrize(
    "shape",
    [(1, 1), (1, 2), (2, 1), (1, 97), (83, 1), (2, 2), (3, 5), (7, 3), (13, 250), (99, 101),
     (224, 225), (241, 319), (480, 640), (720, 1280)],
)
def test_identical_to_opencv_on_random_images(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(sum(shape))
    h, w = shape
    assert_identical(rng.integers(0, 256, (h, w, 3), dtype=np.uint8))
    assert_identical(rng.integers(0, 256, (h, w), dtype=np.uint8))
    # Blocky images (few levels, large flat areas) stress the on/off normalisation.
    blocks = rng.integers(0, 4, (max(1, h // 16) + 1, max(1, w // 16) + 1, 3)) * 85
    blocky = np.kron(blocks, np.ones((16, 16, 1))).astype(np.uint8)[:h, :w]
    assert_identical(np.ascontiguousarray(blocky))


@needs_cv2_saliency
def test_identical_to_opencv_on_many_small_images() -> None:
    rng = np.random.default_rng(2024)
    for _ in range(150):
        h, w = (int(v) for v in rng.integers(1, 160, 2))
        img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        if rng.random() < 0.3:
            img = (img // 128 * 255).astype(np.uint8)  # high contrast, many ties
        assert_identical(img)


@needs_cv2_saliency
def test_strided_crops_are_read_in_place_and_identical() -> None:
    rng = np.random.default_rng(7)
    frame = rng.integers(0, 256, (300, 400, 3), dtype=np.uint8)
    for y0, y1, x0, x1 in [(0, 300, 0, 400), (10, 200, 33, 391), (150, 151, 0, 400), (0, 300, 399, 400),
                           (5, 299, 1, 2), (100, 180, 100, 101)]:
        crop = frame[y0:y1, x0:x1]
        assert not crop.flags.c_contiguous or (y1 - y0, x1 - x0) == frame.shape[:2] or y1 - y0 == 1
        ours = gazeintent.saliency_vsf(crop)
        np.testing.assert_array_equal(ours, gazeintent.saliency_vsf(np.ascontiguousarray(crop)))
        np.testing.assert_array_equal(ours, opencv_vsf(np.ascontiguousarray(crop)))
    gray = frame[..., 1]  # pixel stride 3: copied, still correct
    np.testing.assert_array_equal(gazeintent.saliency_vsf(gray), opencv_vsf(np.ascontiguousarray(gray)))
    flipped = frame[::-1, ::-2]  # negative and non-unit strides: copied, still correct
    np.testing.assert_array_equal(gazeintent.saliency_vsf(flipped), opencv_vsf(np.ascontiguousarray(flipped)))


def test_threads_do_not_change_the_result() -> None:
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (613, 517, 3), dtype=np.uint8)  # big enough for 4 threads
    one = gazeintent.saliency_vsf(img)
    for threads in (2, 3, 4, 8):
        np.testing.assert_array_equal(gazeintent.saliency_vsf(img, threads=threads), one)


@pytest.mark.parametrize("shape", [(1, 1), (1, 30), (40, 1), (50, 60), (50, 60, 3)])
@pytest.mark.parametrize("value", [0, 128, 255])
def test_flat_image_gives_zeros(shape: tuple[int, ...], value: int) -> None:
    out = gazeintent.saliency_vsf(np.full(shape, value, np.uint8))
    assert out.shape == shape[:2] and out.dtype == np.float32
    assert not out.any()


def test_output_range_and_quantisation() -> None:
    img = skimage_bgr("coffee")
    out = gazeintent.saliency_vsf(img)
    assert out.min() >= 0.0 and out.max() == 1.0
    levels = np.round(out * 255).astype(np.uint8)
    np.testing.assert_array_equal(out, levels.astype(np.float32) * np.float32(1 / 255))


@pytest.mark.parametrize(
    ("image", "exc", "words"),
    [
        (np.zeros((10, 10), np.float32), TypeError, "uint8"),
        (np.zeros((10, 10), np.int64), TypeError, "uint8"),
        ([[1, 2], [3, 4]], TypeError, "list that numpy.asarray makes dtype int64"),
        (np.zeros(10, np.uint8), ValueError, "2-D"),
        (np.zeros((2, 3, 3, 1), np.uint8), ValueError, "2-D"),
        (np.zeros((10, 10, 4), np.uint8), ValueError, "H×W×3"),
        (np.zeros((0, 10), np.uint8), ValueError, "empty"),
        (np.zeros((10, 0, 3), np.uint8), ValueError, "empty"),
    ],
)
def test_bad_input_names_the_problem(image: object, exc: type[Exception], words: str) -> None:
    with pytest.raises(exc, match="image") as info:
        gazeintent.saliency_vsf(image)  # type: ignore[arg-type]
    assert words in str(info.value)


@pytest.mark.parametrize(("threads", "exc"), [(0, ValueError), (-3, ValueError), (1.5, TypeError), ("2", TypeError),
                                              (2**80, ValueError)])
def test_bad_threads(threads: object, exc: type[Exception]) -> None:
    with pytest.raises(exc, match="threads"):
        gazeintent.saliency_vsf(np.zeros((4, 4), np.uint8), threads=threads)  # type: ignore[arg-type]


garbage_arrays = hnp.arrays(
    dtype=st.one_of(hnp.scalar_dtypes(), st.just(np.dtype(np.uint8))),
    shape=hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=12),
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(arr=garbage_arrays, threads=st.integers(-2, 4))
def test_fuzz_only_clean_errors(arr: np.ndarray, threads: int) -> None:
    try:
        out = gazeintent.saliency_vsf(arr, threads=threads)
    except (TypeError, ValueError):
        return
    # Accepted: it must have been a valid image, and the output must be well formed.
    assert arr.dtype == np.uint8 and threads >= 1
    assert arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] == 3)
    assert out.shape == arr.shape[:2] and out.dtype == np.float32
    assert np.all((out >= 0) & (out <= 1))


@needs_cv2_saliency
@settings(max_examples=60, deadline=None)
@given(
    arr=hnp.arrays(np.uint8, st.tuples(st.integers(1, 40), st.integers(1, 40), st.sampled_from([3]))),
    y0=st.integers(0, 5), x0=st.integers(0, 5),
)
def test_fuzz_identical_on_crops(arr: np.ndarray, y0: int, x0: int) -> None:
    crop = arr[y0:, x0:]
    if crop.shape[0] == 0 or crop.shape[1] == 0:
        return
    np.testing.assert_array_equal(gazeintent.saliency_vsf(crop), opencv_vsf(np.ascontiguousarray(crop)))
