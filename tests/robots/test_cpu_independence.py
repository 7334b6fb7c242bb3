"""A seeded robot evaluation is the same to the bit whichever BLAS kernels the CPU gets.

OpenBLAS picks its kernels per CPU (``OPENBLAS_CORETYPE`` overrides the choice), and
NumPy its SIMD loops (``NPY_DISABLE_CPU_FEATURES`` turns some off). The robot geometry,
its mass properties and principal axes (:mod:`qdmod.robots.small_linalg`) use neither,
so the same robots, each evaluated in a subprocess under other kernels, give the same
builder inputs, final link poses and fitness, compared as ``float.hex``. Under the
LAPACK ``eigh`` used before, the Katmai kernels (``Prescott``) gave other principal
axes than the Haswell ones, in the last bits, and other fitnesses.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

#: Kernels to compare (``OPENBLAS_CORETYPE``) and the CPU flags each needs.
KERNELS = {"Haswell": ("avx2", "fma"), "Zen": ("avx2", "fma"), "Sandybridge": ("avx",),
           "Prescott": ("pni",)}                      # pni: SSE3
#: Random robots: realised modules and servos, drawn in this order from one generator.
RANDOM_SIZES = [(6, 3), (10, 5), (16, 8)]
#: qdmod 0.1 elites (tests/robots/data/legacy_elites.json) evaluated under its physics.
LEGACY_ROBOTS = (2, 6)
SIM_SECONDS, WARMUP_SECONDS = 3.0, 1.0
ROOT = Path(__file__).resolve().parents[2]


def _hex(value: Any) -> Any:
    """``value`` with every float as ``float.hex``, arrays and tuples as lists."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, float):
        return value.hex()
    if isinstance(value, list | tuple):
        return [_hex(v) for v in value]
    if isinstance(value, dict):
        return {k: _hex(v) for k, v in value.items()}
    return value


def _record_builder_calls(calls: list) -> None:
    """Makes ``pybullet.createMultiBody`` and ``changeDynamics`` log their arguments."""
    import pybullet

    made, changed = pybullet.createMultiBody, pybullet.changeDynamics

    def create(*args: Any, **kwargs: Any) -> int:
        calls.append(_hex({k: v for k, v in kwargs.items() if k != "physicsClientId"}))
        return made(*args, **kwargs)

    def change(*args: Any, **kwargs: Any) -> None:
        calls.append(_hex([list(args), {k: v for k, v in kwargs.items()
                                        if k != "physicsClientId"}]))
        changed(*args, **kwargs)

    pybullet.createMultiBody, pybullet.changeDynamics = create, change


def probe() -> dict[str, Any]:
    """The builder inputs, final link poses and fitness of every robot, as hex.

    Run in a subprocess: it patches PyBullet to record what the builder passes it.
    """
    from benchmarks.random_robots import realised_robot
    from qdmod.robots.encoding import from_json
    from qdmod.robots.physics import LEGACY_PHYSICS
    from qdmod.robots.simulation import World, simulate

    calls: list = []
    _record_builder_calls(calls)
    rng = np.random.default_rng(20261215)
    randoms = {f"random {n} modules": realised_robot(rng, n, s) for n, s in RANDOM_SIZES}
    elites = json.loads((ROOT / "tests" / "robots" / "data" / "legacy_elites.json")
                        .read_text())["robots"]
    legacy = {f"legacy {k}": from_json(json.dumps(elites[k]["genome"])) for k in LEGACY_ROBOTS}
    out: dict[str, Any] = {}
    for physics, robots in ((None, randoms), (LEGACY_PHYSICS, legacy)):
        with World("flat", physics=physics) as world:
            for name, morphology in robots.items():
                calls.clear()
                last: dict[str, np.ndarray] = {}

                def keep(robot: Any, k: int, last: dict = last) -> None:
                    last["poses"] = robot.link_poses()

                result = simulate(world, morphology, SIM_SECONDS, WARMUP_SECONDS, on_step=keep)
                out[name] = {"fitness": _hex(float(result.fitness)), "builder": list(calls),
                             "poses": _hex(last["poses"])}
    return out


def _kernel_names() -> list[str]:
    """OpenBLAS's names of the kernels this process loaded (empty if unknown)."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return []
    return sorted({str(i.get("architecture")) for i in threadpool_info()
                   if i.get("internal_api") == "openblas"})


SCRIPT = f"""
import importlib.util, json, sys
spec = importlib.util.spec_from_file_location("cpu_test", {str(Path(__file__))!r})
module = importlib.util.module_from_spec(spec); spec.loader.exec_module(module)
print(json.dumps({{"kernels": module._kernel_names(), "robots": module.probe()}}))
"""


def _run(env: dict[str, str]) -> dict[str, Any]:
    done = subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True,
                          text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT), **env})
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _variants() -> dict[str, dict[str, str]]:
    """Environments to compare: each runnable kernel, and one with NumPy's AVX2 loops off."""
    flags = set(Path("/proc/cpuinfo").read_text().split()) if Path("/proc/cpuinfo").exists() \
        else set()
    out = {k: {"OPENBLAS_CORETYPE": k} for k, needs in KERNELS.items()
           if flags.issuperset(needs)}
    try:
        from numpy._core._multiarray_umath import __cpu_features__  # NumPy >= 2
    except ImportError:
        return out
    if __cpu_features__.get("X86_V3") and "Prescott" in out:
        out["Prescott, NumPy without X86_V3"] = {"OPENBLAS_CORETYPE": "Prescott",
                                                 "NPY_DISABLE_CPU_FEATURES": "X86_V3"}
    return out


@pytest.mark.skipif(sys.platform != "linux", reason="OPENBLAS_CORETYPE and /proc/cpuinfo")
def test_robots_are_the_same_under_every_kernel() -> None:
    variants = _variants()
    if len(variants) < 2:
        pytest.skip(f"this CPU runs only the kernels {sorted(variants)}")
    runs = {name: _run(env) for name, env in variants.items()}
    first, *others = runs
    reference = runs[first]["robots"]
    for name in others:
        for robot, want in reference.items():
            got = runs[name]["robots"][robot]
            for part in ("builder", "poses", "fitness"):
                assert got[part] == want[part], (
                    f"{robot}: the {part} under {name} (OpenBLAS {runs[name]['kernels']}) "
                    f"differ from those under {first} (OpenBLAS {runs[first]['kernels']})")
