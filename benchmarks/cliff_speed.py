"""Cliff env-steps/s: single env, and batched copies on 1 and 2 threads, in one run.

Each configuration steps the sketch env (world physics + rewards + features,
random torques, STOP never chosen, done copies restarted) for ``--seconds``
and prints env steps per second. The ratios within one run are what to read:
the machine is shared and absolute numbers move with its load.

    .venv/bin/python benchmarks/cliff_speed.py [--seconds 5] [--sizes 1 16 64]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from sketchrl.env import make_sketch_env  # noqa: E402


def measure(num_envs: int, threads: int, seconds: float, integrator: str | None = None, seed: int = 0) -> float:
    """Env steps per second of ``num_envs`` copies stepped on ``threads`` threads."""
    env = make_sketch_env("cliff", num_envs, tasks=["path 0", "path 5", "path 10"], num_threads=threads)
    if integrator is not None:
        import mujoco

        for m in env.world.models:
            m.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    env.reset(seed=seed)
    gen = np.random.default_rng(seed)
    feats = np.zeros((num_envs, env.world.feature_size), np.float32)
    stop = np.zeros(num_envs, np.int64)
    controls = gen.uniform(-1, 1, (64, num_envs, 8))
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for k in range(16):
            r = env.step({"control": controls[(steps + k) % 64], "stop": stop})
            env.write_features(feats)
            done = r.terminated | r.truncated
            if done.any():
                env.restart(done)
        steps += 16
    elapsed = time.perf_counter() - start
    env.world.close()
    return steps * num_envs / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64])
    parser.add_argument("--integrators", nargs="*", default=["RK4"],
                        help="also time these integrators (the world file's is Euler) at the largest size, 2 threads")
    args = parser.parse_args()
    rows = []
    for n in args.sizes:
        for threads in ((1,) if n == 1 else (1, 2)):
            sps = measure(n, threads, args.seconds)
            rows.append({"num_envs": n, "threads": threads, "integrator": "world file", "steps_per_s": round(sps)})
            print(json.dumps(rows[-1]), flush=True)
    for integ in args.integrators:
        n = max(args.sizes)
        sps = measure(n, 2, args.seconds, integ)
        rows.append({"num_envs": n, "threads": 2, "integrator": integ, "steps_per_s": round(sps)})
        print(json.dumps(rows[-1]), flush=True)


if __name__ == "__main__":
    main()
