"""Darknet cfg parsing, weights reading and conversion: layer semantics, shapes, bad inputs."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest

from gazeintent.adapters.detection.darknet import (
    DarknetError,
    WeightsSizeError,
    build_onnx,
    convert_darknet,
    expected_weight_count,
    parse_cfg,
)
from gazeintent.adapters.detection.yolo import YoloOnnx

REPO = Path(__file__).resolve().parents[1]
CFG = REPO / "tests" / "data" / "darknet_cfg"

_spec = importlib.util.spec_from_file_location("darknet_reference", REPO / "scripts" / "darknet_reference.py")
assert _spec and _spec.loader
ref = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ref)


def _write_weights(path: Path, floats: np.ndarray, major: int = 0, minor: int = 2) -> None:
    header = np.array([major, minor, 0], "<i4").tobytes()
    seen = np.array([0], "<i8" if major * 10 + minor >= 2 else "<i4").tobytes()
    path.write_bytes(header + seen + floats.astype("<f4").tobytes())


def _run(model: onnx.ModelProto, x: np.ndarray) -> list[np.ndarray]:
    sess = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    return sess.run(None, {"images": x.astype(np.float32)})


NET = "[net]\nwidth={w}\nheight={h}\nchannels={c}\n"


def _head(filters: int) -> str:
    """A trailing 1×1 linear conv + [yolo] head so the graph has an output (1 anchor, C classes)."""
    return (f"[convolutional]\nsize=1\nstride=1\npad=0\nfilters={filters}\nactivation=linear\n"
            f"[yolo]\nmask=0\nanchors=10,10\nclasses={filters - 5}\nnum=1\n")


@pytest.mark.parametrize(
    "name,floats,seen_bytes",
    [("yolov2", 50_983_561, 4), ("yolov2-tiny", 11_237_145, 8), ("yolov3-tiny", 8_858_734, 8), ("yolov4-tiny", 6_062_814, 8)],
)
def test_weight_counts_match_released_files(name: str, floats: int, seen_bytes: int) -> None:
    """The cfg's weight count equals the released .weights files' size (yolov2.weights: 203 934 260 bytes, …)."""
    assert expected_weight_count(parse_cfg((CFG / f"{name}.cfg").read_text())) == floats
    # and the independent counter of the reference script agrees
    shapes = ref.conv_shapes((CFG / f"{name}.cfg").read_text())
    assert sum(f * (4 if bn else 1) + f * c * s * s for f, c, s, bn in shapes) == floats


def test_maxpool_size2_stride1_pads_bottom_right_like_darknet() -> None:
    """darknet: out(y,x) = max over input rows y..y+1, cols x..x+1, cells outside ignored."""
    cfg = NET.format(w=5, h=4, c=5) + "[maxpool]\nsize=2\nstride=1\n" + _head(5)
    secs = parse_cfg(cfg)
    # head conv = identity on 5 channels so the output is the maxpool result itself
    w = np.concatenate([np.zeros(5), np.eye(5).ravel()]).astype(np.float32)
    model = build_onnx(secs, w, 5, 4)
    x = np.random.default_rng(0).normal(size=(1, 5, 4, 5)).astype(np.float32)
    (y,) = _run(model, x)
    expect = np.empty_like(x)
    for yy in range(4):
        for xx in range(5):
            expect[0, :, yy, xx] = x[0, :, yy : yy + 2, xx : xx + 2].reshape(5, -1).max(axis=1)
    np.testing.assert_allclose(y, expect, rtol=1e-6)
    assert y.shape == x.shape  # size kept


def test_maxpool_size2_stride2_odd_input_like_darknet() -> None:
    """darknet keeps the last column/row of an odd-sized map: out = (w + 1 − 2)//2 + 1."""
    cfg = NET.format(w=5, h=5, c=5) + "[maxpool]\nsize=2\nstride=2\n" + _head(5)
    w = np.concatenate([np.zeros(5), np.eye(5).ravel()]).astype(np.float32)
    x = np.random.default_rng(1).normal(size=(1, 5, 5, 5)).astype(np.float32)
    (y,) = _run(build_onnx(parse_cfg(cfg), w, 5, 5), x)
    assert y.shape == (1, 5, 3, 3)
    np.testing.assert_allclose(y[0, :, 2, 2], x[0, :, 4, 4])  # the corner cell sees only itself
    np.testing.assert_allclose(y[0, :, 0, 0], x[0, :, :2, :2].reshape(5, -1).max(1))


