"""``sketchrl adapt RUN --tasks ...``: learn tasks with no sketch by reusing a run's skills (Table 1's adaptation).

Modular runs: a Q-learning controller picks which learnt subpolicy runs next
(or ends the episode) and the subpolicies keep training
(:mod:`sketchrl.training.adaptation`). Option-critic runs: the trainer learns
the tasks with the run's settings, starting from its options. Independent
runs: the tasks are learnt from scratch by the trainer, with the run's
settings. The adaptation gets its
own folder (default ``RUN/adapt``) with metrics, TensorBoard and a checkpoint
every round; ``--resume`` continues it exactly.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sketchrl.agents.config import CONTROLLER_REPLAYS

    parser.allow_abbrev = False
    parser.add_argument("run", metavar="RUN", help="a trained run folder (usually trained with --hold-out)")
    parser.add_argument("--tasks", nargs="+", metavar="TASK", help="tasks to adapt to (default: the run's --hold-out tasks)")
    parser.add_argument("--episodes", type=int, default=None, help="adaptation episodes (default: 300000)")
    parser.add_argument("--out", metavar="DIR", help="the adaptation folder (default: RUN/adapt)")
    parser.add_argument("--resume", action="store_true", help="continue the adaptation folder from its checkpoint "
                        "(only --episodes, --threads, --progress may change)")
    parser.add_argument("--evaluate", type=int, metavar="N", default=None,
                        help="instead of training: run the adaptation folder's controller greedily (no learning; a retrained run, option-critic or independent: its policies as in training) "
                             "for N episodes per task, write its eval.json")
    parser.add_argument("--seed", type=int, default=0, help="seed of the adaptation's random streams (default: 0)")
    parser.add_argument("--num-envs", type=int, default=100, help="environment copies stepped together (default: 100)")
    parser.add_argument("--batch-transitions", type=int, default=2000,
                        help="skill steps (of finished episodes) per iteration (default: 2000)")
    parser.add_argument("--iterations-per-round", type=int, default=50,
                        help="controller iterations (one skill update + one Q step each) per round (default: 50)")
    parser.add_argument("--train-skills", type=_bool, default=True, metavar="BOOL",
                        help="keep training the skills (default: true)")
    parser.add_argument("--controller-replay", choices=CONTROLLER_REPLAYS, default=None,
                        help="the controller's replay: shared by every task (one Q step per iteration), or per "
                             "task as the authors' Q-learners (each task's own 50k + 5k decisions and Q step, "
                             "once per 100 finished episodes) (default: the run's own, shared for a run "
                             "without a controller)")
    parser.add_argument("--threads", type=int, default=1, help="torch / numba threads (default: 1)")
    parser.add_argument("--progress", type=_bool, default=True, metavar="BOOL", help="show a progress bar (default: true)")
    parser.add_argument("--tensorboard", type=_bool, default=True, metavar="BOOL", help="write tb/ (default: true)")


def _how(agent: str) -> str:
    from sketchrl.training.adaptation import RETRAINED
    return "from the run's weights" if RETRAINED[agent] else "from scratch"


def _bool(text: str) -> bool:
    from sketchrl.training.config import _bool as parse
    return parse(text)


def run(args: argparse.Namespace) -> int:
    from sketchrl.spec import UnknownTaskError
    from sketchrl.training import adaptation as ad
    from sketchrl.training import runs
    from sketchrl.training import trainer as tr

    try:
        source = runs.read_config(args.run)
        out = Path(args.out) if args.out else Path(args.run) / ad.ADAPT_DIR
        tasks = args.tasks or source.hold_out
        if not tasks and not args.resume:
            raise ValueError(f"{args.run}: the run held no task out and --tasks was not given")
        if ad.retrains(source) and args.evaluate is not None:
            from sketchrl.training.evaluate import evaluate, format_table, load_run
            loaded = load_run(out)  # the retrained run is a training run folder
            learnt = loaded.config.tasks or list(tasks)
            result = evaluate(loaded, learnt, args.evaluate)
            print(f"{out}: {source.agent} agent retrained {_how(source.agent)}, {int(loaded.state['counters']['episodes'])} "
                  f"episodes; {args.evaluate} sampled episodes per task")
            print(format_table(result))
            print(f"wrote {runs.write_eval(out, result, out=out / 'eval.json')}")
            return 0
        if ad.retrains(source):
            if args.resume:
                overrides = {k: v for k, v in (("episodes", args.episodes), ("threads", args.threads),
                                               ("progress", args.progress)) if v is not None}
                config = tr.load_run_config(out, overrides)
                t = tr.Trainer(config, out, resume=True)
                if "episodes" in overrides:
                    tr.save_config(config, out)
                if t.machine_note:
                    print(t.machine_note, flush=True)
            else:
                config = ad.retrain_config(source, args.run, list(tasks), args.episodes or ad.AdaptConfig.episodes,
                                           args.seed)
                config = dataclasses.replace(config, threads=args.threads, progress=args.progress,
                                             tensorboard=args.tensorboard)
                t = tr.Trainer(config, out)
            print(f"{args.run}: {source.agent} agent: learning {', '.join(config.tasks or [])} {_how(source.agent)} "
                  f"in {out}", flush=True)
            t.train()
            print(ad.adaptation_summary(out))
            return 0
        if source.agent not in ad.SKILL_SETS and not source.trains_options:
            raise ValueError(f"the {source.agent} agent has no adaptation (Table 1's '-'): it has no skills to "
                             f"sequence; agents that adapt: {', '.join((*ad.SKILL_SETS, *ad.RETRAINED))}")
        if args.evaluate is not None:
            config = ad.AdaptConfig.load(out / ad.ADAPT_CONFIG)
            config.threads, config.progress, config.tensorboard = args.threads, False, False
            trainer = ad.AdaptationTrainer(config, out, resume=True, record_machine=False)
            trainer.logger.close()
            result = trainer.evaluate(args.evaluate)
            from sketchrl.training.evaluate import format_table
            print(f"{out}: controller after {trainer.episodes} adaptation episodes, greedy, "
                  f"{args.evaluate} episodes per task")
            print(format_table(result))
            print(f"wrote {runs.write_eval(out, result)}")
            return 0
        if args.resume:
            config = ad.AdaptConfig.load(out / ad.ADAPT_CONFIG)
            if args.tasks and list(args.tasks) != config.tasks:
                raise ValueError(f"--tasks cannot change on --resume (the adaptation learns {config.tasks})")
            config.threads, config.progress = args.threads, args.progress
            if args.episodes is not None:
                config.episodes = args.episodes
            trainer = ad.AdaptationTrainer(config, out, resume=True)
            runs.write_json_file(out / ad.ADAPT_CONFIG, dataclasses.asdict(config))
            if trainer.machine_note:
                print(trainer.machine_note, flush=True)
        else:
            config = ad.AdaptConfig(source=str(args.run), tasks=list(tasks), seed=args.seed, num_envs=args.num_envs,
                                    batch_transitions=args.batch_transitions,
                                    iterations_per_round=args.iterations_per_round, train_skills=args.train_skills,
                                    threads=args.threads, progress=args.progress, tensorboard=args.tensorboard,
                                    controller={**dataclasses.asdict(ad.QSettings()),
                                                "replay_scope": args.controller_replay or source.controller_replay})
            if args.episodes is not None:
                config.episodes = args.episodes
            trainer = ad.AdaptationTrainer(config, out)
        if trainer.finished:
            print(f"{out}: already adapted {trainer.episodes} episodes (budget {config.episodes}); raise --episodes")
            return 0
        print(f"{args.run}: {source.agent} agent, {len(trainer.skills)} skills + terminate; adapting to "
              f"{', '.join(config.tasks)} in {out}", flush=True)
        trainer.train()
    except (ValueError, FileNotFoundError, FileExistsError, UnknownTaskError) as e:
        print(f"sketchrl adapt: error: {e}", file=sys.stderr)
        return 2
    print(ad.adaptation_summary(out))
    return 0
