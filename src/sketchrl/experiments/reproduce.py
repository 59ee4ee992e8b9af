"""``sketchrl reproduce``: every training a figure or table needs, run to its budget, then the report.

A *suite* names the figures and tables to reproduce; its jobs are the presets
of :mod:`sketchrl.experiments.presets` (plus the cliff run, Figure 4c) times
the seeds asked for. Each job owns one run folder ``OUT/runs/<preset>__seed<k>``
and goes through the same steps wherever it runs:

* finished (its checkpoint has the episode budget): skipped;
* unfinished (a checkpoint exists): ``sketchrl train --resume``, continuing
  exactly where the checkpoint stopped;
* new (no checkpoint; a folder that never finished a round is cleared): ``sketchrl train``;
* then ``sketchrl eval`` unless ``eval.json`` already matches the checkpoint.

Locally the jobs run ``parallel`` at a time, each in its own subprocess
(``sketchrl reproduce --run-steps``, which runs the steps in one process; log
in ``OUT/logs/<job>.log``). With a Ray address each job is a Ray task (one
CPU, retried ``retries`` times: a task that dies resumes from the job's own
checkpoint); the task sends the run's summary files (config, metrics, eval)
back to the driver, so the report is built even where the nodes share no
disk (then a retry on another node starts that run over; put ``--out`` on
shared storage to keep checkpoints across nodes, see docs/cluster.md).

At the end :func:`write_report` builds ``OUT/report/report.md`` with the
``sketchrl report`` machinery and puts a seeds section first: per preset the
mean, standard deviation, min and max over seeds of the final mean reward,
beside the authors' number.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from sketchrl.experiments import tables
from sketchrl.experiments.presets import PRESETS, Preset
from sketchrl.experiments.reference import PAPER_EPISODES
from sketchrl.training import runs

#: Figure 4c: the modular ant on all 24 paths, with the recipe of docs/cliff.md ("Running it")
#: (the continuous joint agent does not exist yet, so Figure 4c has one curve)
CLIFF_PRESETS: Mapping[str, Preset] = {
    "cliff-modular": Preset("cliff-modular", "cliff", "modular", {
        "update": "ppo", "gamma": "0.99", "gae_lambda": "0.95", "lr": "0.0003", "entropy_coef": "0",
        "critic_coef": "0.5", "num_envs": "32", "batch_transitions": "4000", "ppo_epochs": "5",
        "ppo_minibatches": "4", "updates_per_round": "10", "curriculum": "none", "stop_bias": "-5"},
        "Figure 4c"),
}

ALL_PRESETS: Mapping[str, Preset] = {**PRESETS, **CLIFF_PRESETS}

_FIG4 = ("modular", "joint", "independent", "option-critic", "q-automaton")
#: suite -> preset names (in the order they are run)
SUITES: Mapping[str, tuple[str, ...]] = {
    "craft": tuple(f"craft-{a}" for a in _FIG4),
    "maze": tuple(f"maze-{a}" for a in _FIG4),
    "cliff": tuple(CLIFF_PRESETS),
    "ablations": ("craft-modular", "craft-critic-state", "craft-critic-task", "craft-critic-none",
                  "craft-curriculum-length", "craft-curriculum-weight", "craft-curriculum-none"),
    # Table 1's multitask column (its zero-shot and adaptation columns need held-out runs, issue 11)
    "table1": tuple(f"craft-{a}" for a in ("modular", "joint", "independent", "option-critic")),
    "smoke": ("craft-modular", "craft-joint", "maze-modular"),
}
SUITES = {**SUITES, "paper": tuple(dict.fromkeys(
    (*SUITES["craft"], *SUITES["maze"], *SUITES["ablations"], *SUITES["cliff"])))}

#: what each suite reproduces (printed and written in the report)
SUITE_FIGURES: Mapping[str, str] = {
    "craft": "Figure 4a", "maze": "Figure 4b", "cliff": "Figure 4c", "ablations": "Figures 5a and 5b",
    "table1": "Table 1 (multitask column)", "smoke": "a check of the whole pipeline in minutes (tiny budgets)",
    "paper": "Figures 4a, 4b, 4c, 5a, 5b and Table 1's multitask column",
}

#: the smoke suite's tiny settings (every preset's own overrides still apply)
SMOKE_OVERRIDES: Mapping[str, str] = {"num_envs": "16", "batch_transitions": "200", "updates_per_round": "4",
                                      "tensorboard": "false"}
SMOKE_EPISODES = 300
SMOKE_SEEDS = (0, 1)
SMOKE_EVAL_EPISODES = 10


@dataclass(frozen=True)
class Job:
    """One training of the suite: a preset at a seed, to an episode budget."""

    preset: Preset
    seed: int
    episodes: int
    #: settings on top of the preset's (the smoke suite's tiny budgets)
    extra: Mapping[str, str] = field(default_factory=dict)
    eval_episodes: int = 200
    threads: int = 1

    @property
    def name(self) -> str:
        return f"{self.preset.name}__seed{self.seed}"

    def run_dir(self, out: Path) -> Path:
        return out / "runs" / self.name

    def train_argv(self, out: Path) -> list[str]:
        """``sketchrl train`` arguments of a fresh start."""
        args = self.preset.train_args(out / "runs", self.seed, self.episodes)[:-2]  # without its --out
        for key, value in self.extra.items():
            args += ["--" + key.replace("_", "-"), value]
        return [*args, "--threads", str(self.threads), "--progress", "false", "--out", str(self.run_dir(out))]

    def resume_argv(self, out: Path) -> list[str]:
        return ["train", "--resume", str(self.run_dir(out)), "--episodes", str(self.episodes),
                "--threads", str(self.threads), "--progress", "false"]

    def eval_argv(self, out: Path) -> list[str]:
        return ["eval", str(self.run_dir(out)), "--episodes", str(self.eval_episodes)]


def suite_jobs(suite: str, seeds: Sequence[int] | None = None, episodes: int | None = None,
               eval_episodes: int | None = None, threads: int = 1) -> list[Job]:
    """The jobs of ``suite`` (ValueError naming the known suites if unknown)."""
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}; choose from {', '.join(SUITES)}")
    smoke = suite == "smoke"
    seeds = list(seeds) if seeds else list(SMOKE_SEEDS if smoke else (0,))
    budget = episodes or (SMOKE_EPISODES if smoke else PAPER_EPISODES)
    n_eval = eval_episodes or (SMOKE_EVAL_EPISODES if smoke else 200)
    extra = dict(SMOKE_OVERRIDES) if smoke else {}
    return [Job(ALL_PRESETS[name], seed, budget, extra, n_eval, threads) for name in SUITES[suite] for seed in seeds]


# --- the state of a job's run folder -------------------------------------------------
def checkpoint_episodes(run_dir: Path) -> int | None:
    """Episodes trained by the run's last checkpoint (None: no readable checkpoint)."""
    path = run_dir / runs.CHECKPOINT
    if not path.is_file():
        return None
    try:
        return int(runs.load_checkpoint(path)["counters"]["episodes"])
    except runs.CheckpointError:
        return None


