"""The typed training configuration: one dataclass, every field a ``--flag``.

Defaults are the paper's settings (docs/paper.md section 6). :func:`add_config_arguments`
turns the fields into argparse flags (``num_envs`` -> ``--num-envs``) with the
field's help text; unknown flags and unknown keys in a saved ``config.json``
are rejected, and :meth:`TrainConfig.validate` checks every value.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sketchrl.agents.config import (
    CONTROLLER_REPLAYS,
    CRITIC_INITS,
    CRITIC_KINDS,
    INITS,
    OC_BASELINES,
    Q_INITS,
    AgentConfig,
    default_options,
)
from sketchrl.training.curriculum import MODES as CURRICULA
from sketchrl.training.curriculum import SIGNALS as CURRICULUM_SIGNALS

UPDATES = ("ac", "ppo", "sac")
#: how ``--agent option-critic`` learns its options (``--oc-variant``)
OC_VARIANTS = ("bacon-precup", "authors")
#: which actions the entropy bonus spans (``--entropy-actions``)
ENTROPY_ACTIONS = ("all", "moves")
LOSS_SCALES = ("sum", "mean")
#: when the subtask cap forces STOP (docs/baselines.md): on the step after the cap, or on the cap-th step (the authors')
FORCED_STOPS = ("after-cap", "authors")
#: how batches are sampled (docs/baselines.md): a continuous stream of episodes, or fresh episodes per update (the authors')
SAMPLERS = ("stream", "episodes")
#: task weights in the first round after l_max grows: the usual weighting, or uniform (the authors')
ADVANCE_WEIGHTS = ("keep", "uniform")
#: the sampler's policy forward paths (:mod:`sketchrl.training.sampler`)
SAMPLER_FORWARDS = ("exact", "fused", "torch")
#: how the learner computes the ac rule's loss and gradients; auto = fused where the agent has the
#: kernel (TrainConfig.resolve)
LEARNER_KERNELS = ("auto", "torch", "fused")
#: ``--off-policy-correction``: none, or the actor term weighted by min(1, pi(a|s) / mu(a|s)) (mu: the
#: sampling policy); auto = truncated-is where it applies (TrainConfig.resolve)
OFF_POLICY_CORRECTIONS = ("auto", "none", "truncated-is")
#: ``--progress`` values; the old booleans still work (true = bar, false = off)
PROGRESS_MODES = ("auto", "bar", "lines", "off")


#: named settings presets (``sketchrl train --preset NAME``): field -> value. A preset fills these
#: fields; flags given beside it override them; the run's config.json records the resulting
#: values and the preset's name. ``paper`` computes the paper's update as its torch reference
#: would (synchronous, uncorrected, bit for bit the earlier defaults); ``robust`` adds a patience cap with a
#: floor to the curriculum's advance rule, restarts a run whose first round collapses and flattens
#: the task weights (floor 0.25) (docs/robust.md has the evidence behind each value); ``fast`` names
#: the fused kernels (the defaults' too; docs/experiments.md, "Faster runs, and the defaults").
SETTINGS_PRESETS: dict[str, dict[str, Any]] = {
    "paper": {"sampler_forward": "exact", "learner": "torch", "overlap": False, "off_policy_correction": "none"},
    "robust": {"advance_patience": 15, "advance_floor": 0.6, "restart_below": 2e-3, "max_restarts": 3,
               "weight_floor": 0.25},
    "fast": {"sampler_forward": "fused", "learner": "fused"},
}

#: settings a config.json written before they existed ran with (its run resumes unchanged)
LEGACY: dict[str, Any] = {"init": "torch", "loss_scale": "sum", "rmsprop_initial": 0.0, "rmsprop_eps": 1e-8,
                          "curriculum_signal": "reward", "sampler_forward": "exact", "learner": "torch",
                          "overlap": False, "off_policy_correction": "none"}


def _f(default: Any, help: str, **kw: Any) -> Any:
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata={"help": help, **kw})
    return field(default=default, metadata={"help": help, **kw})


def trains_options(agent: str, oc_variant: str) -> bool:
    """Whether a run of ``agent`` / ``oc_variant`` is trained by the adaptation trainer (option-critic as the
    authors ran it), whose rounds are its iterations, not ``updates_per_round`` updates."""
    return agent == "option-critic" and oc_variant == "authors"


@dataclass
class TrainConfig:
    """Everything a training run depends on (written to the run's ``config.json``)."""

    # --- what is trained
    world: str = _f("craft", "world name (craft, maze, cliff)")
    world_file: str | None = _f(None, "a world file (TOML) to use instead of the built-in one: a path, or the name of a shipped variant (maze: authors, the authors' light-world layout)")
    agent: str = _f("modular", "agent name (modular, joint, independent, option-critic, q-automaton)")
    tasks: list[str] | None = _f(None, "tasks to train on (default: all tasks of the world)", nargs="+")
    init_from: str | None = _f(None, "start from the agent's weights (and observation statistics) in this run folder's checkpoint, with a fresh optimiser, curriculum and counters: a new stage of training, e.g. longer paths after the one-segment ones (same world, agent and model settings)")
    hold_out: list[str] | None = _f(None, "tasks never drawn in training (kept for sketchrl zeroshot / adapt), e.g. \"make bed\" \"make axe\"", nargs="+")
    seed: int = _f(0, "seed of every random stream (envs, action sampling, initial weights)")
    # --- model
    hidden: int = _f(128, "hidden ReLU units of each subpolicy MLP")
    stop_bias: float = _f(-3.0, "initial bias of the STOP logit")
    init: str = _f("unit-scaling", "initial weights of the discrete agents' MLPs: unit-scaling (the authors' TensorFlow uniform_unit_scaling, factor 1.43, zero biases) or torch (nn.Linear's)", choices=INITS)
    options: int | None = _f(None, "option-critic: number of options K (default: 8 on craft, 4 on maze and others, the paper's)")
    oc_variant: str = _f("bacon-precup", "option-critic: bacon-precup (Bacon & Precup's intra-option policy and termination gradients) or authors (as Andreas et al. ran it, the 'Opt-Crit' curve of their Figure 4: K actor-critic options that end themselves with a learned STOP, chosen per task by a linear Q over the features plus 'terminate', trained from scratch on all tasks; docs/baselines-options.md)", choices=OC_VARIANTS)
    controller_init: str = _f("zeros", "option-critic --oc-variant authors: the controller Q's initial weights: zeros (ties broken at random: an untrained controller chooses uniformly) or unit-scaling (the authors' draw for their linear layers, zero biases; docs/baselines-options.md)", choices=Q_INITS)
    controller_replay: str = _f("shared", "option-critic --oc-variant authors: the controller's replay and Q steps: shared (one replay of 50k + 5k successful decisions for every task, one Q step per iteration) or per-task (the authors' layout: each task its own 50k + 5k and its own 2000-decision Q step once per 100 finished episodes, epsilon and the target sync counted in those steps; docs/baselines-options.md)", choices=CONTROLLER_REPLAYS)
    oc_xi: float = _f(0.01, "option-critic: margin xi of the termination gradient (Bacon & Precup's 0.01; favours longer options)")
    oc_random_terminate: bool = _f(True, "option-critic: may epsilon's random choice over options be \"terminate\" (the episode-ending STOP)? false: the random draw picks an option, terminate stays open to the greedy choice (docs/baselines-options.md)")
    oc_baseline: str = _f("max", "option-critic: V(s) in the termination advantage Q(s, w) - V(s) + xi: max (the max over choices, as Bacon & Precup's code) or epsilon (its expectation under the epsilon-greedy policy over options, the V_Omega of their termination gradient theorem)", choices=OC_BASELINES)
    oc_deliberation_cost: float = _f(0.0, "option-critic: deliberation cost eta (Harb et al. 2018): the critic pays eta on every option switch (U = (1 - beta) Q(s', w) + beta (max Q(s') - eta)) and the termination advantage gains + eta (0 = off)")
    oc_double_q: bool = _f(False, "option-critic: double Q-learning target (van Hasselt et al. 2016): the switch value max Q_target(s') becomes Q_target(s', argmax of the online Q) (counters the max's overestimation)")
    critic: str = _f("state+task", "critic: state+task (linear per task), state (one linear), task (scalar per task), none (one scalar), mlp (a two-layer tanh MLP of --hidden units with a head per task; not with --learner fused)", choices=CRITIC_KINDS)
    critic_init: str = _f("zeros", "initial weights of the linear critics: zeros (ours: every baseline starts at 0) or unit-scaling (the authors' code: U(+-1.43 sqrt(3/fan_in)) over the critic's input, which for the joint agent is its policy's input, features + sketch one-hot; docs/baselines.md)", choices=CRITIC_INITS)
    joint_sketch_slots: int | None = _f(None, "joint agent: symbol slots per sketch position in its one-hot (default: the world's symbols); more slots are always 0 and only widen the input, so the unit-scaling init draws smaller weights (the authors' maze code had 6 slots for 4 symbols; docs/baselines.md)")
    obs_norm: bool = _f(False, "continuous agents: feed the policy and critic the features normalised by their running mean and standard deviation (docs/cliff.md)")
    # --- learner
    gamma: float = _f(0.9, "discount of the Monte-Carlo returns")
    lr: float = _f(0.001, "RMSProp step size")
    lr_decay_start: int = _f(0, "env steps (transitions) after which --lr starts a linear decay to --lr-final")
    lr_decay_end: int = _f(0, "env steps (transitions) at which the linear decay reaches --lr-final, held after (0 = a constant --lr, the paper's); the on-policy learners (--update ac, ppo)")
    lr_final: float = _f(0.0, "the step size the linear decay ends at (--lr-decay-end)")
    rmsprop_alpha: float = _f(0.9, "RMSProp decay of the squared-gradient average")
    rmsprop_eps: float = _f(1e-5, "RMSProp epsilon, added to sqrt(average) (1e-5: about TensorFlow's 1e-10 under the sqrt, as the authors ran it; exactly theirs: --rmsprop-eps 0 --rmsprop-eps-root 1e-10)")
    rmsprop_eps_root: float = _f(0.0, "RMSProp epsilon under the square root, sqrt(average + this) (TensorFlow's; the authors' 1e-10)")
    rmsprop_initial: float = _f(1.0, "RMSProp's starting squared-gradient average: 1.0 as the authors' TensorFlow RMSProp (a warm-up: early steps follow the raw gradient, so the first rare successes outweigh the entropy bonus), 0 as torch's")
    entropy_coef: float = _f(0.001, "weight of the entropy bonus in the actor loss")
    entropy_actions: str = _f("all", "all: the entropy bonus spans every action and STOP (the paper's); moves: discrete agents take it over the softmax of the non-STOP actions only, so it no longer pushes P(STOP) towards uniform before any reward (docs/robust.md)", choices=ENTROPY_ACTIONS)
    critic_coef: float = _f(1.0, "weight of the critic's squared error")
    grad_clip: float = _f(1.0, "global gradient-norm clip (0 = none)")
    loss_scale: str = _f("mean", "mean: losses divided by the batch's transitions, as the authors' code divides its summed gradient by D before the clip; sum: summed over the batch", choices=LOSS_SCALES)
    batch_transitions: int = _f(2000, "D: transitions (of completed episodes) per update")
    update: str = _f("ac", "update rule: ac (the paper's actor-critic), ppo (clipped surrogate + GAE; continuous worlds only) or sac (soft actor-critic from a replay, tanh-squashed torques, STOP as its own head; continuous worlds only, docs/cliff.md)", choices=UPDATES)
    gae_lambda: float = _f(0.95, "ppo: lambda of the GAE advantages")
    ppo_epochs: int = _f(4, "ppo: passes over each batch")
    ppo_minibatches: int = _f(4, "ppo: minibatches per pass")
    ppo_clip: float = _f(0.2, "ppo: clip range of the probability ratio")
    sac_batch: int = _f(256, "sac: transitions per gradient step, drawn with replacement from the replay")
    sac_replay: int = _f(200_000, "sac: the replay keeps the last this many transitions")
    sac_utd: float = _f(0.125, "sac: gradient steps per stored transition (the update-to-data ratio)")
    sac_start: int = _f(10_000, "sac: transitions in the replay before the first gradient step")
    sac_tau: float = _f(0.005, "sac: Polyak step of the target Q-networks per gradient step")
    sac_stop_alpha: float = _f(0.05, "sac: the STOP head's fixed entropy temperature (the torques' alpha is tuned to their entropy target)")
    q_batch: int = _f(2000, "off-policy agents (option-critic, q-automaton): transitions per Q-learning step, drawn with replacement from the replay; also the replay's size before the first step (the authors' 2000)")
    q_replay: int = _f(50_000, "off-policy agents: the replay keeps the last this many transitions (the authors' 50k)")
    q_replay_good: int = _f(5_000, "off-policy agents: ... plus the last this many from successful episodes (the authors' 5k)")
    q_sync: int = _f(100, "off-policy agents: the target network is synced after every this many Q-learner calls (the authors' 100)")
    # --- curriculum
    curriculum: str = _f("length+weight", "curriculum: length+weight, length (uniform weights), weight (all tasks, weighted), none", choices=CURRICULA)
    updates_per_round: int = _f(500, "updates per curriculum round (one metrics row and checkpoint per round)")
    curriculum_signal: str | None = _f(None, "what the curriculum reads per task: reward (mean episode reward) or completion (share of episodes whose final STOP came with the goal met); default: the world file's [world] curriculum_signal (cliff: completion), else reward", choices=CURRICULUM_SIGNALS)
    l_max_start: int = _f(1, "initial maximum sketch length of the length curriculum")
    r_good: float = _f(0.8, "advance l_max when the minimum task reward of a round exceeds this")
    weight_floor: float = _f(0.01, "task weight = (1 - mean reward) + weight_floor")
    advance_patience: int = _f(0, "also advance l_max once a level has run this many rounds and the round's minimum task reward is >= --advance-floor (0 = off, the paper's rule; docs/robust.md)")
    advance_floor: float = _f(0.6, "the minimum task reward --advance-patience and --advance-plateau need before they advance")
    advance_plateau: int = _f(0, "P: also advance when the mean of the round minimum over the level's last P rounds is >= --advance-floor and gained < --plateau-delta over the P rounds before (0 = off)")
    plateau_delta: float = _f(0.02, "the gain below which --advance-plateau calls the minimum reward flat")
    restart_below: float = _f(0.0, "restart on collapse: if the mean reward over the drawn tasks in the first round of an attempt is below this, draw fresh initial weights (stream seed, restart), a fresh optimiser and curriculum; episodes stay counted (0 = off; docs/robust.md)")
    max_restarts: int = _f(3, "at most this many --restart-below restarts per run")
    advance_weights: str = _f("keep", "task weights of the first round after l_max grows: keep (the usual (1 - r) + floor, where a new task has r = 0) or uniform (the authors' code: uniform over the new task set)", choices=ADVANCE_WEIGHTS)
    episodes: int = _f(3_000_000, "stop after this many training episodes")
    # --- environment and sampling
    num_envs: int = _f(256, "environment copies stepped in lockstep by the sampler")
    max_steps: int | None = _f(None, "episode cap, STOPs included (default: the world file's, else 100)")
    max_subtask_steps: int | None = _f(None, "steps in one subtask before STOP is forced (default: the world file's, else 15; the independent agent: 100)")
    forced_stop: str = _f("after-cap", "when the subtask cap forces STOP: after-cap (on the step after max_subtask_steps actions) or authors (the cap-th step of a subtask is the forced STOP: max_subtask_steps - 1 actions, as the authors' code)", choices=FORCED_STOPS)
    sampler: str = _f("stream", "stream (num_envs copies run continuously; a batch holds the episodes that completed, which may have started under older policies) or episodes (the authors': num_envs fresh episodes run to completion under the current policy each rollout, rollouts repeated until batch_transitions non-forced transitions exist, the first batch_transitions kept and the rest dropped; every sampled episode is counted)", choices=SAMPLERS)
    sparse: bool = _f(True, "feed sparse (active-index) features when the world and agent support them")
    sampler_forward: str = _f("fused", "the sampler's policy forward + action draw: fused (one numba kernel; agrees with torch to float32 rounding), exact (numba kernels + torch's matmul and softmax; the same actions as torch bit for bit), torch (the agent's torch forward); agents without a kernel use torch", choices=SAMPLER_FORWARDS)
    learner: str = _f("auto", "how the learner computes the ac update's gradients: torch (autograd over the agent's torch forward), fused (one numba kernel over each row's own subpolicy, for the modular, independent and joint agents with a linear critic; agrees to float32 rounding) or auto (fused where it applies, else torch)", choices=LEARNER_KERNELS)
    overlap: bool | None = _f(None, "sample the next batch in a second thread while the learner computes its gradient (the policy that samples is one update behind: batch i+1 comes from the weights before update i); false = the paper's synchronous update; default auto: on where --off-policy-correction resolves to truncated-is")
    off_policy_correction: str = _f("auto", "the ac rule's actor term for transitions sampled by an older policy (the streaming sampler's carried-over episodes, --overlap's one-update lag): none (the paper's), truncated-is (each transition weighted by min(1, pi(a|s) / mu(a|s)), mu the probability the sampling policy gave the action; discrete stateless agents under the local streaming sampler) or auto (truncated-is where it applies, else none)", choices=OFF_POLICY_CORRECTIONS)
    # --- runtime
    threads: int = _f(1, "threads of torch's ops and of numba's parallel env kernels (1 is fastest here: the batches are small and the machine is shared; 2+ threads wait on each other when cores are busy)")
    tensorboard: bool = _f(True, "write TensorBoard events under tb/")
    progress: str = _f("auto", "progress display: auto (a bar on a terminal, one line per round otherwise), bar, lines, off; true/false are bar/off", choices=PROGRESS_MODES)
    preset: str | None = _f(None, "a named settings preset (paper, robust, fast; docs/robust.md, docs/experiments.md) filling the fields it names; flags given beside it override them", choices=tuple(SETTINGS_PRESETS))
    # --- distributed sampling (the ray extra: pip install sketchrl[ray]; docs/cluster.md)
    ray: str | None = _f(None, "sample with Ray actors: 'local' (start a Ray instance here; the value when --ray is given alone), 'auto' (the cluster this machine belongs to) or an address (host:6379, ray://host:10001); default: the local sampler", nargs="?", const="local")
    workers: int = _f(1, "Ray rollout workers (actors); the --num-envs copies are split among them (1 worker gives exactly the local sampler's numbers)")

    # ------------------------------------------------------------------
    def validate(self) -> TrainConfig:
        """Raise ValueError naming the field and value if a setting is out of range."""
        def need(ok: bool, name: str, rule: str) -> None:
            if not ok:
                raise ValueError(f"config: --{name.replace('_', '-')} {rule}, got {getattr(self, name)!r}")

        for f in dataclasses.fields(self):  # every float setting: NaN and +-inf are never meaningful
            value = getattr(self, f.name)
            if "float" in str(f.type) and isinstance(value, float):
                need(math.isfinite(value), f.name, "must be a finite number")
        self.progress = progress_mode(self.progress)

        for name in ("hidden", "batch_transitions", "updates_per_round", "episodes", "num_envs",
                     "max_steps", "max_subtask_steps", "threads", "ppo_epochs", "ppo_minibatches",
                     "q_batch", "q_replay", "q_replay_good", "q_sync", "workers", "sac_batch", "sac_replay",
                     "sac_start"):
            value = getattr(self, name)
            if value is None and name in ("max_steps", "max_subtask_steps"):
                continue
            need(isinstance(value, int) and not isinstance(value, bool) and value >= 1, name,
                 "must be an integer >= 1")
        need(self.lr > 0, "lr", "must be > 0")
        need(isinstance(self.lr_decay_start, int) and self.lr_decay_start >= 0, "lr_decay_start",
             "must be an integer >= 0")
        need(isinstance(self.lr_decay_end, int) and (self.lr_decay_end == 0 or self.lr_decay_end > self.lr_decay_start),
             "lr_decay_end", f"must be 0 (no decay) or above --lr-decay-start ({self.lr_decay_start})")
        need(0 <= self.lr_final <= self.lr, "lr_final", f"must be in [0, --lr] ([0, {self.lr}])")
        need(0 < self.gamma <= 1, "gamma", "must be in (0, 1]")
        need(0 <= self.rmsprop_alpha < 1, "rmsprop_alpha", "must be in [0, 1)")
        need(self.rmsprop_eps >= 0, "rmsprop_eps", "must be >= 0")
        need(self.rmsprop_eps_root >= 0, "rmsprop_eps_root", "must be >= 0")
        need(self.rmsprop_eps + self.rmsprop_eps_root > 0, "rmsprop_eps",
             "must be > 0 unless --rmsprop-eps-root is (both 0 divides by zero)")
        need(self.entropy_coef >= 0, "entropy_coef", "must be >= 0")
        need(self.critic_coef >= 0, "critic_coef", "must be >= 0")
        need(self.grad_clip >= 0, "grad_clip", "must be >= 0")
        need(self.rmsprop_initial >= 0, "rmsprop_initial", "must be >= 0")
        need(self.init in INITS, "init", f"must be one of {', '.join(INITS)}")
        need(self.loss_scale in LOSS_SCALES, "loss_scale", f"must be one of {', '.join(LOSS_SCALES)}")
        need(self.weight_floor >= 0, "weight_floor", "must be >= 0")
        need(self.entropy_actions in ENTROPY_ACTIONS, "entropy_actions", f"must be one of {', '.join(ENTROPY_ACTIONS)}")
        for name in ("advance_patience", "advance_plateau", "max_restarts"):
            value = getattr(self, name)
            need(isinstance(value, int) and not isinstance(value, bool) and value >= 0, name,
                 "must be an integer >= 0")
        need(0 <= self.advance_floor <= 1, "advance_floor", "must be in [0, 1]")
        need(self.plateau_delta >= 0, "plateau_delta", "must be >= 0")
        need(self.restart_below >= 0, "restart_below", "must be >= 0")
        need(self.l_max_start >= 1, "l_max_start", "must be >= 1")
        need(self.critic in CRITIC_KINDS, "critic", f"must be one of {', '.join(CRITIC_KINDS)}")
        need(self.curriculum in CURRICULA, "curriculum", f"must be one of {', '.join(CURRICULA)}")
        need(self.curriculum_signal is None or self.curriculum_signal in CURRICULUM_SIGNALS, "curriculum_signal",
             f"must be one of {', '.join(CURRICULUM_SIGNALS)}")
        need(self.update in UPDATES, "update", f"must be one of {', '.join(UPDATES)}")
        need(self.sampler_forward in SAMPLER_FORWARDS, "sampler_forward",
             f"must be one of {', '.join(SAMPLER_FORWARDS)}")
        need(self.learner in LEARNER_KERNELS, "learner", f"must be one of {', '.join(LEARNER_KERNELS)}")
        need(self.learner != "fused" or self.update == "ac", "learner", "fused computes the ac rule only (use --update ac)")
        need(self.overlap is None or isinstance(self.overlap, bool), "overlap", "must be true or false")
        need(self.off_policy_correction in OFF_POLICY_CORRECTIONS, "off_policy_correction",
             f"must be one of {', '.join(OFF_POLICY_CORRECTIONS)}")
        need(self.off_policy_correction != "truncated-is" or (self.update == "ac" and self.ray is None
                                                               and self.sampler == "stream"),
             "off_policy_correction", "truncated-is corrects the ac rule under the local streaming sampler "
             "(--update ac, --sampler stream, no --ray)")
        need(self.critic_init in CRITIC_INITS, "critic_init", f"must be one of {', '.join(CRITIC_INITS)}")
        need(self.critic_init == "zeros" or self.critic != "mlp", "critic_init",
             "unit-scaling is for the linear critics (state+task, state), not --critic mlp")
        need(self.learner != "fused" or self.critic != "mlp", "learner", "fused has no kernel for --critic mlp (use --learner torch)")
        need(0 <= self.gae_lambda <= 1, "gae_lambda", "must be in [0, 1]")
        need(0 < self.ppo_clip < 1, "ppo_clip", "must be in (0, 1)")
        need(self.sac_utd > 0, "sac_utd", "must be > 0")
        need(0 < self.sac_tau <= 1, "sac_tau", "must be in (0, 1]")
        need(self.sac_stop_alpha > 0, "sac_stop_alpha", "must be > 0")
        need(self.options is None or (isinstance(self.options, int) and self.options >= 1), "options",
             "must be an integer >= 1")
        need(self.joint_sketch_slots is None or (isinstance(self.joint_sketch_slots, int)
                                                  and not isinstance(self.joint_sketch_slots, bool)
                                                  and self.joint_sketch_slots >= 1),
             "joint_sketch_slots", "must be an integer >= 1 (at least the world's symbols)")
        need(self.controller_init in Q_INITS, "controller_init", f"must be one of {', '.join(Q_INITS)}")
        need(self.controller_init == "zeros" or self.trains_options, "controller_init",
             "is a setting of --agent option-critic --oc-variant authors (its Q controller)")
        need(self.controller_replay in CONTROLLER_REPLAYS, "controller_replay",
             f"must be one of {', '.join(CONTROLLER_REPLAYS)}")
        need(self.controller_replay == "shared" or self.trains_options, "controller_replay",
             "is a setting of --agent option-critic --oc-variant authors (its Q controller)")
        need(self.oc_variant in OC_VARIANTS, "oc_variant", f"must be one of {', '.join(OC_VARIANTS)}")
        need(self.oc_variant == "bacon-precup" or self.agent == "option-critic", "oc_variant",
             "is an option-critic setting (--agent option-critic)")
        need(self.oc_variant == "bacon-precup" or (self.ray is None and self.workers == 1), "oc_variant",
             "authors trains in one process (no --ray)")
        need(self.oc_xi >= 0, "oc_xi", "must be >= 0")
        need(self.oc_baseline in OC_BASELINES, "oc_baseline", f"must be one of {', '.join(OC_BASELINES)}")
        need(self.oc_deliberation_cost >= 0, "oc_deliberation_cost", "must be >= 0")
        for name in ("oc_random_terminate", "oc_double_q"):
            need(isinstance(getattr(self, name), bool), name, "must be true or false")
        need(self.tasks is None or len(self.tasks) > 0, "tasks", "must list at least one task")
        need(self.preset is None or self.preset in SETTINGS_PRESETS, "preset",
             f"must be one of {', '.join(SETTINGS_PRESETS)}")
        need(self.hold_out is None or len(self.hold_out) > 0, "hold_out", "must list at least one task")
        need(self.forced_stop in FORCED_STOPS, "forced_stop", f"must be one of {', '.join(FORCED_STOPS)}")
        need(self.sampler in SAMPLERS, "sampler", f"must be one of {', '.join(SAMPLERS)}")
        need(self.advance_weights in ADVANCE_WEIGHTS, "advance_weights",
             f"must be one of {', '.join(ADVANCE_WEIGHTS)}")
        need(self.forced_stop != "authors" or self.max_subtask_steps is None or self.max_subtask_steps >= 2,
             "max_subtask_steps", "must be >= 2 with --forced-stop authors (the cap-th step is the STOP)")
        need(not (self.sampler == "episodes" and self.update in ("ppo", "sac")), "sampler",
             f"episodes keeps part of the last episode, which --update {self.update} cannot use; use --sampler stream")
        need(self.workers == 1 or self.ray is not None, "workers", "needs --ray (several workers are Ray actors)")
        need(self.workers <= self.num_envs, "workers", f"must be <= --num-envs ({self.num_envs}), each worker steps a share of the copies")
        need(self.ray is None or (isinstance(self.ray, str) and self.ray.strip() != ""), "ray", "must be 'local', 'auto' or a Ray address")
        return self

    def resolve(self, agent_cls: type) -> TrainConfig:
        """A copy with the ``auto`` settings decided for agents of ``agent_cls`` (a run's config.json
        records the outcome, so a resumed run never re-decides).

        ``--learner auto``: fused where the agent has the kernel (``ac_gradients``), the rule is ac
        and the critic linear. ``--off-policy-correction auto``: truncated-is for agents trained by
        the ac rule with a discrete stateless policy (modular, independent, joint) under the local
        streaming sampler, else none. ``--overlap`` unset: on exactly where the correction is.
        Option-critic as the authors ran it (:attr:`trains_options`) is trained by the adaptation
        trainer, which has neither: the torch learner, no correction, no overlap.
        """
        from sketchrl.agents.ac_gradient import CRITIC_LAYOUT

        ac = self.update == "ac" and not getattr(agent_cls, "update_rule", "") and not self.trains_options
        corrects = (ac and getattr(agent_cls, "action_kind", "discrete") == "discrete"
                    and not hasattr(agent_cls, "reset_memory") and self.ray is None and self.sampler == "stream")
        changes: dict[str, Any] = {}
        if self.learner == "auto":
            fused = ac and hasattr(agent_cls, "ac_gradients") and self.critic in CRITIC_LAYOUT
            changes["learner"] = "fused" if fused else "torch"
        if self.off_policy_correction == "auto":
            changes["off_policy_correction"] = "truncated-is" if corrects else "none"
        if self.overlap is None:
            changes["overlap"] = corrects and changes.get("off_policy_correction", self.off_policy_correction) == "truncated-is"
        return dataclasses.replace(self, **changes) if changes else self

    @property
    def trains_options(self) -> bool:
        """Whether the run is option-critic as the authors ran it, trained by the adaptation trainer
        (``sketchrl.training.adaptation.options_trainer``) rather than the shared one."""
        return trains_options(self.agent, self.oc_variant)

    def agent_config(self) -> AgentConfig:
        """The agent's settings taken from this config."""
        return AgentConfig(hidden=self.hidden, stop_bias=self.stop_bias, init=self.init, critic=self.critic,
                           critic_init=self.critic_init, obs_norm=self.obs_norm,
                           joint_sketch_slots=self.joint_sketch_slots,
                           seed=self.seed, options=self.options or default_options(self.world), oc_xi=self.oc_xi,
                           oc_random_terminate=self.oc_random_terminate, oc_baseline=self.oc_baseline,
                           oc_deliberation_cost=self.oc_deliberation_cost,
                           squash="tanh" if self.update == "sac" else "none")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "config") -> TrainConfig:
        """Build from a mapping, rejecting unknown keys (typos) by name."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"{source}: unknown config key(s) {', '.join(map(repr, unknown))}; "
                             f"known keys: {', '.join(sorted(names))}")
        return cls(**dict(data))

    @classmethod
    def load(cls, path: Path | str) -> TrainConfig:
        """A saved ``config.json``; keys it lacks take the values that older versions used (:data:`LEGACY`)."""
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise FileNotFoundError(f"{path}: no such config file") from None
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: not valid JSON ({e})") from None
        if not isinstance(data, dict):
            raise ValueError(f"{path}: expected a JSON object, got {type(data).__name__}")
        return cls.from_dict({**LEGACY, **data}, str(path)).validate()


def progress_mode(value: Any) -> str:
    """A ``--progress`` value as one of :data:`PROGRESS_MODES` (booleans and their spellings: bar / off)."""
    if isinstance(value, bool):
        return "bar" if value else "off"
    low = str(value).lower()
    if low in PROGRESS_MODES:
        return low
    if low in ("1", "true", "yes", "on"):
        return "bar"
    if low in ("0", "false", "no", "off", "none"):
        return "off"
    raise ValueError(f"config: --progress must be one of {', '.join(PROGRESS_MODES)} (or true/false), got {value!r}")


def finite_float(text: str) -> float:
    """argparse type: a float that is not NaN or +-inf."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _progress_arg(text: str) -> str:
    try:
        return progress_mode(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected one of {', '.join(PROGRESS_MODES)} (or true/false), got {text!r}") from None


#: ``train --help`` groups: title -> the config fields shown under it (fields not listed go to "other")
HELP_GROUPS: dict[str, tuple[str, ...]] = {
    "world": ("world", "world_file", "tasks", "max_steps", "max_subtask_steps", "num_envs", "sparse"),
    "agent and model": ("agent", "hidden", "stop_bias", "init", "critic", "critic_init", "joint_sketch_slots",
                        "init_from"),
    "optimiser": ("update", "gamma", "lr", "lr_decay_start", "lr_decay_end", "lr_final", "rmsprop_alpha", "rmsprop_eps", "rmsprop_eps_root", "rmsprop_initial",
                  "entropy_coef", "critic_coef", "grad_clip", "loss_scale", "batch_transitions", "gae_lambda", "ppo_epochs",
                  "ppo_minibatches", "ppo_clip", "sac_batch", "sac_replay", "sac_utd", "sac_start", "sac_tau",
                  "sac_stop_alpha"),
    "curriculum": ("curriculum", "updates_per_round", "l_max_start", "r_good", "weight_floor"),
    "budget and seed": ("episodes", "seed"),
    "output": ("progress", "tensorboard", "threads"),
}


def _bool(text: str) -> bool:
    low = text.lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def add_config_arguments(parser: argparse.ArgumentParser, skip: tuple[str, ...] = ()
                         ) -> dict[str, argparse._ArgumentGroup]:
    """One ``--flag`` per config field (default None = "not given", so overrides can be told apart).

    Flags are grouped as :data:`HELP_GROUPS` says; returns the groups by title (so a
    command can add its own flags to one). A help text that already names its
    default is not given a second "(default: ...)".
    """
    hints = {"int": int, "float": finite_float, "str": str, "bool": _bool}
    titles = {name: title for title, names in HELP_GROUPS.items() for name in names}
    groups: dict[str, argparse._ArgumentGroup] = {}
    for title in (*HELP_GROUPS, "other"):
        groups[title] = parser.add_argument_group(title)
    for f in dataclasses.fields(TrainConfig):
        if f.name in skip:
            continue
        kind = str(f.type).replace(" | None", "")
        meta = f.metadata
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        text = meta["help"] if "default" in meta["help"] or default is None else f"{meta['help']} (default: {default})"
        kw: dict[str, Any] = {"default": None, "dest": f.name, "help": text}
        group = groups[titles.get(f.name, "other")]
        if kind.startswith("list["):
            kw.update(nargs=meta.get("nargs", "+"), type=str, metavar="NAME")
        elif "const" in meta:  # an optional value: ``--flag`` alone means ``const``
            kw.update(nargs="?", const=meta["const"], type=hints[kind], metavar="VALUE")
        else:
            kw["type"] = hints[kind]
            if kind == "bool":
                kw["metavar"] = "BOOL"
        if "choices" in meta and f.name != "progress":
            kw["choices"] = meta["choices"]
        if f.name == "progress":
            kw.update(type=_progress_arg, metavar="{" + ",".join(PROGRESS_MODES) + "}")
        group.add_argument("--" + f.name.replace("_", "-"), **kw)
    return groups


def apply_preset(config: TrainConfig, name: str | None) -> TrainConfig:
    """A copy of ``config`` with the named preset's fields filled in and ``preset`` set (None: unchanged)."""
    if name is None:
        return dataclasses.replace(config)
    if name not in SETTINGS_PRESETS:
        raise ValueError(f"config: unknown --preset {name!r}; known presets: {', '.join(SETTINGS_PRESETS)}")
    return dataclasses.replace(config, **SETTINGS_PRESETS[name], preset=name)


def config_from_args(args: argparse.Namespace, base: TrainConfig | None = None) -> TrainConfig:
    """``base`` (default: the defaults), then ``--preset``'s fields, then every other flag given, validated."""
    cfg = dataclasses.replace(base) if base is not None else TrainConfig()
    cfg = apply_preset(cfg, getattr(args, "preset", None))
    for f in dataclasses.fields(TrainConfig):
        value = getattr(args, f.name, None)
        if value is not None:
            setattr(cfg, f.name, value)
    return cfg.validate()


def overrides_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The config fields the user gave on the command line."""
    return {f.name: getattr(args, f.name) for f in dataclasses.fields(TrainConfig)
            if getattr(args, f.name, None) is not None}
