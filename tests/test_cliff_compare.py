"""benchmarks/cliff_compare.py: completion split by sketch length, known answers on a synthetic run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench_scripts import load_benchmark
from sketchrl.training.runs import Run


def _module():
    return load_benchmark("cliff_compare")


def _row(transitions: int, completion: dict) -> dict:
    return {"round": 1, "episodes": 1, "transitions": transitions, "task_completion": completion}


def test_completion_by_length_averages_the_drawn_tasks_of_each_length():
    module = _module()
    # path 0 and path 1 are one segment, path 4 and path 7 two, path 23 three (the packaged world file)
    run = Run(Path("synthetic"), {"world": "cliff"}, [
        _row(1000, {"path 0": 0.5, "path 1": 1.0, "path 4": 0.2, "path 7": None, "path 23": None}),
        _row(2000, {"path 0": 0.7, "path 1": 0.9, "path 4": 0.1, "path 7": 0.3, "path 23": 0.05}),
    ], None)
    lengths = module.sketch_lengths(run)
    assert (lengths["path 0"], lengths["path 4"], lengths["path 23"]) == (1, 2, 3)
    by = module.completion_by_length(run)
    np.testing.assert_allclose(by[1], [0.75, 0.8])
    np.testing.assert_allclose(by[2], [0.2, 0.2])
    assert np.isnan(by[3][0]) and by[3][1] == pytest.approx(0.05)
    # the mark's window averages rows inside (mark - window, mark]
    assert module.at_mark(run.transitions(), by[1], 2000, 1500) == pytest.approx(0.775)


def test_smoothed_curve_is_the_windowed_mean_every_half_window():
    module = _module()
    steps = np.array([0.5e6, 1.0e6, 1.5e6, 2.0e6])
    values = np.array([0.2, 0.4, 0.6, 0.8])
    curve = module.smoothed_curve("length 1", steps, values, window=1.0)
    np.testing.assert_allclose(curve.x, [1.0, 1.5, 2.0])
    # (0, 1M] holds 0.2 and 0.4; (0.5M, 1.5M] holds 0.4 and 0.6; (1M, 2M] holds 0.6 and 0.8
    np.testing.assert_allclose(curve.y, [0.3, 0.5, 0.7])
    assert curve.label == "length 1"
