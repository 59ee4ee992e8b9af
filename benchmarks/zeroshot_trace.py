"""Where a zero-shot craft task fails: per subtask of its sketch, how the subtask ended and whether it did anything.

For each subtask position of the task's sketch, over sampled episodes run as
``sketchrl zeroshot`` runs them (no learning, sampled actions), count the
subtask's STOPs by how they came (chosen, or forced by the subtask cap) and
whether the inventory changed during the subtask (a `get X` picked something
up, a `use S` made something). A skill that STOPs without changing the
inventory gave up or misread its context; one whose STOP is forced after a
change did its job but did not recognise it. Craft only (it reads the
inventory).

    python benchmarks/zeroshot_trace.py RUN [--task "make bed"] [--episodes 1000] [--seed 12345]
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np
import torch

from sketchrl.training.evaluate import ObsWriter, choose, load_run
from sketchrl.training.sampler import env_seeds


def trace(run: str, task: str, episodes: int, seed: int) -> tuple[list[str], Counter, Counter, dict[int, list[int]]]:
    loaded = load_run(run)
    if loaded.config.world != "craft":
        raise SystemExit(f"{run}: a {loaded.config.world} run; this trace reads the craft inventory")
    env = loaded.make_env(episodes)
    world = env.world
    symbols = list(env.spec.tasks[env.spec.task_index(task)].sketch)
    writer = ObsWriter(env, loaded.config.sparse and loaded.agent.accepts_sparse)
    generator = torch.Generator().manual_seed(seed)
    env.set_task_weights([task])
    env.reset(seed=env_seeds(seed, 0, episodes))
    active = np.ones(episodes, bool)
    start_inventory = world.inventory.copy()
    steps = np.zeros(episodes, np.int64)
    stops: Counter = Counter()
    ends: Counter = Counter()
    lengths: dict[int, list[int]] = {}
    while active.any():
        pointer = env.pointer.copy()
        res = env.step(choose(loaded.agent, writer(), generator, False), active)
        steps[active] += 1
        for i in np.flatnonzero(res.stopped & active):
            k = int(pointer[i])
            changed = bool((world.inventory[i] != start_inventory[i]).any())
            stops[(k, "forced" if res.forced[i] else "chosen", changed)] += 1
            lengths.setdefault(k, []).append(int(steps[i]))
            start_inventory[i] = world.inventory[i]
            steps[i] = 0
        done = active & (res.terminated | res.truncated)
        for i in np.flatnonzero(done):
            ends["completed" if res.completed[i] else "failed"] += 1
        active &= ~done
    return symbols, stops, ends, lengths


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("--task", default="make bed")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=12345)
    a = p.parse_args()
    torch.set_num_threads(1)
    symbols, stops, ends, lengths = trace(a.run, a.task, a.episodes, a.seed)
    print(f"{a.run}: {a.task}, {a.episodes} sampled episodes, seed {a.seed}: completed {ends['completed']}, "
          f"failed {ends['failed']}")
    print("| subtask | chosen STOP, inventory changed | chosen, unchanged | forced, changed | forced, unchanged "
          "| mean steps |")
    print("|---|---|---|---|---|---|")
    for k, name in enumerate(symbols):
        cells = [stops[(k, how, changed)] for how in ("chosen", "forced") for changed in (True, False)]
        mean = np.mean(lengths[k]) if lengths.get(k) else float("nan")
        print(f"| {k + 1}. {name} | " + " | ".join(map(str, cells)) + f" | {mean:.1f} |")
    print(f"reproduce: python benchmarks/zeroshot_trace.py {a.run} --task {a.task!r} --episodes {a.episodes} "
          f"--seed {a.seed}")


if __name__ == "__main__":
    main()
