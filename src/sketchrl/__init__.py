"""sketchrl: modular multitask reinforcement learning guided by policy sketches."""

from sketchrl.env import SketchEnv, SketchVectorEnv, make_sketch_env, make_world, register_envs
from sketchrl.sketch import SketchVecEnv
from sketchrl.spec import Task, WorldFileError, WorldSpec, load_world_spec

__version__ = "0.1.0"

register_envs()

__all__ = [
    "SketchEnv",
    "SketchVecEnv",
    "SketchVectorEnv",
    "Task",
    "WorldFileError",
    "WorldSpec",
    "load_world_spec",
    "make_sketch_env",
    "make_world",
    "register_envs",
]
