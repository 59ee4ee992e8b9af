"""``sketchrl eval RUN``: per-task success of a trained agent.

Every evaluation is kept: it is written to ``RUN/eval/<tasks>__ep<N>__seed<S>.json``
(so evaluations of other tasks, episodes or seeds never overwrite each other);
one that covers every task is also ``RUN/eval.json``, the one ``report`` reads.
``--out FILE`` writes exactly that file instead.
"""

from __future__ import annotations

import argparse

from sketchrl.commands._common import check_task_names, fail, positive_int, world_task_names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.allow_abbrev = False
    parser.add_argument("run", metavar="RUN", help="a run folder made by sketchrl train")
    parser.add_argument("--tasks", nargs="+", metavar="TASK", help="tasks to evaluate (default: all)")
    parser.add_argument("--episodes", type=positive_int, default=200, help="episodes per task (default: 200)")
    parser.add_argument("--seed", type=int, default=12345, help="seed of the evaluation episodes (default: 12345)")
    parser.add_argument("--greedy", action="store_true", help="take the most likely action instead of sampling")
    parser.add_argument("--num-envs", type=positive_int, default=200,
                        help="environment copies run together (default: 200)")
    parser.add_argument("--out", metavar="FILE",
                        help="write the result here (default: RUN/eval/<key>.json, and RUN/eval.json "
                             "when every task is evaluated)")


def run(args: argparse.Namespace) -> int:
    from sketchrl.training import runs

    try:
        config = runs.read_config(args.run)
        known = world_task_names(config.world, config.world_file)
        check_task_names(args.tasks, known, config.world)
    except (ValueError, FileNotFoundError) as e:
        return fail("eval", e)

    from sketchrl.spec import UnknownTaskError
    from sketchrl.training.evaluate import evaluate, format_table, load_run

    try:
        if config.trains_options:
            loaded, result = _evaluate_options(config, args)
        else:
            loaded = load_run(args.run)
            result = evaluate(loaded, args.tasks, args.episodes, args.seed, args.greedy, args.num_envs)
            result["checkpoint_episodes"] = int(loaded.state["counters"]["episodes"])
    except (ValueError, FileNotFoundError, UnknownTaskError) as e:
        return fail("eval", e)
    result["covers_all_tasks"] = set(result["tasks"]) == set(known)
    result["world_tasks"] = len(known)
    print(f"{loaded.run_dir}: {config.agent} agent on {config.world}, "
          f"trained {result['checkpoint_episodes']} episodes; {args.episodes} episodes per task"
          f"{' (greedy)' if args.greedy else ''}")
    print(format_table(result))
    key = runs.eval_key(args.tasks, args.episodes, args.seed, args.greedy, known)
    paths = runs.write_eval(loaded.run_dir, result, key=key, out=args.out)
    print("wrote " + " and ".join(str(p) for p in paths))
    return 0


def _evaluate_options(config, args: argparse.Namespace):
    """An authors'-variant option-critic run: its controller (greedy) over its options, on its own tasks."""
    from sketchrl.training import adaptation

    if args.tasks:
        raise ValueError("an option-critic run of --oc-variant authors is evaluated on its own tasks "
                         "(leave out --tasks)")
    trainer = adaptation.options_trainer(config, args.run, resume=True, save=False)
    return trainer.loaded, trainer.evaluate(args.episodes, args.seed)
