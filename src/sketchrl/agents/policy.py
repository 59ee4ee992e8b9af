"""Policy outputs: the action distributions over a world's actions + STOP.

An agent's :meth:`~sketchrl.agents.base.Agent.forward_policy` returns a tensor of
distribution parameters, one row per observation; the agent's
:class:`PolicyOutput` reads it. The sampler, the learner and evaluation only
talk to this interface, so they need no discrete/continuous branches:

* :meth:`PolicyOutput.sample` / :meth:`PolicyOutput.greedy` -- an action per row;
* :meth:`PolicyOutput.log_prob_entropy` -- ``log pi(a|s)`` and the entropy per row;
* :meth:`PolicyOutput.env_action` -- the action rows as ``SketchVecEnv.step`` takes them.

An action is one tensor per row: an int64 index for :class:`CategoricalStop`,
float32 ``[control | stop]`` for :class:`GaussianStop`. ``action_shape`` and
``action_dtype`` tell the sampler how to allocate its buffer.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import torch
from torch import nn

#: the action kinds a world can have (``World.continuous`` False / True)
ACTION_KINDS = ("discrete", "continuous")

LOG_2PI = math.log(2 * math.pi)


def sample_categorical(logits: torch.Tensor, generator: torch.Generator,
                       out: torch.Tensor | None = None) -> torch.Tensor:
    """One categorical draw per row of ``logits`` (inverse CDF with one uniform per row)."""
    probs = torch.softmax(logits, dim=1)
    cdf = probs.cumsum_(1)
    u = torch.rand(logits.shape[0], 1, generator=generator) * cdf[:, -1:]
    a = (cdf <= u).sum(1)
    return a.clamp_(max=logits.shape[1] - 1) if out is None else torch.clamp(a, max=logits.shape[1] - 1, out=out)


class PolicyOutput:
    """The distribution an agent's policy parameters describe (see the module docstring)."""

    kind: ClassVar[str] = ""
    #: per-row shape and dtype of an action
    action_shape: tuple[int, ...] = ()
    action_dtype: torch.dtype = torch.int64

    def sample(self, params: torch.Tensor, generator: torch.Generator,
               out: torch.Tensor | None = None) -> torch.Tensor:
        """One action per row, drawn from the caller's generator (written into ``out`` if given)."""
        raise NotImplementedError

    def greedy(self, params: torch.Tensor) -> torch.Tensor:
        """The most likely action per row."""
        raise NotImplementedError

    def log_prob_entropy(self, params: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(log pi(action | s), entropy)``, both (B,)."""
        raise NotImplementedError

    def log_prob(self, params: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.log_prob_entropy(params, action)[0]

    def entropy(self, params: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def env_action(self, action: np.ndarray) -> np.ndarray | dict[str, np.ndarray]:
        """Action rows (numpy) as ``SketchVecEnv.step`` takes them."""
        raise NotImplementedError


class CategoricalStop(PolicyOutput):
    """Logits (B, A + 1) over the world's A actions and STOP (the last index)."""

    kind = "discrete"

    def sample(self, params: torch.Tensor, generator: torch.Generator,
               out: torch.Tensor | None = None) -> torch.Tensor:
        return sample_categorical(params, generator, out)

    def greedy(self, params: torch.Tensor) -> torch.Tensor:
        return params.argmax(1)

    def log_prob_entropy(self, params: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logp = torch.log_softmax(params, dim=1)
        chosen = logp.gather(1, action.view(-1, 1)).squeeze(1)
        return chosen, -(logp.exp() * logp).sum(1)

    def entropy(self, params: torch.Tensor) -> torch.Tensor:
        logp = torch.log_softmax(params, dim=1)
        return -(logp.exp() * logp).sum(1)

    def move_entropy(self, params: torch.Tensor) -> torch.Tensor:
        """Entropy of the softmax over the world's actions alone (STOP, the last logit, left out).

        Its gradient on the STOP logit is exactly 0, so an entropy bonus built on it
        spreads the moves without raising P(STOP) (``--entropy-actions moves``).
        """
        logq = torch.log_softmax(params[:, :-1], dim=1)
        return -(logq.exp() * logq).sum(1)

    def env_action(self, action: np.ndarray) -> np.ndarray:
        return action


class GaussianStop(PolicyOutput):
    """A diagonal Gaussian over A torques and a Bernoulli STOP, parameters (B, 2A + 1).

    Parameters are packed ``[mean | log_std | stop logit]``; an action is
    ``[control | stop]`` (float32, stop 0 or 1). On a STOP step the torques are
    not applied, so they are not part of the action::

        log pi(a|s) = log Bern(stop; sigmoid(l)) + (1 - stop) * log N(control; mu, sigma)

    The control is sampled unclipped (the world clips it to [-1, 1]).
    """

    kind = "continuous"
    action_dtype = torch.float32

    def __init__(self, num_controls: int):
        if num_controls < 1:
            raise ValueError(f"a Gaussian policy needs at least one control, got {num_controls}")
        self.num_controls = num_controls
        self.action_shape = (num_controls + 1,)

    @staticmethod
    def split(params: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(mean (B, A), log_std (B, A), stop_logit (B,))`` from packed parameters."""
        a = (params.shape[1] - 1) // 2
        return params[:, :a], params[:, a:2 * a], params[:, 2 * a]

    @staticmethod
    def pack(control: torch.Tensor, stop: torch.Tensor) -> torch.Tensor:
        """The action rows ``[control | stop]`` of torques (B, A) and STOP flags (B,)."""
        return torch.cat([control, stop.to(control.dtype).view(-1, 1)], dim=1)

    def sample(self, params: torch.Tensor, generator: torch.Generator,
               out: torch.Tensor | None = None) -> torch.Tensor:
        mean, log_std, logit = self.split(params)
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        control = mean + log_std.exp() * noise
        u = torch.rand(logit.shape, generator=generator, dtype=logit.dtype)
        stop = u < torch.sigmoid(logit)
        if out is None:
            return self.pack(control, stop)
        out[:, :-1] = control
        out[:, -1] = stop
        return out

    def greedy(self, params: torch.Tensor) -> torch.Tensor:
        """The means, and STOP where its probability exceeds 1/2."""
        mean, _, logit = self.split(params)
        return self.pack(mean, logit > 0)

    def log_prob(self, params: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        mean, log_std, logit = self.split(params)
        control, stop_f = action[:, :-1], action[:, -1]
        z = (control - mean) * torch.exp(-log_std)
        gauss = (-0.5 * z * z - log_std - 0.5 * LOG_2PI).sum(1)
        # log sigmoid(l) for stop = 1, log sigmoid(-l) for stop = 0
        bern = nn.functional.logsigmoid(torch.where(stop_f > 0, logit, -logit))
        return bern + (1 - stop_f) * gauss

    def entropy(self, params: torch.Tensor) -> torch.Tensor:
        """The Bernoulli's entropy plus the Gaussian's (weighted by P(no stop))."""
        _, log_std, logit = self.split(params)
        p = torch.sigmoid(logit)
        bern = nn.functional.binary_cross_entropy_with_logits(logit, p, reduction="none")
        gauss = (log_std + 0.5 * (1 + LOG_2PI)).sum(1)
        return bern + (1 - p) * gauss

    def log_prob_entropy(self, params: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.log_prob(params, action), self.entropy(params)

    def env_action(self, action: np.ndarray) -> dict[str, np.ndarray]:
        return {"control": np.ascontiguousarray(action[:, :-1]), "stop": action[:, -1].astype(np.int64)}


class TanhGaussianStop(GaussianStop):
    """:class:`GaussianStop` with the torques squashed by tanh into (-1, 1) (``--update sac``).

    The control is ``tanh(z)``, ``z ~ N(mu, sigma)``, so the torque limits are part of
    the distribution instead of a clip in the world, and its log-density is finite and
    differentiable everywhere (what the soft actor-critic needs)::

        log pi(control) = log N(z; mu, sigma) - sum log(1 - tanh(z)^2)

    :meth:`entropy` is the entropy of z (the squash's part has no closed form);
    :meth:`rsample` draws reparameterised controls for the learner.
    """

    #: keeps atanh finite on controls stored as float32 at +-1
    EDGE = 1.0 - 1e-6

    @staticmethod
    def squash_log_det(z: torch.Tensor) -> torch.Tensor:
        """``sum log(1 - tanh(z)^2)`` per row, in the overflow-free form ``2 (log 2 - z - softplus(-2z))``."""
        return (2.0 * (math.log(2.0) - z - nn.functional.softplus(-2.0 * z))).sum(1)

    def sample(self, params: torch.Tensor, generator: torch.Generator,
               out: torch.Tensor | None = None) -> torch.Tensor:
        action = super().sample(params, generator, out)
        action[:, :-1] = torch.tanh(action[:, :-1])
        return action

    def greedy(self, params: torch.Tensor) -> torch.Tensor:
        mean, _, logit = self.split(params)
        return self.pack(torch.tanh(mean), logit > 0)

    def control_log_prob(self, mean: torch.Tensor, log_std: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """``log pi(tanh(z))`` per row for pre-squash values ``z``."""
        e = (z - mean) * torch.exp(-log_std)
        return (-0.5 * e * e - log_std - 0.5 * LOG_2PI).sum(1) - self.squash_log_det(z)

    def rsample(self, params: torch.Tensor, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """``(control (B, A), log pi(control) (B,))``, differentiable in ``params``."""
        mean, log_std, _ = self.split(params)
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        z = mean + log_std.exp() * noise
        return torch.tanh(z), self.control_log_prob(mean, log_std, z)

    def log_prob(self, params: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        mean, log_std, logit = self.split(params)
        control, stop_f = action[:, :-1], action[:, -1]
        z = torch.atanh(control.clamp(-self.EDGE, self.EDGE))
        bern = nn.functional.logsigmoid(torch.where(stop_f > 0, logit, -logit))
        return bern + (1 - stop_f) * self.control_log_prob(mean, log_std, z)
