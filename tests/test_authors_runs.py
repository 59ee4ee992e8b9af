"""The authors' run tables (package data) and their overlay in `sketchrl report`."""

from __future__ import annotations

import numpy as np

from sketchrl.experiments import authors_runs
from sketchrl.experiments.presets import AS_AUTHORS, preset
from sketchrl.experiments.report import build_report
from sketchrl.training.runs import load_run
from test_report import is_png, write_run


def test_tables_give_the_papers_final_means_under_our_task_names():
    joint = authors_runs.authors_run("craft", "joint")
    assert joint.table == "craft_joint-feat-plan"
    assert abs(joint.final_mean - 0.49) < 0.005  # the paper's Figure 4a number is this run's end
    assert abs(authors_runs.authors_run("craft", "independent").final_mean - 0.44) < 0.005
    assert "make plank" in joint.task_reward and "get gem" not in joint.task_reward  # never drawn
    assert np.isnan(joint.task_reward["make bridge"][0])  # drawn only once l_max reached 3
    assert int(joint.l_max[-1]) == 4 and int(joint.rounds[-1]) == len(joint.rounds)
    maze = authors_runs.authors_run("maze", "joint")
    assert sorted(maze.task_reward) == ["room 1", "room 2", "room 3", "room 4", "room 5"]  # go[LL] .. go[UR]
    assert authors_runs.our_task_name("maze", "go[RD]") == "room 3"
    assert authors_runs.our_task_name("craft", "get[gold]") == "get gold"
    indep = authors_runs.authors_run("maze", "independent")
    assert set(indep.l_max.tolist()) == {1.0}  # all ten tasks from the first round
    assert authors_runs.authors_run("cliff", "joint") is None
    # the paper's option-critic numbers are the ends of the authors' unsup runs
    assert abs(authors_runs.authors_run("craft", "option-critic").final_mean - 0.479) < 0.001
    assert abs(authors_runs.authors_run("maze", "option-critic").final_mean - 0.589) < 0.001


def test_round_table_matches_rounds():
    theirs = authors_runs.authors_run("craft", "joint")
    ours = [{"round": k, "episodes": 50_000 * k, "l_max": 2, "mean_reward": 0.01 * k,
             "task_reward": {"make plank": 0.1 * k}} for k in (1, 2, 3)]
    table = authors_runs.round_table(ours, theirs, tasks=["make plank"]).splitlines()
    assert table[2].startswith("| 1 | 0.05M | 2 | 0.010 | 0.06M | 2 | 0.005 | 0.10 / 0.01 |")
    assert table[-1].startswith(f"| {len(theirs.rounds)} | - | - | - |")


def test_report_overlays_the_authors_run_and_states_the_gap(tmp_path):
    root = tmp_path / "runs"
    path = write_run(root, "craft-joint", "craft", "joint", {"make plank": 0.6, "make stick": 0.3, "get gem": None})
    report = build_report([load_run(path)], tmp_path / "out")
    assert "beside the authors' `craft_joint-feat-plan`" in report.markdown
    assert "gap to their final" in report.markdown
    assert all(is_png(p) for p in report.figures)


def test_as_authors_presets():
    p = preset("craft-joint-authors")
    assert p in AS_AUTHORS.values()
    args = p.train_args("runs")
    assert args[args.index("--sampler") + 1] == "episodes" and args[args.index("--num-envs") + 1] == "100"
    assert args[args.index("--forced-stop") + 1] == "authors"
    independent = preset("maze-independent-authors").train_args()
    assert "--advance-weights" not in independent
    for run_args in (args, independent):  # their per-task critic starts from their unit-scaling draw
        assert run_args[run_args.index("--critic-init") + 1] == "unit-scaling"


def test_option_critic_as_the_authors_ran_it_joins_figure_4_and_table_1_under_its_own_label(tmp_path):
    from sketchrl.experiments.report import comparison_groups
    from sketchrl.experiments.tables import agent_label, table1, table1_runs

    tasks = {"make plank": 0.9, "make stick": 0.5}
    modular = write_run(tmp_path, "craft-modular", "craft", "modular", tasks)
    bacon = write_run(tmp_path, "craft-option-critic", "craft", "option-critic", {"make plank": 0.1},
                      curriculum="weight")
    theirs = write_run(tmp_path, "craft-option-critic-authors", "craft", "option-critic", {"make plank": 0.6},
                       curriculum="weight", oc_variant="authors", controller_replay="per-task")
    shared = write_run(tmp_path, "craft-option-critic-authors-shared", "craft", "option-critic",
                       {"make plank": 0.5}, curriculum="weight", oc_variant="authors")
    runs = [load_run(p) for p in (modular, bacon, theirs, shared)]
    assert agent_label(runs[2]) == "Option-critic, as the authors ran it, per-task Q-learners"
    assert agent_label(runs[3]) == "Option-critic, as the authors ran it" and agent_label(runs[1]) == "Option-critic"
    assert [r.name for r in comparison_groups(runs, "craft")[""]] == [r.name for r in runs]  # one Figure 4a
    full, _, settings = table1_runs(runs, "option-critic")
    assert [r.name for r in full] == ["craft-option-critic-authors"] and settings == "authors'"  # theirs: per task
    assert "| Option-critic, authors' settings | 0.600 (1 seed) | 0.47 |" in table1(runs)


def test_the_authors_option_critic_reports_its_last_full_adaptation_round(tmp_path):
    import json
    path = write_run(tmp_path, "craft-option-critic-authors", "craft", "option-critic", {"make plank": 0.6},
                     curriculum="weight", oc_variant="authors", updates_per_round=500)
    rows = [json.loads(line) for line in (path / "metrics.jsonl").read_text().splitlines()]
    for k, row in enumerate(rows):  # the adaptation trainer's rounds: 50 iterations, the budget cuts the last
        row["updates"] = 50 * (k + 1) if k < len(rows) - 1 else 50 * k + 1
    rows[-1]["mean_reward"] = 0.0  # the cut round: a handful of episodes
    (path / "metrics.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    run = load_run(path)
    assert run.final_index == len(rows) - 2 and run.final_mean_reward == rows[-2]["mean_reward"] > 0
