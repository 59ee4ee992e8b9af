"""The craft benchmark: the command runs, and its Python reference computes the same world."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench_scripts import load_benchmark
from sketchrl.cli import main
from sketchrl.env import make_sketch_env
from sketchrl.worlds.craft.tables import MOVES

REFERENCE = Path(__file__).resolve().parents[1] / "benchmarks" / "reference_craft.py"


def _reference_module():
    return load_benchmark("reference_craft")


def test_bench_command_prints_rates_and_ratio(capsys, monkeypatch):
    monkeypatch.chdir(REFERENCE.parents[1])
    assert main(["bench", "craft", "--num-envs", "1", "8", "--seconds", "0.2", "--reference-envs", "3"]) == 0
    text = capsys.readouterr().out
    assert "env-steps/s with float32 features" in text
    lines = {line.split()[0]: line.split() for line in text.splitlines() if line.strip()}
    assert float(lines["8"][1].replace(",", "")) > 0 and "reference" in lines
    assert "ratio ours (N=" in text


def test_reference_world_agrees_with_the_batched_world():
    """Copy our state into the reference, apply the same action in both, compare the features."""
    ref_module = _reference_module()
    env = make_sketch_env("craft", 1)
    env.reset(seed=4)
    w = env.world
    ref = ref_module.ReferenceCraftEnv(0)
    rng = np.random.default_rng(0)
    out = np.zeros((1, w.feature_size), np.float32)
    for t in range(400):
        ref.cells = [[0] * w.grid.shape[2] for _ in range(w.grid.shape[1])]
        ref.onehot[:] = 0
        for x in range(w.grid.shape[1]):
            for y in range(w.grid.shape[2]):
                ref._set(x, y, int(w.grid[0, x, y]))
        ref.pos, ref.facing = (int(w.px[0]), int(w.py[0])), int(w.facing[0])
        ref.inventory = w.inventory[0].astype(np.float32)
        a = int(rng.integers(5))
        if a == 4:
            ref._use()
        else:
            ref.facing = a
            nx, ny = ref.pos[0] + MOVES[a][0], ref.pos[1] + MOVES[a][1]
            if not ref.cells[nx][ny]:
                ref.pos = (nx, ny)
        w.step(np.array([a]), np.ones(1, bool))
        w.write_features(out)
        assert np.array_equal(ref.features(), out[0]), f"step {t}"
        assert [[int(v) for v in col] for col in w.grid[0]] == ref.cells
        if t % 40 == 39:
            env.restart(np.ones(1, bool))
