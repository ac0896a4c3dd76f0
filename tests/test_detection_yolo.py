"""YoloOnnx on real photos, ultralytics layouts, NMS, letterbox and bad inputs."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import onnx
import pytest
import skimage.data
from onnx import TensorProto, helper, numpy_helper

from gazeintent.adapters.detection import (
    COCO_NAMES,
    ModelKindError,
    ModelUnavailableError,
    YoloOnnx,
    box_iou_matrix,
    letterbox,
    load_default_detector,
    nms_class_aware,
)
from gazeintent.adapters.detection.models import ensure_default_model
from gazeintent.adapters.detection.yolo import infer_kind


def _default(size: int = 320, model: str = "yolov3-tiny") -> Path:
    """A cached model at ``size``, converted locally from the cached darknet files if needed.
    YOLOv3-tiny unless told otherwise: the scores below are its darknet/OpenCV 4 scores (the
    default YOLOv4-tiny has its own reference check, tests/test_detection_reference.py)."""
    try:
        return ensure_default_model(size, download=False, model=model)
    except ModelUnavailableError as exc:
        pytest.skip(f"{model} absent ({exc})")


def _coffee_bgr() -> np.ndarray:
    return np.ascontiguousarray(skimage.data.coffee()[:, :, ::-1])  # skimage gives RGB


@pytest.mark.parametrize("backend", ["onnxruntime", "opencv"])
def test_cup_found_in_coffee_photo(backend: str) -> None:
    det = YoloOnnx(_default(320), backend=backend)
    found = det.detect(_coffee_bgr())
    cups = [d for d in found if d.label == "cup"]
    assert len(cups) == 1
    cup = cups[0]
    assert cup.class_id == COCO_NAMES.index("cup") == 41
    assert 0.8 < cup.score < 0.92  # darknet/OpenCV 4 give 0.858 at 320
    # the cup fills most of the 600×400 photo, left of centre at the top
    assert cup.x0 < 200 and cup.x1 > 380 and cup.y0 < 60 and cup.y1 > 300


def test_rgb_input_by_mistake_changes_the_result() -> None:
    """Why the BGR convention matters: the same photo fed as RGB scores the cup differently."""
    det = YoloOnnx(_default(320))
    bgr = det.detect(_coffee_bgr())
    rgb = det.detect(np.ascontiguousarray(skimage.data.coffee()))
    assert [d.label for d in bgr] == ["cup"]
    assert not rgb or abs(rgb[0].score - bgr[0].score) > 0.01


def test_class_filter_names_and_ids() -> None:
    path = _default(320)
    img = _coffee_bgr()
    assert [d.label for d in YoloOnnx(path, classes=["cup", "bottle", "scissors"]).detect(img)] == ["cup"]
    assert YoloOnnx(path, classes=["bottle", 76]).detect(img) == []  # 76 = scissors
    assert [d.label for d in YoloOnnx(path, classes=[41]).detect(img)] == ["cup"]
    with pytest.raises(ValueError, match="unknown class name 'cupp'"):
        YoloOnnx(path, classes=["cupp"])
    with pytest.raises(ValueError, match="outside 0..79"):
        YoloOnnx(path, classes=[80])
    with pytest.raises(ValueError, match="empty class filter"):
        YoloOnnx(path, classes=[])


def test_load_default_detector(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    _default(416, "yolov4-tiny")
    det = load_default_detector(classes=["cup"])  # the default model: YOLOv4-tiny
    assert Path(det.model_path).name == "yolov4-tiny-coco-416.onnx"
    assert det.input_size == (416, 416) and det.kind == "darknet_yolo"
    assert [d.label for d in det.detect(_coffee_bgr())] == ["cup"]
    monkeypatch.setenv("GAZEINTENT_MODEL_DIR", str(tmp_path))
    with pytest.raises(ModelUnavailableError, match="run 'gazeintent fetch-model'"):
        load_default_detector()


def test_bad_images_are_refused_clearly() -> None:
    det = YoloOnnx(_default(320))
    img = _coffee_bgr()
    with pytest.raises(ValueError, match="H×W×3.*grey"):
        det.detect(img[:, :, 0])
    with pytest.raises(ValueError, match="4 channels"):
        det.detect(np.dstack([img, img[:, :, :1]]))
    with pytest.raises(ValueError, match="uint8.*float32"):
        det.detect(img.astype(np.float32))
    with pytest.raises(TypeError, match="numpy array"):
        det.detect(img.tolist())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="empty"):
        det.detect(np.zeros((0, 10, 3), np.uint8))


def test_bad_models_are_refused_clearly(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="fetch-model"):
        YoloOnnx(tmp_path / "nope.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"this is not a protobuf" * 10)
    with pytest.raises(ModelKindError, match="not a readable ONNX model"):
        YoloOnnx(junk)
    path = _default(320)
    with pytest.raises(ModelKindError, match="is a 'darknet_yolo' model .* not 'yolov5'"):
        YoloOnnx(path, kind="yolov5")
    with pytest.raises(ValueError, match="fixed input of 320×320"):
        YoloOnnx(path, input_size=416)
    with pytest.raises(ValueError, match="backend"):
        YoloOnnx(path, backend="tensorrt")  # type: ignore[arg-type]


# ---------------------------------------------------------------- ultralytics export layouts
def _fixed_output_model(path: Path, out: np.ndarray, size: int = 640, names: dict[int, str] | None = None,
                        dynamic: bool = False) -> Path:
    """An ONNX model with an ultralytics-style output: ``out + 0·mean(images)`` (so it depends on its input)."""
    const = numpy_helper.from_array(out.astype(np.float32), "pred_const")
    zero = numpy_helper.from_array(np.zeros((), np.float32), "zero")
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["m0"]),
        helper.make_node("Add", ["pred_const", "m0"], ["output0"]),
    ]
    dims = [1, 3, "height", "width"] if dynamic else [1, 3, size, size]
    graph = helper.make_graph(nodes, "fake_ultralytics",
                              [helper.make_tensor_value_info("images", TensorProto.FLOAT, dims)],
                              [helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(out.shape))],
                              initializer=[const, zero])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    if names is not None:
        helper.set_model_props(model, {"names": str(names), "stride": "32", "task": "detect"})
    onnx.save(model, str(path))
    return path


def _v8_rows(n_classes: int, boxes: list[tuple[float, float, float, float, int, float]], n: int = 2100) -> np.ndarray:
    """(1, 4+C, n): given boxes (cx, cy, w, h, class, score) first, the rest background noise."""
    rng = np.random.default_rng(0)
    p = np.zeros((4 + n_classes, n), np.float32)
    p[:4] = rng.uniform(50, 100, (4, n))
    p[4:] = rng.uniform(0, 0.05, (n_classes, n))
    for i, (cx, cy, w, h, c, s) in enumerate(boxes):
        p[:4, i] = (cx, cy, w, h)
        p[4 + c, i] = s
    return p[None]


@pytest.mark.parametrize("backend", ["onnxruntime", "opencv"])
def test_yolov8_layout_decoded_and_letterbox_undone(tmp_path: Path, backend: str) -> None:
    # A 640×480 image is letterboxed into 640×640 with 80 px of grey above and below.
    out = _v8_rows(80, [(320, 320, 100, 50, 41, 0.9), (322, 321, 98, 52, 41, 0.7), (322, 321, 98, 52, 39, 0.6)])
    det = YoloOnnx(_fixed_output_model(tmp_path / "v8.onnx", out), backend=backend)
    assert det.kind == "yolov8"
    found = det.detect(np.zeros((480, 640, 3), np.uint8))
    # the second cup overlaps the first (same class) and is suppressed; the bottle stays
    assert [(d.label, round(d.score, 2)) for d in found] == [("cup", 0.9), ("bottle", 0.6)]
    cup = found[0]
    np.testing.assert_allclose([cup.x0, cup.y0, cup.x1, cup.y1], [270, 215, 370, 265], atol=1e-3)


def test_yolov5_layout_with_objectness_and_names(tmp_path: Path) -> None:
    names = {0: "apple", 1: "pear", 2: "plum"}
    rows = np.zeros((1, 20, 8), np.float32)
    rows[0, :, :4] = [100, 100, 20, 20]
    rows[0, 0] = [200, 100, 40, 80, 0.5, 0.1, 0.9, 0.0]  # obj 0.5 × pear 0.9 = 0.45
    rows[0, 1] = [50, 60, 10, 10, 0.2, 0.9, 0.0, 0.0]  # 0.18 < 0.25: dropped
    det = YoloOnnx(_fixed_output_model(tmp_path / "v5.onnx", rows, size=320, names=names))
    assert det.kind == "yolov5" and det.names == ("apple", "pear", "plum")
    found = det.detect(np.zeros((320, 320, 3), np.uint8))
    assert len(found) == 1
    d = found[0]
    assert (d.label, d.class_id) == ("pear", 1) and d.score == pytest.approx(0.45)
    np.testing.assert_allclose([d.x0, d.y0, d.x1, d.y1], [180, 60, 220, 140], atol=1e-3)
    with pytest.raises(ModelKindError, match="needs output \\(1, 84, N\\)|needs 4-D|yolov8"):
        YoloOnnx(tmp_path / "v5.onnx", kind="yolov8")


def test_dynamic_input_model_takes_input_size(tmp_path: Path) -> None:
    out = _v8_rows(80, [(160, 160, 64, 64, 0, 0.8)])
    det = YoloOnnx(_fixed_output_model(tmp_path / "dyn.onnx", out, dynamic=True), input_size=320)
    assert det.input_size == (320, 320)
    (d,) = det.detect(np.zeros((320, 320, 3), np.uint8))
    assert d.label == "person"


def test_infer_kind_from_shapes() -> None:
    assert infer_kind([[1, 84, 8400]], 80) == "yolov8"
    assert infer_kind([[1, 25200, 85]], 80) == "yolov5"
    assert infer_kind([[1, 84, "anchors"]], None) == "yolov8"
    assert infer_kind([[1, 6300, 7]], None) == "yolov5"
    with pytest.raises(ModelKindError, match="convert-darknet"):
        infer_kind([[1, 255, 13, 13], [1, 255, 26, 26]], 80)


# ---------------------------------------------------------------- NMS and letterbox
def test_nms_is_class_aware_and_matches_opencv() -> None:
    rng = np.random.default_rng(5)
    n = 300
    xy = rng.uniform(0, 500, (n, 2))
    wh = rng.uniform(10, 120, (n, 2))
    boxes = np.hstack([xy, xy + wh])
    scores = rng.uniform(0.3, 1.0, n)
    cls = rng.integers(0, 4, n)
    ours = nms_class_aware(boxes, scores, cls, 0.45)
    theirs = cv2.dnn.NMSBoxesBatched(np.hstack([xy, wh]).tolist(), scores.tolist(), cls.astype(np.int32).tolist(), 0.0, 0.45)
    assert sorted(ours.tolist()) == sorted(np.asarray(theirs).reshape(-1).tolist())
    # kept boxes of one class never overlap above the threshold; across classes they may
    for c in range(4):
        k = ours[cls[ours] == c]
        iou = box_iou_matrix(boxes[k], boxes[k])
        np.fill_diagonal(iou, 0)
        assert iou.max() <= 0.45
    same = np.array([[0, 0, 10, 10], [1, 1, 11, 11]], float)
    assert len(nms_class_aware(same, np.array([0.9, 0.8]), np.array([0, 0]), 0.5)) == 1
    assert len(nms_class_aware(same, np.array([0.9, 0.8]), np.array([0, 1]), 0.5)) == 2


def test_letterbox_roundtrip() -> None:
    img = np.zeros((1200, 1600, 3), np.uint8)
    blob, lb = letterbox(img, 416, 416)
    assert blob.shape == (1, 3, 416, 416) and blob.dtype == np.float32
    assert (lb.pad_x, lb.pad_y) == (0, 52)  # 1600×1200 → 416×312, 52 px bands
    assert blob[0, 0, 0, 0] == pytest.approx(0.5) and blob[0, 0, 100, 100] == 0.0
    boxes = np.array([[100.0, 200.0, 900.0, 1100.0]])
    net = boxes.copy()
    net[:, 0::2] = net[:, 0::2] * lb.scale_x + lb.pad_x
    net[:, 1::2] = net[:, 1::2] * lb.scale_y + lb.pad_y
    np.testing.assert_allclose(lb.to_image(net), boxes, rtol=1e-9)


# ---------------------------------------------------------------- real network, ultralytics layouts
def _with_in_graph_decoding(src: Path, dst: Path, layout: str) -> Path:
    """Rewrite the converted YOLOv3-tiny so that it decodes in the graph, as ultralytics exports do.

    YOLOv5 export: (1, N, 85) = cx, cy, w, h in input pixels, σ(obj), σ(classes).
    YOLOv8 export: (1, 84, N) = cx, cy, w, h, class scores (here σ(obj)·σ(class)), no objectness.
    The darknet metadata is dropped and replaced by ultralytics' ``names`` entry.
    """
    import json

    model = onnx.load(str(src))
    meta = {p.key: p.value for p in model.metadata_props}
    heads = json.loads(meta["gazeintent.heads"])
    width, height = json.loads(meta["gazeintent.input_size"])
    g = model.graph
    nodes, inits = list(g.node), list(g.initializer)

    def const(name: str, arr: np.ndarray) -> str:
        inits.append(numpy_helper.from_array(np.asarray(arr), name))
        return name

    def node(op: str, ins: list[str], out: str, **kw: object) -> str:
        nodes.append(helper.make_node(op, ins, [out], **kw))
        return out

    parts = []
    for h in heads:
        a, c = len(h["anchors"]), h["classes"]
        gh, gw = h["grid"]
        s = float(h.get("scale_x_y", 1.0))
        k = h["index"]
        n = gh * gw * a
        t = node("Reshape", [h["output"], const(f"sh{k}", np.array([1, a, 5 + c, gh, gw], np.int64))], f"r{k}")
        t = node("Transpose", [t], f"t{k}", perm=[0, 3, 4, 1, 2])  # (1, gh, gw, A, 5+C)
        t = node("Reshape", [t, const(f"sh2{k}", np.array([1, n, 5 + c], np.int64))], f"f{k}")

        def sl(lo: int, hi: int, name: str, k: int = k, t: str = t) -> str:
            return node("Slice", [t, const(f"{name}lo{k}", np.array([lo], np.int64)),
                                  const(f"{name}hi{k}", np.array([hi], np.int64)),
                                  const(f"{name}ax{k}", np.array([2], np.int64))], f"{name}{k}")

        row, col, _ = np.meshgrid(np.arange(gh), np.arange(gw), np.arange(a), indexing="ij")
        grid = np.stack([col.ravel(), row.ravel()], axis=1).astype(np.float32)[None]
        stride = np.array([width / gw, height / gh], np.float32)
        anchors = np.tile(np.asarray(h["anchors"], np.float32), (gh * gw, 1))[None]
        sig_xy = node("Sigmoid", [sl(0, 2, "xy")], f"sxy{k}")
        xy = node("Mul", [node("Add", [node("Sub", [node("Mul", [sig_xy, const(f"s{k}", np.float32(s))], f"m{k}"),
                                                   const(f"off{k}", np.float32((s - 1) / 2))], f"o{k}"),
                                       const(f"g{k}", grid)], f"a{k}"), const(f"st{k}", stride)], f"xy_{k}")
        wh = node("Mul", [node("Exp", [sl(2, 4, "wh")], f"e{k}"), const(f"an{k}", anchors)], f"wh_{k}")
        obj = node("Sigmoid", [sl(4, 5, "ob")], f"obj{k}")
        cls = node("Sigmoid", [sl(5, 5 + c, "cl")], f"cls{k}")
        if layout == "yolov5":
            parts.append(node("Concat", [xy, wh, obj, cls], f"p{k}", axis=2))
        else:
            parts.append(node("Concat", [xy, wh, node("Mul", [cls, obj], f"sc{k}")], f"p{k}", axis=2))
    out = node("Concat", parts, "cat", axis=1)
    if layout == "yolov8":
        out = node("Transpose", [out], "cat_t", perm=[0, 2, 1])
    nodes.append(helper.make_node("Identity", [out], ["output0"]))
    n_total = sum(h["grid"][0] * h["grid"][1] * len(h["anchors"]) for h in heads)
    shape = [1, n_total, 85] if layout == "yolov5" else [1, 84, n_total]
    graph = helper.make_graph(nodes, "ultralytics_like", list(g.input),
                              [helper.make_tensor_value_info("output0", TensorProto.FLOAT, shape)], initializer=inits)
    new = helper.make_model(graph, opset_imports=list(model.opset_import))
    new.ir_version = model.ir_version
    helper.set_model_props(new, {"names": str(dict(enumerate(COCO_NAMES))), "stride": "32", "task": "detect"})
    onnx.save(new, str(dst))
    return dst


@pytest.mark.parametrize("layout", ["yolov5", "yolov8"])
def test_ultralytics_layouts_of_a_real_network_give_the_same_cup(layout: str, tmp_path: Path) -> None:
    """The same trained network, decoded in-graph into ultralytics' layouts, finds the same cup."""
    src = _default(320)
    path = _with_in_graph_decoding(src, tmp_path / f"{layout}.onnx", layout)
    det = YoloOnnx(path)  # kind from the output shape, names from ultralytics' metadata
    assert det.kind == layout and det.names[41] == "cup"
    assert det.fill == pytest.approx(114 / 255)  # ultralytics' border grey by default…
    det = YoloOnnx(path, letterbox_fill=0.5)  # …but this network was trained with darknet's 0.5
    ref_cup = YoloOnnx(src).detect(_coffee_bgr())
    found = det.detect(_coffee_bgr())
    assert [d.label for d in found] == [d.label for d in ref_cup] == ["cup"]
    assert found[0].score == pytest.approx(ref_cup[0].score, abs=1e-4)
    np.testing.assert_allclose([found[0].x0, found[0].y0, found[0].x1, found[0].y1],
                               [ref_cup[0].x0, ref_cup[0].y0, ref_cup[0].x1, ref_cup[0].y1], atol=0.05)
    other = "yolov8" if layout == "yolov5" else "yolov5"
    with pytest.raises(ModelKindError):
        YoloOnnx(path, kind=other)  # type: ignore[arg-type]
    with pytest.raises(ModelKindError, match="no darknet head metadata"):
        YoloOnnx(path, kind="darknet_yolo")
