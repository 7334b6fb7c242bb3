"""Runs the medium surrogate suite's performance runs repetition by repetition (every
strategy's r0, then r1, ...), so that a partial suite compares the strategies."""
import sys
from pathlib import Path

from qdmod.paper.cli import _check_suite
from qdmod.paper.plan import SURROGATE_TASK, plan
from qdmod.paper.runner import execute
from qdmod.paper.scales import SCALES

if __name__ == "__main__":
    out = Path(sys.argv[1])
    scale = SCALES["medium"]
    _check_suite(out, scale.name, task=SURROGATE_TASK)
    specs = plan(scale, ("performance", "genealogy"), SURROGATE_TASK)
    for spec in sorted(specs, key=lambda s: (s.repetition, s.strategy)):
        done = execute(spec, out)
        print(f"{spec.key}: {done['status']}, {done['evaluations']} evaluations, best "
              f"{done['best_fitness']:.4g}, {done['seconds']:.0f} s", flush=True)
