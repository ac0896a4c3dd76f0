"""YOLO on ONNX: preprocessing, running (onnxruntime or OpenCV DNN), decoding, NMS.

Supported output layouts (``kind``):

* ``"yolov2"`` — darknet ``[region]`` head converted by :mod:`gazeintent.adapters.detection.darknet`:
  raw map (1, A·(5+C), h, w); x,y = (cell + σ(t))/grid, w,h = exp(t)·anchor/grid (anchors in
  grid cells), objectness σ, classes softmax (or σ if ``softmax=0``), score = obj·p(class).
* ``"darknet_yolo"`` — YOLOv3/v4 ``[yolo]`` heads (one per scale): x,y = (cell + σ(t)·s − (s−1)/2)/grid
  with s = ``scale_x_y``, w,h = exp(t)·anchor/input (anchors in input pixels, chosen by ``mask``),
  objectness and classes σ, score = obj·σ(class).
* ``"yolov5"`` — ultralytics YOLOv5 export (1, N, 5+C): cx, cy, w, h in input pixels, objectness,
  class probabilities (already sigmoided); score = obj·p.
* ``"yolov8"`` — ultralytics YOLOv8/v11 export (1, 4+C, N): cx, cy, w, h, class scores; no objectness.

The kind is read from the model's metadata (converted darknet models carry their heads there)
or inferred from the output shapes; a ``kind`` stated by the caller that contradicts the model
is an error. Everything after the network is vectorised numpy.
"""

from __future__ import annotations

import ast
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from gazeintent._extras import needs
from gazeintent.adapters.detection.base import Detector, Letterbox, check_bgr_image, letterbox, nms_class_aware
from gazeintent.adapters.detection.coco import COCO_NAMES
from gazeintent.method.types import Detection

__all__ = ["YoloOnnx", "ModelKindError", "DecodedBoxes", "decode_darknet_heads", "decode_yolov5", "decode_yolov8", "infer_kind"]

Kind = Literal["auto", "yolov2", "darknet_yolo", "yolov5", "yolov8"]
Backend = Literal["auto", "onnxruntime", "opencv"]
KINDS = ("yolov2", "darknet_yolo", "yolov5", "yolov8")


class ModelKindError(ValueError):
    """The model's outputs do not fit the stated (or any known) YOLO layout."""


@dataclass(frozen=True, slots=True)
class DecodedBoxes:
    """All candidate boxes of one image before thresholding.

    ``boxes``: (N,4) x0,y0,x1,y1 in network-input pixels; ``scores``: (N,C) class scores
    (objectness included); ``objectness``: (N,) (1 for layouts without one).
    """

    boxes: np.ndarray
    scores: np.ndarray
    objectness: np.ndarray


def _sigmoid(x: np.ndarray) -> np.ndarray:
    # Numerically stable: exp of a negative number only.
    e = np.exp(-np.abs(x))
    out: np.ndarray = np.where(x >= 0, 1.0 / (1.0 + e), e / (1.0 + e)).astype(np.float32)
    return out


def _softmax(x: np.ndarray, axis: int) -> np.ndarray:
    z = np.exp(x - x.max(axis=axis, keepdims=True))
    out: np.ndarray = z / z.sum(axis=axis, keepdims=True)
    return out


