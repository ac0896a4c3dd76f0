"""``gazeintent detect`` and ``gazeintent fetch-model`` from the command line."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest
import skimage.data

from gazeintent.adapters.detection.models import ModelUnavailableError, default_model_path, ensure_default_model
from gazeintent.apps.cli import main


@pytest.fixture()
def coffee_png(tmp_path: Path) -> Path:
    p = tmp_path / "coffee.png"
    cv2.imwrite(str(p), skimage.data.coffee()[:, :, ::-1])
    return p


def test_detect_prints_writes_csv_and_draws(coffee_png: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    try:
        ensure_default_model(320, download=False)
    except ModelUnavailableError as exc:
        pytest.skip(str(exc))
    out_csv, draw = tmp_path / "d.csv", tmp_path / "draw"
    rc = main(["detect", str(coffee_png), "--input-size", "320", "--classes", "cup,bottle", "--csv", str(out_csv),
               "--draw", str(draw)])
    assert rc == 0
    assert " cup 0.8" in capsys.readouterr().out
    rows = list(csv.DictReader(out_csv.open()))
    assert [r["label"] for r in rows] == ["cup"] and rows[0]["class_id"] == "41"
    drawn = cv2.imread(str(draw / "coffee.jpg"))
    original = cv2.imread(str(coffee_png))
    assert drawn.shape == original.shape and np.abs(drawn.astype(int) - original).max() > 100  # a box was drawn


def test_detect_errors(coffee_png: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Paths are checked while parsing, before any model is loaded.
    assert main(["detect", str(tmp_path / "missing.png")]) == 2
    assert "argument inputs" in (err := capsys.readouterr().err) and "no such file" in err
    assert main(["detect", str(coffee_png), "--model", str(tmp_path / "none.onnx")]) == 2
    assert "argument --model" in (err := capsys.readouterr().err) and "no such file" in err
    if default_model_path(416).is_file():
        ensure_default_model(320, download=False)
        not_image = tmp_path / "x.png"
        not_image.write_text("hello")
        assert main(["detect", str(not_image), "--input-size", "320"]) == 2
        assert "cannot read image" in capsys.readouterr().err
        assert main(["detect", str(coffee_png), "--input-size", "320", "--classes", "unicorn"]) == 2
        assert "unknown class name 'unicorn'" in capsys.readouterr().err


def test_detect_says_when_it_finds_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    try:
        ensure_default_model(320, download=False)
    except ModelUnavailableError as exc:
        pytest.skip(str(exc))
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((240, 320, 3), 127, np.uint8))
    assert main(["detect", str(blank), "--input-size", "320"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out == [f"{blank}: no objects found (score >= 0.25)"]


def test_fetch_model_print_path(capsys: pytest.CaptureFixture[str]) -> None:
    if not default_model_path().is_file():
        pytest.skip("run 'gazeintent fetch-model'")
    assert main(["fetch-model", "--print-path"]) == 0
    assert capsys.readouterr().out.strip() == str(default_model_path())


def test_detect_track_says_how_long_a_held_object_went_unseen(coffee_png: Path, tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    try:
        ensure_default_model(320, download=False)
    except ModelUnavailableError as exc:
        pytest.skip(str(exc))
    from gazeintent.adapters.detection.models import load_detector

    img = cv2.imread(str(coffee_png))
    (cup,) = load_detector(None, input_size=320, classes=["cup"]).detect(img)
    hidden = img.copy()
    hidden[int(cup.y0):int(cup.y1), int(cup.x0):int(cup.x1)] = 128  # the detector misses it on these frames
    video = tmp_path / "cup.mp4"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (img.shape[1], img.shape[0]))
    for f in [img] * 4 + [hidden] * 2 + [img] * 2:
        w.write(f)
    w.release()
    out_csv = tmp_path / "t.csv"
    assert main(["detect", str(video), "--input-size", "320", "--classes", "cup", "--track", "--csv", str(out_csv)]) == 0
    rows = {int(r["frame"]): r for r in csv.DictReader(out_csv.open())}
    # one track, shown from the frame that confirms it, held through the two frames without a box:
    # unseen for one and two frame periods of the video's 10 fps, then seen again
    assert {r["track_id"] for r in rows.values()} == {"1"}
    assert sorted(rows) == [1, 2, 3, 4, 5, 6, 7]
    assert [float(rows[i]["unseen_s"]) for i in sorted(rows)] == pytest.approx([0, 0, 0, 0.1, 0.2, 0, 0])
    assert "#1 unseen 0.20s" in capsys.readouterr().out
    # without --track there is no tracker, and no unseen time to report
    assert main(["detect", str(coffee_png), "--input-size", "320", "--classes", "cup", "--csv", str(out_csv)]) == 0
    assert [r["unseen_s"] for r in csv.DictReader(out_csv.open())] == [""]
