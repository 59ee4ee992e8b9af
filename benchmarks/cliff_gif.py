"""Write a GIF of one cliff episode under random torques (tracking camera, EGL).

    MUJOCO_GL=egl .venv/bin/python benchmarks/cliff_gif.py --task "path 5" --out cliff.gif

Torques are drawn from a seeded generator, smoothed over time so the ant
flails rather than buzzes; STOP is chosen every ``--stop-every`` steps.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from PIL import Image, ImageDraw  # noqa: E402

from sketchrl.env import make_sketch_env  # noqa: E402


def episode_frames(task: str, seed: int, steps: int, stop_every: int) -> list[Image.Image]:
    env = make_sketch_env("cliff", 1, tasks=[task])
    env.reset(seed=seed)
    gen = np.random.default_rng(seed)
    control = np.zeros((1, 8))
    frames = []
    for t in range(steps):
        img = Image.fromarray(env.world.render_rgb(0))
        ImageDraw.Draw(img).text((4, 4), f"{task}  subtask {env.symbol_names[env.symbols()[0]]}  step {t}",
                                 fill=(255, 255, 255))
        frames.append(img)
        control = 0.8 * control + 0.2 * gen.uniform(-1, 1, (1, 8)) * 3
        stop = np.array([int((t + 1) % stop_every == 0)])
        r = env.step({"control": control, "stop": stop})
        if r.terminated[0] or r.truncated[0]:
            frames.append(Image.fromarray(env.world.render_rgb(0)))
            break
    env.world.close()
    return frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="path 5")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=120)
    parser.add_argument("--stop-every", type=int, default=40)
    parser.add_argument("--out", type=Path, default=Path("cliff.gif"))
    args = parser.parse_args()
    frames = episode_frames(args.task, args.seed, args.steps, args.stop_every)
    tmp = args.out.with_suffix(".tmp.gif")
    frames[0].save(tmp, save_all=True, append_images=frames[1:], duration=50, loop=0)
    os.replace(tmp, args.out)
    print(f"wrote {args.out} ({len(frames)} frames)")


if __name__ == "__main__":
    main()
