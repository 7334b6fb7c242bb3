"""Runs the surrogate study's performance runs with and without an ablation, shard by shard.

    python study.py SCALE REPETITIONS SHARD SHARDS BASE_OUT ABLATION ABLATED_OUT

The jobs, in order: for each repetition, SOFO, MOFD and QDSA of the unablated suite
(BASE_OUT), then the runs the ABLATION changes, in ABLATED_OUT. Shard k of n takes every
n-th job, so n processes on n cores fill both suites together, repetition by repetition.
The runs are the ones `qdmod bench paper --scale SCALE --task surrogate --repetitions
REPETITIONS [--ablation ABLATION]` plans: same keys, seeds and parameters.
"""
import dataclasses
import sys
from pathlib import Path

from qdmod.paper.plan import SURROGATE_TASK, plan
from qdmod.paper.runner import execute
from qdmod.paper.scales import SCALES

if __name__ == "__main__":
    scale_name, reps, shard, shards, base, ablation, ablated = sys.argv[1:8]
    scale = dataclasses.replace(SCALES[scale_name], repetitions=int(reps))
    plain = plan(scale, ("performance",), SURROGATE_TASK)
    changed = [s for s in plan(scale, ("performance",), SURROGATE_TASK, ablations=(ablation,))
               if s.strategy_params != next(p for p in plain if p.key == s.key).strategy_params]
    jobs = sorted([(s.repetition, 0, s.strategy, s, Path(base)) for s in plain]
                  + [(s.repetition, 1, s.strategy, s, Path(ablated)) for s in changed],
                  key=lambda j: j[:3])
    for *_, spec, out in jobs[int(shard)::int(shards)]:
        done = execute(spec, out)
        print(f"{out.name}/{spec.key}: {done['status']}, {done['evaluations']} evaluations, "
              f"best {done['best_fitness']:.4g}, {done['seconds']:.0f} s", flush=True)
