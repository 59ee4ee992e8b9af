"""The optional advance triggers (patience with a floor, plateau) on synthetic rewards, and a golden
replay: every committed run's rewards, fed through the curriculum with the defaults, give its l_max."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sketchrl.env import make_sketch_env
from sketchrl.training import runs
from sketchrl.training.curriculum import Curriculum
from sketchrl.training.trainer import build_curriculum, build_env, training_tasks

#: tasks 0, 1 of length 2, task 2 of length 3
LENGTHS = [2, 2, 3]
PAPER_RUNS = Path(__file__).resolve().parents[1] / "benchmarks" / "paper_runs"


def level2(c: Curriculum, low: float, high: float = 0.95) -> bool:
    """End a round at l_max 2 with task 0 at ``low`` and task 1 at ``high``."""
    return c.end_round(np.array([low, high, np.nan]))


def rounds_until_advance(c: Curriculum, curve, limit: int = 200) -> int | None:
    for n, low in enumerate(curve, start=1):
        if level2(c, low):
            return n
        if n >= limit:
            break
    return None


@pytest.mark.parametrize("k", [1, 5, 15])
def test_patience_fires_at_round_k_exactly_on_a_constant_079(k):
    c = Curriculum("length+weight", LENGTHS, advance_patience=k, advance_floor=0.6)
    assert rounds_until_advance(c, [0.79] * 100) == k
    assert c.l_max == 3 and c.level_minima == []


def test_patience_off_never_fires_and_the_floor_blocks_it():
    assert rounds_until_advance(Curriculum("length+weight", LENGTHS), [0.79] * 100) is None
    c = Curriculum("length+weight", LENGTHS, advance_patience=5, advance_floor=0.6)
    assert rounds_until_advance(c, [0.5] * 100) is None
    # patience counts rounds at the level, but fires only on a round whose minimum reaches the floor
    c = Curriculum("length+weight", LENGTHS, advance_patience=5, advance_floor=0.6)
    assert rounds_until_advance(c, [0.5] * 7 + [0.6]) == 8


def test_a_round_above_r_good_still_advances_at_once():
    c = Curriculum("length+weight", LENGTHS, advance_patience=15, advance_plateau=5)
    assert rounds_until_advance(c, [0.3, 0.81]) == 2


def test_the_level_counter_restarts_on_advance_and_round_trips_through_state_dict():
    lengths = [2, 3, 4]
    c = Curriculum("length+weight", lengths, advance_patience=3, advance_floor=0.6)
    for _ in range(3):
        c.end_round(np.array([0.7, np.nan, np.nan]))
    assert c.l_max == 3 and c.level_minima == []
    c.end_round(np.array([0.9, 0.7, np.nan]))
    state = c.state_dict()
    d = Curriculum("length+weight", lengths, advance_patience=3, advance_floor=0.6)
    d.load_state_dict(state)
    assert d.level_minima == [0.7] and d.l_max == 3
    for cur in (c, d):
        assert not cur.end_round(np.array([0.9, 0.7, np.nan]))
        assert cur.end_round(np.array([0.9, 0.7, np.nan]))  # third round at l_max 3
        assert cur.l_max == 4


def test_a_state_dict_without_level_minima_loads_as_an_empty_history():
    c = Curriculum("length+weight", LENGTHS, advance_patience=2)
    c.load_state_dict({"l_max": 2, "rounds": 7, "rewards": [0.5, 0.5, 0.0]})
    assert c.level_minima == [] and c.rounds == 7


def test_plateau_fires_on_a_saturating_curve_once_its_gain_is_small():
    p, delta = 5, 0.02
    curve = [0.8 - 0.3 * math.exp(-t / 5) for t in range(100)]  # never exceeds 0.8
    c = Curriculum("length+weight", LENGTHS, advance_plateau=p, plateau_delta=delta, advance_floor=0.6)
    n = rounds_until_advance(c, curve)
    assert n is not None
    gains = [np.mean(curve[m - p:m]) - np.mean(curve[m - 2 * p:m - p]) for m in range(2 * p, n + 1)]
    assert gains[-1] < delta and all(g >= delta for g in gains[:-1])  # the first window where it flattened
    assert np.mean(curve[n - p:n]) >= 0.6


def test_plateau_never_cuts_off_a_ramp_that_rises_fast():
    ramp = [0.4 + 0.02 * t for t in range(30)]  # crosses 0.8 at t = 21 (0.82)
    c = Curriculum("length+weight", LENGTHS, advance_plateau=5, plateau_delta=0.02)
    assert rounds_until_advance(c, ramp) == 22  # fires by r_good, not by the plateau


def test_plateau_on_noisy_flat_curves_depends_on_delta():
    rng = np.random.default_rng(0)
    fired_loose = fired_tight = 0
    for _ in range(50):
        curve = list(0.75 + 0.01 * rng.standard_normal(10))
        fired_loose += rounds_until_advance(
            Curriculum("length+weight", LENGTHS, advance_plateau=5, plateau_delta=0.02), curve) == 10
        fired_tight += rounds_until_advance(
            Curriculum("length+weight", LENGTHS, advance_plateau=5, plateau_delta=0.002), curve) == 10
    assert fired_loose >= 48 and fired_tight <= 35


def test_negative_patience_is_refused():
    with pytest.raises(ValueError, match="advance_patience"):
        Curriculum("length+weight", LENGTHS, advance_patience=-1)


def _committed_runs() -> list[Path]:
    return sorted(p.parent for p in PAPER_RUNS.glob("*/metrics.jsonl"))


def test_there_are_committed_runs_to_replay():
    assert len(_committed_runs()) >= 10


def test_committed_runs_name_world_files_inside_the_repository():
    """A summary's world file must travel with the repository (an absolute path exists only where it was made):
    a path inside it, or the name of a variant the package ships."""
    from sketchrl.worlds.registry import world_entry

    root = PAPER_RUNS.parents[1]
    for config_path in sorted(root.glob("benchmarks/**/config.json")):
        config = json.loads(config_path.read_text())
        world_file = config.get("world_file")
        if world_file:
            assert not Path(world_file).is_absolute(), f"{config_path}: world_file {world_file}"
            if world_file in world_entry(config["world"]).shipped_variants():
                continue
            assert (root / world_file).is_file(), f"{config_path}: world_file {world_file} is not in the repository"


#: runs of sketch-collapsing agents recorded before the curriculum was given the executed (collapsed)
#: sketch lengths: their curriculum saw the original lengths, so that is what their replay uses
RECORDED_WITH_SKETCH_LENGTHS = frozenset({"craft-independent", "maze-independent", "craft-option-critic"})


@pytest.mark.parametrize("run_dir", _committed_runs(), ids=lambda p: p.name)
def test_golden_replay_of_committed_runs_reproduces_their_l_max(run_dir):
    """With the run's own settings (the defaults for the paper's runs); a ``restart`` row starts a fresh curriculum."""
    config = runs.read_config(run_dir)
    rows = runs.read_metrics(run_dir, strict=False)
    if config.trains_options:
        # trained by the adaptation trainer: every task from the first round, no length to replay
        assert {row["l_max"] for row in rows} == {0}
        return
    env = build_env(config, 1)
    spec = env.spec
    train_idx = spec.task_indices(training_tasks(config, list(spec.task_names)) if config.hold_out else config.tasks)

    def fresh() -> Curriculum:
        if run_dir.name in RECORDED_WITH_SKETCH_LENGTHS:
            return Curriculum(config.curriculum, [len(t) for t in spec.tasks], train_idx,
                              config.l_max_start, config.r_good, config.weight_floor)
        return build_curriculum(config, env, train_idx)

    c = fresh()
    recorded = [row["l_max"] for row in rows]
    replayed = []

    def column(table):
        return np.array([np.nan if table.get(n) is None else table[n] for n in spec.task_names])

    for row in rows:
        replayed.append(c.l_max)
        completion = row.get("task_completion")  # what a completion-signal curriculum (the cliff's) reads
        c.end_round(column(row["task_reward"]), column(completion) if completion else None)
        if row.get("restart"):
            c = fresh()
    assert replayed == recorded


def first_divergence(run_dir: Path, **options) -> tuple[int, int] | None:
    """``(l_max, round)`` after which the curriculum with ``options`` would advance where the run did not."""
    config = runs.read_config(run_dir)
    rows = runs.read_metrics(run_dir, strict=False)
    spec = make_sketch_env(config.world, 1).spec
    c = Curriculum(config.curriculum, [len(t) for t in spec.tasks], spec.task_indices(config.tasks),
                   config.l_max_start, config.r_good, config.weight_floor, **options)
    for row, nxt in zip(rows, rows[1:], strict=False):
        table = row["task_reward"]
        c.end_round(np.array([np.nan if table.get(n) is None else table[n] for n in spec.task_names]))
        if c.l_max != nxt["l_max"]:
            return row["l_max"], row["round"]
    return None


@pytest.mark.parametrize(("name", "expect"), [
    ("craft-modular", (4, 36)), ("craft-modular-rerun", (4, 29)), ("craft-modular-seed1", (3, 23)),
    ("craft-modular-seed2", (4, 28)), ("craft-curriculum-length", (4, 36)), ("maze-modular-seed2", None)])
def test_patience_15_on_the_committed_runs_fires_where_the_offline_study_found(name, expect):
    # docs/robust.md: the stalled craft runs would have opened get gem by round 28-36 (1.4-2.2 M episodes)
    assert first_divergence(PAPER_RUNS / name, advance_patience=15, advance_floor=0.6) == expect


def test_the_robust_weight_floor_gives_a_learned_task_its_known_share():
    """Rewards 0.9 and 0.0: weights (1 - r) + floor, 0.11 : 1.01 at the paper's floor, 0.35 : 1.25 at 0.25."""
    from sketchrl.training.config import SETTINGS_PRESETS
    shares = {}
    for floor in (0.01, SETTINGS_PRESETS["robust"]["weight_floor"]):
        c = Curriculum("weight", [1, 1], weight_floor=floor)
        c.end_round(np.array([0.9, 0.0]))
        _, w = c.weights()
        shares[floor] = w[0] / w.sum()
    assert shares[0.01] == pytest.approx(0.11 / 1.12)
    assert shares[0.25] == pytest.approx(0.35 / 1.60)
    assert shares[0.25] > 2 * shares[0.01]
