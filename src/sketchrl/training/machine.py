"""What a run ran on: the CPU and the library builds that decide its floating-point rounding.

A seed fixes every random draw, so a run repeats bit for bit on the same CPU
with the same builds of torch, numpy and numba. On another CPU the same
kernels may take other vector paths (torch picks AVX2 or AVX-512 at run time,
numba compiles for the CPU it runs on) and round differently in the last bit;
reinforcement learning amplifies such a difference within a round or two
into other episodes and other numbers. Each run folder therefore records
these facts in ``machine.json`` (one entry per start and per ``--resume``,
:func:`record_start`),
and a resume on a machine whose facts differ says so
(docs/experiments.md, "What the same seed repeats").
"""

from __future__ import annotations

import datetime
import os
import platform
from importlib import metadata
from pathlib import Path

from sketchrl.training import runs

#: the facts whose difference can change a run's numbers (the others only describe the machine)
ROUNDING_KEYS = ("cpu", "cpu_capability", "torch", "numpy", "numba", "mujoco")


def cpu_model(cpuinfo: Path | str = "/proc/cpuinfo") -> str:
    """The CPU's model name (Linux: ``/proc/cpuinfo``; elsewhere what :mod:`platform` knows)."""
    try:
        for line in Path(cpuinfo).read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def machine_facts() -> dict[str, str | int]:
    """This machine and the builds a run here uses, as a flat JSON-ready mapping (absent packages left out)."""
    import torch

    facts: dict[str, str | int] = {
        "cpu": cpu_model(),
        "cpu_capability": str(torch.backends.cpu.get_cpu_capability()),
        "cores": os.cpu_count() or 0,
        "os": platform.platform(),
        "python": platform.python_version(),
    }
    for package in ("sketchrl", "torch", "numpy", "numba", "mujoco"):
        version = _version(package)
        if version is not None:
            facts[package] = version
    return facts


def rounding_differences(there: dict[str, object], here: dict[str, object]) -> list[str]:
    """``"key: 'a' there, 'b' here"`` for each fact of :data:`ROUNDING_KEYS` that differs (keys absent in
    ``there``, as in a record written before the key existed, are not counted)."""
    return [f"{key}: {there[key]!r} there, {here.get(key)!r} here"
            for key in ROUNDING_KEYS if key in there and there[key] != here.get(key)]


def describe(facts: dict[str, str | int] | None = None) -> str:
    """One line naming the machine, for benchmark output: cores, CPU, its vector path, Python."""
    facts = machine_facts() if facts is None else facts
    return (f"{facts['cores']} cores ({facts['cpu']}, torch {facts.get('torch', '?')} on "
            f"{facts['cpu_capability']}), Python {facts['python']}")


def record_start(run_dir: Path | str, episodes: int, facts: dict[str, str | int] | None = None) -> str | None:
    """Append this start's entry to ``run_dir/machine.json``; on a resume whose rounding facts differ from
    the run's last start, a line saying so (None otherwise)."""
    facts = machine_facts() if facts is None else facts
    before = runs.read_machine(run_dir)
    started = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    runs.write_machine(run_dir, [*before, {"episodes": int(episodes), "started": started, **facts}])
    if not before:
        return None
    changed = rounding_differences(before[-1], facts)
    if not changed:
        return None
    at = before[-1].get("episodes")
    return (f"{Path(run_dir) / runs.MACHINE}: this run's last start "
            f"({f'at {at:,} episodes' if isinstance(at, int) else 'earlier'}) "
            f"was on another CPU or library build ({'; '.join(changed)}); it goes on deterministically here, "
            f"but from now on its numbers can differ from those of the same run continued there "
            f"(docs/experiments.md, \"What the same seed repeats\")")
