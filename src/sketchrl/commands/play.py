"""``sketchrl play WORLD``: play a discrete world with the keyboard, in the terminal.

Keys: arrows or w/a/s/d move (UP/LEFT/DOWN/RIGHT), e = USE, q or Enter = STOP
(ends the current subtask), digits pick an action by index, x quits. Keys are
read one at a time from the terminal, or from standard input when it is a pipe
(``printf 'ddwe\\nq' | sketchrl play craft --task "make plank"``), so a game
can be scripted. After each key the picture, the reward and the sketch
progress are printed; a finished episode starts a new one.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Iterator
from typing import TextIO

from sketchrl.worlds.registry import world_entries

#: key -> action name (resolved against the world's own action names)
KEY_ACTIONS = {
    "w": "UP", "s": "DOWN", "a": "LEFT", "d": "RIGHT",
    "\x1b[A": "UP", "\x1b[B": "DOWN", "\x1b[D": "LEFT", "\x1b[C": "RIGHT",
    "e": "USE", "q": "STOP", "\n": "STOP", "\r": "STOP",
}
QUIT = {"x", "\x03", "\x04"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    discrete = ", ".join(e.name for e in world_entries() if e.action_kind == "discrete")
    parser.add_argument("world", help=f"world name ({discrete})")
    parser.add_argument("--task", help="task to play (default: a random task each episode)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode (default 0)")
    parser.add_argument("--world-file", help="a world file to use instead of the built-in one: a path, or the name of a shipped variant (maze: authors, the authors' light-world layout)")
    parser.add_argument("--episodes", type=int, default=0, help="stop after this many episodes (0: no limit)")


def _keys(stream: TextIO) -> Iterator[str]:
    """Keys from ``stream``: single characters, arrow escape sequences kept whole."""
    while True:
        ch = stream.read(1)
        if not ch:
            return
        if ch == "\x1b":
            rest = stream.read(2)
            yield ch + rest
        else:
            yield ch


@contextlib.contextmanager
def _raw_terminal(stream: TextIO):
    """Unbuffered, no-echo key reading while playing in a real terminal."""
    if not stream.isatty():
        yield
        return
    import termios
    import tty

    fd = stream.fileno()
    saved = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        yield
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


def run(args: argparse.Namespace, stdin: TextIO | None = None, stdout: TextIO | None = None) -> int:
    import gymnasium as gym

    import sketchrl  # noqa: F401  (registers the envs)
    from sketchrl.worlds.registry import world_entry

    stdin = stdin or sys.stdin
    out = stdout or sys.stdout
    from sketchrl.commands._common import check_task_names, fail, world_task_names

    try:
        entry = world_entry(args.world)
        if entry.action_kind == "continuous":
            raise ValueError(f"the {args.world} world has continuous actions; play needs a discrete world")
        if args.task:
            check_task_names([args.task], world_task_names(args.world, args.world_file), args.world)
        kwargs = {"world_file": args.world_file} if args.world_file else {}
        env = gym.make(entry.gym_id, task=args.task, render_mode="ansi", **kwargs)
    except (KeyError, ValueError, FileNotFoundError) as e:
        return fail("play", e)
    core = env.unwrapped.core
    names = (*core.world.action_names, "STOP")
    clear = "\x1b[2J\x1b[H" if out.isatty() else ""
    help_line = ("keys: arrows/wasd move, e USE, q/Enter STOP, 0-9 action by index, x quit   actions: "
                 + ", ".join(f"{i}={n}" for i, n in enumerate(names)))

    def show(message: str) -> None:
        out.write(f"{clear}{env.render()}\n{message}\n{help_line}\n")
        out.flush()

    seed = args.seed
    env.reset(seed=seed)
    episodes, total = 0, 0.0
    show("new episode")
    with _raw_terminal(stdin):
        for key in _keys(stdin):
            if key in QUIT:
                break
            if key.isdigit() and int(key) < len(names):
                action = int(key)
            elif KEY_ACTIONS.get(key) in names:
                action = names.index(KEY_ACTIONS[key])
            else:
                continue  # not a key of this world (e.g. a space)
            _, reward, terminated, truncated, info = env.step(action)
            total += reward
            note = " (forced STOP: subtask step cap)" if info.get("forced_stop") else ""
            message = f"action {names[action]}{note}   reward {reward:g}"
            if terminated or truncated:
                episodes += 1
                show(f"{message}\nepisode over ({'truncated' if truncated else 'done'}): "
                     f"reward {reward:g}, {'SOLVED' if reward > 0 else 'not solved'}")
                if args.episodes and episodes >= args.episodes:
                    break
                seed += 1
                env.reset(seed=seed)
                show("new episode")
            else:
                show(message)
    out.write(f"played {episodes} episode(s), total reward {total:g}{os.linesep}")
    return 0
