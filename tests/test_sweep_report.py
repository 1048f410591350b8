"""The sweep report picks each series' best setting on validation data and shows it on held-out data."""

from __future__ import annotations

from dcplan.sweep.report import _best, _best_value, _table


def _row(setting: str, validation: float, heldout: float, **extra) -> dict:
    test = (validation + heldout) / 2  # the whole test set: both halves
    return {"model": "deepcollide", "train_size": 1000, "setting": {"name": setting}, "accuracy": test,
            "validation_accuracy": validation, "heldout_accuracy": heldout, "tpr": 0.5, "tnr": 0.5,
            "test_occupancy": 0.3, "train_s": 1.0, "infer_us": 1.0, "infer_us_no_fk": 1.0, **extra}


def test_best_is_selected_on_validation_and_scored_on_the_other_half():
    # A wins on validation, B on the whole test set (which a test-set selection would pick)
    a, b = _row("A", 0.90, 0.70), _row("B", 0.80, 0.95)
    assert max([a, b], key=lambda r: r["accuracy"]) is b
    assert _best([a, b]) is a and _best_value([a, b]) == 0.70
    table = "\n".join(_table([a, b], "train_size"))
    assert "| 70.0 |" in table and "| 87.5 |" not in table


def test_rows_without_a_split_fall_back_to_the_test_set():
    a, b = _row("A", 0.90, 0.70), _row("B", 0.80, 0.95)
    for r in (a, b):
        del r["validation_accuracy"], r["heldout_accuracy"]
    assert _best([a, b]) is b and _best_value([a, b]) == b["accuracy"]
