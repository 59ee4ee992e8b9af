"""The agent's own settings: what a model needs to be built, filled in by the trainer.

Agents never read the training configuration; the trainer copies the fields
below out of it (:meth:`sketchrl.training.config.TrainConfig.agent_config`).
The tuples of allowed values live here, next to the settings that use them.
"""

from __future__ import annotations

from dataclasses import dataclass

#: the critics of :mod:`sketchrl.agents.critic`
CRITIC_KINDS = ("state+task", "state", "task", "none", "mlp")
#: initial weights of the linear critics (:class:`sketchrl.agents.critic.Critic`): zeros, or the authors'
#: unit scaling over the critic's input
CRITIC_INITS = ("zeros", "unit-scaling")
#: the Q controller's initial weights: all zero, or the authors' unit-scaling draw (zero biases)
Q_INITS = ("zeros", "unit-scaling")
#: the Q controller's replay: one for every task, or one per task (the authors' per-task Q-learners)
CONTROLLER_REPLAYS = ("shared", "per-task")
#: initial weights of the discrete MLPs (:func:`sketchrl.agents.modular.init_bounds`)
INITS = ("torch", "unit-scaling")
#: option-critic: V_Omega(s) of the termination gradient's advantage (docs/baselines-options.md): the max over
#: choices (Bacon & Precup's code) or the expectation under the epsilon-greedy policy over options
OC_BASELINES = ("max", "epsilon")
#: continuous agents: how the torques are kept in [-1, 1]: clipped by the world (none) or squashed by the
#: policy (tanh, :class:`~sketchrl.agents.policy.TanhGaussianStop`, what ``--update sac`` needs)
SQUASHES = ("none", "tanh")


#: option-critic: the number of options the paper used per world (others: 4)
DEFAULT_OPTIONS = {"craft": 8, "maze": 4}


def default_options(world: str) -> int:
    """The paper's number of options K for ``world`` (docs/paper.md section 7)."""
    return DEFAULT_OPTIONS.get(world, 4)


@dataclass(frozen=True)
class AgentConfig:
    """The model's settings (defaults: the paper's, docs/paper.md section 6)."""

    #: hidden units of each subpolicy MLP
    hidden: int = 128
    #: initial bias of the STOP logit
    stop_bias: float = -3.0
    #: initial weights: ``unit-scaling`` (the authors') or ``torch`` (nn.Linear's)
    init: str = "unit-scaling"
    #: one of :data:`CRITIC_KINDS`
    critic: str = "state+task"
    #: one of :data:`CRITIC_INITS`; ``unit-scaling`` also makes the joint agent's critic read its policy's input
    critic_init: str = "zeros"
    #: joint agent: symbol slots per sketch position in its one-hot (None: the world's symbols)
    joint_sketch_slots: int | None = None
    #: continuous agents: normalise the features by running moments (:mod:`sketchrl.agents.normaliser`)
    obs_norm: bool = False
    #: seed of the initial weights
    seed: int = 0
    #: option-critic: the number of options K
    options: int = 8
    #: option-critic: the termination gradient's margin xi (favours longer options)
    oc_xi: float = 0.01
    #: option-critic: may epsilon's random choice be "terminate" (False: only the greedy choice ends the episode)
    oc_random_terminate: bool = True
    #: option-critic: one of :data:`OC_BASELINES`
    oc_baseline: str = "max"
    #: option-critic: deliberation cost eta (Harb et al. 2018), paid by the critic on every switch
    oc_deliberation_cost: float = 0.0
    #: continuous agents: one of :data:`SQUASHES`
    squash: str = "none"

    def __post_init__(self) -> None:
        if self.squash not in SQUASHES:
            raise ValueError(f"agent config: unknown squash {self.squash!r}; choose from {', '.join(SQUASHES)}")
        if self.oc_baseline not in OC_BASELINES:
            raise ValueError(f"agent config: unknown oc_baseline {self.oc_baseline!r}; choose from {', '.join(OC_BASELINES)}")
        if not self.oc_deliberation_cost >= 0:
            raise ValueError(f"agent config: oc_deliberation_cost must be >= 0, got {self.oc_deliberation_cost!r}")
        if self.critic not in CRITIC_KINDS:
            raise ValueError(f"agent config: unknown critic {self.critic!r}; choose from {', '.join(CRITIC_KINDS)}")
        if self.critic_init not in CRITIC_INITS:
            raise ValueError(f"agent config: unknown critic_init {self.critic_init!r}; choose from {', '.join(CRITIC_INITS)}")
        if self.critic_init != "zeros" and self.critic == "mlp":
            raise ValueError("agent config: critic_init 'unit-scaling' is for the linear critics, not critic 'mlp'")
        if self.init not in INITS:
            raise ValueError(f"agent config: unknown init {self.init!r}; choose from {', '.join(INITS)}")
        if not isinstance(self.hidden, int) or self.hidden < 1:
            raise ValueError(f"agent config: hidden must be an integer >= 1, got {self.hidden!r}")
