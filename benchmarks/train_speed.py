"""Training throughput of the modular agent on craft for several lockstep widths N.

Runs a few short rounds per N (from the same untrained agent) in one process,
round-robin so that machine load hits every N alike, and prints episodes/s and
the split of the time (sampling: env / forward; learning: forward / backward /
optimiser step).

    python benchmarks/train_speed.py --num-envs 64 128 256 512 --updates 40 --repeats 3
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from sketchrl.training.config import TrainConfig
from sketchrl.training.trainer import Trainer


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--num-envs", type=int, nargs="+", default=[64, 128, 256, 512])
    p.add_argument("--updates", type=int, default=40, help="updates per measured round")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    tmp = Path(tempfile.mkdtemp())
    trainers = {}
    for n in args.num_envs:
        cfg = TrainConfig(num_envs=n, updates_per_round=args.updates, episodes=10**9, progress=False,
                          tensorboard=False, threads=args.threads)
        trainers[n] = Trainer(cfg, tmp / f"n{n}")
        trainers[n]._round(None)  # warm-up (numba, allocations)
    stats: dict[int, list] = {n: [] for n in args.num_envs}
    for _ in range(args.repeats):
        for n, t in trainers.items():
            e0, c0, w0 = t.episodes, time.process_time(), time.perf_counter()
            row = t._round(None)
            stats[n].append((t.episodes - e0, time.perf_counter() - w0, time.process_time() - c0, row["timing"]))
    print(f"{'N':>5} {'episodes/s':>10} {'cpu s/1k ep':>11}  env  fwd  batch  l_fwd  l_bwd  l_step (share of wall)")
    for n, runs in stats.items():
        eps = sum(r[0] for r in runs)
        wall = sum(r[1] for r in runs)
        cpu = sum(r[2] for r in runs)
        keys = ("sample_env", "sample_forward", "sample_batch", "learn_forward", "learn_backward", "learn_step")
        shares = [sum(r[3][k] for r in runs) / wall for k in keys]
        print(f"{n:>5} {eps / wall:>10.0f} {cpu / eps * 1000:>11.2f}  " + "  ".join(f"{s:.2f}" for s in shares))


if __name__ == "__main__":
    main()
