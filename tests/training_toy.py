"""The trainer's toy world: the corridor example world of ``examples/corridor``.

Positions 0 .. W-1; actions left/right; a task's ``ends`` lists the ends to reach
in order ("L" = 0, "R" = W-1), its sketch names the same moves. Features: the
position one-hot, the task progress (ends reached / 2) and a constant 1, both
dense and sparse (``max_active = 3``). ``tests/conftest.py`` puts ``examples/``
on the path.
"""

from __future__ import annotations

import tomllib

import corridor
from corridor.world import CorridorWorld

from sketchrl.spec import parse_world_spec
from sketchrl.training.config import TrainConfig

__all__ = ["SPEC_DATA", "VOLATILE", "WIDTH", "CorridorWorld", "register", "stable", "toy_configs", "toy_spec",
           "toy_toml"]

SPEC_DATA = tomllib.loads(corridor.WORLD_FILE.read_text())
WIDTH = SPEC_DATA["corridor"]["width"]


def toy_spec():
    return parse_world_spec(SPEC_DATA, "corridor.toml")


def toy_toml() -> str:
    return corridor.WORLD_FILE.read_text()


def register(monkeypatch, tmp_path):
    """Make ``--world corridor --world-file <tmp>/corridor.toml`` work; returns the world file."""
    corridor.register()
    path = tmp_path / "corridor.toml"
    path.write_text(toy_toml())
    return path


#: metrics-row keys that depend on the machine, not the run (left out when runs are compared)
VOLATILE = ("wall_seconds", "episodes_per_second", "timing")


def stable(rows):
    """Metrics rows without their :data:`VOLATILE` keys."""
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]


def toy_configs(monkeypatch, tmp_path, **defaults):
    """``config(**kw)``: a small corridor TrainConfig (``defaults``, then ``kw``, over the common base)."""
    world_file = register(monkeypatch, tmp_path)

    def config(**kw):
        base = dict(world="corridor", world_file=str(world_file), episodes=600, num_envs=16,
                    batch_transitions=200, updates_per_round=5, hidden=16, progress=False,
                    tensorboard=False, seed=3)
        return TrainConfig(**{**base, **defaults, **kw})

    return config
