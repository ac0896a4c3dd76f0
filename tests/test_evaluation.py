"""``gazeintent eval --quick`` end to end, and the event/selection bookkeeping it relies on."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from gazeintent.apps.evaluation import add_arguments, kappa, main, match_selections
from gazeintent.apps.events import classify_events, table_i
from gazeintent.method.types import Selection


def test_event_categories_follow_the_priority():
    observed = np.array([1, 1, 1, 1, 1, 0], bool)
    hit = np.array([1, 0, 0, 0, 1, 1], bool)
    saccade = np.array([0, 1, 1, 0, 1, 0], bool)
    inside = np.array([1, 1, 0, 0, 1, 1], bool)
    c = classify_events(observed, hit, saccade, inside)
    # sample 0 correct; 1 and 2 missed in a saccade (saccade wins over outside-box);
    # 3 missed outside the box; 4 correct even in a saccade; 5 not observed.
    assert c.as_dict() == {"correct": 2, "deletion_algo": 0, "deletion_bbox": 1, "deletion_saccade": 2, "total": 5}
    c2 = classify_events(np.ones(2, bool), np.zeros(2, bool), np.zeros(2, bool), np.ones(2, bool))
    assert c2.deletion_algo == 2
    c += c2
    t = table_i(c, merge_algo_into_bbox=True)
    assert t["deletion_algo"] is None and t["deletion_bbox"] == pytest.approx(100 * 3 / 7)
    assert sum(v for v in table_i(c, False).values()) == pytest.approx(100.0)


def test_selection_matching():
    closures = [(1.0, 1.5, 1), (3.0, 3.6, 2), (5.0, 5.3, 1)]
    sels = [Selection(1.6, 1, "a", 1, 1.0, 1.5), Selection(3.7, 1, "a", 1, 3.0, 3.6), Selection(9.0, 2, "b", 1, 8.5, 9.0)]
    m = match_selections(sels, closures)
    assert m == {"attempts": 3, "correct": 1, "deletion_classification": 1, "deletion_detection": 1, "insertions": 1}


def test_kappa_edge_cases():
    assert kappa(np.array([1, 1, 0, 0], bool), np.array([1, 1, 0, 0], bool)) == pytest.approx(1.0)
    assert kappa(np.ones(3, bool), np.ones(3, bool)) == 1.0
    assert math.isnan(kappa(np.zeros(0, bool), np.zeros(0, bool)))


def test_eval_quick_writes_all_tables(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["--out", str(tmp_path), "--quick", "--participants", "1", "--no-real", "--no-progress"])
    assert main(args) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    obs = res["observing"]
    assert set(obs["kappa"]) == {"cup", "shuttle"}
    for o in ("cup", "shuttle"):
        assert set(obs["kappa"][o]) == {"emd", "emd_px", "kl", "bhattacharyya", "fixation", "fixation_online", "hitscan", "model"}
        for ks in obs["kappa"][o].values():
            assert len(ks) == 1 and -1.0 <= ks[0] <= 1.0
        t = obs["table_i"][o]
        assert t["fixation"]["percent"]["deletion_algo"] is None  # n/a, as in the paper
        assert sum(v for v in t["emd"]["percent"].values()) == pytest.approx(100.0)
        assert t["emd"]["counts"]["total"] == t["fixation"]["counts"]["total"] > 0
        # On the object the EMD classifier is right more often than chance.
        assert t["emd"]["percent"]["correct"] > 50
    inter = res["interaction"]
    tab = inter["table_ii"]
    assert tab["attempts"] == 4
    assert tab["correct"] + tab["deletion_classification"] + tab["deletion_detection"] == tab["attempts"]
    # The default (decision model) faces the same attempts through its own confirmer.
    tab_m = inter["table_ii_model"]
    assert tab_m["attempts"] == 4
    assert tab_m["correct"] + tab_m["deletion_classification"] + tab_m["deletion_detection"] == tab_m["attempts"]
    assert all(row["model"]["median"] == row["model"]["median"] for row in obs["kappa_summary"].values())  # not NaN
    assert res["real"] == {"skipped": "--no-real"}
    for png in ("kappa.png", "distances.png"):
        assert (tmp_path / png).stat().st_size > 5000
    out = capsys.readouterr().out
    assert "Table I" in out and "Interaction" in out
