"""The cliff world (docs/paper.md section 5): the MuJoCo ant walking a raised, narrow path.

Description
    Gymnasium's Ant-v5 robot on a path of boxes raised above the floor; a
    task's sketch is the path's shape, one straight segment per compass
    symbol. Walking off the edge ends the episode; the goal is the tile at
    the path's end.

Action Space
    Through the env: ``Dict({"control": Box(-1, 1, (8,)), "stop": Discrete(2)})``,
    the eight hinge torques and the STOP flag of the sketch layer.

Observation Space
    ``{"features": Box(-10, 10, (46,)), "task": Discrete(24), "symbol":
    Discrete(4)}``: the torso's pose and velocities, the joints, and the path
    ahead in the robot's frame (table below).

Rewards
    Per step the world's progress along the path, minus a torque cost, plus
    an alive bonus, or the fall penalty (parts below); the sketch layer adds
    ``goal_reward`` at the final STOP when the torso is over the goal tile.

Starting State
    Segment lengths drawn from ``[segment_min, segment_max]``, the ant at the
    path's start ``start_height`` above it in Gymnasium's pose with the hinges
    clipped into their ranges, with Ant-v5's initial-state noise
    (``reset_noise``; the quaternion renormalised, the hinges kept in range);
    all from the copy's stream (:mod:`sketchrl.rng`).

Episode End
    Termination: a fall (torso below the path top + ``fall_height``, or upside
    down), or the final STOP. Truncation: 600 steps, or a forced STOP after
    200 steps of one subtask (``[world]`` of ``cliff.toml``).

Registered Tasks
    ``sketchrl/Cliff-v0`` with ``task=`` one of ``path 0`` .. ``path 23``
    (one to three segments, in ``cliff.toml``). Needs the ``mujoco`` extra.

Every task's sketch is its path: one straight segment per compass symbol
(``N`` = +y, ``E`` = +x, ``S`` = -y, ``W`` = -x, the table ``[cliff]
directions`` of ``cliff.toml``). Each episode draws every segment's length
uniformly from ``[segment_min, segment_max]`` (default 2 .. 4 m) from the
copy's own random stream, then Gymnasium's Ant-v5 initial-state noise.

Design (full version in ``docs/cliff.md``):

* **one MjModel and one MjData per copy.** The model holds a pool of K path
  boxes (K = longest sketch) and a goal tile; at reset the copy's boxes are
  moved, turned and sized for its path (``geom_pos/quat/size`` plus the
  bounding volumes ``geom_rbound/geom_aabb`` the collision broad phase
  reads, and ``geom_sameframe = 0`` so the rotation is used; the mid-phase
  is off, see :mod:`sketchrl.worlds.cliff.model`), unused boxes are hidden
  (parked at ``hidden_depth`` below the floor) and stop colliding. Box k covers segment k
  and reaches ``path_width / 2`` past both of its ends (square corners); the
  boxes are columns from the floor to ``path_height``.
* **stepping**: ``frame_skip`` MuJoCo steps per env step (0.05 s). The
  state of every copy lives in one (N, nstate) array (``state``; ``qpos`` and
  ``qvel`` are views of it); ``[cliff] stepper = "rollout"`` advances all
  acting copies in one ``mujoco.rollout`` call on ``num_threads`` threads,
  ``"mj_step"`` in a Python loop per copy over a thread pool (the old path).
* **fall**: the torso centre is below the path top + ``fall_height``, or the
  torso is upside down. It terminates the episode with ``fall_penalty``.
* **goal**: the torso is over the goal tile (the last ``path_width`` square of
  the path) and has not fallen. The large goal reward is the sketch layer's
  ``goal_reward``, paid at the final STOP when the goal holds; with
  ``[cliff] goal_on_forced_stop = false`` (the world file's) only at a chosen
  one. Reaching the tile pays nothing by itself, and over the tile the alive
  bonus becomes ``goal_step_reward`` (-0.05, a time cost), so the final
  subpolicy must learn to stop there (docs/cliff.md, the STOP trap).

Per-step world reward, its parts (:meth:`CliffWorld.reward_parts`)::

    progress = progress_weight * (s_t - s_{t-1})   s: continuous arc length of the
                                                   torso on the path (m), corners
                                                   blended (path._progress)
    control  = -control_weight * sum(control**2)
    alive    = alive_weight if not fallen (goal_step_reward over the goal tile)
    fall     = fall_penalty if fallen (and the episode ends)

Constants (constructor arguments; ``make_world("cliff", n, progress_weight=2)``):
``progress_weight`` 1.0 per metre, ``alive_weight`` 0.05 per step (Ant-v5's
+1 per step for staying up, in our units: Ant-v5 pays 1 per unit of forward
velocity, i.e. 20 per metre at 0.05 s a step), ``control_weight`` 0.005 (a
fifth of Ant-v5's scaled 0.025), ``fall_penalty`` -1.0, ``goal_reward`` 5.0
(about the progress of a whole two-segment path). Why an alive bonus: STOP
ends a one-segment episode, so when a beginner's expected return is negative
(falls, torque cost) the policy learns to STOP at once and never walks -- a
PPO run with ``alive_weight`` 0 did exactly that within 120k steps. Geometry and physics constants are world-file data
(``[cliff]`` in ``cliff.toml``).

Features (fixed size, 46 for the ant; all in the robot's frame where it
matters, clipped to [-10, 10]; no contact forces):

====  ==================================================================
0     torso height above the path top
1-3   torso z axis in the world frame (3)
4-5   heading: torso x axis projected on the floor, (cos, sin) of the yaw
6-13  joint positions (8 hinges); 14-21 joint velocities (8)
22-24 torso linear velocity in the heading frame; 25-27 angular velocity
28-29 direction of the current (nearest) segment, heading frame
30-31 direction of the next segment, heading frame (0, 0 on the last)
32    signed lateral offset from the segment's centre line (left +);
      the edges are at +- path_width / 2
33    metres left to the end of the current segment; 34 to the goal
35-44 5 points of the centre line, 0.5 m apart ahead of the torso's
      projection (clamped at the goal), relative to the torso, heading frame
45    1 if the torso is over the goal tile
====  ==================================================================

With ``[cliff] features = "terrain"`` rows 28 onwards are ``terrain_rays``
(8) distances instead, in the world frame: ray r points at angle 2 pi r / R
from east (E, NE, N, ... SE) and measures how far the path's surface reaches
from the torso's floor position, capped at ``terrain_range`` (4 m), 0 off
the path. Nothing there names the goal or the next segment, so the corner at
the end of a segment looks to the subpolicy walking it like the end of a
path (docs/cliff.md, "Features").
"""

