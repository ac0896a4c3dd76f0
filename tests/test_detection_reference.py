"""The converted darknet models agree with OpenCV 4.x's native darknet reader.

The vectors in tests/data/darknet_reference/ were written by scripts/darknet_reference.sh
(OpenCV 4.10 ``readNetFromDarknet`` in its own virtualenv); here the same cfg/weights go through
our converter and run on onnxruntime and OpenCV 5 DNN.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from gazeintent.adapters.detection import base
from gazeintent.adapters.detection.darknet import convert_darknet
from gazeintent.adapters.detection.models import MODELS, ModelUnavailableError, ensure_default_model
from gazeintent.adapters.detection.yolo import YoloOnnx

REPO = Path(__file__).resolve().parents[1]
REF = REPO / "tests" / "data" / "darknet_reference"
CFG = REPO / "tests" / "data" / "darknet_cfg"


def _reference_module():
    spec = importlib.util.spec_from_file_location("darknet_reference", REPO / "scripts" / "darknet_reference.py")
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


ref = _reference_module()


def _opencv_region_nms(boxes: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    """OpenCV's region-layer do_nms_sort: per class, greedy NMS; suppressed boxes get score 0."""
    out = np.zeros_like(scores)
    for k in range(scores.shape[1]):
        live = np.flatnonzero(scores[:, k] > 0)
        keep = base.nms_class_aware(boxes[live], scores[live, k], np.zeros(len(live), np.int64), iou)
        out[live[keep], k] = scores[live[keep], k]
    return out


def _model(size: int, model: str) -> Path:
    """``model`` at ``size``, converted locally from the cached darknet files if needed."""
    try:
        return ensure_default_model(size, download=False, model=model)
    except ModelUnavailableError as exc:
        pytest.skip(f"{model} absent ({exc})")


@pytest.mark.parametrize("backend", ["onnxruntime", "opencv"])
@pytest.mark.parametrize("size", [320, 416])
@pytest.mark.parametrize("model", sorted(ref.COCO_MODELS))
def test_coco_models_match_opencv4_darknet(model: str, size: int, backend: str) -> None:
    vectors = json.loads((REF / f"{model}_{size}.json").read_text())
    assert vectors["weights_sha256"] == MODELS[model].weights_sha256  # the very file fetch-model checks
    det = YoloOnnx(_model(size, model), backend=backend, score_threshold=vectors["score_threshold"],
                   nms_threshold=vectors["nms_threshold"])
    images = ref.photo_images()
    n_compared = 0
    for name, expected in vectors["images"].items():
        img = images[name]
        assert hashlib.sha256(img.tobytes()).hexdigest() == expected["sha256"], f"{name}: image differs from the reference's"
        got = det.detect(img)
        exp = expected["detections"]
        assert len(got) == len(exp), f"{name}@{size}: {[(d.label, round(d.score, 3)) for d in got]} vs {exp}"
        for g, e in zip(got, exp):
            iou = base.box_iou_matrix(np.array([[g.x0, g.y0, g.x1, g.y1]]), np.array([e["box"]]))[0, 0]
            assert g.class_id == e["class_id"], name
            assert iou >= 0.99, f"{name}: IoU {iou:.4f}"
            assert abs(g.score - e["score"]) <= 0.01, f"{name}: score {g.score:.4f} vs {e['score']:.4f}"
            n_compared += 1
    assert n_compared >= 3  # the vectors are not empty


RANDOM_CFGS = {"yolov2-tiny": 1, "yolov2": 2, "yolov4-tiny": 3}


@pytest.fixture(scope="module", params=list(RANDOM_CFGS))
def random_model(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    """Convert each cfg once, with the reference's seeded random weights (checked by SHA-256)."""
    cfg_name = request.param
    vectors = json.loads((REF / f"random_{cfg_name}_320.json").read_text())
    tmp = tmp_path_factory.mktemp(cfg_name)
    weights = tmp / "w.weights"
    sha = ref.make_random_weights(CFG / f"{cfg_name}.cfg", weights, RANDOM_CFGS[cfg_name])
    assert sha == vectors["weights_sha256"], "the regenerated random weights differ from the reference's"
    onnx_path = convert_darknet(CFG / f"{cfg_name}.cfg", weights, tmp / "m.onnx", input_size=320)
    weights.unlink()
    return cfg_name, onnx_path


@pytest.mark.parametrize("backend", ["onnxruntime", "opencv"])
def test_random_weights_match_opencv4_darknet(random_model: tuple[str, Path], backend: str) -> None:
    """YOLOv2 (region + reorg), YOLOv2-tiny, YOLOv4-tiny (grouped route, scale_x_y) with random weights."""
    cfg_name, onnx_path = random_model
    vectors = json.loads((REF / f"random_{cfg_name}_320.json").read_text())
    img = ref.generated_image()
    assert hashlib.sha256(img.tobytes()).hexdigest() == vectors["image_sha256"]
    det = YoloOnnx(onnx_path, backend=backend)
    expected_kind = "yolov2" if cfg_name.startswith("yolov2") else "darknet_yolo"
    assert det.kind == expected_kind
    blob, _ = base.letterbox(img, 320, 320)
    dec = det.decode(det.infer(blob))
    exp = np.asarray(vectors["rows"], dtype=np.float64)
    assert dec.boxes.shape[0] == exp.shape[0]
    # our boxes are x0,y0,x1,y1 in input pixels; the reference's cx,cy,w,h normalised
    cxcywh = np.column_stack([(dec.boxes[:, 0] + dec.boxes[:, 2]) / 2, (dec.boxes[:, 1] + dec.boxes[:, 3]) / 2,
                              dec.boxes[:, 2] - dec.boxes[:, 0], dec.boxes[:, 3] - dec.boxes[:, 1]]) / 320
    np.testing.assert_allclose(cxcywh, exp[:, :4], rtol=2e-3, atol=2e-4)
    np.testing.assert_allclose(dec.objectness, exp[:, 4], atol=2e-3)
    # The reference ran with thresh=0 so every row keeps its class scores. OpenCV's [region] layer
    # (YOLOv2) also runs darknet's do_nms_sort (per-class NMS at IoU 0.4 that zeroes suppressed
    # class scores) inside the layer; emulate it to compare the same quantity.
    scores = _opencv_region_nms(dec.boxes, dec.scores, 0.4) if expected_kind == "yolov2" else dec.scores
    best = scores.max(axis=1)
    np.testing.assert_allclose(best, exp[:, 5], atol=2e-3)
    assert np.mean(scores.argmax(axis=1) == exp[:, 6]) >= 0.99  # near-ties may flip a few
