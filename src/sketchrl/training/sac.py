"""Soft actor-critic for the continuous agents (``--update sac``): off-policy, from a replay of transitions.

Haarnoja et al. (2018, "Soft Actor-Critic Algorithms and Applications"):
twin Q-networks with target copies moved by Polyak averaging, a reparameterised
tanh-Gaussian actor, and the temperature alpha tuned so the torques' entropy
stays near ``-A`` (A torques). The sketch adds one thing, the STOP head: a
step's action is STOP with probability ``p = sigmoid(stop logit)``, else torques
``u ~ pi(.|s)``. Its soft value, the expectation over that hybrid action, is
(:func:`hybrid_soft_value`)::

    V(s) = p (Q(s, STOP) - alpha_s log p) + (1 - p) (Q(s, u) - alpha log pi(u|s) - alpha_s log(1 - p))

with the STOP head's own fixed temperature ``alpha_s`` (``--sac-stop-alpha``):
the torques' alpha grows as large as their entropy target asks, and the same
weight on the STOP Bernoulli would push P(STOP) towards 1/2 on every step,
ending episodes at random. For fixed Q values, ``-V`` is minimised over p at
``p = sigmoid((Q(s, STOP) - soft Q(s, u)) / alpha_s)`` (tested): STOP where
stopping is worth more, with a margin of ``alpha_s``.

Per transition ``(s, k, a, r, s', k')`` (k: the sketch symbol; after a STOP,
s' = s with the next symbol), the critics regress on
``r + discount (1 - terminal) V_target(s', k')`` (discount gamma, or gamma^2 below), V_target from the target Q's
``min`` and a fresh draw of the current policy at s'. The actor minimises
``alpha log pi(u|s) - min Q(s, u)`` (reparameterised) and ``-V`` in the STOP
logit; alpha minimises ``-log alpha (log pi(u|s) - A)``. Adam at ``--lr`` for
all three.

Transitions: every step the agent chose. A step whose STOP was forced by the
subtask cap is not the agent's choice, so it is folded into the chosen step
before it, a two-step transition (:func:`fold_forced_steps`): reward
``r_t + gamma r_forced``, discount ``gamma^2``, next state the one after the
forced STOP, terminal if that STOP ended the episode. Bootstrapping from the
capped state as if the policy chose there would value standing still until
the cap at ``alive / (1 - gamma)`` when the forced final STOP in fact ends the
episode (a one-segment path's cap pays 0): the learner would prefer standing
to walking. An episode's last transition is terminal, the 600-step
truncation included (a subtask cap ends every episode long before it).
Features are stored raw and normalised with the agent's current statistics
when drawn (``--obs-norm``).

Gradient steps: ``--sac-utd`` per stored transition (fractional credit carries
over), once the replay holds ``--sac-start`` transitions, each on
``--sac-batch`` transitions drawn uniformly with replacement. Everything (Q
networks, targets, optimisers, alpha, the replay, the draw generator, the
credit) is in ``learner.optimizer.state_dict()``, so ``--resume`` continues
exactly.
"""

from __future__ import annotations

import copy
import math
import time
from typing import Any

import numpy as np
import torch
from torch import nn

from sketchrl.agents.base import Agent, ObsBatch
from sketchrl.agents.policy import TanhGaussianStop
from sketchrl.agents.soft_q import TwinSoftQ
from sketchrl.rng import stream_seed
from sketchrl.threads import pin_threads
from sketchrl.training.config import TrainConfig
from sketchrl.training.learner import NonFiniteError
from sketchrl.training.optim import clip_grad_norm
from sketchrl.training.qlearning import Ring, episode_rows
from sketchrl.training.sampler import Batch

#: the stream key of the SAC learner's generator (Q-network init, replay draws, reparameterised noise)
SAC_STREAM = 13
#: alpha's starting value
INITIAL_ALPHA = 0.1


def hybrid_soft_value(stop_logit: torch.Tensor, q_stop: torch.Tensor, soft_control: torch.Tensor,
                      stop_alpha: float) -> torch.Tensor:
    """``p (q_stop - a_s log p) + (1 - p) (soft_control - a_s log(1 - p))``, p = sigmoid(stop_logit).

    ``soft_control`` is ``Q(s, u) - alpha log pi(u|s)`` of a drawn torque vector u;
    all (B,). The soft value of the hybrid STOP-or-torques action.
    """
    p = torch.sigmoid(stop_logit)
    log_p = nn.functional.logsigmoid(stop_logit)
    log_q = nn.functional.logsigmoid(-stop_logit)
    return p * (q_stop - stop_alpha * log_p) + (1 - p) * (soft_control - stop_alpha * log_q)


