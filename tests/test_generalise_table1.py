"""Table 1 in ``sketchrl report``: multitask / zero-shot / adaptation beside the paper's numbers."""

from __future__ import annotations

import json

from sketchrl.experiments import reference, tables
from sketchrl.experiments.report import build_report
from sketchrl.training.runs import load_runs
from test_report import write_run

TASKS = {"make plank": 0.9, "make bed": None, "make axe": None}


def test_table1_means_over_seeds_with_the_papers_numbers(tmp_path):
    full = [write_run(tmp_path, f"mod{s}", "craft", "modular", {"make plank": 0.8 + 0.1 * s}, seed=s) for s in (0, 1)]
    held = []
    for s, (zero, adapt) in enumerate(((0.7, 0.6), (0.8, 0.7))):
        run = write_run(tmp_path, f"held{s}", "craft", "modular", TASKS, hold_out=["make bed", "make axe"])
        (run / "zeroshot.json").write_text(json.dumps({
            "tasks": {"make bed": {"success": zero, "reward": zero, "episodes": 10},
                      "make axe": {"success": zero, "reward": zero, "episodes": 10}},
            "mean_reward": zero, "hold_out": ["make bed", "make axe"]}))
        (run / "adapt").mkdir()
        (run / "adapt" / "metrics.jsonl").write_text(json.dumps(
            {"episodes": 100, "mean_reward": adapt, "task_reward": {"make bed": adapt + 0.1, "make axe": adapt - 0.1}}) + "\n")
        held.append(run)
    joint = write_run(tmp_path, "joint", "craft", "joint", {"make plank": 0.4})
    runs = load_runs([*full, *held, joint])
    cells = tables.table1_cells(runs)
    assert abs(cells["modular"]["multitask"][0] - 0.85) < 1e-9 and cells["modular"]["multitask"][1] == 2
    assert abs(cells["modular"]["zeroshot"][0] - 0.75) < 1e-9 and cells["modular"]["zeroshot"][1] == 2
    assert abs(cells["modular"]["adaptation"][0] - 0.65) < 1e-9
    assert cells["joint"]["multitask"] == (0.4, 1) and cells["joint"]["zeroshot"] == (None, 0)
    text = tables.table1(runs)
    lines = text.splitlines()
    assert [line.split("|")[1].strip() for line in lines[2:]] == ["Joint", "Independent", "Option-critic", "Modular"]
    assert "0.850 (2 seeds)" in text and "0.750 (2 seeds)" in text and "0.650 (2 seeds)" in text
    modular = lines[-1]
    assert "0.89" in modular and "0.77" in modular and "0.76" in modular
    assert reference.TABLE1["independent"]["zeroshot"] is None
    md = build_report(runs, tmp_path / "report").markdown
    assert "## Table 1" in md and text in md


def test_table1_prefers_a_baseline_run_as_the_authors_ran_it(tmp_path):
    authors = dict(sampler="episodes", num_envs=100, forced_stop="authors", advance_weights="uniform",
                   critic_init="unit-scaling")
    ours = write_run(tmp_path, "joint", "craft", "joint", {"make plank": 0.2})
    zeros = write_run(tmp_path, "joint-authors-critic-zeros", "craft", "joint", {"make plank": 0.4},
                      **{**authors, "critic_init": "zeros"})  # their sampling, not their critic init
    theirs = write_run(tmp_path, "joint-authors", "craft", "joint", {"make plank": 0.5}, **authors)
    held = write_run(tmp_path, "joint-authors-held", "craft", "joint", TASKS, hold_out=["make bed", "make axe"],
                     **authors)
    (held / "zeroshot.json").write_text(json.dumps({
        "tasks": {"make bed": {"success": 0.0, "reward": 0.0, "episodes": 10},
                  "make axe": {"success": 0.02, "reward": 0.02, "episodes": 10}},
        "mean_reward": 0.01, "hold_out": ["make bed", "make axe"]}))
    other = write_run(tmp_path, "joint-other", "craft", "joint", {"make plank": 0.9}, sampler="episodes")
    runs = load_runs([ours, theirs, held, other, zeros])
    full, held_runs, settings = tables.table1_runs(runs, "joint")
    assert [r.name for r in full] == ["joint-authors"] and [r.name for r in held_runs] == ["joint-authors-held"]
    assert settings == "authors'"
    cells = tables.table1_cells(runs)
    assert cells["joint"]["multitask"] == (0.5, 1) and abs(cells["joint"]["zeroshot"][0] - 0.01) < 1e-9
    assert "| Joint, authors' settings | 0.500 (1 seed) |" in tables.table1(runs)
    # without an authors'-settings run the paper-settings one counts; a partial match counts as neither
    assert tables.table1_runs(load_runs([ours, other]), "joint")[0][0].name == "joint"