def decode_darknet_heads(raw: Sequence[np.ndarray], heads: Sequence[dict[str, Any]], input_size: tuple[int, int]) -> DecodedBoxes:
    """Decode raw darknet head maps (one (1, A·(5+C), h, w) array per head) into boxes.

    Rows are ordered per head, then row-major over the grid, then by anchor — the order
    darknet's and OpenCV's region layers emit them in.
    """
    width, height = input_size
    all_boxes, all_scores, all_obj = [], [], []
    for out, head in zip(raw, heads):
        anchors = np.asarray(head["anchors"], dtype=np.float32)  # (A, 2)
        a, c = len(anchors), int(head["classes"])
        out = np.asarray(out, dtype=np.float32)
        if out.ndim != 4 or out.shape[0] != 1 or out.shape[1] != a * (5 + c):
            raise ModelKindError(
                f"head {head.get('index')}: output shape {out.shape} does not fit {a} anchors × (5 + {c} classes)"
            )
        gh, gw = out.shape[2], out.shape[3]
        t = out[0].reshape(a, 5 + c, gh, gw).transpose(2, 3, 0, 1)  # (gh, gw, A, 5+C)
        col = np.arange(gw, dtype=np.float32)[None, :, None]
        row = np.arange(gh, dtype=np.float32)[:, None, None]
        if head["type"] == "region":
            cx = (col + _sigmoid(t[..., 0])) / gw
            cy = (row + _sigmoid(t[..., 1])) / gh
            bw = np.exp(t[..., 2]) * anchors[:, 0] / gw
            bh = np.exp(t[..., 3]) * anchors[:, 1] / gh
            cls = _softmax(t[..., 5:], axis=-1) if head.get("softmax", True) else _sigmoid(t[..., 5:])
        else:
            s = float(head.get("scale_x_y", 1.0))
            cx = (col + _sigmoid(t[..., 0]) * s - (s - 1) / 2) / gw
            cy = (row + _sigmoid(t[..., 1]) * s - (s - 1) / 2) / gh
            bw = np.exp(t[..., 2]) * anchors[:, 0] / width
            bh = np.exp(t[..., 3]) * anchors[:, 1] / height
            cls = _sigmoid(t[..., 5:])
        obj = _sigmoid(t[..., 4])
        # float64 corners: with a huge w/h (exp of a large logit) float32 would lose the centre.
        cx, cy, bw, bh = (v.astype(np.float64) for v in (cx, cy, bw, bh))
        boxes = np.stack([(cx - bw / 2) * width, (cy - bh / 2) * height, (cx + bw / 2) * width, (cy + bh / 2) * height], axis=-1)
        all_boxes.append(boxes.reshape(-1, 4))
        all_scores.append((cls * obj[..., None]).reshape(-1, c))
        all_obj.append(obj.reshape(-1))
    return DecodedBoxes(np.concatenate(all_boxes), np.concatenate(all_scores), np.concatenate(all_obj))


def _cxcywh_to_xyxy(b: np.ndarray) -> np.ndarray:
    half = b[:, 2:4] / 2
    return np.concatenate([b[:, :2] - half, b[:, :2] + half], axis=1)


def decode_yolov5(out: np.ndarray) -> DecodedBoxes:
    """Decode an ultralytics YOLOv5 export output (1, N, 5+C) into boxes."""
    out = np.asarray(out, dtype=np.float32)
    if out.ndim != 3 or out.shape[0] != 1 or out.shape[2] < 6:
        raise ModelKindError(f"YOLOv5 layout needs an output (1, N, 5+C), got {out.shape}")
    p = out[0]
    obj = p[:, 4]
    return DecodedBoxes(_cxcywh_to_xyxy(p[:, :4]), p[:, 5:] * obj[:, None], obj)


def decode_yolov8(out: np.ndarray) -> DecodedBoxes:
    """Decode an ultralytics YOLOv8/v11 export output (1, 4+C, N) into boxes."""
    out = np.asarray(out, dtype=np.float32)
    if out.ndim != 3 or out.shape[0] != 1 or out.shape[1] < 5:
        raise ModelKindError(f"YOLOv8 layout needs an output (1, 4+C, N), got {out.shape}")
    p = out[0].T  # (N, 4+C)
    return DecodedBoxes(_cxcywh_to_xyxy(p[:, :4]), p[:, 4:], np.ones(len(p), np.float32))


def infer_kind(output_shapes: Sequence[Sequence[int | str | None]], n_classes: int | None) -> str:
    """Guess the layout from the output shapes (used when the model carries no gazeintent metadata).

    One 3-D output: (1, N, 5+C) is YOLOv5, (1, 4+C, N) is YOLOv8 (the box axis is the long one).
    4-D outputs without metadata are darknet heads whose anchors are unknown: refused.
    """
    if len(output_shapes) != 1 or len(output_shapes[0]) != 3:
        raise ModelKindError(
            f"cannot infer the YOLO layout from outputs {list(map(list, output_shapes))}: expected one (1, N, 5+C) "
            "(YOLOv5) or (1, 4+C, N) (YOLOv8/v11) output, or a model converted by 'gazeintent convert-darknet' "
            "(which stores its heads as metadata)"
        )
    _, d1, d2 = output_shapes[0]
    if n_classes is not None:
        if d2 == 5 + n_classes:
            return "yolov5"
        if d1 == 4 + n_classes:
            return "yolov8"
    if isinstance(d1, int) and isinstance(d2, int):
        return "yolov5" if d1 > d2 else "yolov8"
    if isinstance(d2, int) and not isinstance(d1, int):
        return "yolov5"
    if isinstance(d1, int):
        return "yolov8"
    raise ModelKindError(f"cannot infer the YOLO layout from output shape {output_shapes[0]}")


