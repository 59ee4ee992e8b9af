"""``sketchrl reproduce``: suites from the presets, job states (skip, resume, evaluate), the report."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sketchrl import cli
from sketchrl.experiments import reproduce as rp
from sketchrl.experiments.presets import PRESETS
from sketchrl.training import runs

TINY = {**rp.SMOKE_OVERRIDES, "updates_per_round": "2"}


def _job(name: str = "craft-modular", seed: int = 0, episodes: int = 20) -> rp.Job:
    return rp.Job(rp.ALL_PRESETS[name], seed, episodes, TINY, eval_episodes=2)


def test_suites_come_from_the_presets() -> None:
    assert set(rp.SUITES["paper"]) == set(PRESETS) | set(rp.CLIFF_PRESETS)
    assert set(rp.SUITES["ablations"]) <= set(PRESETS)
    jobs = rp.suite_jobs("craft", seeds=[0, 1, 2])
    assert [j.name for j in jobs][:3] == ["craft-modular__seed0", "craft-modular__seed1", "craft-modular__seed2"]
    assert all(j.episodes == 3_000_000 for j in jobs)
    smoke = rp.suite_jobs("smoke")
    assert {j.seed for j in smoke} == set(rp.SMOKE_SEEDS) and all(j.episodes == rp.SMOKE_EPISODES for j in smoke)
    with pytest.raises(ValueError, match="unknown suite 'figure9'; choose from"):
        rp.suite_jobs("figure9")


def test_train_argv_is_the_preset_plus_extras(tmp_path: Path) -> None:
    job = rp.Job(PRESETS["craft-critic-none"], 3, 1000, {"num_envs": "8"})
    argv = job.train_argv(tmp_path)
    assert argv[:2] == ["train", "--world"] and "--critic" in argv and argv[argv.index("--seed") + 1] == "3"
    assert argv[argv.index("--num-envs") + 1] == "8"
    assert argv[-1] == str(tmp_path / "runs" / "craft-critic-none__seed3")


def test_job_states_skip_resume_evaluate(tmp_path: Path) -> None:
    job = _job()
    assert rp.job_state(job, tmp_path) == "new"
    state, steps = rp.job_steps(job, tmp_path)
    assert state == "new" and [s[0] for s in steps] == ["train", "eval"]
    assert cli.main(steps[0]) == 0
    assert rp.job_state(job, tmp_path) == "evaluate"
    assert rp.job_state(_job(episodes=10_000), tmp_path) == "resume"
    assert rp.job_steps(_job(episodes=10_000), tmp_path)[1][0][:2] == ["train", "--resume"]
    assert cli.main(steps[1]) == 0
    assert rp.job_state(job, tmp_path) == "done"
    assert rp.job_steps(job, tmp_path) == ("done", [])


def test_a_folder_that_died_in_its_first_round_starts_over(tmp_path: Path) -> None:
    job = _job()
    run_dir = job.run_dir(tmp_path)
    run_dir.mkdir(parents=True)
    for name in (runs.CONFIG, runs.WORLD, runs.MACHINE, runs.LOG):  # what a start writes before round 1 ends
        (run_dir / name).write_text("{}")
    state, steps = rp.job_steps(job, tmp_path)
    assert state == "new" and not run_dir.exists() and steps[0][0] == "train"
    run_dir.mkdir()
    (run_dir / "notes.txt").write_text("mine")
    with pytest.raises(RuntimeError, match="holds other files"):
        rp.job_steps(job, tmp_path)


def test_report_has_mean_and_spread_over_seeds(tmp_path: Path) -> None:
    jobs = [_job(seed=0), _job(seed=1)]
    for job in jobs:
        assert cli.main(job.train_argv(tmp_path)) == 0
    path = rp.write_report(jobs, tmp_path, "craft")
    text = path.read_text()
    assert "## Over seeds" in text and "| craft-modular | Figure 4a | 2 | 0, 1 |" in text
    assert "## Table 1" in text  # the per-run report's (its multitask column counts paper-settings runs only)
    assert list((tmp_path / "report").glob("compare_craft*.png"))


def test_summary_files_round_trip(tmp_path: Path) -> None:
    src, dst = tmp_path / "a", tmp_path / "b"
    src.mkdir()
    (src / runs.CONFIG).write_text('{"world": "craft"}')
    (src / runs.METRICS).write_text('{"episodes": 1, "mean_reward": 0.5}\n')
    files = rp.summary_files(src)
    assert set(files) == {runs.CONFIG, runs.METRICS}
    rp.store_summary(dst, files)
    assert rp.summary_files(dst) == files


def test_cli_dry_run_lists_every_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["reproduce", "--suite", "paper", "--seeds", "0", "1", "--dry-run", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.count(": new") == 2 * len(rp.SUITES["paper"])
    assert "sketchrl train --world cliff --agent modular" in out
    assert cli.main(["reproduce", "--parallel", "0", "--out", str(tmp_path)]) == 2


@pytest.mark.slow
def test_smoke_suite_end_to_end(tmp_path: Path) -> None:
    """`sketchrl reproduce --suite smoke` trains, evaluates and reports; a second call skips every run."""
    argv = [sys.executable, "-m", "sketchrl.cli", "reproduce", "--suite", "smoke", "--seeds", "0",
            "--parallel", "2", "--out", str(tmp_path)]
    first = subprocess.run(argv, capture_output=True, text=True, check=True)
    assert "3 of 3 runs done" in first.stdout
    assert (tmp_path / "report" / "report.md").is_file()
    second = subprocess.run(argv, capture_output=True, text=True, check=True)
    assert second.stdout.count(": done -> done") == 3


@pytest.mark.slow
def test_ray_tasks_run_and_sync_back(tmp_path: Path) -> None:
    """With a Ray address each job is a task; a rerun finds them done."""
    ray = pytest.importorskip("ray", exc_type=ImportError)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        jobs = [_job(seed=0), _job("craft-joint", 0)]
        results = rp.run_jobs(jobs, tmp_path, ray_address="local", echo=lambda s: None)
        assert all(r.ok and r.state == "new" for r in results)
        assert all(rp.job_state(j, tmp_path) == "done" for j in jobs)
        again = rp.run_jobs(jobs, tmp_path, ray_address="local", echo=lambda s: None)
        assert all(r.state == "done" for r in again)
    finally:
        ray.shutdown()
