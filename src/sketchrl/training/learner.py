"""The learner: one gradient-based update rule per ``--update``, for every agent.

Both rules read the agent's policy only through its
:class:`~sketchrl.agents.policy.PolicyOutput` (log-probabilities and entropy of
the sampled actions), so they serve discrete and continuous agents alike.

``ac``, the paper's decoupled actor-critic (docs/paper.md section 6). For a
batch of transitions with Monte-Carlo returns R:

* advantage ``A = R - V(s)`` with V detached for the actor;
* actor loss ``-sum log pi(a|s) * A - entropy_coef * sum entropy`` over the
  transitions whose STOP was not forced (``--entropy-actions moves``: the entropy
  of the non-STOP actions only) (forced stops get no gradient, but
  their episode's return already flowed into the earlier steps' R);
* critic loss ``critic_coef * sum (R - V(s))^2`` over all transitions;
* ``--off-policy-correction truncated-is``: the actor's advantage weighted by
  ``min(1, pi(a|s) / mu(a|s))``, mu the probability the sampling policy gave
  the action (the batch's ``behaviour_prob``): transitions whose action the
  policy has since made less likely count less (the streaming sampler's
  carried-over episodes and ``--overlap`` sample from older weights);
* with ``loss_scale="mean"`` the sum is divided by the batch's transitions
  (the authors' code divides its summed gradient by D before clipping);
* RMSProp, the global gradient norm clipped to ``grad_clip`` (the real norm);
  sparse first-layer gradients are applied row-lazily (:mod:`sketchrl.training.optim`).

``--learner fused``: the same ``ac`` loss and gradients from one numba kernel
over each row's own subpolicy (:mod:`sketchrl.agents.ac_gradient`; the modular,
independent and joint agents), then the same clip and optimiser; equal to autograd's
to float32 rounding, so a run drifts from the torch learner's after a few
updates.

``ppo`` (an option beside the paper; continuous agents): GAE(``gae_lambda``)
advantages from the critic (an episode's last step is not bootstrapped, as in
the paper; the advantages are normalised), ``ppo_epochs`` passes of
``ppo_minibatches`` minibatches of the clipped surrogate (ratio clip
``ppo_clip``), the critic regressed on the GAE targets, Adam at ``--lr``. The
minibatch order is drawn from a stream keyed by the run seed and the
optimiser's step count, so a resumed run shuffles as the uninterrupted one would.

Each update runs on ``config.threads`` torch threads (re-set if something changed
them); ``benchmarks/learner_speed.py`` times it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numba as nb
import numpy as np
import torch

from sketchrl.agents.base import Agent
from sketchrl.agents.policy import PolicyOutput
from sketchrl.threads import pin_threads
from sketchrl.training.config import UPDATES, TrainConfig
from sketchrl.training.optim import LazyRMSprop, clip_grad_norm
from sketchrl.training.sampler import Batch

LOSS_KEYS = ("actor", "critic", "entropy")


def make_rmsprop(params: list[torch.Tensor], config: TrainConfig) -> LazyRMSprop:
    """The RMSProp of every ``ac`` / Q-learning update, with the config's settings."""
    return LazyRMSprop(params, lr=config.lr, alpha=config.rmsprop_alpha, eps=config.rmsprop_eps,
                       initial=config.rmsprop_initial, eps_root=config.rmsprop_eps_root)


class NonFiniteError(FloatingPointError):
    """A loss or gradient norm is NaN or infinite; raised before the optimiser step, so no weight changed."""


