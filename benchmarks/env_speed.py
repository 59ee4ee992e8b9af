"""Craft env speed: the batched world through ``gymnasium.make_vec`` vs the plain Python reference.

    NUMBA_CACHE_DIR=.numba_cache .venv/bin/python benchmarks/env_speed.py [--seconds 3]

Prints env-steps/s (float32 features included) at N = 1, 100 and 2000, the
per-environment Python/NumPy reference (``benchmarks/reference_craft.py``) at
N = 100, their ratio, and the command. Same code as ``sketchrl bench craft``.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from sketchrl.commands import bench


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    bench.add_arguments(parser)
    args = parser.parse_args(argv)
    print("command:", " ".join(shlex.quote(a) for a in [sys.executable, *sys.argv]))
    return bench.run(args)


if __name__ == "__main__":
    sys.exit(main())
