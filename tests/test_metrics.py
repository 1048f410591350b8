"""Confusion counts, rates and the majority-class baseline."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dcplan.metrics import confusion, majority_accuracy, time_per_call


def test_confusion_counts_and_rates():
    pred = np.array([True, True, False, False, True])
    truth = np.array([True, False, False, True, True])
    c = confusion(pred, truth)
    assert (c.tp, c.tn, c.fp, c.fn, c.n) == (2, 1, 1, 1, 5)
    assert c.accuracy == pytest.approx(3 / 5)
    assert c.tpr == pytest.approx(2 / 3)
    assert c.tnr == pytest.approx(1 / 2)
    d = c.as_dict()
    assert d["n"] == 5 and d["accuracy"] == pytest.approx(0.6)


def test_rates_with_empty_denominator_are_nan():
    c = confusion(np.array([True, False]), np.array([True, True]))
    assert math.isnan(c.tnr) and c.tpr == 0.5
    assert math.isnan(confusion(np.zeros(0, bool), np.zeros(0, bool)).accuracy)


def test_confusion_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="one length"):
        confusion(np.zeros(3, bool), np.zeros(4, bool))


def test_majority_accuracy():
    assert majority_accuracy(np.array([True, True, True, False])) == 0.75
    assert majority_accuracy(np.array([False, False, True])) == pytest.approx(2 / 3)


def test_time_per_call_calls_the_function(monkeypatch):
    """Warm-up calls are not measured and the best of the repeats is returned (on a scripted clock, so
    nothing is timed here)."""
    clock = [0.0]
    durations = iter([100.0, 100.0, 5.0, 3.0, 4.0])  # 2 warm-up calls, then 3 measured ones

    def fn():
        clock[0] += next(durations)

    monkeypatch.setattr("dcplan.metrics.time.perf_counter", lambda: clock[0])
    assert time_per_call(fn, repeats=3, warmup=2) == 3.0
