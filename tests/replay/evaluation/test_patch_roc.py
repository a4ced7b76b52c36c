import numpy as np
import pytest

from replay.evaluation.patch_roc import patch_roc, roc_end_point
from replay.evaluation.table1 import summarise, table1, table1_markdown, table1_rows

NAMES = ["sand", "rock", "grass"]


def test_roc_counts_by_hand():
    # four sand patches, two rock; one sand patch unpredicted (NaN row)
    truth = np.array([0, 0, 0, 0, 1, 1])
    proba = np.array([
        [0.9, 0.05, 0.05],   # sand, confident, right
        [0.6, 0.3, 0.1],     # sand, right, low confidence
        [0.2, 0.7, 0.1],     # sand called rock
        [np.nan] * 3,        # no prediction
        [0.8, 0.1, 0.1],     # rock called sand (confident)
        [0.1, 0.85, 0.05],   # rock right
    ])
    curves = patch_roc(truth, proba, NAMES)
    assert set(curves) == {"sand", "rock"}  # grass never true
    sand = curves["sand"]
    # thresholds 0.9, 0.8, 0.6 then end
    assert sand.threshold[0] == np.inf and sand.threshold[-1] == 0.0
    np.testing.assert_allclose(sand.tp_pct, [0, 25, 25, 50, 50])
    np.testing.assert_allclose(sand.fp_pct, [0, 0, 50, 50, 50])
    end = roc_end_point(sand)
    assert end["tp_pct"] == 50 and end["fp_pct"] == 50 and end["precision_ratio"] == pytest.approx(0.5)
    rock = curves["rock"]
    assert rock.end_tp_pct == 50 and rock.end_fp_pct == 25  # 1 of 4 sand patches called rock


def test_curve_is_monotone_and_ignores_unlabelled():
    rng = np.random.default_rng(3)
    n = 500
    truth = rng.integers(-1, 3, n)
    logits = rng.normal(size=(n, 3)) + 2.0 * np.eye(3)[np.maximum(truth, 0)]
    proba = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    curves = patch_roc(truth, proba, NAMES)
    for c in curves.values():
        assert np.all(np.diff(c.tp_pct) >= 0) and np.all(np.diff(c.fp_pct) >= 0)
        assert c.n_positive + c.n_negative == int((truth >= 0).sum())
    # every labelled patch is classified at threshold 0: the TP end points sum to the accuracy
    acc = np.mean(proba[truth >= 0].argmax(1) == truth[truth >= 0])
    tp_total = sum(c.end_tp_pct / 100 * c.n_positive for c in curves.values())
    assert tp_total == pytest.approx(acc * (truth >= 0).sum())


def test_bad_inputs_are_one_line_errors():
    with pytest.raises(ValueError, match="proba must be"):
        patch_roc([0, 1], np.zeros((2, 2)), NAMES)
    with pytest.raises(ValueError, match="truth must hold class indices"):
        patch_roc([0, 5], np.full((2, 3), 1 / 3), NAMES)
    with pytest.raises(ValueError, match="probabilities") as info:
        patch_roc([0, 1], np.full((2, 3), 2.0), NAMES)
    assert "got values 2.0..2.0" in str(info.value)


def test_summary_uses_student_t():
    s = summarise([50.0, 70.0, 90.0, None, float("nan")])
    assert s.n == 3 and s.mean == pytest.approx(70.0) and s.std == pytest.approx(20.0)
    # t(0.975, 2) = 4.303
    assert s.ci_high - s.mean == pytest.approx(4.3027 * 20 / np.sqrt(3), rel=1e-4)
    assert summarise([]).mean is None


def test_table1_and_markdown():
    truth = np.array([0, 0, 1, 1])
    good = np.array([[0.9, 0.1, 0], [0.8, 0.2, 0], [0.1, 0.9, 0], [0.3, 0.7, 0]])
    bad = good[:, [1, 0, 2]]
    t = table1({"self-supervised": {"a": (truth, good), "b": (truth, good)},
                "prior": {"a": (truth, bad), "b": (truth, good)}}, NAMES)
    assert t["self-supervised"]["tp_pct"]["mean"] == 100.0
    assert t["prior"]["tp_pct"]["mean"] == 50.0 and t["prior"]["tp_pct"]["n"] == 4
    md = table1_markdown(t)
    assert "| Mean % true pos. [95 % conf. int.] | 100.0%" in md
    assert md.count("\n") >= 7


def test_table1_rows_are_the_markdown_cells_and_the_pair_counts():
    truth = np.array([0, 0, 1, 1])
    good = np.array([[0.9, 0.1, 0], [0.8, 0.2, 0], [0.1, 0.9, 0], [0.3, 0.7, 0]])
    t = table1({"manual": {"a": (truth, good), "b": (truth, good[:, [1, 0, 2]])}}, NAMES)
    rows = table1_rows(t)
    assert [r[0] for r in rows][-1] == "(data set, terrain) pairs" and rows[-1][1] == "4"
    assert rows[0][1].startswith("50.0% [") and rows[1][1] == f"{t['manual']['tp_pct']['std']:.1f}%"
    md = table1_markdown(t)
    for cells in rows[:4]:
        assert "| " + " | ".join(cells) + " |" in md