def actor_critic_losses(head: PolicyOutput, params: torch.Tensor, values: torch.Tensor, action: torch.Tensor,
                        returns: torch.Tensor, actor_mask: torch.Tensor, entropy_actions: str = "all",
                        behaviour_prob: torch.Tensor | None = None,
                        ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(actor, critic, entropy)`` summed over the batch (actor and entropy over ``actor_mask``).

    ``entropy_actions="moves"``: the entropy of the non-STOP actions' softmax
    (:meth:`~sketchrl.agents.policy.CategoricalStop.move_entropy`) instead of the full one.
    ``behaviour_prob``: the sampling policy's probability of each action; the
    actor's advantage is then weighted by ``min(1, pi(a|s) / mu(a|s))`` (detached).
    """
    logp, entropy = head.log_prob_entropy(params, action)
    if entropy_actions == "moves":
        entropy = head.move_entropy(params)  # type: ignore[attr-defined]
    advantage = returns - values.detach()
    if behaviour_prob is not None:
        advantage = advantage * torch.clamp(torch.exp(logp.detach()) / behaviour_prob, max=1.0)
    mask = actor_mask.to(params.dtype)
    actor = -(logp * advantage * mask).sum()
    entropy = (entropy * mask).sum()
    critic = ((returns - values) ** 2).sum()
    return actor, critic, entropy


@nb.njit(cache=True)
def gae(rewards, values, lengths, gamma, lam, advantages):
    """GAE(lambda) of consecutive episodes (``lengths`` each, in time order); no bootstrap at the end."""
    start = 0
    for j in range(lengths.shape[0]):
        end = start + lengths[j]
        acc = 0.0
        for t in range(end - 1, start - 1, -1):
            nxt = values[t + 1] if t + 1 < end else 0.0
            delta = rewards[t] + gamma * nxt - values[t]
            acc = delta + gamma * lam * acc
            advantages[t] = acc
        start = end


def scheduled_lr(config: TrainConfig, transitions: int) -> float:
    """The step size after ``transitions`` env steps: ``--lr`` until ``--lr-decay-start``, then linear to
    ``--lr-final`` at ``--lr-decay-end`` and held there (a constant ``--lr`` when ``--lr-decay-end`` is 0).

    A function of the run's env-step counter alone, so a resumed or forked run gets the same step
    sizes as one that never stopped.
    """
    start, end = config.lr_decay_start, config.lr_decay_end
    if end == 0 or transitions <= start:
        return config.lr
    if transitions >= end:
        return config.lr_final
    return config.lr + (config.lr_final - config.lr) * (transitions - start) / (end - start)


class Learner:
    """Owns the optimiser; :meth:`update` applies the configured rule to a batch."""

    def __init__(self, agent: Agent, config: TrainConfig):
        if config.update not in UPDATES:
            raise ValueError(f"unknown update {config.update!r}; choose from {', '.join(UPDATES)}")
        if config.update == "ppo" and agent.action_kind != "continuous":
            raise ValueError(f"config: --update ppo is for continuous worlds; {config.world!r} is "
                             f"{agent.action_kind} (use --update ac)")
        #: an undecided correction applies to the batches that carry behaviour probabilities
        self._correct_if_recorded = config.off_policy_correction == "auto"
        config = config.resolve(type(agent))  # its auto settings, if the caller left them undecided
        self.agent = agent
        self.head = agent.policy_output
        self.config = config
        self.mode = config.update
        self.params = [p for p in agent.parameters() if p.requires_grad]
        if self.mode == "ppo":
            self.optimizer: torch.optim.Optimizer = torch.optim.Adam(self.params, lr=config.lr)
        else:
            self.optimizer = make_rmsprop(self.params, config)
        if config.entropy_actions != "all" and not hasattr(self.head, "move_entropy"):
            raise ValueError(f"config: --entropy-actions {config.entropy_actions} needs a discrete agent "
                             f"(its policy has a STOP logit to leave out); {config.world!r} is {agent.action_kind}")
        if config.obs_norm and agent.action_kind != "continuous":
            raise ValueError(f"config: --obs-norm is for the continuous agents; {config.world!r} is {agent.action_kind}")
        self.fused = config.learner == "fused"
        if self.fused and not hasattr(agent, "ac_gradients"):
            raise ValueError(f"config: --learner fused has no kernel for agent {agent.name!r} "
                             "(it covers the modular, independent and joint agents; use --learner torch)")
        self.timers = {"learn_forward": 0.0, "learn_backward": 0.0, "learn_step": 0.0}
        #: called right before every optimiser step (the trainer's --overlap waits there for the
        #: sampler thread, which reads the weights the step writes)
        self.before_step: Callable[[], None] | None = None

    def set_progress(self, transitions: int) -> None:
        """Set the optimiser's step size for a run that has taken ``transitions`` env steps (:func:`scheduled_lr`)."""
        lr = scheduled_lr(self.config, transitions)
        for group in self.optimizer.param_groups:
            group["lr"] = lr

    def update(self, batch: Batch) -> dict[str, float]:
        """One update; returns per-transition mean losses and the pre-clip gradient norm."""
        if torch.get_num_threads() != self.config.threads:  # something reset them (see sketchrl.threads)
            pin_threads(self.config.threads)
        self.agent.observe(batch.obs)
        if self.mode == "ppo":
            return self._ppo(batch)
        return self._ac_fused(batch) if self.fused else self._ac(batch)

    def _total(self, actor: Any, critic: Any, entropy: Any) -> Any:
        """``actor - entropy_coef * entropy + critic_coef * critic`` (tensors or floats)."""
        cfg = self.config
        return actor - cfg.entropy_coef * entropy + cfg.critic_coef * critic

    def _step(self, loss: torch.Tensor | float, grads: dict[torch.Tensor, torch.Tensor] | None = None) -> float:
        """Backward (or the given gradients), clip, optimiser step; returns the pre-clip gradient norm."""
        clock = time.perf_counter
        t0 = clock()
        self.optimizer.zero_grad(set_to_none=True)
        value = float(loss.detach()) if isinstance(loss, torch.Tensor) else float(loss)
        if not math.isfinite(value):
            raise NonFiniteError(f"the loss is {value} (not finite) at optimiser step {self._steps() + 1}")
        if grads is None:
            loss.backward()  # type: ignore[union-attr]
        else:
            for p, g in grads.items():
                p.grad = g
        norm = clip_grad_norm(self.params, self.config.grad_clip)
        if not math.isfinite(norm):
            self.optimizer.zero_grad(set_to_none=True)
            raise NonFiniteError(f"the gradient norm is {norm} (not finite) at optimiser step {self._steps() + 1}")
        t1 = clock()
        if self.before_step is not None:
            self.before_step()
        t2 = clock()
        self.optimizer.step()
        self.timers["learn_backward"] += t1 - t0
        self.timers["learn_step"] += clock() - t2
        return norm

    def _steps(self) -> int:
        state = self.optimizer.state.get(self.params[0], {}) if self.params else {}
        return int(state["step"]) if "step" in state else 0

    def _ac(self, batch: Batch) -> dict[str, float]:
        t0 = time.perf_counter()
        params = self.agent.forward_policy(batch.obs)
        values = self.agent.value(batch.obs)
        actor, critic, entropy = actor_critic_losses(self.head, params, values, batch.action, batch.returns,
                                                     batch.actor_mask, self.config.entropy_actions,
                                                     self._behaviour(batch))
        loss = self._total(actor, critic, entropy)
        if self.config.loss_scale == "mean":
            loss = loss / max(batch.num_transitions, 1)
        self.timers["learn_forward"] += time.perf_counter() - t0
        norm = self._step(loss)
        n = max(batch.num_transitions, 1)
        return {"actor": actor.item() / n, "critic": critic.item() / n, "entropy": entropy.item() / n,
                "grad_norm": norm}

    def _behaviour(self, batch: Batch) -> torch.Tensor | None:
        """The batch's behaviour probabilities when the run corrects for them, else None."""
        if self.config.off_policy_correction == "none":
            return None
        if batch.behaviour_prob is None:
            if self._correct_if_recorded:
                return None
            raise ValueError("--off-policy-correction truncated-is needs batches with behaviour probabilities "
                             "(the local streaming sampler records them when its record_behaviour is set)")
        return batch.behaviour_prob

    def _ac_fused(self, batch: Batch) -> dict[str, float]:
        """:meth:`_ac` with the loss and gradients from the agent's kernel (``--learner fused``)."""
        cfg = self.config
        t0 = time.perf_counter()
        n = max(batch.num_transitions, 1)
        scale = 1.0 / n if cfg.loss_scale == "mean" else 1.0
        sums, grads = self.agent.ac_gradients(  # type: ignore[attr-defined]
            batch.obs, batch.action, batch.returns, batch.actor_mask, scale=scale,
            entropy_coef=cfg.entropy_coef, critic_coef=cfg.critic_coef, moves=cfg.entropy_actions == "moves",
            behaviour_prob=self._behaviour(batch))
        loss = scale * self._total(sums["actor"], sums["critic"], sums["entropy"])
        self.timers["learn_forward"] += time.perf_counter() - t0
        norm = self._step(loss, grads)
        return {"actor": sums["actor"] / n, "critic": sums["critic"] / n, "entropy": sums["entropy"] / n,
                "grad_norm": norm}

    def _ppo(self, batch: Batch) -> dict[str, float]:
        cfg, head, clock = self.config, self.head, time.perf_counter
        t0 = clock()
        with torch.no_grad():
            old = head.log_prob(self.agent.forward_policy(batch.obs), batch.action)
            values = self.agent.value(batch.obs).numpy().astype(np.float64)
        adv = np.zeros(batch.num_transitions, np.float64)
        gae(batch.reward.numpy().astype(np.float64), values, batch.episode_length.astype(np.int64),
            float(cfg.gamma), float(cfg.gae_lambda), adv)
        target = torch.from_numpy((adv + values).astype(np.float32))
        mask = batch.actor_mask
        a = torch.from_numpy(adv.astype(np.float32))
        sel = a[mask]
        a = (a - sel.mean()) / (sel.std() + 1e-8) if sel.numel() > 1 else a
        self.timers["learn_forward"] += clock() - t0
        n = batch.num_transitions
        state = self.optimizer.state.get(self.params[0], {})
        steps = int(state["step"]) if "step" in state else 0
        gen = torch.Generator().manual_seed(int(np.random.SeedSequence([int(cfg.seed), 7, steps]).generate_state(1)[0]))
        sums = dict.fromkeys((*LOSS_KEYS, "grad_norm"), 0.0)
        count = 0
        for _ in range(cfg.ppo_epochs):
            order = torch.randperm(n, generator=gen)
            for rows in order.chunk(cfg.ppo_minibatches):
                t1 = clock()
                obs = batch.obs.select(rows)
                params = self.agent.forward_policy(obs)
                m = mask[rows].to(params.dtype)
                denom = m.sum().clamp(min=1.0)
                logp, entropy = head.log_prob_entropy(params, batch.action[rows])
                ratio = torch.exp(logp - old[rows])
                adv_r = a[rows]
                surrogate = torch.minimum(ratio * adv_r, ratio.clamp(1 - cfg.ppo_clip, 1 + cfg.ppo_clip) * adv_r)
                actor = -(surrogate * m).sum() / denom
                ent = (entropy * m).sum() / denom
                critic = ((self.agent.value(obs) - target[rows]) ** 2).mean()
                loss = self._total(actor, critic, ent)
                self.timers["learn_forward"] += clock() - t1
                sums["grad_norm"] += self._step(loss)
                sums["actor"] += actor.item()
                sums["critic"] += critic.item()
                sums["entropy"] += ent.item()
                count += 1
        return {k: v / max(count, 1) for k, v in sums.items()}