def fold_forced_steps(lengths: np.ndarray, reward: np.ndarray, forced: np.ndarray, gamma: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The chosen steps of consecutive episodes as transitions, forced STOPs folded in.

    ``lengths`` per episode; ``reward`` and ``forced`` per step. Returns, per
    chosen step (in order): ``(row, next_row, reward, discount, terminal)``;
    ``next_row`` is the row of the next state (any row where terminal). A chosen
    step followed by a forced one takes its reward times gamma, discount gamma^2,
    and the state after it.
    """
    nxt, last, _ = episode_rows(lengths, np.zeros(len(lengths)))
    chosen = np.flatnonzero(~forced)
    step_next = nxt[chosen]
    fold = forced[step_next] & ~last[chosen]
    r = reward[chosen].astype(np.float64)
    r[fold] += gamma * reward[step_next[fold]]
    terminal = last[chosen].copy()
    terminal[fold] = last[step_next[fold]]
    next_row = step_next.copy()
    next_row[fold] = nxt[step_next[fold]]
    discount = np.where(fold, gamma * gamma, gamma)
    return chosen, next_row, r.astype(np.float32), discount.astype(np.float32), terminal


def polyak(target: nn.Module, online: nn.Module, tau: float) -> None:
    """``target <- (1 - tau) target + tau online``, parameter by parameter."""
    with torch.no_grad():
        for t, o in zip(target.parameters(), online.parameters(), strict=True):
            t.mul_(1 - tau).add_(o, alpha=tau)


class _SACState:
    """``learner.optimizer`` of :class:`SACLearner`: all of its state as one dict."""

    def __init__(self, learner: SACLearner):
        self.learner = learner

    def state_dict(self) -> dict[str, Any]:
        s = self.learner
        return {"q": s.q.state_dict(), "q_target": s.q_target.state_dict(), "log_alpha": s.log_alpha.detach().clone(),
                "q_opt": s.q_opt.state_dict(), "actor_opt": s.actor_opt.state_dict(),
                "alpha_opt": s.alpha_opt.state_dict(), "replay": s.replay.state_dict(),
                "generator": s.generator.get_state(), "credit": torch.tensor(s.credit, dtype=torch.float64),
                "steps": torch.tensor(s.steps, dtype=torch.int64)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        s = self.learner
        s.q.load_state_dict(state["q"])
        s.q_target.load_state_dict(state["q_target"])
        with torch.no_grad():
            s.log_alpha.copy_(state["log_alpha"])
        s.q_opt.load_state_dict(state["q_opt"])
        s.actor_opt.load_state_dict(state["actor_opt"])
        s.alpha_opt.load_state_dict(state["alpha_opt"])
        s.replay.load_state_dict(state["replay"])
        s.generator.set_state(state["generator"])
        s.credit = float(state["credit"])
        s.steps = int(state["steps"])


class SACLearner:
    """The soft actor-critic update of a continuous agent (module docstring)."""

    def __init__(self, agent: Agent, config: TrainConfig):
        if agent.action_kind != "continuous" or not isinstance(agent.policy_output, TanhGaussianStop):
            raise ValueError(f"config: --update sac is for continuous worlds (tanh-squashed torques); "
                             f"{config.world!r} is {agent.action_kind}")
        self.agent, self.config = agent, config
        self.head: TanhGaussianStop = agent.policy_output
        info = agent.info
        self.num_controls = self.head.num_controls
        self.generator = torch.Generator().manual_seed(stream_seed(config.seed, SAC_STREAM))
        self.q = TwinSoftQ(info.feature_size, info.num_symbols, info.num_tasks, self.num_controls, self.generator)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.log_alpha = torch.tensor(math.log(INITIAL_ALPHA), requires_grad=True)
        self.target_entropy = -float(self.num_controls)
        # the actor's parameters: the agent's, less its on-policy critic (SAC's critics are the Q-networks)
        critic = {id(p) for p in getattr(agent, "critic", nn.Module()).parameters()}
        self.actor_params = [p for p in agent.parameters() if p.requires_grad and id(p) not in critic]
        self.q_opt = torch.optim.Adam(self.q.parameters(), lr=config.lr)
        self.actor_opt = torch.optim.Adam(self.actor_params, lr=config.lr)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=config.lr)
        self.replay = Ring(config.sac_replay)
        self.credit = 0.0
        self.steps = 0
        self.gamma = float(config.gamma)
        self.optimizer = _SACState(self)
        self.timers = {"learn_forward": 0.0, "learn_backward": 0.0, "learn_step": 0.0}
        self.before_step = None

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    # --- replay ------------------------------------------------------------
    def store(self, batch: Batch) -> int:
        """Add the batch's chosen steps to the replay; returns how many."""
        rows, nxt, reward, discount, terminal = fold_forced_steps(
            batch.episode_length, batch.reward.numpy(), ~batch.actor_mask.numpy(), self.gamma)
        features = batch.obs.dense_features(self.agent.info.feature_size).numpy()
        action = batch.action.numpy()[rows]
        symbol = batch.obs.symbol.numpy().astype(np.int64)
        cols = {"features": features[rows], "next_features": features[nxt],
                "task": batch.obs.task.numpy().astype(np.int64)[rows], "symbol": symbol[rows],
                "next_symbol": symbol[nxt], "control": action[:, :-1].astype(np.float32),
                "stop": action[:, -1].astype(np.float32), "reward": reward, "discount": discount,
                "terminal": terminal}
        self.replay.add({k: np.ascontiguousarray(v) for k, v in cols.items()})
        return len(rows)

    def _obs(self, cols: dict[str, np.ndarray], prefix: str = "") -> ObsBatch:
        return ObsBatch(torch.from_numpy(cols["task"]), torch.from_numpy(cols[prefix + "symbol"]),
                        features=torch.from_numpy(cols[prefix + "features"]))

    # --- the update ----------------------------------------------------------
    def update(self, batch: Batch) -> dict[str, float]:
        if torch.get_num_threads() != self.config.threads:
            pin_threads(self.config.threads)
        t0 = time.perf_counter()
        self.agent.observe(batch.obs)
        added = self.store(batch)
        self.timers["learn_forward"] += time.perf_counter() - t0
        if self.replay.size < self.config.sac_start:
            return {"actor": 0.0, "critic": 0.0, "entropy": 0.0, "grad_norm": 0.0}
        self.credit += self.config.sac_utd * added
        steps = int(self.credit)
        self.credit -= steps
        sums = dict.fromkeys(("actor", "critic", "entropy", "grad_norm"), 0.0)
        for _ in range(steps):
            for k, v in self.gradient_step().items():
                sums[k] += v
        return {k: v / max(steps, 1) for k, v in sums.items()}

    def gradient_step(self) -> dict[str, float]:
        """One critic, actor and temperature step on a batch drawn from the replay."""
        agent, head, clock = self.agent, self.head, time.perf_counter
        t0 = clock()
        pick = torch.randint(self.replay.size, (self.config.sac_batch,), generator=self.generator).numpy()
        cols = self.replay.rows(pick)
        obs, nobs = self._obs(cols), self._obs(cols, "next_")
        task = obs.task
        state = self.q.state_input(agent.features(obs), obs.symbol, task)
        n = len(task)
        stop_action = self.q.action_input(torch.zeros(n, self.num_controls), torch.ones(n))
        alpha, stop_alpha = self.alpha, float(self.config.sac_stop_alpha)
        with torch.no_grad():
            nstate = self.q_target.state_input(agent.features(nobs), nobs.symbol, task)
            nparams = agent.forward_policy(nobs)
            nu, nlogp = head.rsample(nparams, self.generator)
            both = self.q_target.min_q(nstate.repeat(2, 1),
                                       torch.cat([self.q.action_input(nu, torch.zeros(n)), stop_action]))
            nq_u, nq_stop = both[:n], both[n:]
            v_next = hybrid_soft_value(head.split(nparams)[2], nq_stop, nq_u - alpha * nlogp, stop_alpha)
            nonterminal = torch.from_numpy(~cols["terminal"]).to(v_next.dtype)
            target = torch.from_numpy(cols["reward"]) + torch.from_numpy(cols["discount"]) * nonterminal * v_next
        q1, q2 = self.q(state, self.q.action_input(torch.from_numpy(cols["control"]),
                                                   torch.from_numpy(cols["stop"])))
        critic = ((q1 - target) ** 2).mean() + ((q2 - target) ** 2).mean()
        t1 = clock()
        self._descend(self.q_opt, critic, list(self.q.parameters()))
        t2 = clock()

        params = agent.forward_policy(obs)
        u, logp = head.rsample(params, self.generator)
        self.q.requires_grad_(False)
        q_u = self.q.min_q(state, self.q.action_input(u, torch.zeros(n)))
        with torch.no_grad():
            q_stop = self.q.min_q(state, stop_action)
        self.q.requires_grad_(True)
        control_loss = (alpha * logp - q_u).mean()
        stop_loss = -hybrid_soft_value(head.split(params)[2], q_stop, (q_u - alpha * logp).detach(), stop_alpha).mean()
        actor = control_loss + stop_loss
        t3 = clock()
        norm = self._descend(self.actor_opt, actor, self.actor_params)
        alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        self._descend(self.alpha_opt, alpha_loss, [self.log_alpha])
        t4 = clock()
        polyak(self.q_target, self.q, self.config.sac_tau)
        self.steps += 1
        self.timers["learn_forward"] += (t1 - t0) + (t3 - t2)
        self.timers["learn_backward"] += (t2 - t1) + (t4 - t3)
        self.timers["learn_step"] += clock() - t4
        return {"actor": float(actor.detach()), "critic": float(critic.detach()) / 2,
                "entropy": -float(logp.detach().mean()), "grad_norm": norm}

    def _descend(self, optimizer: torch.optim.Optimizer, loss: torch.Tensor, params: list[torch.Tensor]) -> float:
        value = float(loss.detach())
        if not math.isfinite(value):
            raise NonFiniteError(f"the SAC loss is {value} (not finite) at gradient step {self.steps + 1}")
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        norm = clip_grad_norm(params, 0.0)  # SAC does not clip; the norm is reported
        optimizer.step()
        return norm