def _darknet_reorg_loops(x: np.ndarray, stride: int) -> np.ndarray:
    """darknet's reorg_cpu(x, w, h, c, batch=1, stride, forward=0, out), transcribed literally."""
    _, c, h, w = x.shape
    flat = x.ravel()
    out = np.empty_like(flat)
    out_c = c // (stride * stride)
    for k in range(c):
        for j in range(h):
            for i in range(w):
                in_index = i + w * (j + h * k)
                c2 = k % out_c
                offset = k // out_c
                w2 = i * stride + offset % stride
                h2 = j * stride + offset // stride
                out_index = w2 + w * stride * (h2 + h * stride * c2)
                out[in_index] = flat[out_index]
    return out.reshape(c * stride * stride, h // stride, w // stride)


def test_reorg_replicates_darknet_reorg_cpu() -> None:
    c, h, w = 8, 6, 4
    cfg = NET.format(w=w, h=h, c=c) + "[reorg]\nstride=2\n" + _head(32)
    weights = np.concatenate([np.zeros(32), np.eye(32).ravel()]).astype(np.float32)
    x = np.arange(c * h * w, dtype=np.float32).reshape(1, c, h, w)
    (y,) = _run(build_onnx(parse_cfg(cfg), weights, w, h), x)
    np.testing.assert_array_equal(y[0], _darknet_reorg_loops(x, 2))
    # and it is *not* the textbook space-to-depth
    s2d = x.reshape(c, h // 2, 2, w // 2, 2).transpose(2, 4, 0, 1, 3).reshape(4 * c, h // 2, w // 2)
    assert not np.array_equal(y[0], s2d)


def test_route_groups_takes_the_second_half() -> None:
    cfg = (NET.format(w=4, h=4, c=6) + "[convolutional]\nsize=1\nfilters=6\nactivation=linear\n"
           + "[route]\nlayers=-1\ngroups=2\ngroup_id=1\n" + "[route]\nlayers=-1,0\n" + _head(9))
    eye6 = np.eye(6).ravel()
    head = np.eye(9).ravel()
    weights = np.concatenate([np.zeros(6), eye6, np.zeros(9), head]).astype(np.float32)
    x = np.random.default_rng(2).normal(size=(1, 6, 4, 4)).astype(np.float32)
    (y,) = _run(build_onnx(parse_cfg(cfg), weights, 4, 4), x)
    np.testing.assert_allclose(y[0, :3], x[0, 3:], rtol=1e-6)  # group 1 of 2
    np.testing.assert_allclose(y[0, 3:], x[0], rtol=1e-6)  # then layer 0 itself


def test_batchnorm_folding_uses_darknet_epsilon_placement() -> None:
    """darknet: (x − mean)/(sqrt(var) + 1e-6)·scale + bias — checked with a tiny variance where it matters."""
    cfg = (NET.format(w=2, h=2, c=1) + "[convolutional]\nbatch_normalize=1\nsize=1\nfilters=6\nactivation=linear\n"
           "[yolo]\nmask=0\nanchors=1,1\nclasses=1\nnum=1\n")
    bias = np.arange(6) * 0.1
    scale = np.linspace(0.5, 2, 6)
    mean = np.linspace(-1, 1, 6)
    var = np.array([1e-10, 1e-4, 0.5, 1, 2, 4])
    wts = np.linspace(-1, 1, 6)
    model = build_onnx(parse_cfg(cfg), np.concatenate([bias, scale, mean, var, wts]).astype(np.float32), 2, 2)
    x = np.full((1, 1, 2, 2), 0.3, np.float32)
    (y,) = _run(model, x)
    expect = (0.3 * wts - mean) / (np.sqrt(var) + 1e-6) * scale + bias
    np.testing.assert_allclose(y[0, :, 0, 0], expect, rtol=1e-4)


def test_leaky_mish_upsample_shortcut() -> None:
    cfg = (NET.format(w=2, h=2, c=5) + "[convolutional]\nsize=1\nfilters=5\nactivation=mish\n"
           "[convolutional]\nsize=1\nfilters=5\nactivation=leaky\n[shortcut]\nfrom=-2\n[upsample]\nstride=2\n" + _head(5))
    eye = np.eye(5).ravel()
    weights = np.concatenate([np.zeros(5), eye, np.zeros(5), eye, np.zeros(5), eye]).astype(np.float32)
    x = np.random.default_rng(3).normal(size=(1, 5, 2, 2)).astype(np.float32) * 3
    (y,) = _run(build_onnx(parse_cfg(cfg), weights, 2, 2), x)
    mish = x * np.tanh(np.log1p(np.exp(x)))
    leaky = np.where(mish > 0, mish, 0.1 * mish)
    expect = np.repeat(np.repeat(mish + leaky, 2, axis=2), 2, axis=3)
    assert y.shape == (1, 5, 4, 4)
    np.testing.assert_allclose(y, expect, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name,kind,shapes", [
    ("yolov2", "yolov2", [(1, 425, 13, 13)]),
    ("yolov2-tiny", "yolov2", [(1, 425, 13, 13)]),
    ("yolov4-tiny", "darknet_yolo", [(1, 255, 13, 13), (1, 255, 26, 26)]),
])
def test_full_cfgs_convert_and_run_with_random_weights(name: str, kind: str, shapes: list, tmp_path: Path) -> None:
    weights = tmp_path / f"{name}.weights"
    ref.make_random_weights(CFG / f"{name}.cfg", weights, seed=11)
    out = convert_darknet(CFG / f"{name}.cfg", weights, tmp_path / f"{name}.onnx", input_size=416)
    weights.unlink()
    model = onnx.load(str(out), load_external_data=False)
    meta = {p.key: p.value for p in model.metadata_props}
    assert meta["gazeintent.kind"] == kind
    det = YoloOnnx(out, score_threshold=0.0001)
    assert det.kind == kind and det.input_size == (416, 416)
    blob = np.random.default_rng(0).uniform(size=(1, 3, 416, 416)).astype(np.float32)
    raw = det.infer(blob)
    assert [r.shape for r in raw] == shapes
    dec = det.decode(raw)
    n_boxes = sum(s[2] * s[3] for s in shapes) * (5 if kind == "yolov2" else 3)
    assert dec.boxes.shape == (n_boxes, 4) and dec.scores.shape == (n_boxes, 80)
    assert np.all(np.isfinite(dec.boxes)) and np.all((dec.objectness > 0) & (dec.objectness < 1))
    if kind == "yolov2":  # softmax over classes: class probabilities sum to 1 → scores sum to obj
        np.testing.assert_allclose(dec.scores.sum(1), dec.objectness, rtol=1e-4)
    img = (np.random.default_rng(1).uniform(size=(300, 500, 3)) * 255).astype(np.uint8)
    for d in det.detect(img):  # boxes land inside the image
        assert 0 <= d.x0 < d.x1 <= 500 and 0 <= d.y0 < d.y1 <= 300


def test_weights_size_mismatch_says_by_how_much(tmp_path: Path) -> None:
    cfg = CFG / "yolov3-tiny.cfg"
    n = expected_weight_count(parse_cfg(cfg.read_text()))
    short = tmp_path / "short.weights"
    _write_weights(short, np.zeros(n - 3, np.float32))
    with pytest.raises(WeightsSizeError, match=r"-12 bytes = -3 floats missing"):
        convert_darknet(cfg, short, tmp_path / "x.onnx")
    long = tmp_path / "long.weights"
    _write_weights(long, np.zeros(n + 10, np.float32))
    with pytest.raises(WeightsSizeError, match=r"\+40 bytes = \+10 floats too many"):
        convert_darknet(cfg, long, tmp_path / "x.onnx")
    # the yolov4-tiny cfg with yolov3-tiny-sized weights: wrong cfg for the weights
    with pytest.raises(WeightsSizeError, match="Wrong cfg"):
        convert_darknet(CFG / "yolov4-tiny.cfg", long, tmp_path / "x.onnx")


def test_old_header_with_int32_seen(tmp_path: Path) -> None:
    cfg = NET.format(w=32, h=32, c=3) + _head(6)
    p = tmp_path / "c.cfg"
    p.write_text(cfg)
    w = tmp_path / "w.weights"
    _write_weights(w, np.zeros(6 + 18, np.float32), major=0, minor=1)  # 16-byte header
    assert convert_darknet(p, w, tmp_path / "m.onnx").is_file()
    _write_weights(w, np.zeros(6 + 18, np.float32), major=0, minor=2)  # 20-byte header
    assert convert_darknet(p, w, tmp_path / "m.onnx").is_file()


def test_bad_cfgs_are_refused_clearly(tmp_path: Path) -> None:
    with pytest.raises(DarknetError, match="must start with a \\[net\\]"):
        parse_cfg("[convolutional]\nfilters=3\n")
    with pytest.raises(DarknetError, match="unsupported darknet layer \\[lstm\\]"):
        expected_weight_count(parse_cfg(NET.format(w=32, h=32, c=3) + "[lstm]\n"))
    with pytest.raises(DarknetError, match="points outside"):
        expected_weight_count(parse_cfg(NET.format(w=32, h=32, c=3) + "[route]\nlayers=-3\n"))
    bad_head = (NET.format(w=32, h=32, c=3) + "[convolutional]\nsize=1\nfilters=7\nactivation=linear\n"
                "[yolo]\nmask=0\nanchors=1,1\nclasses=80\nnum=1\n")
    with pytest.raises(DarknetError, match="fix filters="):
        build_onnx(parse_cfg(bad_head), np.zeros(7 + 21, np.float32), 32, 32)
    p = tmp_path / "c.cfg"
    p.write_text(NET.format(w=32, h=32, c=3) + _head(6))
    with pytest.raises(FileNotFoundError, match="weights file not found"):
        convert_darknet(p, tmp_path / "missing.weights", tmp_path / "m.onnx")
    with pytest.raises(DarknetError, match="multiple of 32"):
        convert_darknet(p, tmp_path / "missing.weights", tmp_path / "m.onnx", input_size=100)


def test_convert_darknet_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from gazeintent.apps.cli import main

    p = tmp_path / "c.cfg"
    p.write_text(NET.format(w=64, h=64, c=3) + _head(6))
    w = tmp_path / "w.weights"
    _write_weights(w, np.ones(24, np.float32))
    assert main(["convert-darknet", str(p), str(w), "-o", str(tmp_path / "m.onnx"), "--input-size", "32"]) == 0
    assert "wrote" in capsys.readouterr().out
    assert YoloOnnx(tmp_path / "m.onnx").input_size == (32, 32)
    _write_weights(w, np.ones(23, np.float32))
    assert main(["convert-darknet", str(p), str(w), "-o", str(tmp_path / "m.onnx")]) == 2
    assert "floats missing" in capsys.readouterr().err

