"""The paper's runs (Figures 4-5), as presets: name -> world, agent and config overrides.

``python -m sketchrl.experiments.presets`` prints each preset's train command;
``--copy-summaries RUNS_DIR DEST`` copies every finished or partial run's
summary files (config, metrics, eval; not checkpoints or TensorBoard) from
``RUNS_DIR/<name>`` into ``DEST/<name>`` (what ``benchmarks/paper_runs/`` holds).
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sketchrl.experiments.reference import PAPER_EPISODES
from sketchrl.training import runs as run_files
from sketchrl.training.config import SETTINGS_PRESETS


@dataclass(frozen=True)
class Preset:
    """One of the paper's runs: everything else is ``--preset paper`` (the trainer's defaults with the
    paper's synchronous, uncorrected update), unless the overrides name another settings preset."""

    name: str
    world: str
    agent: str
    overrides: Mapping[str, str] = field(default_factory=dict)
    #: what the run reproduces
    figure: str = ""

    def train_args(self, out_root: Path | str = "runs", seed: int = 0, episodes: int = PAPER_EPISODES) -> list[str]:
        """``sketchrl train`` arguments for this preset (run folder ``out_root/name``)."""
        args = ["train", "--world", self.world, "--agent", self.agent, "--seed", str(seed),
                "--episodes", str(episodes)]
        if "preset" not in self.overrides:
            args += ["--preset", "paper"]
        for key, value in self.overrides.items():
            args += ["--" + key.replace("_", "-"), value]
        return [*args, "--out", str(Path(out_root) / self.name)]

    def command(self, out_root: Path | str = "runs", seed: int = 0, episodes: int = PAPER_EPISODES) -> str:
        return "sketchrl " + shlex.join(self.train_args(out_root, seed, episodes))


def _presets() -> dict[str, Preset]:
    out: list[Preset] = []
    for world, fig in (("craft", "Figure 4a"), ("maze", "Figure 4b")):
        for agent in ("modular", "joint", "independent"):
            out.append(Preset(f"{world}-{agent}", world, agent, figure=fig))
    # the hierarchical baselines without sketches' supervision of subpolicies (docs/baselines-options.md):
    # option-critic with the weighting curriculum over every task from the start (the paper: it suited it best)
    for world, fig in (("craft", "Figure 4a"), ("maze", "Figure 4b")):
        out.append(Preset(f"{world}-option-critic", world, "option-critic", {"curriculum": "weight"}, fig))
        out.append(Preset(f"{world}-q-automaton", world, "q-automaton", figure=fig))
    for critic in ("state", "task", "none"):
        out.append(Preset(f"craft-critic-{critic}", "craft", "modular", {"critic": critic}, "Figure 5a"))
    for curriculum in ("length", "weight", "none"):
        out.append(Preset(f"craft-curriculum-{curriculum}", "craft", "modular",
                          {"curriculum": curriculum}, "Figure 5b"))
    return {p.name: p for p in out}


#: every paper run by name; craft-modular is also the state+task critic and length+weight curriculum point
PRESETS: Mapping[str, Preset] = _presets()

#: runs that deviate from the paper's settings on purpose, to explain a gap (see benchmarks/RESULTS.md):
#: the maze agents with the entropy bonus off (with it, every maze agent's policy drifts to uniform
#: before the first reward and stays at 0)
DEVIATIONS: Mapping[str, Preset] = {
    f"maze-{agent}-ent0": Preset(f"maze-{agent}-ent0", "maze", agent, {"entropy_coef": "0"},
                                 "Figure 4b, entropy bonus off")
    for agent in ("modular", "joint", "independent")
}

#: the modular agent under ``--preset robust`` (training.config.SETTINGS_PRESETS; docs/robust.md):
#: the paper's settings plus an advance rule with patience and a restart when the first round collapses,
#: with the paper's update (as its runs in benchmarks/paper_runs were made)
ROBUST: Mapping[str, Preset] = {
    f"{world}-modular-robust": Preset(f"{world}-modular-robust", world, "modular",
                                      {"preset": "robust", **{k: str(v).lower() for k, v in
                                                              SETTINGS_PRESETS["paper"].items()}},
                                      f"{fig}, preset robust")
    for world, fig in (("craft", "Figure 4a"), ("maze", "Figure 4b"))
}

