"""Like study.py, but the processes share one queue: each claims the next unclaimed job
(an exclusive claim file), so n processes stay busy until the queue is empty.

    python study_queue.py SCALE REPETITIONS CLAIMS_DIR BASE_OUT ABLATION ABLATED_OUT
"""
import dataclasses
import os
import sys
from pathlib import Path

from qdmod.paper.plan import SURROGATE_TASK, plan
from qdmod.paper.runner import execute
from qdmod.paper.scales import SCALES

if __name__ == "__main__":
    scale_name, reps, claims, base, ablation, ablated = sys.argv[1:7]
    scale = dataclasses.replace(SCALES[scale_name], repetitions=int(reps))
    plain = plan(scale, ("performance",), SURROGATE_TASK)
    changed = [s for s in plan(scale, ("performance",), SURROGATE_TASK, ablations=(ablation,))
               if s.strategy_params != next(p for p in plain if p.key == s.key).strategy_params]
    jobs = sorted([(s.repetition, 0, s.strategy, s, Path(base)) for s in plain]
                  + [(s.repetition, 1, s.strategy, s, Path(ablated)) for s in changed],
                  key=lambda j: j[:3])
    Path(claims).mkdir(parents=True, exist_ok=True)
    for *_, spec, out in jobs:
        claim = Path(claims) / f"{out.name}--{spec.key.replace('/', '--')}"
        try:
            os.close(os.open(claim, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            continue
        done = execute(spec, out)
        print(f"{out.name}/{spec.key}: {done['status']}, {done['evaluations']} evaluations, "
              f"best {done['best_fitness']:.4g}, {done['seconds']:.0f} s", flush=True)
