"""The sampler's policy forward + draw, and whole sample + update calls, per path, side by side.

One process, the paths interleaved in every repeat (so load bursts hit them
alike); times are this thread's CPU time (``time.thread_time``) and wall time.

* ``forward``: one policy forward + action draw of the N rows of one env step
  (the observations of a real craft/maze sampler after a few rounds of training),
  per ``--sampler-forward`` path;
* ``train``: a few updates per configuration (sample + learner update), from
  the same trained state, reporting CPU-seconds and wall-seconds per 1,000 episodes.
  ``overlap`` runs the trainer's overlapped loop (two threads: its CPU time is
  the process's, over both cores); the CPU time of each thread is reported
  too (main: learner + each round's first batch; sampler: the other batches),
  and ``idle 2-core`` is the larger of the two: what the round would take on
  two idle cores if the threads never waited on each other (for a
  synchronous configuration it is its CPU time; with ``+tN``, N > 1 threads
  of parallel kernels, it is the wall time, meaningful on an idle machine only).
  On a shared machine this, not the wall time, is what can be compared.

    python benchmarks/sampler_speed.py --world craft --rounds 2 --updates 30 --repeats 3
    python benchmarks/sampler_speed.py --configs torch exact fused+fused-learner+overlap
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import threading
import time
from pathlib import Path

import torch

from sketchrl.training.config import SAMPLER_FORWARDS, TrainConfig
from sketchrl.training.trainer import Trainer


def forward_times(trainer: Trainer, calls: int, repeats: int) -> dict[str, tuple[float, float]]:
    """us per call (thread CPU, wall) of each path's forward + draw on the sampler's current step."""
    s, agent = trainer.sampler, trainer.agent
    slot = (s.g - 1) % s.cap
    obs = s.obs.view(slot)
    out = s.act_buf[slot].copy()
    u = torch.rand(s.n, 1, generator=torch.Generator().manual_seed(0))
    paths = {}
    for name in SAMPLER_FORWARDS:
        if name == "torch":
            head = agent.policy_output
            gen = torch.Generator().manual_seed(0)
            t_out = torch.from_numpy(out)

            def call(head=head, gen=gen, t_out=t_out):
                with torch.no_grad():
                    head.sample(agent.forward_policy(obs), gen, out=t_out)
        else:
            fwd = agent.sampler_forward(fused=name == "fused")
            un = u.numpy().reshape(-1)

            def call(fwd=fwd, un=un):
                fwd(obs, un, out)
        for _ in range(20):
            call()
        paths[name] = call
    best = {k: (float("inf"), float("inf")) for k in paths}
    for _ in range(repeats):
        for name, call in paths.items():
            c, w = time.thread_time(), time.perf_counter()
            for _ in range(calls):
                call()
            cpu, wall = (time.thread_time() - c) / calls * 1e6, (time.perf_counter() - w) / calls * 1e6
            best[name] = (min(best[name][0], cpu), min(best[name][1], wall))
    return best


def timed(sample, acc: list[float]):
    """``sample`` adding its thread's CPU time to ``acc[0]`` (main thread) or ``acc[1]`` (another)."""
    def wrapper(*args, **kwargs):
        c = time.thread_time()
        try:
            return sample(*args, **kwargs)
        finally:
            acc[threading.current_thread() is not threading.main_thread()] += time.thread_time() - c
    return wrapper


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--world", default="craft")
    p.add_argument("--agent", default="modular")
    p.add_argument("--rounds", type=int, default=2, help="training rounds before measuring (a non-trivial policy)")
    p.add_argument("--updates", type=int, default=30, help="updates per round (warm-up and measured)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--calls", type=int, default=500, help="forward calls per timing")
    p.add_argument("--configs", nargs="+",
                   default=["exact", "fused", "fused+fused-learner", "fused+overlap", "fused+fused-learner+overlap"],
                   help="FORWARD[+fused-learner][+overlap][+tN]: a --sampler-forward path, optionally with "
                        "--learner fused, --overlap true and --threads N (default 1)")
    p.add_argument("--switch-interval", type=float, default=None,
                   help="sys.setswitchinterval for the whole benchmark (seconds; default: Python's)")
    args = p.parse_args()
    if args.switch_interval is not None:
        sys.setswitchinterval(args.switch_interval)
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}, {args.world} {args.agent}, "
          f"{time.strftime('%Y-%m-%d %H:%M:%S')}")
    tmp = Path(tempfile.mkdtemp())
    base = dict(world=args.world, agent=args.agent, updates_per_round=args.updates, episodes=10**9,
                progress=False, tensorboard=False, threads=1)
    warm = Trainer(TrainConfig(**base), tmp / "warm")
    for _ in range(args.rounds):
        warm._round(None)
    state = warm.state_dict()
    print(f"forward + draw of {warm.sampler.n} rows (best of {args.repeats} x {args.calls} calls), us per call:")
    for name, (cpu, wall) in forward_times(warm, args.calls, args.repeats).items():
        print(f"  {name:>6}  cpu {cpu:8.1f}  wall {wall:8.1f}")
    trainers = {}
    thread_cpu: dict[str, list[float]] = {}
    for name in args.configs:
        fwd, *flags = name.split("+")
        threads = [int(f[1:]) for f in flags if re.fullmatch(r"t[1-9][0-9]*", f)]
        unknown = set(flags) - {"overlap", "fused-learner"} - {f"t{n}" for n in threads}
        if unknown or len(threads) > 1:
            p.error(f"--configs {name}: unknown part(s) {', '.join(sorted(unknown))} "
                    "(known: overlap, fused-learner, tN = N threads, at most one)")
        t = Trainer(TrainConfig(**{**base, "threads": threads[0] if threads else 1}, sampler_forward=fwd,
                                overlap="overlap" in flags,
                                learner="fused" if "fused-learner" in flags else "torch"), tmp / name)
        t._restore(state)
        acc = thread_cpu[name] = [0.0, 0.0]  # CPU of sample() in the main thread, in the sampler thread
        t.sampler.sample = timed(t.sampler.sample, acc)
        t._round(None)  # warm-up of this path (numba, threads)
        trainers[name] = t
    stats = {k: [0, 0.0, 0.0, {}, 0.0, 0.0] for k in trainers}
    for _ in range(args.repeats):
        for name, t in trainers.items():
            t._restore(state)
            acc = thread_cpu[name]
            s0 = acc[1]
            e0, c0, w0, m0 = t.episodes, time.process_time(), time.perf_counter(), time.thread_time()
            row = t._round(None)
            st = stats[name]
            st[0] += t.episodes - e0
            st[1] += time.perf_counter() - w0
            st[2] += time.process_time() - c0
            st[4] += time.thread_time() - m0
            st[5] += acc[1] - s0
            for k, v in row["timing"].items():
                st[3][k] = st[3].get(k, 0.0) + v
    ref = stats[args.configs[0]]
    print(f"training rounds of {args.updates} updates from the same state, {args.repeats} repeats:")
    print(f"{'config':>15} {'episodes':>9} {'wall':>6} {'cpu':>6} {'main':>6} {'sampler':>7} {'idle 2-core':>11} "
          f"{'x':>5}   env  fwd  batch  l_fwd  l_bwd  l_step  (s per 1k episodes; x: idle 2-core vs the first)")
    keys = ("sample_env", "sample_forward", "sample_batch", "learn_forward", "learn_backward", "learn_step")
    def idle_time(name):  # multi-threaded kernels: only the wall time says what two idle cores give
        eps, wall, cpu, _, main_cpu, other_cpu = stats[name]
        if trainers[name].config.threads > 1:
            return wall
        return max(main_cpu, other_cpu) if other_cpu > 0 else cpu

    ref_idle = idle_time(args.configs[0]) / ref[0]
    for name, (eps, wall, cpu, timing, main_cpu, other_cpu) in stats.items():
        k = 1000 / eps
        idle = idle_time(name)
        print(f"{name:>15} {eps:>9} {wall * k:>6.3f} {cpu * k:>6.3f} {main_cpu * k:>6.3f} {other_cpu * k:>7.3f} "
              f"{idle * k:>11.3f} {ref_idle / (idle / eps):>5.2f}   "
              + "  ".join(f"{timing.get(x, 0) * k:.3f}" for x in keys))
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
