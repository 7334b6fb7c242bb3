"""How long ``import qdmod`` takes, and which heavy packages it loads.

Every figure is the median over ``--repeats`` fresh interpreters (``python -c "import
qdmod"``, the wall time of the import alone, measured inside the interpreter so that
its own start-up is left out); the interpreter's start-up and ``import numpy`` alone are
measured the same way for scale. Then one more fresh interpreter reports which of
:data:`HEAVY` are in ``sys.modules`` after ``import qdmod`` (none of pyribs, pymoo, DEAP,
numba and PyBullet should be: they are loaded on first use) and, with ``-X
importtime``, the slowest modules of the import::

    python -m benchmarks.import_time [--repeats 7]

Target (issue 29, item 8): ``import qdmod`` under 0.6 s on a quiet machine; the load
average is printed with the figures, which are noisy under load.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from typing import Any

from benchmarks.measurement import Measurement, at_most
from benchmarks.sphere_overhead import load_average

#: Target: seconds of ``import qdmod`` in a fresh interpreter on a quiet machine.
TARGET_SECONDS = 0.6
#: Packages that ``import qdmod`` must not load (they are loaded on first use).
LAZY = ("ribs", "pymoo", "deap", "numba", "pybullet", "pandas")
#: Packages whose presence after ``import qdmod`` is reported.
HEAVY = (*LAZY, "scipy", "sklearn", "gymnasium", "mujoco", "rerun",
         "matplotlib", "dask", "tqdm")

_TIMED = """
import json, sys, time
start = time.perf_counter()
import {module}
seconds = time.perf_counter() - start
print(json.dumps({{"seconds": seconds,
                  "loaded": sorted(m for m in {heavy!r} if m in sys.modules)}}))
"""


def import_once(module: str = "qdmod", python: str = sys.executable) -> dict[str, Any]:
    """``import module`` in a fresh interpreter: its seconds and the heavy packages loaded.

    Parameters
    ----------
    module : str
        What to import (``"pass"`` would fail: give a module, e.g. ``"sys"`` for none).
    python : str
        The interpreter.

    Returns
    -------
    dict
        ``seconds`` (float) and ``loaded`` (the names of :data:`HEAVY` in
        ``sys.modules`` afterwards).

    Raises
    ------
    RuntimeError
        If the import fails (with its error output).
    """
    code = _TIMED.format(module=module, heavy=HEAVY)
    done = subprocess.run([python, "-c", code], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"import {module} failed: {done.stderr.strip()}")
    return dict(json.loads(done.stdout.strip().splitlines()[-1]))


def slowest_modules(module: str = "qdmod", top: int = 12,
                    python: str = sys.executable) -> list[tuple[str, float]]:
    """The ``top`` modules of ``python -X importtime -c "import module"`` by cumulative time.

    Returns
    -------
    list of (str, float)
        Module name and cumulative seconds, slowest first.
    """
    done = subprocess.run([python, "-X", "importtime", "-c", f"import {module}"],
                          capture_output=True, text=True, check=True)
    rows = []
    for line in done.stderr.splitlines():
        parts = line.split("|")
        if len(parts) != 3 or not parts[1].strip().isdigit():
            continue
        rows.append((parts[2].rstrip(), int(parts[1]) / 1e6))
    return sorted(rows, key=lambda row: -row[1])[:top]


def import_time_figures(repeats: int = 7) -> dict[str, Any]:
    """Median seconds of ``import qdmod``, of ``import numpy`` and of nothing, interleaved.

    Returns
    -------
    dict
        ``qdmod``, ``numpy``, ``nothing`` (median seconds), ``qdmod_all`` (every
        run's seconds), ``loaded`` (heavy packages after ``import qdmod``), ``load``
        (the 1-minute load average at the end).
    """
    runs: dict[str, list[float]] = {"qdmod": [], "numpy": [], "nothing": []}
    loaded: list[str] = []
    for _ in range(repeats):
        for name, module in (("qdmod", "qdmod"), ("numpy", "numpy"), ("nothing", "sys")):
            figures = import_once(module)
            runs[name].append(float(figures["seconds"]))
            if name == "qdmod":
                loaded = list(figures["loaded"])
    return {**{name: statistics.median(values) for name, values in runs.items()},
            "qdmod_all": runs["qdmod"], "loaded": loaded, "load": load_average()}


def import_time_measurements(figures: dict[str, Any]) -> list[Measurement]:
    """The performance-table rows of :func:`import_time_figures`.

    Returns
    -------
    list of Measurement
    """
    repeats = len(figures["qdmod_all"])
    lazy = [name for name in figures["loaded"] if name in LAZY]
    return [
        Measurement("import", f"import qdmod, fresh interpreter, median of {repeats}",
                    figures["qdmod"], "s", at_most(TARGET_SECONDS)),
        Measurement("import", f"import numpy, fresh interpreter, median of {repeats}",
                    figures["numpy"], "s"),
        Measurement("import", f"of {', '.join(LAZY)}: loaded by import qdmod", len(lazy),
                    "packages", at_most(0)),
        Measurement("import", "load average (1 min) at the end", figures["load"], ""),
    ]


def main() -> None:
    """Prints the medians, the heavy packages loaded and the slowest modules."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--top", type=int, default=12)
    args = parser.parse_args()
    print(f"load average at the start: {load_average():.2f}")
    figures = import_time_figures(args.repeats)
    print(f"fresh interpreters, median of {args.repeats} (interleaved), seconds of the "
          "import alone")
    print(f"  import qdmod  {figures['qdmod']:.3f}  (target < {TARGET_SECONDS:g} on a quiet "
          f"machine; runs {', '.join(f'{s:.3f}' for s in figures['qdmod_all'])})")
    print(f"  import numpy  {figures['numpy']:.3f}")
    print(f"  import sys    {figures['nothing']:.3f}")
    lazy = [name for name in figures["loaded"] if name in LAZY]
    print(f"heavy packages loaded by import qdmod: {', '.join(figures['loaded']) or 'none'}")
    print(f"of them loaded on first use only ({', '.join(LAZY)}): "
          f"{'none loaded' if not lazy else 'LOADED: ' + ', '.join(lazy)}")
    print("slowest modules of import qdmod (-X importtime, cumulative, one run):")
    for name, seconds in slowest_modules(top=args.top):
        print(f"  {seconds:7.3f} s  {name}")
    print(f"load average at the end: {figures['load']:.2f}")


if __name__ == "__main__":
    main()