#: the settings of the authors' own runs of the baselines (docs/baselines.md): every update from 100 fresh
#: episodes run to completion (the first 2000 chosen steps kept), the forced STOP on the cap-th step of a
#: subtask, the per-task linear critic starting from their unit-scaling draw over its input, and (joint)
#: uniform task weights in the first round after l_max grows. The independent agent's own settings
#: (collapsed sketches, subtask cap 100) come with the agent.
AUTHORS_SETTINGS: Mapping[str, Mapping[str, str]] = {
    "joint": {"sampler": "episodes", "num_envs": "100", "forced_stop": "authors", "critic_init": "unit-scaling",
              "advance_weights": "uniform"},
    "independent": {"sampler": "episodes", "num_envs": "100", "forced_stop": "authors",
                    "critic_init": "unit-scaling"},
    # their "Opt-Crit": fresh options under one Q-learner per task, every task weighted
    # (docs/baselines-options.md, "As the authors ran it")
    "option-critic": {"oc_variant": "authors", "curriculum": "weight", "controller_replay": "per-task"},
}

#: the baselines as the authors ran them (their run tables: craft_joint-feat-plan, craft_indep,
#: light_joint-feat-plan, light_indep in sketchrl/experiments/authors_runs/)
AS_AUTHORS: Mapping[str, Preset] = {
    f"{world}-{agent}-authors": Preset(f"{world}-{agent}-authors", world, agent, dict(AUTHORS_SETTINGS[agent]),
                                       f"{fig}, sampled as the authors' runs")
    for world, fig in (("craft", "Figure 4a"), ("maze", "Figure 4b"))
    for agent in ("joint", "independent", "option-critic")
}

#: the order to spend a small machine on (the trainer's own runs first cover craft-modular)
PRIORITY: tuple[str, ...] = (
    "craft-joint", "craft-independent", "maze-modular", "maze-joint", "maze-independent",
    "craft-modular", "craft-critic-state", "craft-critic-task", "craft-critic-none",
    "craft-curriculum-length", "craft-curriculum-weight", "craft-curriculum-none",
    "craft-option-critic", "craft-q-automaton", "maze-option-critic", "maze-q-automaton",
)


def preset(name: str) -> Preset:
    """A paper preset, a deliberate deviation, a robust-settings run or an as-the-authors-ran-it baseline, by name."""
    known = {**PRESETS, **DEVIATIONS, **ROBUST, **AS_AUTHORS}
    if name not in known:
        raise ValueError(f"unknown preset {name!r}; known presets: {', '.join(known)}")
    return known[name]


def copy_summary(run_dir: Path, dest: Path) -> list[Path]:
    """Copy a run's summary files (those present) into ``dest``; returns the copies.

    A run that has not logged a round yet is skipped (nothing to report); a folder
    that is not a run is a :class:`~sketchrl.training.runs.RunFolderError`.
    """
    run_files.check_run_dir(run_dir)
    metrics = run_dir / run_files.METRICS
    if not metrics.is_file() or not metrics.read_text().strip():
        return []
    dest.mkdir(parents=True, exist_ok=True)
    copied = []
    for name in run_files.SUMMARY_FILES:
        src = run_dir / name
        if src.is_file():
            tmp = dest / (name + ".tmp")
            shutil.copyfile(src, tmp)
            tmp.replace(dest / name)
            copied.append(dest / name)
    return copied


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sketchrl.experiments.presets", description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="presets (default: all, in priority order, then the deviations "
                                                 "and the baselines as the authors ran them)")
    parser.add_argument("--out-root", default="runs", help="parent folder of the run folders (default: runs)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--copy-summaries", nargs=2, metavar=("RUNS_DIR", "DEST"),
                        help="copy config/metrics/eval of each preset's run from RUNS_DIR into DEST")
    args = parser.parse_args(argv)
    try:
        names = [preset(n).name for n in args.names] or [*PRIORITY, *DEVIATIONS, *AS_AUTHORS]
    except ValueError as e:
        parser.error(str(e))
    if args.copy_summaries:
        runs_dir, dest = map(Path, args.copy_summaries)
        for name in names:
            if (runs_dir / name).is_dir():
                for path in copy_summary(runs_dir / name, dest / name):
                    print(path)
        return 0
    for name in names:
        print(preset(name).command(args.out_root, args.seed))
    return 0


if __name__ == "__main__":
    sys.exit(main())
