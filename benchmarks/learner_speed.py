"""Speed of the actor-critic update (craft, modular agent): the implementation before the fused kernels vs now.

Builds the craft modular agent of a default ``sketchrl train --world craft
--agent modular`` run, samples a few realistic batches with the lockstep sampler
(an untrained agent on every task, ~2000-4000 transitions each), and times the
learner's update -- forward (agent + losses), backward (+ gradient clip) and
optimiser step -- for three variants, round-robin in one process so that machine
load hits all alike:

* ``old``: the code before this benchmark (a verbatim copy: torch-op
  LazyRMSprop step and clip, sparse kernels taking one slot per pass, one set
  for every width), on the torch threads the trainer left it: numba's OpenMP
  start-up during the first sampling resets torch to the core count;
* ``old-1thread``: the same code on ``--threads`` threads (the kernels' gain alone);
* ``new``: :class:`sketchrl.training.learner.ActorCriticLearner` as it is (it
  re-sets ``config.threads``).

Each variant updates its own copy of the same agent on the same batches. Wall
times (what training pays) and this thread's CPU time (less affected by other
jobs on the machine) are printed per update, with the ratios old / new. A first
check runs ``old-1thread`` and ``new`` through the batches from the same state
and prints the largest parameter difference (float32 rounding: 0 to ~1e-8).

    python benchmarks/learner_speed.py --updates 20 --repeats 3
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import dataclasses
import sys
import time

import numba as nb
import numpy as np
import torch

import sketchrl.agents.critic as critic_module
import sketchrl.agents.modular as modular_module
import sketchrl.training.learner as learner_module
from sketchrl.agents import sparse
from sketchrl.training.config import TrainConfig
from sketchrl.training.learner import ActorCriticLearner
from sketchrl.training.sampler import LockstepSampler
from sketchrl.training.trainer import agent_class_for, build_agent_for, build_env

# --- the code path before the fused kernels (verbatim, for the comparison) ----------------------------


def old_clip_grad_norm(params: list[torch.Tensor], max_norm: float) -> float:
    total = torch.zeros((), dtype=torch.float64)
    grads = []
    for p in params:
        g = p.grad
        if g is None:
            continue
        vals = g._values() if g.is_sparse else g
        grads.append(vals)
        total += vals.double().square().sum()
    norm = float(total.sqrt())
    if max_norm > 0 and norm > max_norm:
        coef = max_norm / (norm + 1e-6)
        for vals in grads:
            vals.mul_(coef)
    return norm


class OldLazyRMSprop(torch.optim.Optimizer):
    def __init__(self, params, lr: float = 1e-3, alpha: float = 0.99, eps: float = 1e-8, initial: float = 0.0):
        super().__init__(params, {"lr": lr, "alpha": alpha, "eps": eps, "initial": initial})

    @torch.no_grad()
    def step(self, closure=None):  # type: ignore[override]
        for group in self.param_groups:
            lr, alpha, eps = group["lr"], group["alpha"], group["eps"]
            for p in group["params"]:
                g = p.grad
                if g is None:
                    continue
                state = self.state[p]
                if not state:
                    state["step"] = torch.tensor(0.0)
                    state["square_avg"] = torch.full_like(p, group["initial"])
                    state["last_step"] = torch.zeros(p.shape[0] if p.dim() else 1, dtype=torch.int64)
                state["step"] += 1
                t = int(state["step"])
                v = state["square_avg"]
                if g.is_sparse:
                    rows = g._indices()[0]
                    vals = g._values()
                    k = (t - state["last_step"][rows]).to(v.dtype)
                    decay = torch.pow(torch.tensor(alpha, dtype=v.dtype), k).view(-1, *([1] * (v.dim() - 1)))
                    v_rows = v[rows].mul_(decay).addcmul_(vals, vals, value=1 - alpha)
                    v[rows] = v_rows
                    p[rows] -= lr * vals / (v_rows.sqrt() + eps)
                    state["last_step"][rows] = t
                else:
                    if p.dim():
                        k = (t - state["last_step"]).to(v.dtype)
                        if bool((k > 1).any()):
                            v.mul_(torch.pow(torch.tensor(alpha, dtype=v.dtype), k - 1).view(-1, *([1] * (v.dim() - 1))))
                        state["last_step"].fill_(t)
                    v.mul_(alpha).addcmul_(g, g, value=1 - alpha)
                    p.addcdiv_(g, v.sqrt().add_(eps), value=-lr)
        return None


@nb.njit(cache=True)
def _old_forward(indices, values, counts, offset, weight, out):
    hidden = out.shape[1]
    for b in range(out.shape[0]):
        row = out[b]
        row[:] = 0.0
        base = offset[b]
        for k in range(counts[b]):
            v = values[b, k]
            w = weight[base + indices[b, k]]
            for h in range(hidden):
                row[h] += v * w[h]


@nb.njit(cache=True)
def _old_backward_rows(indices, values, counts, offset, position, grad_out, grad_rows):
    hidden = grad_out.shape[1]
    for b in range(grad_out.shape[0]):
        g = grad_out[b]
        base = offset[b]
        for k in range(counts[b]):
            v = values[b, k]
            gw = grad_rows[position[base + indices[b, k]]]
            for h in range(hidden):
                gw[h] += v * g[h]


class _OldSparseLinear(torch.autograd.Function):
    """One slot per pass for every width (now: four slots per pass; one output column has its own kernels)."""

    @staticmethod
    def forward(ctx, weight, indices, values, counts, offset, sparse_grad):  # type: ignore[override]
        out = torch.empty(indices.shape[0], weight.shape[1], dtype=weight.dtype)
        _old_forward(indices.numpy(), values.numpy(), counts.numpy(), offset.numpy(),
                     weight.detach().numpy(), out.numpy())
        ctx.save_for_backward(indices, values, counts, offset)
        ctx.weight_shape = weight.shape
        ctx.sparse_grad = sparse_grad
        return out

    @staticmethod
    def backward(ctx, grad_out):  # type: ignore[override]
        indices, values, counts, offset = ctx.saved_tensors
        args = indices.numpy(), values.numpy(), counts.numpy(), offset.numpy()
        g = grad_out.contiguous().numpy()
        if not ctx.sparse_grad:
            grad_weight = torch.zeros(ctx.weight_shape, dtype=grad_out.dtype)
            sparse._backward(*args, g, grad_weight.numpy())
            return grad_weight, None, None, None, None, None
        position = np.zeros(ctx.weight_shape[0], np.int64)
        rows = sparse._touched_rows(args[0], args[2], args[3], ctx.weight_shape[0], position)
        grad_rows = torch.zeros(len(rows), ctx.weight_shape[1], dtype=grad_out.dtype)
        _old_backward_rows(*args, position, g, grad_rows.numpy())
        grad_weight = torch.sparse_coo_tensor(torch.from_numpy(rows)[None], grad_rows, ctx.weight_shape,
                                              is_coalesced=True, check_invariants=False)
        return grad_weight, None, None, None, None, None


def old_sparse_linear(weight, indices, values, counts, offset, sparse_grad=False):
    if counts is None:
        counts = torch.full((indices.shape[0],), indices.shape[1], dtype=torch.int32)
    return _OldSparseLinear.apply(weight, indices.contiguous(), values.contiguous(),
                                  counts.contiguous(), offset.contiguous(), sparse_grad)


@contextlib.contextmanager
def old_kernels():
    """Inside this block the agent modules call the old ``sparse_linear`` and the learner the old clip."""
    saved = [(m, name, getattr(m, name)) for m, name, _ in OLD_CODE if hasattr(m, name)]
    for m, name, old in OLD_CODE:
        setattr(m, name, old)
    try:
        yield
    finally:
        for m, name, f in saved:
            setattr(m, name, f)


OLD_CODE = ((modular_module, "sparse_linear", old_sparse_linear),
            (critic_module, "sparse_linear", old_sparse_linear),
            (learner_module, "clip_grad_norm", old_clip_grad_norm))


class OldLearner(ActorCriticLearner):
    """The learner's update with the old optimiser, clip and kernels (on ``config.threads``, as it re-pins)."""

    def __init__(self, agent, config):
        super().__init__(agent, config)
        self.optimizer = OldLazyRMSprop(self.params, lr=config.lr, alpha=config.rmsprop_alpha,
                                        eps=config.rmsprop_eps, initial=config.rmsprop_initial)

    def update(self, batch):
        with old_kernels():
            return super().update(batch)