from __future__ import annotations

import copy
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import gymnasium as gym
import numpy as np

if not os.environ.get("DISPLAY"):
    # headless machines render through EGL; mujoco reads this when imported
    os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco  # noqa: E402
from mujoco import rollout as mj_rollout  # noqa: E402

from sketchrl.spec import WorldFileError, WorldSpec, optional_choice, require
from sketchrl.worlds.base import World
from sketchrl.worlds.cliff import path as cliff_path
from sketchrl.worlds.cliff.model import INTEGRATORS, box_name, cliff_xml

PARTS = ("progress", "control", "alive", "fall")
#: how the copies are stepped: ``rollout`` = one ``mujoco.rollout`` call over
#: all acting copies (C++ thread pool, no Python per copy); ``mj_step`` = a
#: Python loop of ``mujoco.mj_step`` per copy, split over a thread pool (the
#: pre-issue-12 path, kept for side-by-side measurements)
STEPPERS = ("rollout", "mj_step")
#: the features the policies read: ``path`` = proprioception and the nearest
#: segment, the next segment, the goal and centre-line lookahead points in the
#: heading frame (46 floats); ``segment`` = the same 46 floats describing the
#: segment of the sketch step being executed as if the path ended there
#: (equal to ``path`` on one-segment paths); ``terrain`` = proprioception and rays in the
#: world frame measuring how far the path's surface reaches (28 + terrain_rays),
#: which describe a corner and a goal alike (docs/cliff.md, "Features")
FEATURE_SETS = ("path", "segment", "terrain")
#: how far the progress part counts: ``none`` = the whole path; ``segment`` = up to the end of the sketch
#: pointer's segment, so walking past a corner pays only after the STOP that hands over (docs/cliff.md)
PROGRESS_CAPS = ("none", "segment")
#: the state vector the world keeps per copy (time, qpos, qvel, act, mocap, plugin)
STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


