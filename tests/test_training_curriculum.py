"""The curriculum's task sets, weights and advancing rule on synthetic rewards."""

from __future__ import annotations

import numpy as np
import pytest

from sketchrl.training.curriculum import Curriculum

LENGTHS = [2, 2, 3, 4, 4, 5]


def rewards(*values):
    return np.array(values, dtype=np.float64)


def test_starts_at_the_shortest_sketch_with_uniform_weights():
    c = Curriculum("length+weight", LENGTHS)
    assert c.l_max == 2
    idx, w = c.weights()
    assert idx.tolist() == [0, 1] and w.tolist() == [1.0, 1.0]


def test_weights_are_one_minus_reward_plus_floor_after_the_first_round():
    c = Curriculum("length+weight", LENGTHS)
    c.end_round(rewards(0.3, 0.9, np.nan, np.nan, np.nan, np.nan))
    idx, w = c.weights()
    assert c.l_max == 2  # min reward 0.3 <= 0.8: no advance
    np.testing.assert_allclose(w, [0.71, 0.11])


def test_advances_only_when_the_minimum_exceeds_r_good_and_undrawn_counts_zero():
    c = Curriculum("length+weight", LENGTHS)
    assert not c.end_round(rewards(0.85, 0.8, np.nan, np.nan, np.nan, np.nan))  # 0.8 is not > 0.8
    assert c.end_round(rewards(0.85, 0.81, np.nan, np.nan, np.nan, np.nan))
    assert c.l_max == 3
    idx, w = c.weights()
    assert idx.tolist() == [0, 1, 2]
    np.testing.assert_allclose(w, [0.16, 0.20, 1.01])  # the new task: no reward yet -> 1 + 0.01
    # task 2 not drawn in a round: counts 0, so no advance even if the others are perfect
    assert not c.end_round(rewards(1.0, 1.0, np.nan, np.nan, np.nan, np.nan))
    for expect in (4, 5, 5):
        c.end_round(rewards(*[0.9] * 6))
        assert c.l_max == expect  # never past the longest sketch


def test_length_only_is_uniform_and_weight_only_uses_all_tasks():
    c = Curriculum("length", LENGTHS)
    c.end_round(rewards(0.1, 0.7, 0, 0, 0, 0))
    idx, w = c.weights()
    assert idx.tolist() == [0, 1] and w.tolist() == [1.0, 1.0]
    c = Curriculum("weight", LENGTHS)
    idx, w = c.weights()
    assert idx.tolist() == list(range(6)) and np.all(w == 1.0)
    c.end_round(rewards(1.0, 0.5, 0, 0, 0, 0.25))
    np.testing.assert_allclose(c.weights()[1], [0.01, 0.51, 1.01, 1.01, 1.01, 0.76])
    c = Curriculum("none", LENGTHS)
    c.end_round(rewards(1.0, 0.5, 0, 0, 0, 0.25))
    idx, w = c.weights()
    assert idx.tolist() == list(range(6)) and np.all(w == 1.0) and c.l_max == 5


def test_training_task_subset_and_state_round_trip():
    c = Curriculum("length+weight", LENGTHS, tasks=[1, 2, 3])  # tasks 0, 4, 5 held out
    assert c.active().tolist() == [1]
    c.end_round(rewards(0.0, 0.95, 0, 0, 0, 0))
    assert c.l_max == 3 and c.active().tolist() == [1, 2]
    d = Curriculum("length+weight", LENGTHS, tasks=[1, 2, 3])
    d.load_state_dict(c.state_dict())
    assert d.l_max == 3 and np.array_equal(d.weights()[1], c.weights()[1])


def test_bad_mode_is_rejected():
    with pytest.raises(ValueError, match="unknown curriculum 'lenght'"):
        Curriculum("lenght", LENGTHS)