def _check_kind(kind: str, shapes: Sequence[Sequence[int | str | None]], n_classes: int) -> None:
    if kind in ("yolov5", "yolov8"):
        if len(shapes) != 1 or len(shapes[0]) != 3:
            raise ModelKindError(f"kind={kind!r} needs one 3-D output, the model has outputs {[list(s) for s in shapes]}")
        _, d1, d2 = shapes[0]
        if kind == "yolov5" and isinstance(d2, int) and d2 != 5 + n_classes:
            raise ModelKindError(f"kind='yolov5' needs output (1, N, {5 + n_classes}), the model has {list(shapes[0])}")
        if kind == "yolov8" and isinstance(d1, int) and d1 != 4 + n_classes:
            raise ModelKindError(f"kind='yolov8' needs output (1, {4 + n_classes}, N), the model has {list(shapes[0])}")
    elif any(len(s) != 4 for s in shapes):
        raise ModelKindError(f"kind={kind!r} needs 4-D head maps, the model has outputs {[list(s) for s in shapes]}")


class _OrtRunner:
    def __init__(self, path: Path, threads: int | None, spinning: bool | None = None) -> None:
        with needs("the YOLO detector on onnxruntime"):
            import onnxruntime as ort

        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = threads
        if spinning is not None:
            # onnxruntime's pool threads busy-wait for work after each run by default: CPU a
            # 2-core machine shares with the frame decoder and the gaze loop
            opts.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
        self.session = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
        self.input_name = self.session.get_inputs()[0].name
        self.output_names = [o.name for o in self.session.get_outputs()]

    def __call__(self, blob: np.ndarray) -> list[np.ndarray]:
        return list(self.session.run(self.output_names, {self.input_name: blob}))


class _CvRunner:
    def __init__(self, path: Path, output_names: list[str]) -> None:
        with needs("the YOLO detector on OpenCV DNN"):
            import cv2

        self.net = cv2.dnn.readNetFromONNX(str(path))
        self.output_names = output_names

    def __call__(self, blob: np.ndarray) -> list[np.ndarray]:
        self.net.setInput(blob)
        outs = self.net.forward(self.output_names)
        return [np.asarray(o) for o in outs]