class CliffSettings:
    """The ``[cliff]`` table of a world file, checked."""

    FLOATS = ("segment_min", "segment_max", "path_width", "path_height", "fall_height",
              "start_height", "reset_noise", "timestep", "lookahead_spacing", "hidden_depth",
              "hidden_half_size", "goal_half_thickness")
    CAMERA = ("distance", "elevation", "azimuth")
    INTS = ("frame_skip", "lookahead_points")

    def __init__(self, spec: WorldSpec):
        path = spec.path
        table = require(spec.raw, "cliff", dict, path, "")
        for key in self.FLOATS:
            value = require(table, key, (int, float), path, "cliff")
            setattr(self, key, float(value))
        for key in self.INTS:
            value = require(table, key, int, path, "cliff")
            if value < 1:
                raise WorldFileError(path, f"cliff.{key}", f"must be >= 1, got {value}")
            setattr(self, key, value)
        for key in ("path_width", "path_height", "timestep", "lookahead_spacing", "hidden_depth",
                    "hidden_half_size", "goal_half_thickness"):
            if getattr(self, key) <= 0:
                raise WorldFileError(path, f"cliff.{key}", f"must be > 0, got {getattr(self, key)}")
        if not 0 < self.segment_min <= self.segment_max:
            raise WorldFileError(path, "cliff.segment_min",
                                 f"need 0 < segment_min <= segment_max, got {self.segment_min}, {self.segment_max}")
        camera = require(table, "camera", dict, path, "cliff")
        #: the tracking camera of :meth:`CliffWorld.render_rgb`: distance (m), elevation, azimuth (degrees)
        self.camera = tuple(float(require(camera, key, (int, float), path, "cliff.camera")) for key in self.CAMERA)
        if not self.camera[0] > 0:
            raise WorldFileError(path, "cliff.camera.distance", f"must be > 0, got {self.camera[0]}")
        #: the STOP trap (docs/cliff.md): the alive part over the goal tile (None: alive_weight), and
        #: whether a forced final STOP pays the goal reward
        value = table.get("goal_step_reward")
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise WorldFileError(path, "cliff.goal_step_reward", f"expected a number, got {value!r}")
        self.goal_step_reward = None if value is None else float(value)
        self.goal_on_forced_stop = table.get("goal_on_forced_stop", True)
        if not isinstance(self.goal_on_forced_stop, bool):
            raise WorldFileError(path, "cliff.goal_on_forced_stop",
                                 f"expected true or false, got {self.goal_on_forced_stop!r}")
        #: the bail-out (docs/cliff.md): paid by a final STOP that does not complete the path
        value = table.get("failed_stop_reward", 0.0)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise WorldFileError(path, "cliff.failed_stop_reward", f"expected a number, got {value!r}")
        self.failed_stop_reward = float(value)
        #: the goal holds only while the torso moves at most this fast (m/s, horizontally; absent: any
        #: speed): a skill that ends at rest hands the next one an ant that can turn (docs/cliff.md)
        value = table.get("goal_max_speed")
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0):
            raise WorldFileError(path, "cliff.goal_max_speed", f"expected a number > 0, got {value!r}")
        self.goal_max_speed = float("inf") if value is None else float(value)
        #: a push at reset (m/s; 0: none): the torso starts moving at U(0, start_speed) within 90 degrees
        #: of the first segment's direction, as a skill inherits the ant at a corner (docs/cliff.md)
        value = table.get("start_speed", 0.0)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
            raise WorldFileError(path, "cliff.start_speed", f"expected a number >= 0, got {value!r}")
        self.start_speed = float(value)
        #: how far the progress part may count, one of :data:`PROGRESS_CAPS` (default ``none``: the whole
        #: path); ``segment``: the arc length counts up to the end of the segment the sketch pointer is on
        self.progress_cap = optional_choice(table, "progress_cap", PROGRESS_CAPS, path, "cliff")
        #: which features the policies read, one of :data:`FEATURE_SETS` (default ``path``)
        self.features = optional_choice(table, "features", FEATURE_SETS, path, "cliff")
        #: the ``terrain`` set's rays: how many (evenly spaced, the first pointing east) and their range (m)
        self.terrain_rays = table.get("terrain_rays", 8)
        if isinstance(self.terrain_rays, bool) or not isinstance(self.terrain_rays, int) or self.terrain_rays < 1:
            raise WorldFileError(path, "cliff.terrain_rays", f"expected an integer >= 1, got {self.terrain_rays!r}")
        value = table.get("terrain_range", 4.0)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise WorldFileError(path, "cliff.terrain_range", f"expected a number > 0, got {value!r}")
        self.terrain_range = float(value)
        #: how the copies are stepped, one of :data:`STEPPERS` (default ``rollout``)
        self.stepper = optional_choice(table, "stepper", STEPPERS, path, "cliff")
        self.integrator = require(table, "integrator", str, path, "cliff")
        if self.integrator not in INTEGRATORS:
            raise WorldFileError(path, "cliff.integrator",
                                 f"expected one of {', '.join(INTEGRATORS)}, got {self.integrator!r}")
        directions = require(table, "directions", dict, path, "cliff")
        self.directions: dict[str, np.ndarray] = {}
        for symbol in spec.symbols:
            if symbol not in directions:
                raise WorldFileError(path, "cliff.directions", f"no direction for symbol {symbol!r}")
            v = np.asarray(directions[symbol], dtype=np.float64) if isinstance(directions[symbol], list) else None
            if v is None or v.shape != (2,) or not np.isfinite(v).all() or np.linalg.norm(v) == 0:
                raise WorldFileError(path, f"cliff.directions.{symbol}",
                                     f"expected a non-zero [x, y] pair, got {directions[symbol]!r}")
            self.directions[symbol] = v / np.linalg.norm(v)


