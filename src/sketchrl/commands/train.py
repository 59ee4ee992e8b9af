"""``sketchrl train``: train an agent; ``--resume RUN`` continues a stopped run exactly."""

from __future__ import annotations

import argparse
from pathlib import Path

from sketchrl.commands._common import check_task_names, fail, world_task_names
from sketchrl.training.config import add_config_arguments, config_from_args, overrides_from_args

EPILOG = """\
examples:
  sketchrl train --world craft --episodes 700000 --out runs/quick     (the README's quickstart run)
  sketchrl train --world craft --tasks "make plank" "make stick" --episodes 100000
  sketchrl train --world maze --agent joint --seed 1
  sketchrl train --resume runs/quick --episodes 3000000               (continue, with a bigger budget)
  sketchrl train --world craft --progress lines > train.log           (one line per round)
  sketchrl train --fork runs/walk --world-file stop_penalty.toml --out runs/walk-fork
                                                  (continue a run's checkpoint under another world file)

Defaults are the paper's settings (docs/paper.md section 6). Progress: a bar on a
terminal, one line per curriculum round otherwise (--progress auto|bar|lines|off).
The run folder gets config.json, metrics.jsonl (one row per round), train.log (one
line per round), checkpoint.pt (rewritten every round) and tb/ (TensorBoard)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.allow_abbrev = False
    groups = add_config_arguments(parser)
    out = groups["output"]
    out.add_argument("--out", metavar="DIR", help="run folder (default: runs/<world>__<agent>__<seed>__<time>)")
    out.add_argument("--resume", metavar="RUN",
                     help="continue this run folder from its last checkpoint (only --episodes, "
                          "--progress, --tensorboard, --threads may change)")
    out.add_argument("--fork", metavar="RUN",
                     help="a new run folder (--out) that continues RUN's last checkpoint (weights, optimiser, "
                          "curriculum, counters, metrics so far) under another --world-file: a change of reward "
                          "or caps at a chosen point of training (fork.json records it); the step-size schedule "
                          "(--lr-decay-start, --lr-decay-end, --lr-final) may change with it")


def run(args: argparse.Namespace) -> int:
    if args.fork:
        return _fork(args)
    try:
        if args.resume:
            if args.out:
                raise ValueError("--out and --resume exclude each other (a resumed run stays in its folder)")
            from sketchrl.training import runs

            overrides = overrides_from_args(args)
            config = runs.read_config(args.resume)  # checked before torch is imported
        else:
            config = config_from_args(args)
            check_task_names(config.tasks, world_task_names(config.world, config.world_file), config.world)
    except (ValueError, FileNotFoundError, KeyError) as e:
        return fail("train", e)

    what = f"resuming {args.resume}" if args.resume else (
        f"training {config.agent} on {config.world}, seed {config.seed}, {config.episodes:,} episodes")
    print(f"{what} (loading torch and the world's kernels first)", flush=True)
    from sketchrl.spec import UnknownTaskError
    from sketchrl.training import trainer as tr
    from sketchrl.training.learner import NonFiniteError

    try:
        if args.resume:
            config = tr.load_run_config(args.resume, overrides)
        else:
            out = Path(args.out) if args.out else tr.default_run_dir(config)
        if config.trains_options:
            return _train_options(config, Path(args.resume) if args.resume else out, bool(args.resume))
        if args.resume:
            t = tr.Trainer(config, args.resume, resume=True)
            if t.finished:
                print(f"{args.resume}: already trained {t.episodes} episodes (budget {config.episodes}); "
                      f"raise --episodes to continue")
                return 0
            if "episodes" in overrides:
                tr.save_config(config, Path(args.resume))
            for note in (t.resume_note, t.machine_note):
                if note:
                    print(note, flush=True)
        else:
            t = tr.Trainer(config, out)
        print(f"run folder: {t.run_dir}", flush=True)
        t.train()
    except (ValueError, FileNotFoundError, FileExistsError, UnknownTaskError, NonFiniteError) as e:
        return fail("train", e)
    print(tr.summary(t))
    return 0


def _fork(args: argparse.Namespace) -> int:
    try:
        if args.resume:
            raise ValueError("--fork and --resume exclude each other (--resume the fork's own folder later)")
        if not args.out or not args.world_file:
            raise ValueError("--fork RUN needs --out (the new folder) and --world-file (the world it continues in)")
        overrides = {k: v for k, v in overrides_from_args(args).items() if k != "world_file"}
        print(f"forking {args.fork} into {args.out} (loading torch and the world's kernels first)", flush=True)
        from sketchrl.training import trainer as tr

        t = tr.fork(args.fork, args.out, args.world_file, overrides)
        print(f"run folder: {t.run_dir} (round {t.round} of {args.fork}, {t.episodes} episodes, "
              f"on to {t.config.episodes} under {args.world_file})", flush=True)
        t.train()
    except (ValueError, FileNotFoundError, FileExistsError, KeyError, FloatingPointError) as e:
        # KeyError: an unknown task (spec.UnknownTaskError); FloatingPointError: learner.NonFiniteError
        return fail("train", e)
    print(tr.summary(t))
    return 0


def _train_options(config, run_dir: Path, resume: bool) -> int:
    """``--agent option-critic --oc-variant authors``: the controller over K fresh options (training/adaptation.py)."""
    from sketchrl.training import adaptation

    t = adaptation.options_trainer(config, run_dir, resume=resume)
    if t.finished:
        print(f"{run_dir}: already trained {t.episodes} episodes (budget {config.episodes}); raise --episodes to continue")
        return 0
    if t.machine_note:
        print(t.machine_note, flush=True)
    print(f"run folder: {run_dir}", flush=True)
    t.train()
    print(adaptation.adaptation_summary(run_dir))
    return 0