def test_table1_counts_option_critic_runs_with_its_paper_preset(tmp_path):
    """Option-critic's paper setting is the weighting curriculum (reference.PAPER_CURRICULUM)."""
    preset = write_run(tmp_path, "oc", "craft", "option-critic", {"make plank": 0.3}, curriculum="weight")
    default = write_run(tmp_path, "oc-length", "craft", "option-critic", {"make plank": 0.9})
    held = write_run(tmp_path, "oc-held", "craft", "option-critic", TASKS, hold_out=["make bed", "make axe"],
                     curriculum="weight")
    (held / "adapt").mkdir()
    (held / "adapt" / "metrics.jsonl").write_text(json.dumps(
        {"episodes": 100, "mean_reward": 0.2, "task_reward": {"make bed": 0.3, "make axe": 0.1}}) + "\n")
    full, held_runs, settings = tables.table1_runs(load_runs([preset, default, held]), "option-critic")
    assert [r.name for r in full] == ["oc"] and [r.name for r in held_runs] == ["oc-held"] and settings == "paper"
    cells = tables.table1_cells(load_runs([preset, default, held]))
    assert cells["option_critic"]["multitask"] == (0.3, 1)
    assert abs(cells["option_critic"]["adaptation"][0] - 0.2) < 1e-9
    assert "| Option-critic | 0.300 (1 seed) |" in tables.table1(load_runs([preset, default, held]))


def test_table1_gives_the_robust_preset_its_own_modular_row(tmp_path):
    from sketchrl.training.config import SETTINGS_PRESETS
    robust = dict(SETTINGS_PRESETS["robust"])
    paper = write_run(tmp_path, "mod", "craft", "modular", {"make plank": 0.8})
    full = write_run(tmp_path, "rob", "craft", "modular", {"make plank": 0.9}, preset="robust", **robust)
    held = write_run(tmp_path, "rob-held", "craft", "modular", TASKS, hold_out=["make bed", "make axe"],
                     preset="robust", **robust)
    (held / "zeroshot.json").write_text(json.dumps({"tasks": {}, "mean_reward": 0.6, "hold_out": ["make bed"]}))
    old = write_run(tmp_path, "rob-old", "craft", "modular", {"make plank": 0.1}, preset="robust",
                    **{**robust, "weight_floor": 0.01})  # a robust run from before the preset's weight floor
    runs = load_runs([paper, full, held, old])
    assert [[r.name for r in part] for part in tables.table1_preset_runs(runs, "robust")] == [["rob"], ["rob-held"]]
    text = tables.table1(runs)
    row = next(line for line in text.splitlines() if "preset robust" in line)
    assert row.startswith("| Modular, preset robust | 0.900 (1 seed) | 0.89 | 0.600 (1 seed) | 0.77 | – |")
    assert "| Modular | 0.800 (1 seed) |" in text  # the paper-settings row keeps only the paper run
    assert "preset robust" not in tables.table1(load_runs([paper]))  # no robust runs: no row


def test_table1_gives_the_corrected_defaults_their_own_row_and_paper_or_fast_presets_stay_paper(tmp_path):
    from sketchrl.training.config import SETTINGS_PRESETS
    corrected = {"sampler_forward": "fused", "learner": "fused", "overlap": True,
                 "off_policy_correction": "truncated-is"}
    paper = write_run(tmp_path, "mod", "craft", "modular", {"make plank": 0.8})
    as_preset = write_run(tmp_path, "mod-preset", "craft", "modular", {"make plank": 0.6}, seed=1,
                          preset="paper", **SETTINGS_PRESETS["paper"])
    fast = write_run(tmp_path, "mod-fast", "craft", "modular", {"make plank": 0.7}, seed=2, preset="fast",
                     sampler_forward="fused", learner="fused")
    new = write_run(tmp_path, "mod-new", "craft", "modular", {"make plank": 0.95}, **corrected)
    new_fast = write_run(tmp_path, "mod-new-fast", "craft", "modular", {"make plank": 0.85}, seed=1,
                         preset="fast", **corrected)
    held = write_run(tmp_path, "new-held", "craft", "modular", TASKS, hold_out=["make bed", "make axe"],
                     **corrected)
    (held / "zeroshot.json").write_text(json.dumps({"tasks": {}, "mean_reward": 0.8, "hold_out": ["make bed"]}))
    runs = load_runs([paper, as_preset, fast, new, new_fast, held])
    # the paper preset and the speed-only fast preset are the paper's settings
    assert [tables.settings_label(r) for r in runs[:3]] == ["Modular, paper"] * 3
    assert tables.settings_label(runs[3]) == "Modular, overlap=True off_policy_correction=truncated-is"
    text = tables.table1(runs)
    assert "| Modular | 0.700 (3 seeds) |" in text
    row = next(line for line in text.splitlines() if "defaults (corrected update)" in line)
    assert row.startswith("| Modular, defaults (corrected update) | 0.900 (2 seeds) | 0.89 | 0.800 (1 seed) | 0.77 |")
    assert "corrected" not in tables.table1(load_runs([paper]))  # no such runs: no row