class YoloOnnx(Detector):
    """A YOLO detector running an ONNX model on onnxruntime (default) or OpenCV DNN.

    Args:
        model_path: the ``.onnx`` file (from ``gazeintent convert-darknet``/``fetch-model`` or an
            ultralytics YOLOv5/v8/v11 export).
        kind: ``"auto"`` (metadata, then output shapes) or one of ``yolov2``, ``darknet_yolo``,
            ``yolov5``, ``yolov8``; contradicting the model raises :class:`ModelKindError`.
        input_size: network input (width, height) or an int; for fixed-size models it must
            match the model (None = the model's own size, or 640 for dynamic ultralytics models).
        backend: ``"auto"`` (onnxruntime if importable, else OpenCV), ``"onnxruntime"``, ``"opencv"``.
        score_threshold, nms_threshold, classes: see :class:`~gazeintent.adapters.detection.base.Detector`.
        names: class names; default from the model metadata, else COCO.
        threads: onnxruntime intra-op threads (None = onnxruntime's default, one per core).
        spinning: whether onnxruntime's intra-op threads busy-wait for work between runs
            (None = onnxruntime's default, which spins).
        letterbox_fill: grey level in [0, 1] of the letterbox borders (None: 0.5 for darknet
            models, 114/255 for ultralytics ones — what each was trained with).
    """

    def __init__(
        self,
        model_path: str | Path,
        kind: Kind = "auto",
        input_size: int | tuple[int, int] | None = None,
        backend: Backend = "auto",
        score_threshold: float = 0.25,
        nms_threshold: float = 0.45,
        classes: Iterable[str | int] | None = None,
        names: Sequence[str] | None = None,
        threads: int | None = None,
        letterbox_fill: float | None = None,
        spinning: bool | None = None,
    ) -> None:
        with needs("the YOLO detector (YoloOnnx)"):
            import cv2  # noqa: F401  -- the letterbox; fail here, not on the first frame
            import onnx

        path = Path(model_path)
        if not path.is_file():
            raise FileNotFoundError(f"ONNX model not found: {path} (run 'gazeintent fetch-model' for the default one)")
        if kind not in ("auto", *KINDS):
            raise ValueError(f"kind must be 'auto' or one of {KINDS}, got {kind!r}")
        try:
            model = onnx.load(str(path), load_external_data=False)
        except Exception as exc:  # onnx raises DecodeError & co for non-ONNX files
            raise ModelKindError(f"{path} is not a readable ONNX model: {exc}") from exc
        meta = {p.key: p.value for p in model.metadata_props}
        graph_inputs = [i for i in model.graph.input if i.name not in {t.name for t in model.graph.initializer}]
        in_dims = [d.dim_value if d.HasField("dim_value") else None for d in graph_inputs[0].type.tensor_type.shape.dim]
        out_shapes = [
            [d.dim_value if d.HasField("dim_value") else (d.dim_param or None) for d in o.type.tensor_type.shape.dim]
            for o in model.graph.output
        ]
        output_names = [o.name for o in model.graph.output]
        del model  # the runners load their own copy

        self.heads: list[dict[str, Any]] | None = json.loads(meta["gazeintent.heads"]) if "gazeintent.heads" in meta else None
        model_names = self._names_from_meta(meta)
        names_t = tuple(names) if names is not None else (model_names or COCO_NAMES)
        if model_kind := meta.get("gazeintent.kind"):
            if kind != "auto" and kind != model_kind:
                raise ModelKindError(f"{path} is a {model_kind!r} model (its metadata says so), not {kind!r}")
            kind = model_kind
        elif kind in ("yolov2", "darknet_yolo"):
            raise ModelKindError(
                f"{path} has no darknet head metadata (anchors, masks); convert darknet models with 'gazeintent convert-darknet'"
            )
        if kind == "auto":
            # Class count from the names (COCO's 80 by default); infer_kind falls back to the long-axis rule.
            kind = infer_kind(out_shapes, len(names_t))  # type: ignore[assignment]
        n_classes = int(self.heads[0]["classes"]) if self.heads else len(names_t)
        if self.heads and names is None and model_names is None and n_classes != len(COCO_NAMES):
            names_t = tuple(f"class{i}" for i in range(n_classes))
        if kind in ("yolov5", "yolov8") and names is None and model_names is None:
            # Class count from the output when the model doesn't name its classes.
            _, d1, d2 = out_shapes[0]
            n = (d2 - 5) if kind == "yolov5" and isinstance(d2, int) else (d1 - 4) if isinstance(d1, int) else None
            if n is not None and n != len(COCO_NAMES):
                names_t = tuple(f"class{i}" for i in range(n))
            n_classes = n if n is not None else n_classes
        _check_kind(kind, out_shapes, n_classes)
        if len(names_t) != n_classes:
            raise ValueError(f"{len(names_t)} class names for a {n_classes}-class model")
        super().__init__(score_threshold, nms_threshold, classes, names_t)
        self.kind: str = kind
        self.model_path = path

        fixed = tuple(in_dims[2:4]) if len(in_dims) == 4 and None not in in_dims[2:4] else None  # (h, w)
        if isinstance(input_size, int):
            input_size = (input_size, input_size)
        if fixed is not None:
            model_size = (int(fixed[1]), int(fixed[0]))  # type: ignore[arg-type]  # None excluded above
            if input_size is not None and tuple(input_size) != model_size:
                raise ValueError(
                    f"{path} has a fixed input of {model_size[0]}×{model_size[1]}; input_size={input_size} cannot be used "
                    "(convert the model again with --input-size)"
                )
            input_size = model_size
        elif input_size is None:
            input_size = tuple(json.loads(meta["gazeintent.input_size"])) if "gazeintent.input_size" in meta else (640, 640)
        self.input_size: tuple[int, int] = (int(input_size[0]), int(input_size[1]))
        # darknet letterboxes with 0.5 grey; ultralytics with 114/255.
        default_fill = 0.5 if kind in ("yolov2", "darknet_yolo") else 114 / 255
        self.fill = float(letterbox_fill if letterbox_fill is not None else meta.get("gazeintent.letterbox_fill", default_fill))

        if backend == "auto":
            try:
                import onnxruntime  # noqa: F401

                backend = "onnxruntime"
            except ImportError:
                backend = "opencv"
        self._run: _OrtRunner | _CvRunner
        if backend == "onnxruntime":
            self._run = _OrtRunner(path, threads, spinning)
        elif backend == "opencv":
            self._run = _CvRunner(path, output_names)
        else:
            raise ValueError(f"backend must be 'auto', 'onnxruntime' or 'opencv', got {backend!r}")
        self.backend: str = backend

    @staticmethod
    def _names_from_meta(meta: dict[str, str]) -> tuple[str, ...] | None:
        if "gazeintent.names" in meta:
            return tuple(json.loads(meta["gazeintent.names"]))
        if "names" in meta:  # ultralytics stores str(dict) like "{0: 'person', 1: 'bicycle'}"
            try:
                d = ast.literal_eval(meta["names"])
                return tuple(d[i] for i in sorted(d)) if isinstance(d, dict) else tuple(d)
            except (ValueError, SyntaxError):
                return None
        return None

    def infer(self, blob: np.ndarray) -> list[np.ndarray]:
        """Run the network on an NCHW float32 blob; return its raw outputs."""
        return self._run(np.ascontiguousarray(blob, dtype=np.float32))

    def decode(self, outputs: Sequence[np.ndarray]) -> DecodedBoxes:
        """Decode raw network outputs into candidate boxes in network-input pixels."""
        if self.kind in ("yolov2", "darknet_yolo"):
            assert self.heads is not None
            return decode_darknet_heads(outputs, self.heads, self.input_size)
        if self.kind == "yolov5":
            return decode_yolov5(outputs[0])
        return decode_yolov8(outputs[0])

    def detect(self, bgr_image: np.ndarray) -> list[Detection]:
        """Detections in ``bgr_image`` (H×W×3 uint8 BGR), best score first, in image pixels."""
        img = check_bgr_image(bgr_image)
        blob, lb = letterbox(img, self.input_size[0], self.input_size[1], fill=self.fill)
        dec = self.decode(self.infer(blob))
        return self.postprocess(dec, lb)

    def postprocess(self, dec: DecodedBoxes, lb: Letterbox | None) -> list[Detection]:
        """Best class per box, score threshold, class filter, class-aware NMS, back to image pixels.

        With ``lb=None`` the boxes stay in network-input pixels.
        """
        if dec.scores.size == 0:
            return []
        cls = np.argmax(dec.scores, axis=1)
        score = dec.scores[np.arange(len(cls)), cls]
        keep = score > self.score_threshold
        if self.class_filter is not None:
            keep &= np.isin(cls, np.fromiter(self.class_filter, dtype=np.int64))
        keep &= np.all(np.isfinite(dec.boxes), axis=1)
        boxes, score, cls = dec.boxes[keep], score[keep], cls[keep]
        if len(score) == 0:
            return []
        if lb is not None:
            boxes = lb.to_image(boxes)
        idx = nms_class_aware(boxes, score, cls, self.nms_threshold)
        out = []
        for i in idx:
            x0, y0, x1, y1 = (float(v) for v in boxes[i])
            if x1 <= x0 or y1 <= y0:  # a box entirely outside the image after clipping
                continue
            out.append(Detection(x0, y0, x1, y1, label=self.names[int(cls[i])], score=float(score[i]), class_id=int(cls[i])))
        return out

    def __repr__(self) -> str:
        return (
            f"YoloOnnx({str(self.model_path)!r}, kind={self.kind!r}, input_size={self.input_size}, backend={self.backend!r}, "
            f"score_threshold={self.score_threshold}, nms_threshold={self.nms_threshold})"
        )
