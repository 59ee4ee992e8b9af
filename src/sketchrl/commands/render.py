"""``sketchrl render RUN --task T --out x.gif``: a GIF of the trained agent playing a task.

Each frame is the world's ``render_rgb`` picture with a caption strip under it
naming the task, the active subtask symbol and the step.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sketchrl.commands._common import fail, positive_float


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.allow_abbrev = False
    parser.add_argument("run", metavar="RUN", help="a run folder made by sketchrl train")
    parser.add_argument("--task", required=True, help="the task to play")
    parser.add_argument("--out", required=True, metavar="FILE", help="the GIF to write")
    parser.add_argument("--seed", type=int, default=0, help="seed of the episode (default: 0)")
    parser.add_argument("--episodes", type=int, default=1, help="episodes to play one after another (default: 1)")
    parser.add_argument("--fps", type=positive_float, default=4.0, help="frames per second (default: 4)")
    parser.add_argument("--greedy", action="store_true", help="take the most likely action instead of sampling")


def run(args: argparse.Namespace) -> int:
    from sketchrl.commands._common import check_task_names, world_task_names
    from sketchrl.training import runs

    try:
        if args.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
        out = Path(args.out)
        if out.suffix.lower() != ".gif":
            raise ValueError(f"--out must name a .gif file, got {args.out!r}")
        config = runs.read_config(args.run)
        check_task_names([args.task], world_task_names(config.world, config.world_file), config.world)
        if config.trains_options:
            raise ValueError(f"{args.run}: render draws agents that act alone; an option-critic run of "
                             "--oc-variant authors acts through its controller (use sketchrl eval)")
    except (ValueError, FileNotFoundError) as e:
        return fail("render", e)

    from sketchrl.spec import UnknownTaskError
    from sketchrl.training.evaluate import load_run
    from sketchrl.training.render import render_episodes

    try:
        loaded = load_run(args.run)
        info = render_episodes(loaded, args.task, out, args.seed, args.episodes, args.fps, args.greedy)
    except (ValueError, FileNotFoundError, UnknownTaskError, NotImplementedError) as e:
        return fail("render", e)
    print(f"wrote {out}: {info['frames']} frames, {args.episodes} episode(s), "
          f"successes {info['successes']}/{args.episodes}")
    return 0