def job_state(job: Job, out: Path) -> str:
    """``done`` (trained and evaluated), ``evaluate``, ``resume`` or ``new``."""
    run_dir = job.run_dir(out)
    trained = checkpoint_episodes(run_dir)
    if trained is None:
        return "new"
    if trained < job.episodes:
        return "resume"
    eval_path = run_dir / runs.EVAL
    if eval_path.is_file():
        try:
            if runs.read_eval(eval_path).get("checkpoint_episodes") == trained:
                return "done"
        except runs.RunFolderError:
            pass
    return "evaluate"


def job_steps(job: Job, out: Path) -> tuple[str, list[list[str]]]:
    """The job's state and the ``sketchrl`` commands that take it to done.

    A folder without a checkpoint (it died in its first round) is cleared first,
    so the fresh start does not refuse a non-empty folder.
    """
    state = job_state(job, out)
    run_dir = job.run_dir(out)
    steps: list[list[str]] = []
    if state == "new":
        if run_dir.exists():
            if any(p.name not in runs.STARTED_FILES for p in run_dir.iterdir()):
                raise RuntimeError(f"{run_dir}: has no checkpoint but holds other files; move it away")
            shutil.rmtree(run_dir)
        steps.append(job.train_argv(out))
    elif state == "resume":
        steps.append(job.resume_argv(out))
    if state != "done":
        steps.append(job.eval_argv(out))
    return state, steps


def summary_files(run_dir: Path) -> dict[str, str]:
    """The run's summary files (config, metrics, eval, machine) that exist, name -> text."""
    return {name: (run_dir / name).read_text() for name in runs.SUMMARY_FILES if (run_dir / name).is_file()}


def store_summary(run_dir: Path, files: Mapping[str, str]) -> None:
    """Write the summary files a remote job sent back (atomically; unchanged files are left alone)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        path = run_dir / name
        if path.is_file() and path.read_text() == text:
            continue
        tmp = path.with_name(name + ".sync.tmp")
        tmp.write_text(text)
        tmp.replace(path)


@dataclass
class JobResult:
    job: Job
    state: str
    seconds: float
    ok: bool
    message: str = ""


# --- running ---------------------------------------------------------------------------
#: runs a job's steps in this process (the command layer's): (job, out) -> (state, seconds, summary files)
InProcess = Callable[[Job, Path], tuple[str, float, dict[str, str]]]


def _run_local(job: Job, out: Path) -> JobResult:
    """The job's steps in one ``sketchrl reproduce --run-steps`` subprocess, logging to ``OUT/logs/<job>.log``."""
    start = time.perf_counter()
    state, steps = job_steps(job, out)
    if not steps:
        return JobResult(job, state, 0.0, True)
    log = out / "logs" / f"{job.name}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("a") as f:
        rc = subprocess.call([sys.executable, "-m", "sketchrl.cli", "reproduce", "--run-steps", json.dumps(steps)],
                             stdout=f, stderr=subprocess.STDOUT)
    if rc != 0:
        return JobResult(job, state, time.perf_counter() - start, False, f"exited {rc}; see {log}")
    return JobResult(job, state, time.perf_counter() - start, True)