class CliffWorld(World):
    """N copies of the ant on its path (see the module docstring for every constant)."""

    name = "cliff"
    continuous = True
    feature_low = -10.0
    feature_high = 10.0

    def __init__(
        self,
        spec: WorldSpec,
        num_envs: int,
        progress_weight: float = 1.0,
        control_weight: float = 0.005,
        alive_weight: float = 0.05,
        fall_penalty: float = -1.0,
        goal_reward: float = 5.0,
        num_threads: int | None = None,
        render_size: tuple[int, int] = (240, 320),
        stepper: str | None = None,
        goal_step_reward: float | None = None,
        goal_on_forced_stop: bool | None = None,
        failed_stop_reward: float | None = None,
    ):
        super().__init__(spec, num_envs)
        self.settings = cfg = CliffSettings(spec)
        self.progress_weight = float(progress_weight)
        self.control_weight = float(control_weight)
        self.alive_weight = float(alive_weight)
        self.fall_penalty = float(fall_penalty)
        self.goal_reward = float(goal_reward)
        #: the alive part while the torso is over the goal tile (world file ``[cliff] goal_step_reward``;
        #: absent: ``alive_weight``, the pre-issue-12 reward)
        self.goal_step_reward = float(self.alive_weight if cfg.goal_step_reward is None else cfg.goal_step_reward) \
            if goal_step_reward is None else float(goal_step_reward)
        #: whether a *forced* final STOP on the goal still pays ``goal_reward`` (the sketch layer reads
        #: it; world file ``[cliff] goal_on_forced_stop``, absent: true as in the grid worlds)
        self.goal_on_forced_stop = cfg.goal_on_forced_stop if goal_on_forced_stop is None else bool(goal_on_forced_stop)
        #: paid (by the sketch layer) at a final STOP, chosen or forced, that does not complete the
        #: path; world file ``[cliff] failed_stop_reward``, absent: 0
        self.failed_stop_reward = cfg.failed_stop_reward if failed_stop_reward is None else float(failed_stop_reward)
        if num_threads is not None and num_threads < 1:
            raise ValueError(f"num_threads must be >= 1, got {num_threads}")
        self.num_threads = int(num_threads) if num_threads is not None else min(2, os.cpu_count() or 1)
        self.render_size = render_size
        #: ``rollout`` or ``mj_step`` (:data:`STEPPERS`); None = the world file's ``[cliff] stepper``
        self.stepper = cfg.stepper if stepper is None else stepper
        if self.stepper not in STEPPERS:
            raise ValueError(f"stepper must be one of {', '.join(STEPPERS)}, got {self.stepper!r}")
        n = self.num_envs

        self.num_boxes = k = spec.max_sketch_length
        base = mujoco.MjModel.from_xml_string(cliff_xml(k, cfg.integrator, cfg.timestep))
        self.models = [base] + [copy.copy(base) for _ in range(n - 1)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self.box_ids = np.array([mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_GEOM, box_name(j))
                                 for j in range(k)])
        self.goal_id = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_GEOM, "goal")
        self.torso_id = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, "torso")
        self.nq, self.nv, self.nu = base.nq, base.nv, base.nu
        #: the torque controls, named by their joints (continuous: STOP is not among them)
        self.action_names = tuple(mujoco.mj_id2name(base, mujoco.mjtObj.mjOBJ_JOINT, int(j))
                                  for j in base.actuator_trnid[:, 0])
        self.qpos0 = base.qpos0.copy()
        self.top = cfg.path_height
        #: half-length (m) of the band where the progress arc length turns a corner
        self.blend = min(cfg.path_width, cfg.segment_min) / 2
        # the start pose: Gymnasium's qpos0 has the ankles at 0, outside their
        # +-(30, 70) degree ranges; starting there, the limit constraints throw the
        # legs across their range into the other limit and can flip a fresh ant
        # (Euler). Start them at the nearest limit and keep the noisy pose inside.
        hinges = [j for j in range(base.njnt)
                  if base.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and base.jnt_limited[j]]
        self._joint_adr = base.jnt_qposadr[hinges].astype(np.int64)
        self._joint_low = base.jnt_range[hinges, 0].copy()
        self._joint_high = base.jnt_range[hinges, 1].copy()
        self.start_qpos = self.qpos0.copy()
        self.start_qpos[self._joint_adr] = np.clip(self.qpos0[self._joint_adr], self._joint_low, self._joint_high)
        if cfg.features == "terrain":
            angles = 2 * np.pi * np.arange(cfg.terrain_rays) / cfg.terrain_rays
            self.ray_dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
            self.feature_size = cliff_path.proprio_size(self.nq, self.nv) + cfg.terrain_rays
        else:
            self.ray_dirs = np.zeros((0, 2))
            self.feature_size = cliff_path.feature_size(self.nq, self.nv, cfg.lookahead_points)

        self.task_lengths = spec.sketch_table()[1]
        self.task_dirs = np.zeros((len(spec.tasks), k, 2))
        for t, task in enumerate(spec.tasks):
            for j, symbol in enumerate(task.sketch):
                self.task_dirs[t, j] = cfg.directions[symbol]

        self.points = np.zeros((n, k + 1, 2))
        self.dirs = np.zeros((n, k, 2))
        self.lengths = np.zeros((n, k))
        self.cum = np.zeros((n, k + 1))
        self.nseg = np.zeros(n, np.int64)
        self.s = np.zeros(n)
        # the canonical physics state of every copy, (N, nstate) in MuJoCo's
        # FULLPHYSICS layout (time, qpos, qvel, ...); qpos and qvel are views
        # into it, read by the numba feature and reward kernels
        self.nstate = mujoco.mj_stateSize(base, STATE_SPEC)
        self.state = np.zeros((n, self.nstate))
        self._state_off = mujoco.mj_stateSize(base, mujoco.mjtState.mjSTATE_TIME)
        self._bind_state_views()
        self._synced = np.ones(n, bool)  # datas[i] holds state[i] (rollout steps only the array)
        self._rollout: Any = None
        self._scratch: list[mujoco.MjData] = []
        skip = cfg.frame_skip
        self._ctrl_buf = np.zeros((n, skip, self.nu))
        self._out_buf = np.zeros((n, skip, self.nstate))
        self._warm_buf = np.zeros((n, self.nv))
        self._sens_buf = np.zeros((n, skip, base.nsensordata))
        self.control = np.zeros((n, self.nu))
        self._qpos_noise = np.zeros((n, self.nq))
        self._qvel_noise = np.zeros((n, self.nv))
        self.parts = np.zeros((n, len(PARTS)))
        self._reward = np.zeros(n, np.float32)
        self._terminated = np.zeros(n, bool)
        self._goal = np.zeros(n, bool)
        self._all_rows = np.arange(n)
        #: the sketch layer's pointer (bind_sketch_step), read by the ``segment`` features and
        #: ``progress_cap = "segment"``; -1s (``_nearest``): the nearest segment, the whole path
        self._sketch_step: np.ndarray | None = None
        self._nearest = np.full(n, -1, np.int32)
        self._pool: ThreadPoolExecutor | None = None
        self._control_space: gym.spaces.Box | None = None
        self._renderer: Any = None
        reset_all = np.ones(n, bool)
        self.reset(reset_all, np.zeros(n, np.int32), np.arange(n, dtype=np.uint64))

    # --- state ------------------------------------------------------------
    def reset(self, mask: np.ndarray, tasks: np.ndarray, states: np.ndarray) -> None:
        cfg = self.settings
        cliff_path.draw_episodes(mask, tasks, states, self.task_dirs, self.task_lengths,
                                 cfg.segment_min, cfg.segment_max, cfg.reset_noise,
                                 self.points, self.dirs, self.lengths, self.cum, self.nseg,
                                 self._qpos_noise, self._qvel_noise, cfg.start_speed)
        half_w = cfg.path_width / 2
        half_h = self.top / 2
        hidden, goal_h = cfg.hidden_half_size, cfg.goal_half_thickness
        for i in np.flatnonzero(mask):
            m, d = self.models[i], self.datas[i]
            for j, g in enumerate(self.box_ids):
                if j < self.nseg[i]:
                    a, b = self.points[i, j], self.points[i, j + 1]
                    dx, dy = self.dirs[i, j]
                    size = (self.lengths[i, j] / 2 + half_w, half_w, half_h)
                    yaw = np.arctan2(dy, dx)
                    _place_box(m, g, ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2, half_h), yaw, size, True)
                else:
                    _place_box(m, g, (0.0, 0.0, -cfg.hidden_depth - j), 0.0, (hidden,) * 3, False)
            end = self.points[i, self.nseg[i]]
            _place_box(m, self.goal_id, (end[0], end[1], self.top + goal_h), 0.0, (half_w, half_w, goal_h), False)
            m.geom_rgba[self.goal_id, 3] = 1.0
            mujoco.mj_resetData(m, d)
            q = self.start_qpos + self._qpos_noise[i]
            q[2] = self.top + cfg.start_height + self._qpos_noise[i, 2]
            q[3:7] /= np.linalg.norm(q[3:7])  # the noise leaves the quaternion off unit length
            q[self._joint_adr] = np.clip(q[self._joint_adr], self._joint_low, self._joint_high)
            d.qpos[:] = q
            d.qvel[:] = self._qvel_noise[i]
            mujoco.mj_forward(m, d)
            mujoco.mj_getState(m, d, self.state[i], STATE_SPEC)
            self._synced[i] = True
        rows = np.flatnonzero(mask)
        cliff_path.project_rows(rows, self.qpos, self.points, self.dirs, self.lengths, self.cum,
                                self.nseg, self.s, self.blend)
        self.parts[rows] = 0.0

    def step(self, actions: Any, acting: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        control = np.asarray(actions, dtype=np.float64)
        if control.shape != (self.num_envs, self.nu):
            raise ValueError(f"expected control of shape {(self.num_envs, self.nu)}, got {control.shape}")
        if not np.isfinite(control[acting]).all():
            raise ValueError("control contains NaN or infinite values")
        np.clip(control, -1.0, 1.0, out=self.control)
        rows = np.flatnonzero(acting)
        if len(rows):
            self._step_rows(rows)
        cfg = self.settings
        capped = cfg.progress_cap == "segment" and self._sketch_step is not None
        cliff_path.step_rewards(acting, self.qpos, self.control, self.points, self.dirs, self.lengths,
                                self.cum, self.nseg, self._sketch_step if capped else self._nearest,
                                self.s, self.top, cfg.fall_height,
                                self.progress_weight, self.control_weight, self.alive_weight,
                                self.fall_penalty, self.parts, self._reward, self._terminated, self.blend,
                                self.goal_step_reward, cfg.path_width / 2)
        return self._reward, self._terminated

    def _step_rows(self, rows: np.ndarray) -> None:
        """Advance copies ``rows`` by one env step (``frame_skip`` substeps) with ``self.control``."""
        if self.stepper == "rollout":
            self._rollout_rows(rows)
        elif self.num_threads == 1 or len(rows) == 1:
            self._mj_step_rows(rows)
        else:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(self.num_threads, thread_name_prefix="cliff")
            list(self._pool.map(self._mj_step_rows, np.array_split(rows, self.num_threads)))

    def _rollout_rows(self, rows: np.ndarray) -> None:
        """One ``mujoco.rollout`` call over copies ``rows``: per-copy models, one scratch MjData per thread.

        The C++ thread pool steps the copies with no Python per copy; the
        result's last substep becomes the copies' state. The solver's
        warmstart is not part of the state, so every env step starts it from
        zero (``initial_warmstart``): deterministic, and the same for a copy
        stepped alone or in any batch, on any number of threads; it differs
        from a persistent ``mj_step`` loop by ~1e-9 after 40 env steps (1e-13 after 10).
        """
        if self._rollout is None:
            threads = self.num_threads if self.num_threads > 1 else 0  # 0: in the calling thread
            self._rollout = mj_rollout.Rollout(nthread=threads)
            self._scratch = [mujoco.MjData(self.models[0]) for _ in range(max(threads, 1))]
        n, skip = len(rows), self.settings.frame_skip
        if n == self.num_envs:
            models, state, out = self.models, self.state, self._out_buf
            ctrl = self._ctrl_buf
            ctrl[:] = self.control[:, None, :]
        else:
            models = [self.models[i] for i in rows]
            state, out = self.state[rows], self._out_buf[:n]
            ctrl = self._ctrl_buf[:n]
            ctrl[:] = self.control[rows][:, None, :]
        self._rollout.rollout(models, self._scratch, state, ctrl, skip_checks=True, nstep=skip,
                              initial_warmstart=self._warm_buf[:n], state=out, sensordata=self._sens_buf[:n],
                              control_spec=mujoco.mjtState.mjSTATE_CTRL.value)
        if n == self.num_envs:
            self.state[:] = out[:, -1]
        else:
            self.state[rows] = out[:, -1]
        self._synced[rows] = False

    def _mj_step_rows(self, rows: np.ndarray) -> None:
        skip = self.settings.frame_skip
        for i in rows:
            m, d = self.models[i], self.datas[i]
            d.ctrl[:] = self.control[i]
            mujoco.mj_step(m, d, skip)
            mujoco.mj_getState(m, d, self.state[i], STATE_SPEC)

    def _bind_state_views(self) -> None:
        off = self._state_off
        self.qpos = self.state[:, off:off + self.nq]
        self.qvel = self.state[:, off + self.nq:off + self.nq + self.nv]

    def data(self, i: int) -> mujoco.MjData:
        """Copy ``i``'s MjData holding its current state (forward-computed; for rendering and inspection)."""
        if not self._synced[i]:
            m, d = self.models[i], self.datas[i]
            mujoco.mj_setState(m, d, self.state[i], STATE_SPEC)
            mujoco.mj_forward(m, d)
            self._synced[i] = True
        return self.datas[i]

    def goal_reached(self, tasks: np.ndarray) -> np.ndarray:
        cfg = self.settings
        cliff_path.goal_flags(self.qpos, self.qvel, self.points, self.nseg, cfg.path_width / 2, self.top,
                              cfg.fall_height, cfg.goal_max_speed, self._goal)
        return self._goal

    def reward_parts(self, i: int) -> dict[str, float]:
        """The last step's world-reward parts of copy ``i`` (they sum to its world reward)."""
        return {name: float(self.parts[i, p]) for p, name in enumerate(PARTS)}

    def write_features(self, out: np.ndarray, rows: np.ndarray | None = None) -> None:
        rows = self._all_rows if rows is None else np.asarray(rows)
        cfg = self.settings
        if cfg.features == "terrain":
            cliff_path.write_terrain_features(rows, self.qpos, self.qvel, self.points, self.dirs, self.lengths,
                                              self.nseg, self.top, cfg.path_width / 2, self.ray_dirs,
                                              cfg.terrain_range, self.feature_high, out)
            return
        steps = self._sketch_step if cfg.features == "segment" and self._sketch_step is not None \
            else self._nearest
        cliff_path.write_features(rows, self.qpos, self.qvel, self.points, self.dirs, self.lengths,
                                  self.cum, self.nseg, self.top, cfg.path_width / 2,
                                  cfg.lookahead_points, cfg.lookahead_spacing, self.feature_high, out, steps)

    def bind_sketch_step(self, step: np.ndarray) -> None:
        """The ``segment`` features describe segment ``step[i]`` (the sketch layer's pointer) of copy i."""
        if step.shape != (self.num_envs,):
            raise ValueError(f"expected a sketch step per copy, shape ({self.num_envs},), got {step.shape}")
        self._sketch_step = step

    def set_state(self, i: int, qpos: np.ndarray, qvel: np.ndarray | None = None) -> None:
        """Put copy ``i``'s ant in a given state (tests, demos); the path stays."""
        m, d = self.models[i], self.data(i)
        d.qpos[:] = qpos
        d.qvel[:] = 0.0 if qvel is None else qvel
        mujoco.mj_forward(m, d)
        mujoco.mj_getState(m, d, self.state[i], STATE_SPEC)
        rows = np.array([i])
        cliff_path.project_rows(rows, self.qpos, self.points, self.dirs, self.lengths, self.cum,
                                self.nseg, self.s, self.blend)

    def path_points(self, i: int) -> np.ndarray:
        """The (n + 1, 2) vertices of copy ``i``'s path, start first."""
        return self.points[i, : self.nseg[i] + 1].copy()

    # --- spaces -------------------------------------------------------------
    def control_space(self) -> gym.Space:
        # built once: the sketch layer asks for it on every step
        if self._control_space is None:
            self._control_space = gym.spaces.Box(-1.0, 1.0, (self.nu,), np.float32)
        return self._control_space

    # --- rendering ------------------------------------------------------------
    def render_ansi(self, i: int) -> str:
        x, y, z = self.qpos[i, :3]
        pts = " -> ".join(f"({p[0]:.1f}, {p[1]:.1f})" for p in self.path_points(i))
        total = self.cum[i, self.nseg[i]]
        return (f"path {pts}\ntorso ({x:.2f}, {y:.2f}, {z - self.top:+.2f} above the path)   "
                f"progress {self.s[i]:.2f} / {total:.2f} m")

    def render_rgb(self, i: int) -> np.ndarray:
        """An (H, W, 3) picture of copy ``i`` from a camera tracking the torso (needs MUJOCO_GL=egl)."""
        if self._renderer is None:
            height, width = self.render_size
            self._renderer = mujoco.Renderer(self.models[0], height, width)
            self._camera = mujoco.MjvCamera()
            self._camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            self._camera.trackbodyid = self.torso_id
            self._camera.distance, self._camera.elevation, self._camera.azimuth = self.settings.camera
            self._vopt = mujoco.MjvOption()
        mujoco.mjv_updateScene(self.models[i], self.data(i), self._vopt, None, self._camera,
                               mujoco.mjtCatBit.mjCAT_ALL.value, self._renderer.scene)
        return self._renderer.render()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
        if self._rollout is not None:
            self._rollout.close()
            self._rollout = None
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_pool"] = None
        state["_rollout"] = None
        state["_scratch"] = []
        state["_renderer"] = None
        state.pop("_camera", None)
        state.pop("_vopt", None)
        del state["qpos"], state["qvel"]  # views into state: rebound on unpickling
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind_state_views()


def _place_box(m: mujoco.MjModel, g: int, pos, yaw: float, size, collides: bool) -> None:
    """Move, turn (about z) and size box geom ``g``, keeping the broad phase's bounds right."""
    m.geom_pos[g] = pos
    m.geom_quat[g] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    # the compiler flagged the placeholder as sharing its body's orientation,
    # which would make MuJoCo skip our rotation
    m.geom_sameframe[g] = 0
    m.geom_size[g] = size
    m.geom_rbound[g] = float(np.linalg.norm(size))
    m.geom_aabb[g] = (0.0, 0.0, 0.0, *size)
    m.geom_contype[g] = 1 if collides else 0
    m.geom_conaffinity[g] = 1 if collides else 0
    m.geom_rgba[g, 3] = 1.0 if collides else 0.0
