"""Learners of the agents that do not fit the on-policy :class:`~sketchrl.training.learner.Learner`.

:func:`make_learner` is what the trainer calls: an agent whose class names an
``update_rule`` (a :class:`~sketchrl.agents.stateful.StatefulAgent`) gets the
learner :data:`LEARNERS` lists for it, every other agent the on-policy
``Learner``. Each learner here has the on-policy learner's interface:
``update(batch) -> {"actor", "critic", "entropy", "grad_norm"}``, ``timers``,
and ``optimizer`` whose ``state_dict()`` holds *all* its state (optimisers,
target network, replay, counters), so the trainer checkpoints it unchanged and
``--resume`` continues exactly.

Both read ``Batch.record``, the per-step decisions the agent filed (see the
agents' docstrings), and use :mod:`sketchrl.training.qlearning` for the replay,
target network and exploration schedule. Per update (one sampler batch of
>= 2000 transitions): add the batch to the replay, apply the agent's own
on-policy step if it has one, then one Q-learning step of a 2000-transition
replay batch; the target syncs after every 100 calls and epsilon follows the
authors' schedule in calls. Discounts are per step (``--gamma``); see
docs/baselines-options.md for why and for the other open choices.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from sketchrl.agents.base import Agent
from sketchrl.agents.option_critic import OptionCriticAgent
from sketchrl.agents.policy import CategoricalStop
from sketchrl.agents.q_automaton import QAutomatonAgent
from sketchrl.rng import stream_seed
from sketchrl.threads import pin_threads
from sketchrl.training.config import TrainConfig
from sketchrl.training.learner import make_rmsprop
from sketchrl.training.optim import clip_grad_norm
from sketchrl.training.qlearning import (
    QLearning,
    QSettings,
    episode_rows,
    obs_columns,
    obs_from_columns,
    q_target,
)
from sketchrl.training.sampler import Batch

#: the stream key of the replay's sampling generator (with the run seed)
REPLAY_STREAM = 11


class _State:
    """``learner.optimizer`` of an off-policy learner: the named parts' state as one dict."""

    def __init__(self, parts: dict[str, Any]):
        self.parts = parts

    def state_dict(self) -> dict[str, Any]:
        return {k: v.state_dict() for k, v in self.parts.items()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for k, v in self.parts.items():
            v.load_state_dict(state[k])


class _OffPolicyLearner:
    def __init__(self, agent: Agent, config: TrainConfig, q_module: torch.nn.Module):
        self.agent = agent
        self.config = config
        self.gamma = float(config.gamma)
        self.width = max(int(agent.info.max_active), 1)
        settings = QSettings(capacity=config.q_replay, good_capacity=config.q_replay_good, batch=config.q_batch,
                             min_size=config.q_batch, sync_every=config.q_sync)
        self.q = QLearning(q_module, settings, make_rmsprop(list(q_module.parameters()), config),
                           stream_seed(config.seed, REPLAY_STREAM))
        self.timers = {"learn_forward": 0.0, "learn_backward": 0.0, "learn_step": 0.0}
        agent.epsilon.fill_(self.q.epsilon)

    def _columns(self, batch: Batch, nxt: np.ndarray) -> dict[str, np.ndarray]:
        rows = np.arange(batch.num_transitions)
        cols = obs_columns(batch.obs, rows, self.width)
        cols.update(obs_columns(batch.obs, nxt, self.width, "next_"))
        cols["task"] = batch.obs.task.numpy().astype(np.int64)
        cols["reward"] = batch.reward.numpy().astype(np.float32)
        return cols

    def _q_step(self, loss_fn) -> float:
        cols = self.q.sample()
        loss = 0.0
        if cols is not None:
            loss_t = loss_fn(cols)
            self.q.step(loss_t)
            loss = float(loss_t.detach())
        self.q.end_call()
        self.agent.epsilon.fill_(self.q.epsilon)
        return loss

    def update(self, batch: Batch) -> dict[str, float]:
        if torch.get_num_threads() != self.config.threads:
            pin_threads(self.config.threads)
        if batch.record is None:
            raise ValueError(f"agent {self.agent.name!r} needs Batch.record (sample with LockstepSampler)")
        return self._update(batch)

    def _update(self, batch: Batch) -> dict[str, float]:
        raise NotImplementedError


class OptionCriticLearner(_OffPolicyLearner):
    """Intra-option Q-learning of Q_Omega from replay + the option-critic gradients on each batch.

    Per transition (s, c, r, s') with c the choice in effect (an option w, or
    terminate = K) and ``U(w, s') = (1 - beta_w(s')) Q(s', w) + beta_w(s') max_c' Q(s', c')``:

    * Q target (replay, target network): ``r`` for terminate or a final step, else
      ``r + gamma U_target(w, s')`` (Bacon & Precup's intra-option Q-learning);
    * intra-option policy gradient (this batch): ``-log pi_w(a|s) (r + gamma U(w, s') - Q(s, w))``
      plus the entropy bonus, over rows where an option acted;
    * termination gradient (this batch): ``beta_w(s) (Q(s, w) - V(s) + xi)`` minimised over rows
      into which option w was carried (``prev`` of the record), V = max over choices
      (``--oc-baseline epsilon``: its epsilon-greedy expectation, :meth:`OptionCriticAgent.switch_value`).

    Options (docs/baselines-options.md, all off by default): ``--oc-deliberation-cost eta``
    (Harb et al. 2018) puts ``- eta`` on the switch term of U in both the Q target and the
    policy gradient's estimate, and ``+ eta`` in the termination advantage; ``--oc-double-q``
    evaluates the switch term ``max_c' Q_target(s', c')`` of the Q target as
    ``Q_target(s', argmax_c' Q(s', c'))``, the online network's choice.
    """

    def __init__(self, agent: OptionCriticAgent, config: TrainConfig):
        super().__init__(agent, config, agent.q)
        self.ac_params = [*agent.policies.parameters(), *agent.beta.parameters()]
        self.ac_optimizer = make_rmsprop(self.ac_params, config)
        self.optimizer = _State({"q": self.q, "ac": self.ac_optimizer})
        self.head = CategoricalStop()

    def _update(self, batch: Batch) -> dict[str, float]:
        agent, k, clock = self.agent, self.agent.num_options, time.perf_counter
        t0 = clock()
        rec = batch.record.numpy()
        choice, prev = rec[:, 0], rec[:, 1]
        nxt, last, successful = episode_rows(batch.episode_length, batch.episode_reward)
        cols = self._columns(batch, nxt)
        cols["choice"] = choice.astype(np.int64)
        cols["terminal"] = last | (choice == k)
        self.q.replay.add(cols, successful)
        losses = option_critic_losses(agent, batch.obs, batch.action, batch.reward, torch.from_numpy(choice),
                                      torch.from_numpy(prev), torch.from_numpy(nxt),
                                      torch.from_numpy(cols["terminal"]), self.gamma, agent.xi, self.head,
                                      deliberation_cost=agent.deliberation_cost)
        n = max(batch.num_transitions, 1)
        loss = (losses["actor"] - self.config.entropy_coef * losses["entropy"] + losses["termination"]) / n
        t1 = clock()
        self.ac_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        norm = clip_grad_norm(self.ac_params, self.config.grad_clip)
        t2 = clock()
        self.ac_optimizer.step()
        t3 = clock()
        q_loss = self._q_step(lambda c: self._q_loss(c))
        self.timers["learn_forward"] += t1 - t0
        self.timers["learn_backward"] += t2 - t1
        self.timers["learn_step"] += (t3 - t2) + (clock() - t3)
        return {"actor": float(losses["actor"].detach()) / n, "critic": q_loss, "entropy": float(losses["entropy"].detach()) / n,
                "grad_norm": norm}

    def _q_loss(self, cols: dict[str, np.ndarray]) -> torch.Tensor:
        agent, k = self.agent, self.agent.num_options
        zeros = np.zeros(len(cols["task"]), np.int64)
        obs = obs_from_columns(cols, cols["task"], zeros)
        nobs = obs_from_columns(cols, cols["task"], zeros, "next_")
        choice = torch.from_numpy(cols["choice"])
        with torch.no_grad():
            nq = agent.q_values(nobs, self.q.target)
            w = choice.clamp(max=k - 1).view(-1, 1)
            nbeta = agent.termination(nobs).gather(1, w).squeeze(1)
            if self.config.oc_double_q:
                switch = nq.gather(1, agent.q_values(nobs).argmax(1, keepdim=True)).squeeze(1)
            else:
                switch = nq.max(1).values
            u = (1 - nbeta) * nq.gather(1, w).squeeze(1) + nbeta * (switch - agent.deliberation_cost)
            target = q_target(torch.from_numpy(cols["reward"]), torch.from_numpy(~cols["terminal"]), u, self.gamma)
        q = agent.q_values(obs).gather(1, choice.view(-1, 1)).squeeze(1)
        return ((q - target) ** 2).mean()


def option_critic_losses(agent: OptionCriticAgent, obs, action: torch.Tensor, reward: torch.Tensor,
                         choice: torch.Tensor, prev: torch.Tensor, nxt: torch.Tensor, terminal: torch.Tensor,
                         gamma: float, xi: float, head: CategoricalStop,
                         deliberation_cost: float = 0.0) -> dict[str, torch.Tensor]:
    """Summed ``actor`` (intra-option policy gradient), ``entropy`` and ``termination`` losses of a batch.

    Rows are consecutive transitions; ``nxt[t]`` is the row of s_{t+1} (any row where
    ``terminal``). The critic values (Q_Omega) are constants here; only the options'
    policies and terminations get gradients. The termination advantage's V is
    ``agent.switch_value`` (``--oc-baseline``); ``deliberation_cost`` eta is paid on the
    switch term of U and added to the termination advantage.
    """
    k = agent.num_options
    with torch.no_grad():
        q = agent.q_values(obs)
        v = q.max(1).values
    beta = agent.termination(obs)
    acting = choice < k
    w = choice.clamp(max=k - 1).view(-1, 1)
    with torch.no_grad():
        nbeta = beta.detach()[nxt].gather(1, w).squeeze(1)
        u = (1 - nbeta) * q[nxt].gather(1, w).squeeze(1) + nbeta * (v[nxt] - deliberation_cost)
        q_u = q_target(reward, ~terminal, u, gamma)
        advantage = q_u - q.gather(1, w).squeeze(1)
    logp, entropy = head.log_prob_entropy(agent.option_logits(obs, w.view(-1)), action)
    zero = torch.zeros_like(logp)
    actor = -torch.where(acting, logp * advantage, zero).sum()
    entropy = torch.where(acting, entropy, zero).sum()
    carried = prev >= 0
    p = prev.clamp(min=0).view(-1, 1)
    with torch.no_grad():
        term_adv = q.gather(1, p).squeeze(1) - agent.switch_value(q) + xi + deliberation_cost
    termination = torch.where(carried, beta.gather(1, p).squeeze(1) * term_adv, zero).sum()
    return {"actor": actor, "entropy": entropy, "termination": termination}


class QAutomatonLearner(_OffPolicyLearner):
    """Q-learning of every (task, position) Q-network from replay.

    Target of (s, pair, a, r, s', pair'): ``r`` at an episode's last step, else
    ``r + gamma max_a' Q_target_pair'(s', a')``, where pair' is the next step's
    (after STOP: the next position's); if the next step's STOP was forced, its
    value is ``Q_target_pair'(s', STOP)`` (the action that will be taken).
    Steps whose STOP was forced are not trained on.
    """

    def __init__(self, agent: QAutomatonAgent, config: TrainConfig):
        super().__init__(agent, config, agent.q)
        self.optimizer = _State({"q": self.q})

    def _update(self, batch: Batch) -> dict[str, float]:
        agent, clock = self.agent, time.perf_counter
        t0 = clock()
        pos = batch.record[:, 0]
        pair = agent.pair_index(batch.obs.task, pos).numpy()
        nxt, last, successful = episode_rows(batch.episode_length, batch.episode_reward)
        forced = ~batch.actor_mask.numpy()
        cols = self._columns(batch, nxt)
        cols["pair"] = pair
        cols["next_pair"] = pair[nxt]
        cols["action"] = batch.action.numpy().astype(np.int64)
        cols["terminal"] = last
        cols["next_forced"] = forced[nxt] & ~last
        keep = ~forced
        self.q.replay.add({c: v[keep] for c, v in cols.items()}, successful[keep])
        t1 = clock()
        q_loss = self._q_step(lambda c: self._q_loss(c))
        self.timers["learn_forward"] += t1 - t0
        self.timers["learn_step"] += clock() - t1
        return {"actor": 0.0, "critic": q_loss, "entropy": 0.0, "grad_norm": 0.0}

    def _q_loss(self, cols: dict[str, np.ndarray]) -> torch.Tensor:
        agent, stop = self.agent, self.agent.info.stop_action
        obs = obs_from_columns(cols, cols["task"], cols["pair"])
        nobs = obs_from_columns(cols, cols["task"], cols["next_pair"], "next_")
        with torch.no_grad():
            nq = agent.q_values(nobs, torch.from_numpy(cols["next_pair"]), self.q.target)
            nv = torch.where(torch.from_numpy(cols["next_forced"]), nq[:, stop], nq.max(1).values)
            target = q_target(torch.from_numpy(cols["reward"]), torch.from_numpy(~cols["terminal"]), nv, self.gamma)
        q = agent.q_values(obs, torch.from_numpy(cols["pair"])).gather(1, torch.from_numpy(cols["action"]).view(-1, 1))
        return ((q.squeeze(1) - target) ** 2).mean()


#: update rule (``StatefulAgent.update_rule``) -> learner class
LEARNERS: dict[str, type[_OffPolicyLearner]] = {
    "option-critic": OptionCriticLearner,
    "q-automaton": QAutomatonLearner,
}


def make_learner(agent: Agent, config: TrainConfig) -> Any:
    """The learner for ``agent``: its ``update_rule``'s off-policy learner, else SAC (``--update sac``) or the on-policy one."""
    rule = getattr(agent, "update_rule", "")
    if config.lr_decay_end and (rule or config.update == "sac"):
        raise ValueError(f"config: --lr-decay-end applies to the on-policy learners (--update ac, ppo), not to "
                         f"agent {agent.name!r} learning by {rule or 'sac'}")
    if not rule:
        if config.update == "sac":
            from sketchrl.training.sac import SACLearner
            return SACLearner(agent, config)
        from sketchrl.training.learner import Learner
        return Learner(agent, config)
    if rule not in LEARNERS:
        raise ValueError(f"agent {agent.name!r} asks for update rule {rule!r}; known: {', '.join(LEARNERS)}")
    if config.update != "ac":
        raise ValueError(f"config: --update {config.update} does not apply to agent {agent.name!r} "
                         f"(it has its own update rule, {rule})")
    return LEARNERS[rule](agent, config)