def run_jobs(jobs: Sequence[Job], out: Path, parallel: int = 1, ray_address: str | None = None,
             retries: int = 3, echo: Callable[[str], None] = print,
             in_process: InProcess | None = None) -> list[JobResult]:
    """Take every job to done: ``parallel`` subprocesses at a time, or Ray tasks when ``ray_address`` is set.

    A Ray task runs ``in_process`` (default: :func:`sketchrl.commands.reproduce.job_in_process`,
    looked up by name so that this layer does not import the command layer).
    """
    out = out.resolve()
    total = len(jobs)
    results: list[JobResult] = []

    def report(r: JobResult) -> None:
        results.append(r)
        what = "done" if r.ok else f"FAILED: {r.message}"
        echo(f"[{len(results)}/{total}] {r.job.name}: {r.state} -> {what} ({r.seconds:.0f} s)")

    if ray_address is None:
        if parallel < 1:
            raise ValueError(f"--parallel must be >= 1, got {parallel}")
        with ThreadPoolExecutor(max_workers=parallel) as pool:
            for r in pool.map(lambda j: _run_local(j, out), jobs):
                report(r)
        return results

    from sketchrl.training.ray_sampler import connect

    if in_process is None:
        import importlib

        in_process = importlib.import_module("sketchrl.commands.reproduce").job_in_process
    ray = connect(ray_address)
    task = ray.remote(num_cpus=1, max_retries=retries, retry_exceptions=True)(in_process)
    refs = {task.remote(job, out): job for job in jobs}
    pending = list(refs)
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        job = refs[ready[0]]
        try:
            state, seconds, files = ray.get(ready[0])
            store_summary(job.run_dir(out), files)
            report(JobResult(job, state, seconds, True))
        except ray.exceptions.RayError as e:
            report(JobResult(job, "?", 0.0, False, f"{type(e).__name__}: {str(e).splitlines()[0]}"))
    return results


# --- the report ------------------------------------------------------------------------------
def write_report(jobs: Sequence[Job], out: Path, suite: str = "") -> Path | None:
    """``OUT/report/report.md`` (and figures) for the jobs' runs that logged a round; None if none did."""
    from sketchrl.experiments.report import build_report

    present = [j for j in jobs if (j.run_dir(out) / runs.METRICS).is_file()]
    loaded: list[runs.Run] = []
    groups: dict[str, list[runs.Run]] = {}
    for job in present:
        try:
            run = runs.load_run(job.run_dir(out))
        except runs.RunFolderError:
            continue
        loaded.append(run)
        groups.setdefault(job.preset.name, []).append(run)
    if not loaded:
        return None
    report_dir = out / "report"
    report = build_report(loaded, report_dir)
    intro = [f"# sketchrl reproduce{f' --suite {suite}' if suite else ''}", ""]
    if suite:
        intro += [f"Reproduces {SUITE_FIGURES.get(suite, suite)}.", ""]
    intro += ["## Over seeds", "",
              "Final mean reward (last logged round, undrawn tasks count 0) per preset: mean, sample "
              "standard deviation, min and max over its seeds, beside the authors' number "
              "(docs/paper.md section 8: one run each, not a mean over seeds). Table 1 is in the "
              "per-run report below.", "",
              tables.seed_spread_table(groups, "preset", {name: ALL_PRESETS[name].figure
                                                         for name in groups if name in ALL_PRESETS}), ""]
    text = "\n".join(intro) + "\n" + report.markdown.replace("# sketchrl report", "# Per run", 1)
    path = report_dir / "report.md"
    tmp = path.with_name("report.md.tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path


def plan(jobs: Sequence[Job], out: Path) -> list[str]:
    """One line per job: its state and the commands it would run."""
    lines = []
    for job in jobs:
        state = job_state(job, out)
        lines.append(f"{job.name}: {state}")
        if state == "new":
            lines.append("  sketchrl " + " ".join(json.dumps(a) if " " in a else a for a in job.train_argv(out)))
        elif state == "resume":
            lines.append("  sketchrl " + " ".join(job.resume_argv(out)))
        if state != "done":
            lines.append("  sketchrl " + " ".join(job.eval_argv(out)))
    return lines


def reproduce(suite: str, out: Path, seeds: Sequence[int] | None = None, parallel: int = 1,
              ray_address: str | None = None, episodes: int | None = None, eval_episodes: int | None = None,
              retries: int = 3, threads: int = 1, echo: Callable[[str], None] = print,
              in_process: InProcess | None = None) -> tuple[list[JobResult], Path | None]:
    """Run the suite's jobs and write the report; returns the job results and the report's path."""
    jobs = suite_jobs(suite, seeds, episodes, eval_episodes, threads)
    out = out.resolve()
    where = f"Ray at {ray_address}" if ray_address else f"{parallel} at a time here"
    echo(f"suite {suite} ({SUITE_FIGURES.get(suite, '')}): {len(jobs)} runs, {where}; outputs in {out}")
    results = run_jobs(jobs, out, parallel, ray_address, retries, echo, in_process)
    path = write_report(jobs, out, suite)
    return results, path
