"""The report's seed-spread figure and table: runs grouped by their settings apart from the seed."""

from __future__ import annotations

from sketchrl.experiments.report import build_report, seed_groups, settings_label
from sketchrl.training.runs import load_runs
from test_report import is_png, write_run


def test_runs_differing_only_in_seed_share_a_group_and_a_preset_names_its_group(tmp_path):
    root = tmp_path / "runs"
    paths = [
        write_run(root, "maze-modular", "maze", "modular", {"room 1": 0.8, "room 2": 0.6}),
        write_run(root, "maze-modular-seed1", "maze", "modular", {"room 1": 0.9, "room 2": 0.7}, seed=1),
        write_run(root, "maze-modular-seed2", "maze", "modular", {"room 1": 0.0, "room 2": 0.0}, seed=2),
        write_run(root, "maze-robust-seed2", "maze", "modular", {"room 1": 0.8, "room 2": 0.8}, seed=2,
                  preset="robust", advance_patience=15, restart_below=0.002, max_restarts=3, weight_floor=0.25),
        write_run(root, "maze-robust-k9", "maze", "modular", {"room 1": 0.5, "room 2": 0.5}, seed=3,
                  preset="robust", advance_patience=9, restart_below=0.002, weight_floor=0.25),
        write_run(root, "maze-joint", "maze", "joint", {"room 1": 0.4, "room 2": 0.4}),
        write_run(root, "maze-paper-preset", "maze", "modular", {"room 1": 0.7, "room 2": 0.7}, seed=4,
                  preset="paper"),
        write_run(root, "craft-modular", "craft", "modular", {"make plank": 0.9, "get gem": 0.0}),
        # made before the preset gained its weight floor: the run's default floor must show in its label
        write_run(root, "maze-robust-older", "maze", "modular", {"room 1": 0.8, "room 2": 0.8}, seed=5,
                  preset="robust", advance_patience=15, restart_below=0.002, max_restarts=3),
    ]
    runs = load_runs(paths)
    assert [settings_label(r) for r in runs[3:6]] == [
        "Modular, preset robust", "Modular, preset robust advance_patience=9", "Joint, paper"]
    assert settings_label(runs[8]) == "Modular, preset robust weight_floor=0.01"
    groups = seed_groups(runs, "maze")
    assert {k: [r.name for r in v] for k, v in groups.items()} == {
        "Modular, paper": ["maze-modular", "maze-modular-seed1", "maze-modular-seed2", "maze-paper-preset"],
        "Modular, preset robust": ["maze-robust-seed2"],
        "Modular, preset robust advance_patience=9": ["maze-robust-k9"],
        "Joint, paper": ["maze-joint"],
        "Modular, preset robust weight_floor=0.01": ["maze-robust-older"]}
    report = build_report(runs, tmp_path / "report")
    spread = tmp_path / "report" / "seeds_maze.png"
    assert spread in report.figures and is_png(spread)
    assert not (tmp_path / "report" / "seeds_craft.png").exists()  # one run per group: nothing to spread
    row = next(line for line in report.markdown.splitlines() if line.startswith("| Modular, paper | 4 |"))
    # finals (0.7, 0.8, 0.0, 0.7): mean 0.55, min 0, max 0.8
    assert "| 0, 1, 2, 4 | 0.04 | 0.550 | 0.370 | 0.000 | 0.800 | – |" in row  # mean, sd, min, max