# --- the benchmark ------------------------------------------------------------------------------------


def sample_batches(cfg: TrainConfig, count: int):
    cls = agent_class_for(cfg)
    env = build_env(cfg, cfg.num_envs, cls)
    agent = build_agent_for(cfg, env)
    sampler = LockstepSampler(env, torch.Generator().manual_seed(cfg.seed), cfg.gamma, cfg.batch_transitions,
                              sparse=cfg.sparse and cls.accepts_sparse)
    tasks = list(env.spec.task_names)
    sampler.set_task_weights(tasks, [1.0] * len(tasks))
    sampler.restart(cfg.seed, key=1)
    batches = [sampler.sample(agent, cfg.batch_transitions) for _ in range(count)]
    return agent, batches


def max_param_diff(a: ActorCriticLearner, b: ActorCriticLearner) -> float:
    return max(float((x.detach() - y.detach()).abs().max()) for x, y in zip(a.params, b.params, strict=True))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--updates", type=int, default=20, help="updates per variant per repeat")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--batches", type=int, default=8, help="distinct sampled batches (cycled)")
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--threads", type=int, default=1, help="the config's torch threads")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--skip-old", action="store_true", help="leave out the old variant on the trainer's threads")
    args = p.parse_args()
    cfg = TrainConfig(world="craft", agent="modular", num_envs=args.num_envs, threads=args.threads,
                      seed=args.seed, progress=False, tensorboard=False).validate()
    torch.set_num_threads(cfg.threads)
    agent, batches = sample_batches(cfg, args.batches)
    trainer_threads = torch.get_num_threads()  # what sampling (numba's start-up) left
    sizes = [b.num_transitions for b in batches]
    print(f"craft modular, {len(batches)} batches of {min(sizes)}-{max(sizes)} transitions "
          f"(mean {np.mean(sizes):.0f}); torch threads after sampling: {trainer_threads}, config: {cfg.threads}")

    # numbers: the same updates from the same state
    check_old = OldLearner(copy.deepcopy(agent), cfg)
    check_new = ActorCriticLearner(copy.deepcopy(agent), cfg)
    for i, b in enumerate(batches):
        lo, ln = check_old.update(b), check_new.update(b)
        if i in (0, len(batches) - 1):
            print(f"check, update {i + 1}: grad norm old {lo['grad_norm']:.9g} new {ln['grad_norm']:.9g}; "
                  f"max |param old - new| {max_param_diff(check_old, check_new):.3g}")

    variants: dict[str, ActorCriticLearner] = {}
    if not args.skip_old:
        # as the trainer had it: on the threads numba's start-up left
        variants[f"old ({trainer_threads} thr)"] = OldLearner(copy.deepcopy(agent),
                                                               dataclasses.replace(cfg, threads=trainer_threads))
    variants[f"old-{cfg.threads}thread"] = OldLearner(copy.deepcopy(agent), cfg)
    variants["new"] = ActorCriticLearner(copy.deepcopy(agent), cfg)
    keys = ("learn_forward", "learn_backward", "learn_step")
    totals = {name: dict.fromkeys((*keys, "cpu", "n"), 0.0) for name in variants}
    for learner in variants.values():  # warm-up: numba, first optimiser state, allocator
        for b in batches[:2]:
            learner.update(b)
    step = 0
    for _ in range(args.repeats):
        for name, learner in variants.items():
            for k in keys:
                learner.timers[k] = 0.0
            c0 = time.thread_time()
            for i in range(args.updates):
                learner.update(batches[(step + i) % len(batches)])
            tot = totals[name]
            tot["cpu"] += time.thread_time() - c0
            tot["n"] += args.updates
            for k in keys:
                tot[k] += learner.timers[k]
        step += args.updates
    torch.set_num_threads(cfg.threads)

    def ms(name: str, k: str) -> float:
        return totals[name][k] / totals[name]["n"] * 1e3

    print(f"\nms per update ({args.repeats} x {args.updates} updates each, wall unless marked cpu):")
    print(f"{'variant':>16} {'forward':>8} {'backward':>9} {'step':>7} {'total':>7} {'cpu':>7}")
    for name in variants:
        parts = [ms(name, k) for k in keys]
        print(f"{name:>16} {parts[0]:8.2f} {parts[1]:9.2f} {parts[2]:7.2f} {sum(parts):7.2f} {ms(name, 'cpu'):7.2f}")
    print("\nspeed-up (old / new):")
    for name in variants:
        if name == "new":
            continue
        ratios = [ms(name, k) / max(ms("new", k), 1e-9) for k in keys]
        total = sum(ms(name, k) for k in keys) / max(sum(ms("new", k) for k in keys), 1e-9)
        print(f"{name:>16}  forward {ratios[0]:.2f}x  backward {ratios[1]:.2f}x  step {ratios[2]:.2f}x  "
              f"total {total:.2f}x  cpu {ms(name, 'cpu') / max(ms('new', 'cpu'), 1e-9):.2f}x")
    print("\nreproduce: NUMBA_CACHE_DIR=.numba_cache .venv/bin/python " + " ".join(sys.argv))


if __name__ == "__main__":
    main()
