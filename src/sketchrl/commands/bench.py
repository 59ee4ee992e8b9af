"""``sketchrl bench WORLD``: env-steps/s of a batched world with features, through ``gymnasium.make_vec``.

Each measurement builds ``gymnasium.make_vec(id, num_envs=N, copy=False)``,
pre-generates random valid actions (STOP included), warms up (compiles), then
steps for about ``--seconds`` and reports N * steps / elapsed. Run from a
checkout, ``sketchrl bench craft`` also times the plain per-environment
Python/NumPy reference in ``benchmarks/reference_craft.py`` and prints the
ratio. ``sketchrl bench cliff`` times the cliff world's steppers side by side
(``mujoco.rollout`` and the per-copy ``mj_step`` loop) against the bare
physics of the same placed ants (:func:`run_cliff`).
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib.util
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from sketchrl.training.config import finite_float
from sketchrl.worlds.registry import world_names

REFERENCE = Path("benchmarks") / "reference_craft.py"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("world", nargs="?", default="craft",
                        help=f"world: {', '.join(world_names())} (default craft)")
    parser.add_argument("--num-envs", type=int, nargs="+", default=None, metavar="N",
                        help="batch sizes to time (default 1 100 2000; cliff: 1 16 64 256)")
    parser.add_argument("--seconds", type=finite_float, default=3.0, help="time per measurement (default 3)")
    parser.add_argument("--reference-envs", type=int, default=100,
                        help="envs of the Python reference (craft, from a checkout; 0 = skip; default 100)")
    parser.add_argument("--actions", choices=("random", "moves"), default="random",
                        help="random: uniform over all actions (STOP and USE included); moves: only the "
                             "four moves (the features change on most steps; no episode ends but by the caps)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=None,
                        help="cliff: stepping threads (default all cores)")
    parser.add_argument("--reps", type=int, default=3,
                        help="cliff: interleaved repetitions of every measurement, the median is printed (default 3)")


def measure(world: str, num_envs: int, seconds: float = 3.0, seed: int = 0,
            actions: str = "random") -> tuple[float, float]:
    """Env-steps per second of ``gymnasium.make_vec`` for ``world`` with ``num_envs`` copies.

    Returns ``(per wall-clock second, per CPU second of this process)``; the
    second is what the machine would give this process alone, one core busy
    (it counts every thread's CPU time, so with 2 threads it is per 2 cores busy).
    """
    import gymnasium as gym

    import sketchrl  # noqa: F401  (registers the envs)
    from sketchrl.worlds.registry import world_entry

    env = gym.make_vec(world_entry(world).gym_id, num_envs=num_envs, copy=False)
    env.reset(seed=seed)
    space = env.single_action_space
    rng = np.random.default_rng(seed)
    if isinstance(space, gym.spaces.Discrete):
        high = 4 if actions == "moves" else space.n
        ints = rng.integers(0, high, size=(256, num_envs))
        table = [ints[k] for k in range(256)]
    else:  # continuous control + stop flag (cliff): uniform controls, STOP with probability 1/50
        control = space["control"]
        table = [{"control": rng.uniform(control.low, control.high, (num_envs, *control.shape)).astype(control.dtype),
                  "stop": (rng.random(num_envs) < (0.0 if actions == "moves" else 0.02)).astype(np.int64)}
                 for _ in range(256)]
    for k in range(20):  # compile and warm caches
        env.step(table[k])
    steps, start, cpu_start = 0, time.perf_counter(), time.process_time()
    deadline = start + seconds
    while True:
        for k in range(32):
            env.step(table[(steps + k) % 256])
        steps += 32
        now = time.perf_counter()
        if now >= deadline:
            break
    cpu = time.process_time() - cpu_start
    env.close()
    return num_envs * steps / (now - start), num_envs * steps / cpu


def measure_reference(num_envs: int, seconds: float = 3.0, seed: int = 0,
                      path: Path = REFERENCE) -> tuple[float, float]:
    """Env-steps per wall-clock and per CPU second of the Python reference (``benchmarks/reference_craft.py``)."""
    spec = importlib.util.spec_from_file_location("reference_craft", path)
    if spec is None or spec.loader is None:
        raise FileNotFoundError(f"no reference implementation at {path}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    envs = [module.ReferenceCraftEnv(seed + i) for i in range(num_envs)]
    actions = np.random.default_rng(seed).integers(0, 6, size=(256, num_envs)).tolist()
    steps, start, cpu_start = 0, time.perf_counter(), time.process_time()
    while True:
        row = actions[steps % 256]
        for env, a in zip(envs, row, strict=True):
            env.step(a)
        steps += 1
        now = time.perf_counter()
        if now - start >= seconds:
            break
    return num_envs * steps / (now - start), num_envs * steps / (time.process_time() - cpu_start)


def machine() -> str:
    from sketchrl.training.machine import describe

    return describe()


def run(args: argparse.Namespace) -> int:
    import numba

    from sketchrl.commands._common import fail
    from sketchrl.worlds.registry import world_entry

    try:
        world_entry(args.world)
        if args.seconds <= 0 or any(n < 1 for n in args.num_envs or ()):
            raise ValueError("--seconds must be > 0 and every --num-envs >= 1")
    except ValueError as e:
        return fail("bench", e)
    if args.world == "cliff":
        return run_cliff(args)
    if args.num_envs is None:
        args.num_envs = [1, 100, 2000]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{args.world}: env-steps/s with float32 features, gymnasium.make_vec(copy=False), {args.actions} actions;"
          f" {machine()}, numba threads {numba.get_num_threads()}, load average {load:.1f}, {dt.date.today()}")
    print(f"{'num_envs':>10} {'steps/s':>14} {'per CPU-s':>14}")
    results = {}
    for n in args.num_envs:
        results[n] = measure(args.world, n, args.seconds, args.seed, args.actions)
        print(f"{n:>10} {results[n][0]:>14,.0f} {results[n][1]:>14,.0f}", flush=True)
    if args.world == "craft" and args.reference_envs and REFERENCE.exists():
        ref, ref_cpu = measure_reference(args.reference_envs, args.seconds, args.seed)
        best = max(results, key=lambda n: results[n][0])
        print(f"{'reference':>10} {ref:>14,.0f} {ref_cpu:>14,.0f}   "
              f"(plain Python/NumPy per env, {args.reference_envs} envs, random actions)")
        print(f"ratio ours (N={best}) / reference: {results[best][0] / ref:,.0f}x wall, "
              f"{results[best][1] / ref_cpu:,.0f}x per CPU-s")
    return 0


# --- cliff ----------------------------------------------------------------------
CLIFF_TASKS = ("path 0", "path 5", "path 10", "path 17")
CLIFF_SEGMENT = 40  # env steps per timed segment; every segment starts from the same reset


def _cliff_env(num_envs: int, threads: int, stepper: str, seed: int) -> Any:
    from sketchrl.env import make_sketch_env

    env = make_sketch_env("cliff", num_envs, tasks=list(CLIFF_TASKS), num_threads=threads, stepper=stepper)
    env.reset(seed=seed)
    return env


def cliff_env_rate(num_envs: int, threads: int, stepper: str, seconds: float, seed: int = 0) -> tuple[float, float]:
    """Env-steps/s (wall, per CPU-s) of the cliff sketch env: physics, rewards, features, restarts.

    Random torques U(-1, 1), STOP never chosen, the features written every
    step, finished copies restarted. Time is measured over segments of
    ``CLIFF_SEGMENT`` steps, each from the same reset (not timed), so every
    measurement sees the same mix of standing and fallen ants.
    """
    env = _cliff_env(num_envs, threads, stepper, seed)
    controls = np.random.default_rng(seed).uniform(-1, 1, (CLIFF_SEGMENT, num_envs, 8))
    stop = np.zeros(num_envs, np.int64)
    feats = np.zeros((num_envs, env.world.feature_size), np.float32)
    for k in range(3):  # compile and warm caches
        env.step({"control": controls[k], "stop": stop})
        env.write_features(feats)
    wall = cpu = 0.0
    steps = 0
    while wall < seconds:
        env.reset(seed=seed)
        t0, c0 = time.perf_counter(), time.process_time()
        for k in range(CLIFF_SEGMENT):
            r = env.step({"control": controls[k], "stop": stop})
            env.write_features(feats)
            done = r.terminated | r.truncated
            if done.any():
                env.restart(done)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        steps += CLIFF_SEGMENT
    env.world.close()
    return num_envs * steps / wall, num_envs * steps / cpu


def cliff_physics_rate(num_envs: int, threads: int, seconds: float, seed: int = 0) -> tuple[float, float]:
    """Env-steps/s (wall, per CPU-s) of bare ``mj_step(m, d, frame_skip)`` over the same placed ants.

    The limit of any stepper: the world's per-copy models and data after the
    same reset as :func:`cliff_env_rate`, the same torques, no rewards,
    features or restarts; the copies split over ``threads`` Python threads
    (``mj_step`` releases the GIL).
    """
    import mujoco

    env = _cliff_env(num_envs, threads, "mj_step", seed)
    w = env.world
    skip = w.settings.frame_skip
    controls = np.random.default_rng(seed).uniform(-1, 1, (CLIFF_SEGMENT, num_envs, 8))
    start = [np.empty(w.nstate) for _ in range(num_envs)]
    for i in range(num_envs):
        mujoco.mj_getState(w.models[i], w.datas[i], start[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    chunks = np.array_split(np.arange(num_envs), threads)

    def segment(rows: np.ndarray) -> None:
        for k in range(CLIFF_SEGMENT):
            u = controls[k]
            for i in rows:
                d = w.datas[i]
                d.ctrl[:] = u[i]
                mujoco.mj_step(w.models[i], d, skip)

    from concurrent.futures import ThreadPoolExecutor

    wall = cpu = 0.0
    steps = 0
    with ThreadPoolExecutor(threads) as pool:
        while wall < seconds:
            for i in range(num_envs):
                mujoco.mj_setState(w.models[i], w.datas[i], start[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
                mujoco.mj_forward(w.models[i], w.datas[i])
            t0, c0 = time.perf_counter(), time.process_time()
            if threads == 1:
                segment(chunks[0])
            else:
                list(pool.map(segment, chunks))
            wall += time.perf_counter() - t0
            cpu += time.process_time() - c0
            steps += CLIFF_SEGMENT
    w.close()
    return num_envs * steps / wall, num_envs * steps / cpu


def cliff_rollout_physics_rate(num_envs: int, threads: int, seconds: float, seed: int = 0) -> tuple[float, float]:
    """Env-steps/s (wall, per CPU-s) of bare ``mujoco.rollout`` calls, one per env step, over the same ants.

    As :func:`cliff_physics_rate` but the physics stepped by one
    ``rollout.Rollout(nthread=threads)`` call per env step (``frame_skip``
    substeps, the last substep's state fed back): the C++ loop without any
    Python per copy, so a tighter limit for the rollout stepper.
    """
    import mujoco
    from mujoco import rollout

    env = _cliff_env(num_envs, threads, "rollout", seed)
    w = env.world
    skip = w.settings.frame_skip
    controls = np.random.default_rng(seed).uniform(-1, 1, (CLIFF_SEGMENT, num_envs, 8))
    ctrl = np.ascontiguousarray(np.repeat(controls[:, :, None, :], skip, axis=2))
    start = w.state.copy()
    state = np.empty_like(start)
    out = np.empty((num_envs, skip, w.nstate))
    warm = np.zeros((num_envs, w.nv))
    sens = np.empty((num_envs, skip, 0))
    n_threads = threads if threads > 1 else 0
    scratch = [mujoco.MjData(w.models[0]) for _ in range(max(n_threads, 1))]
    wall = cpu = 0.0
    steps = 0
    with rollout.Rollout(nthread=n_threads) as ro:
        while wall < seconds:
            state[:] = start
            t0, c0 = time.perf_counter(), time.process_time()
            for k in range(CLIFF_SEGMENT):
                ro.rollout(w.models, scratch, state, ctrl[k], skip_checks=True, nstep=skip,
                           initial_warmstart=warm, state=out, sensordata=sens,
                           control_spec=mujoco.mjtState.mjSTATE_CTRL.value)
                state[:] = out[:, -1]
            wall += time.perf_counter() - t0
            cpu += time.process_time() - c0
            steps += CLIFF_SEGMENT
    w.close()
    return num_envs * steps / wall, num_envs * steps / cpu


def run_cliff(args: argparse.Namespace) -> int:
    """``sketchrl bench cliff``: both steppers and the bare physics, interleaved, in one run."""
    sizes = args.num_envs or [1, 16, 64, 256]
    threads = args.threads or (os.cpu_count() or 1)
    reps = max(1, args.reps)
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"cliff: env-steps/s (physics + rewards + float32 features + restarts, random torques, no STOP), "
          f"{threads} stepping threads, median of {reps} interleaved reps of ~{args.seconds:g} s; {machine()}; "
          f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} at the start, {dt.date.today()}")
    cols = ("rollout", "mj_step", "physics", "phys_ro")
    print(f"{'num_envs':>8} | {'rollout':>9} {'mj_step':>9} {'physics':>9} | {'rollout/phys':>12} "
          f"{'mj_step/phys':>12} | per CPU-s: {'rollout':>9} {'mj_step':>9} {'physics':>9} {'ratio':>6} | "
          f"{'phys_ro':>9} {'rollout/phys_ro':>15}")
    for n in sizes:
        t = 1 if n == 1 else threads
        samples: dict[str, list[tuple[float, float]]] = {c: [] for c in cols}
        for _ in range(reps):
            samples["rollout"].append(cliff_env_rate(n, t, "rollout", args.seconds, args.seed))
            samples["mj_step"].append(cliff_env_rate(n, t, "mj_step", args.seconds, args.seed))
            samples["physics"].append(cliff_physics_rate(n, t, args.seconds, args.seed))
            samples["phys_ro"].append(cliff_rollout_physics_rate(n, t, args.seconds, args.seed))
        wall = {c: float(np.median([x[0] for x in samples[c]])) for c in cols}
        cpu = {c: float(np.median([x[1] for x in samples[c]])) for c in cols}
        print(f"{n:>8} | {wall['rollout']:>9,.0f} {wall['mj_step']:>9,.0f} {wall['physics']:>9,.0f} | "
              f"{wall['rollout'] / wall['physics']:>12.2f} {wall['mj_step'] / wall['physics']:>12.2f} | "
              f"{'':>10} {cpu['rollout']:>9,.0f} {cpu['mj_step']:>9,.0f} {cpu['physics']:>9,.0f} "
              f"{cpu['rollout'] / cpu['physics']:>6.2f} | {wall['phys_ro']:>9,.0f} "
              f"{wall['rollout'] / wall['phys_ro']:>15.2f}", flush=True)
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"physics = bare mj_step(m, d, frame_skip) over the same placed ants on {threads} threads (the limit); "
          f"phys_ro = bare mujoco.rollout calls over them (no Python per copy); columns up to 'ratio' per CPU-s: "
          f"steps per second of this process's CPU time; load average {load[0]:.1f} at the end "
          f"(a shared machine: read the ratios, measured side by side)")
    return 0
