"""Darknet ``.cfg`` + ``.weights`` → ONNX, replicating darknet's own layer semantics.

OpenCV 5 dropped its darknet importer, so the YOLO models trained with darknet (YOLOv2,
YOLOv3(-tiny), YOLOv4(-tiny)) are converted once into an ONNX graph that onnxruntime and
OpenCV 5's DNN both run. The graph ends at the raw outputs of the convolutions that feed the
``[region]``/``[yolo]`` layers; their decoding (sigmoid/exp/anchors/softmax) is done in numpy by
:mod:`gazeintent.adapters.detection.yolo` from the head description stored in the model's
``metadata_props`` (``gazeintent.kind``, ``gazeintent.heads``, ``gazeintent.names``, …).

Layer semantics reproduced exactly (darknet, pjreddie/AlexeyAB):

* ``[convolutional]``: ``pad=1`` means ``size//2`` padding; batch norm is folded into the
  weights as ``scale/(sqrt(var) + 1e-6)`` (darknet's ``normalize_cpu`` adds ε to the square
  root, not to the variance); activations leaky (0.1), linear, relu, logistic, mish, swish.
* ``[maxpool]``: darknet pads by ``padding = size-1`` in total, ``padding//2`` before and the
  rest after, with out-of-range cells ignored; so ``size=2 stride=1`` keeps the size and pads
  only bottom/right.
* ``[route]`` (several layers; ``groups``/``group_id`` take one channel group, YOLOv4-tiny),
  ``[shortcut]`` (elementwise add), ``[upsample]`` (nearest, integer stride).
* ``[reorg]`` (YOLOv2's passthrough): darknet's ``reorg_cpu(..., forward=0)`` reads the input
  buffer as if it were (C/s², H·s, W·s) and writes a (C, H, W) buffer that is then reinterpreted
  as (C·s², H/s, W/s). That is *not* a space-to-depth; it is replicated as Reshape/Transpose.

Weights file: int32 major, minor, revision, then ``seen`` (int64 if major*10+minor ≥ 2, else
int32), then float32 per convolution: biases, [BN scales, rolling means, rolling variances],
weights. A file whose size does not match the cfg is refused.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar, overload

import numpy as np

if TYPE_CHECKING:
    import onnx

from gazeintent._extras import needs

__all__ = [
    "CfgSection",
    "DarknetError",
    "WeightsSizeError",
    "parse_cfg",
    "expected_weight_count",
    "read_weights",
    "convert_darknet",
    "build_onnx",
]

_Num = TypeVar("_Num", int, float)  # the element type of CfgSection.get_list

OPSET = 13


class DarknetError(ValueError):
    """A cfg the converter cannot turn into a graph (unknown layer, bad reference, …)."""


class WeightsSizeError(DarknetError):
    """The weights file does not hold exactly the floats the cfg needs."""


@dataclass
class CfgSection:
    """One ``[name]`` block of a darknet cfg with its ``key=value`` options (as strings)."""

    name: str
    options: dict[str, str] = field(default_factory=dict)
    line: int = 0

    def get_int(self, key: str, default: int | None = None) -> int:
        """Option ``key`` as int (darknet accepts ``1.0``-style ints too)."""
        if key not in self.options:
            if default is None:
                raise DarknetError(f"[{self.name}] at line {self.line}: missing option {key!r}")
            return default
        try:
            return int(float(self.options[key]))
        except ValueError:
            raise DarknetError(f"[{self.name}] at line {self.line}: {key}={self.options[key]!r} is not a number") from None

    def get_float(self, key: str, default: float | None = None) -> float:
        """Option ``key`` as float."""
        if key not in self.options:
            if default is None:
                raise DarknetError(f"[{self.name}] at line {self.line}: missing option {key!r}")
            return default
        try:
            return float(self.options[key])
        except ValueError:
            raise DarknetError(f"[{self.name}] at line {self.line}: {key}={self.options[key]!r} is not a number") from None

    @overload
    def get_list(self, key: str) -> list[int]: ...
    @overload
    def get_list(self, key: str, kind: type[_Num]) -> list[_Num]: ...
    def get_list(self, key: str, kind: type[_Num] = int) -> list[_Num]:
        """Comma-separated option ``key`` as a list of ``kind`` (empty if absent)."""
        raw = self.options.get(key, "").strip()
        if not raw:
            return []
        try:
            return [kind(float(v)) if kind is int else kind(v) for v in raw.split(",") if v.strip()]
        except ValueError:
            raise DarknetError(f"[{self.name}] at line {self.line}: {key}={raw!r} is not a list of numbers") from None


def parse_cfg(text: str) -> list[CfgSection]:
    """Parse darknet cfg text into sections (comments ``#``/``;`` and blank lines ignored)."""
    sections: list[CfgSection] = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = re.split(r"[#;]", raw, maxsplit=1)[0].strip()
        if not line:
            continue
        if line.startswith("["):
            if not line.endswith("]"):
                raise DarknetError(f"line {lineno}: malformed section header {raw!r}")
            sections.append(CfgSection(line[1:-1].strip().lower(), {}, lineno))
            continue
        if "=" not in line:
            raise DarknetError(f"line {lineno}: expected key=value, got {raw!r}")
        if not sections:
            raise DarknetError(f"line {lineno}: option before the first [section]")
        key, value = line.split("=", 1)
        sections[-1].options[key.strip()] = value.strip()
    if not sections or sections[0].name not in ("net", "network"):
        raise DarknetError("a darknet cfg must start with a [net] section")
    return sections


# --------------------------------------------------------------------------------------------
# Shape walk: the one place that knows how each layer transforms (C, H, W). Both the weight
# count and the ONNX builder use it, so they cannot disagree.


@dataclass
class _Layer:
    section: CfgSection
    c: int
    h: int
    w: int
    inputs: list[int]  # indices of the layers this one reads (-1 = the network input)


def _route_inputs(sec: CfgSection, index: int, n_layers: int) -> list[int]:
    refs = sec.get_list("layers", int)
    if not refs:
        raise DarknetError(f"[{sec.name}] at line {sec.line}: needs layers=")
    out = []
    for r in refs:
        j = index + r if r < 0 else r
        if not 0 <= j < n_layers:
            raise DarknetError(f"[{sec.name}] at line {sec.line}: layer reference {r} points outside 0..{n_layers - 1}")
        out.append(j)
    return out


def _walk(sections: Sequence[CfgSection], width: int, height: int) -> list[_Layer]:
    net = sections[0]
    c, h, w = net.get_int("channels", 3), height, width
    layers: list[_Layer] = []
    for i, sec in enumerate(sections[1:]):
        prev = i - 1
        if sec.name in ("convolutional", "conv"):
            filters, size, stride = sec.get_int("filters"), sec.get_int("size", 1), sec.get_int("stride", 1)
            pad = size // 2 if sec.get_int("pad", 0) else sec.get_int("padding", 0)
            groups = sec.get_int("groups", 1)
            if c % groups or filters % groups:
                raise DarknetError(
                    f"[convolutional] at line {sec.line}: groups={groups} does not divide channels {c} / filters {filters}"
                )
            h, w = (h + 2 * pad - size) // stride + 1, (w + 2 * pad - size) // stride + 1
            c = filters
            layers.append(_Layer(sec, c, h, w, [prev]))
        elif sec.name in ("maxpool", "max"):
            size, stride = sec.get_int("size", 1), sec.get_int("stride", 1)
            pad = sec.get_int("padding", size - 1)
            h, w = (h + pad - size) // stride + 1, (w + pad - size) // stride + 1
            layers.append(_Layer(sec, c, h, w, [prev]))
        elif sec.name == "route":
            refs = _route_inputs(sec, i, len(layers))
            groups = sec.get_int("groups", 1)
            shapes = {(layers[j].h, layers[j].w) for j in refs}
            if len(shapes) != 1:
                raise DarknetError(f"[route] at line {sec.line}: inputs have different sizes {sorted(shapes)}")
            h, w = shapes.pop()
            c = sum(layers[j].c // groups for j in refs)
            layers.append(_Layer(sec, c, h, w, refs))
        elif sec.name == "shortcut":
            if len(sec.get_list("from", int)) != 1:
                raise DarknetError(
                    f"[shortcut] at line {sec.line}: exactly one from= layer is supported, got {sec.options.get('from')!r}"
                )
            (j,) = _route_inputs(CfgSection(sec.name, {"layers": sec.options.get("from", "")}, sec.line), i, len(layers))
            other = layers[j]
            if (other.c, other.h, other.w) != (c, h, w):
                raise DarknetError(
                    f"[shortcut] at line {sec.line}: from-layer shape {(other.c, other.h, other.w)} != {(c, h, w)} "
                    "(not supported)"
                )
            layers.append(_Layer(sec, c, h, w, [prev, j]))
        elif sec.name == "upsample":
            s = sec.get_int("stride", 2)
            if s < 1:
                raise DarknetError(f"[upsample] at line {sec.line}: only positive integer strides are supported, got {s}")
            h, w = h * s, w * s
            layers.append(_Layer(sec, c, h, w, [prev]))
        elif sec.name == "reorg":
            s = sec.get_int("stride", 2)
            if h % s or w % s or c % (s * s):
                raise DarknetError(f"[reorg] at line {sec.line}: input {(c, h, w)} not divisible by stride {s}")
            c, h, w = c * s * s, h // s, w // s
            layers.append(_Layer(sec, c, h, w, [prev]))
        elif sec.name in ("yolo", "region"):
            layers.append(_Layer(sec, c, h, w, [prev]))
        elif sec.name in ("dropout",):
            layers.append(_Layer(sec, c, h, w, [prev]))
        else:
            raise DarknetError(f"unsupported darknet layer [{sec.name}] at line {sec.line}")
        if h < 1 or w < 1:
            raise DarknetError(f"[{sec.name}] at line {sec.line}: output size {h}×{w} is empty (input size too small?)")
    return layers


def _conv_counts(layer: _Layer, in_c: int) -> tuple[int, int, bool]:
    sec = layer.section
    filters, size, groups = sec.get_int("filters"), sec.get_int("size", 1), sec.get_int("groups", 1)
    bn = bool(sec.get_int("batch_normalize", 0))
    return filters, filters * (in_c // groups) * size * size, bn


def _input_channels(layers: list[_Layer], layer: _Layer, net_c: int) -> int:
    j = layer.inputs[0]
    return net_c if j < 0 else layers[j].c


def expected_weight_count(sections: Sequence[CfgSection]) -> int:
    """Number of float32 values the cfg's convolutions need in the weights file."""
    net = sections[0]
    layers = _walk(sections, net.get_int("width", 416), net.get_int("height", 416))
    total = 0
    for layer in layers:
        if layer.section.name in ("convolutional", "conv"):
            filters, nweights, bn = _conv_counts(layer, _input_channels(layers, layer, net.get_int("channels", 3)))
            total += filters * (4 if bn else 1) + nweights
    return total


def _header_size(major: int, minor: int) -> int:
    # darknet parser.c: seen is a size_t when (major*10 + minor) >= 2 and both < 1000.
    return 12 + (8 if (major * 10 + minor) >= 2 and major < 1000 and minor < 1000 else 4)


def read_weights(path: str | Path, sections: Sequence[CfgSection]) -> tuple[dict[str, int], np.ndarray]:
    """Read a darknet weights file; return its header and the float32 body.

    Raises :class:`WeightsSizeError` if the body does not hold exactly the floats the cfg needs,
    saying by how many bytes and floats it differs.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"darknet weights file not found: {path}")
    data = path.read_bytes()
    if len(data) < 16:
        raise WeightsSizeError(f"{path}: {len(data)} bytes is too short for a darknet weights header")
    major, minor, revision = (int(v) for v in np.frombuffer(data[:12], dtype="<i4"))
    hsize = _header_size(major, minor)
    seen = int(np.frombuffer(data[12:hsize], dtype="<i8" if hsize == 20 else "<i4")[0])
    need = expected_weight_count(sections)
    body_bytes = len(data) - hsize
    if body_bytes != need * 4:
        diff = body_bytes - need * 4
        raise WeightsSizeError(
            f"{path}: weights do not match the cfg: the cfg needs {need} floats ({need * 4} bytes after the "
            f"{hsize}-byte header, file size {need * 4 + hsize}), the file has {body_bytes} bytes "
            f"({'+' if diff > 0 else '-'}{abs(diff)} bytes = {'+' if diff > 0 else '-'}{abs(diff) / 4:g} floats "
            f"{'too many' if diff > 0 else 'missing'}). Wrong cfg for these weights?"
        )
    body = np.frombuffer(data, dtype="<f4", offset=hsize).astype(np.float32)
    return {"major": major, "minor": minor, "revision": revision, "seen": seen}, body


# --------------------------------------------------------------------------------------------
# ONNX graph


class _GraphBuilder:
    def __init__(self) -> None:
        from onnx import helper, numpy_helper

        self.helper, self.numpy_helper = helper, numpy_helper
        self.nodes: list[onnx.NodeProto] = []
        self.inits: list[onnx.TensorProto] = []
        self._n = 0

    def name(self, base: str) -> str:
        self._n += 1
        return f"{base}_{self._n}"

    def const(self, array: np.ndarray, base: str) -> str:
        n = self.name(base)
        self.inits.append(self.numpy_helper.from_array(np.asarray(array), n))
        return n

    def node(self, op: str, inputs: list[str], base: str, **attrs: Any) -> str:  # ONNX attributes: ints, floats, lists, str
        out = self.name(base)
        self.nodes.append(self.helper.make_node(op, inputs, [out], name=out, **attrs))
        return out


def _activation(g: _GraphBuilder, x: str, act: str, where: str) -> str:
    if act == "linear":
        return x
    if act == "leaky":
        return g.node("LeakyRelu", [x], "leaky", alpha=0.1)
    if act == "relu":
        return g.node("Relu", [x], "relu")
    if act == "logistic":
        return g.node("Sigmoid", [x], "sigmoid")
    if act == "mish":  # x * tanh(softplus(x)); opset 13 has no Mish op
        return g.node("Mul", [x, g.node("Tanh", [g.node("Softplus", [x], "softplus")], "tanh")], "mish")
    if act == "swish":
        return g.node("Mul", [x, g.node("Sigmoid", [x], "sigmoid")], "swish")
    raise DarknetError(f"{where}: unsupported activation {act!r}")


def build_onnx(
    sections: Sequence[CfgSection],
    weights: np.ndarray,
    width: int,
    height: int,
    names: Sequence[str] | None = None,
    header: dict[str, int] | None = None,
) -> onnx.ModelProto:
    """Build the ONNX ``ModelProto`` of a parsed cfg with the given float32 weights body."""
    from onnx import TensorProto, checker, helper

    net = sections[0]
    net_c = net.get_int("channels", 3)
    layers = _walk(sections, width, height)
    g = _GraphBuilder()
    outputs: list[str] = []  # tensor name of each layer's output
    heads: list[dict[str, Any]] = []  # JSON-ready descriptions of the detection heads
    graph_outputs: list[onnx.ValueInfoProto] = []
    offset = 0

    def take(n: int) -> np.ndarray:
        nonlocal offset
        if offset + n > weights.size:
            raise WeightsSizeError(f"weights end after {weights.size} floats; the cfg needs more")
        a = weights[offset : offset + n]
        offset += n
        return a

    for idx, layer in enumerate(layers):
        sec = layer.section
        where = f"[{sec.name}] at line {sec.line} (layer {idx})"
        src = ["images" if j < 0 else outputs[j] for j in layer.inputs]
        if sec.name in ("convolutional", "conv"):
            in_c = net_c if layer.inputs[0] < 0 else layers[layer.inputs[0]].c
            filters, nweights, bn = _conv_counts(layer, in_c)
            size, stride = sec.get_int("size", 1), sec.get_int("stride", 1)
            pad = size // 2 if sec.get_int("pad", 0) else sec.get_int("padding", 0)
            groups = sec.get_int("groups", 1)
            bias = take(filters).astype(np.float64)
            if bn:
                scales, mean, var = (take(filters).astype(np.float64) for _ in range(3))
            kernel = take(nweights).astype(np.float64).reshape(filters, in_c // groups, size, size)
            if bn:
                # darknet normalize_cpu: (x - mean) / (sqrt(var) + .000001), then * scale + bias
                k = scales / (np.sqrt(var) + 1e-6)
                kernel = kernel * k[:, None, None, None]
                bias = bias - mean * k
            y = g.node(
                "Conv",
                [src[0], g.const(kernel.astype(np.float32), "W"), g.const(bias.astype(np.float32), "B")],
                "conv",
                kernel_shape=[size, size],
                strides=[stride, stride],
                pads=[pad, pad, pad, pad],
                group=groups,
            )
            y = _activation(g, y, sec.options.get("activation", "logistic"), where)
        elif sec.name in ("maxpool", "max"):
            size, stride = sec.get_int("size", 1), sec.get_int("stride", 1)
            pad = sec.get_int("padding", size - 1)
            before, after = pad // 2, pad - pad // 2
            if size == 1 and stride == 1:
                y = src[0]
            else:
                # ONNX pads with -inf for MaxPool, which is darknet's "skip out-of-range cells".
                y = g.node("MaxPool", src, "maxpool", kernel_shape=[size, size], strides=[stride, stride],
                           pads=[before, before, after, after])
        elif sec.name == "route":
            groups, gid = sec.get_int("groups", 1), sec.get_int("group_id", 0)
            parts = []
            for j, part in zip(layer.inputs, src):
                if groups > 1:
                    cj = layers[j].c // groups
                    part = g.node(
                        "Slice",
                        [part, g.const(np.array([gid * cj], np.int64), "st"), g.const(np.array([(gid + 1) * cj], np.int64), "en"),
                         g.const(np.array([1], np.int64), "ax")],
                        "group",
                    )
                parts.append(part)
            y = parts[0] if len(parts) == 1 else g.node("Concat", parts, "route", axis=1)
        elif sec.name == "shortcut":
            y = g.node("Add", src, "shortcut")
            y = _activation(g, y, sec.options.get("activation", "linear"), where)
        elif sec.name == "upsample":
            scale = float(sec.get_int("stride", 2))
            y = g.node(
                "Resize",
                [src[0], g.const(np.zeros(0, np.float32), "roi"), g.const(np.array([1, 1, scale, scale], np.float32), "scales")],
                "upsample",
                mode="nearest",
                coordinate_transformation_mode="asymmetric",
                nearest_mode="floor",
            )
        elif sec.name == "reorg":
            s = sec.get_int("stride", 2)
            j = layer.inputs[0]
            c, h, w = (net_c, height, width) if j < 0 else (layers[j].c, layers[j].h, layers[j].w)
            # darknet reorg_cpu(forward=0) reads the (c, h, w) input buffer as if it were (c/s², h·s, w·s),
            # i.e. as (c2, j, oy, i, ox) of shape (c/s², h, s, w, s); writes it in (oy, ox, c2, j, i) order,
            # a (c, h, w) buffer, which the next layer reads as (c·s², h/s, w/s).
            r = g.node("Reshape", [src[0], g.const(np.array([1, c // (s * s), h, s, w, s], np.int64), "shape")], "reorg_view")
            t = g.node("Transpose", [r], "reorg_perm", perm=[0, 3, 5, 1, 2, 4])
            y = g.node("Reshape", [t, g.const(np.array([1, c * s * s, h // s, w // s], np.int64), "shape")], "reorg")
        elif sec.name == "dropout":
            y = src[0]
        elif sec.name in ("yolo", "region"):
            y = src[0]
            heads.append(_head_description(sec, layer, len(heads), width, height))
            out_name = f"head{len(heads) - 1}"
            g.nodes.append(helper.make_node("Identity", [y], [out_name], name=out_name))
            graph_outputs.append(helper.make_tensor_value_info(out_name, TensorProto.FLOAT, [1, layer.c, layer.h, layer.w]))
        else:  # pragma: no cover - _walk already refused it
            raise DarknetError(f"unsupported layer {where}")
        outputs.append(y)

    if offset != weights.size:
        diff = weights.size - offset
        raise WeightsSizeError(f"weights have {diff} floats ({diff * 4} bytes) more than the cfg uses")
    if not heads:
        raise DarknetError("the cfg has no [yolo] or [region] layer: nothing to decode")
    n_classes = {h["classes"] for h in heads}
    if len(n_classes) != 1:
        raise DarknetError(f"heads disagree on the number of classes: {sorted(n_classes)}")
    if names is not None and len(names) != n_classes.pop():
        raise DarknetError(f"{len(names)} class names given for a {heads[0]['classes']}-class model")

    graph = helper.make_graph(
        g.nodes,
        "darknet",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, net_c, height, width])],
        graph_outputs,
        initializer=g.inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="gazeintent.convert-darknet")
    model.ir_version = 8  # readable by onnxruntime ≥ 1.14 and OpenCV 5
    kind = "yolov2" if heads[0]["type"] == "region" else "darknet_yolo"
    meta = {
        "gazeintent.kind": kind,
        "gazeintent.heads": json.dumps(heads),
        "gazeintent.input_size": json.dumps([width, height]),
        "gazeintent.letterbox_fill": "0.5",
    }
    if names is not None:
        meta["gazeintent.names"] = json.dumps(list(names))
    if header is not None:
        meta["gazeintent.darknet_header"] = json.dumps(header)
    helper.set_model_props(model, meta)
    checker.check_model(model)
    return model


def _head_description(sec: CfgSection, layer: _Layer, index: int, width: int, height: int) -> dict[str, Any]:
    classes = sec.get_int("classes", 20)
    anchors_flat = sec.get_list("anchors", float)
    if len(anchors_flat) % 2:
        raise DarknetError(f"[{sec.name}] at line {sec.line}: odd number of anchor values")
    anchors = [anchors_flat[i : i + 2] for i in range(0, len(anchors_flat), 2)]
    if sec.name == "region":
        num = sec.get_int("num", len(anchors))
        if sec.get_int("coords", 4) != 4:
            raise DarknetError(f"[region] at line {sec.line}: only coords=4 is supported")
        if len(anchors) != num:
            raise DarknetError(f"[region] at line {sec.line}: num={num} but {len(anchors)} anchors")
        expect = num * (5 + classes)
        desc: dict[str, Any] = {"type": "region", "anchors": anchors, "softmax": bool(sec.get_int("softmax", 0)),
                                "mask": list(range(num))}
    else:
        mask = sec.get_list("mask", int) or list(range(len(anchors)))
        if any(not 0 <= m < len(anchors) for m in mask):
            raise DarknetError(f"[yolo] at line {sec.line}: mask {mask} refers to missing anchors ({len(anchors)} given)")
        if sec.get_int("new_coords", 0):
            raise DarknetError(f"[yolo] at line {sec.line}: new_coords=1 (scaled-YOLOv4) is not supported")
        expect = len(mask) * (5 + classes)
        desc = {"type": "yolo", "anchors": [anchors[m] for m in mask], "mask": mask,
                "scale_x_y": sec.get_float("scale_x_y", 1.0)}
    if layer.c != expect:
        raise DarknetError(
            f"[{sec.name}] at line {sec.line}: its input has {layer.c} channels, but {len(desc['anchors'])} anchors × "
            f"(5 + {classes} classes) = {expect}; fix filters= of the convolution before it"
        )
    desc.update({"index": index, "output": f"head{index}", "classes": classes, "grid": [layer.h, layer.w],
                 "input_size": [width, height]})
    return desc


def convert_darknet(
    cfg: str | Path,
    weights: str | Path,
    out: str | Path,
    input_size: int | tuple[int, int] | None = None,
    names: Sequence[str] | str | Path | None = None,
) -> Path:
    """Convert darknet ``cfg`` + ``weights`` into the ONNX file ``out``; return its path.

    ``input_size`` (multiple of 32 for YOLO, int or (width, height)) defaults to the [net]
    width/height. ``names`` is a list of class names or a path to a ``.names`` file; stored in
    the model so the detector labels boxes with them.
    """
    with needs("converting darknet models to ONNX"):
        import onnx

    cfg, weights, out = Path(cfg), Path(weights), Path(out)
    if not cfg.is_file():
        raise FileNotFoundError(f"darknet cfg file not found: {cfg}")
    sections = parse_cfg(cfg.read_text())
    net = sections[0]
    if input_size is None:
        width, height = net.get_int("width", 416), net.get_int("height", 416)
    elif isinstance(input_size, int):
        width = height = input_size
    else:
        width, height = input_size
    if width < 32 or height < 32 or width % 32 or height % 32:
        raise DarknetError(f"input size {width}×{height} must be a positive multiple of 32")
    header, body = read_weights(weights, sections)
    if isinstance(names, (str, Path)):
        names = [n.strip() for n in Path(names).read_text().splitlines() if n.strip()]
    model = build_onnx(sections, body, width, height, names=names, header=header)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".part")
    onnx.save(model, str(tmp))
    tmp.replace(out)  # atomic: a reader never sees a half-written model
    return out
