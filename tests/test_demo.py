"""``gazeintent demo`` runs the whole pipeline and writes summary.json + scene.png."""

from __future__ import annotations

import argparse
import json

from gazeintent.apps.demo import add_arguments, main


def _run(tmp_path, *extra: str) -> dict:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert main(parser.parse_args(["--out", str(tmp_path), "--quick", "--no-progress", *extra])) == 0
    return json.loads((tmp_path / "summary.json").read_text())


def test_demo_ground_truth_boxes(tmp_path, capsys):
    s = _run(tmp_path, "--no-detector")
    assert s["boxes"].startswith("ground-truth boxes")
    assert s["objects_not_detected"] == []
    t = s["selections_vs_intended"]
    assert t["attempts"] == len(s["intended_selections"]) == 2
    assert t["correct"] + t["deletion_classification"] + t["deletion_detection"] == 2
    assert set(s["kappa_multiclass"]) == {s["classifier"], "fixation_online"}
    assert (tmp_path / "scene.png").stat().st_size > 20000
    # Every confirmed selection reached the robot executor (dry run, nothing sent).
    assert len(s["picks"]) == len(s["selected"])
    assert all(p["status"] != "error" for p in s["picks"])
    _assert_intended_labels(s)
    assert "intended" in capsys.readouterr().out


def _assert_intended_labels(s: dict) -> None:
    """What the user and the robot receive names the object the participant intended: the
    selection's label, the pick request's label and the label in the selection message the robot
    link published all equal the intended object's label (the simulator's truth)."""
    assert s["selected"], "no selection to check"
    for row, pick in zip(s["selected"], s["picks"]):
        assert row["intended_label"] is not None, row
        assert row["label"] == row["intended_label"], row
        assert pick["label"] == row["intended_label"], (row, pick)
        assert row["robot_received_label"] == row["intended_label"], row


def test_demo_with_detector_or_says_why_not(tmp_path):
    s = _run(tmp_path)
    if s["boxes"].startswith("ground-truth"):
        assert "detector unavailable" in s["boxes"]  # fetch-model not run: the demo says so
    else:
        assert "YOLOv4-tiny" in s["boxes"]
        assert "cup" not in s["objects_not_detected"]
        # With the detector, track ids are the tracker's, not the scene's object ids: this is
        # where a second numbering used to give the cat's selection the label "person".
        _assert_intended_labels(s)
    assert (tmp_path / "scene.png").exists()
