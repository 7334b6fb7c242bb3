"""A robot run evaluated on a local Dask cluster, and the same run in-process.

`executor=client` sends every batch to the Dask workers, cut into chunks of genomes
(pickled, as plain data). Each worker process keeps the first copy of the task it
receives, so the simulator that copy builds on first use serves every later
evaluation. The workers have one thread each: threads of one worker would share its
copy of the task, and so its simulator. On a real cluster only the `Client` changes:
`Client("tcp://HOST:8786")`, or the client of a `dask_jobqueue.SLURMCluster` (see
docs/scaling.md).

Seeded runs do not depend on where they are evaluated: the script checks that the
in-process run gives the same metrics, bit for bit.

    python examples/dask_local_cluster.py [OUT_DIR]                             # 2 x 200 robots
    QDMOD_EXAMPLE_BUDGET=smoke python examples/dask_local_cluster.py [OUT_DIR]  # 2 x 40, short

Saves the Dask run to OUT_DIR (default `runs/examples/dask`).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from dask.distributed import Client, LocalCluster

import qdmod
from qdmod.paper import paper_task

SMOKE = os.environ.get("QDMOD_EXAMPLE_BUDGET") == "smoke"
EVALUATIONS = 40 if SMOKE else 200
SIZES = {"init_size": 20, "batch_size": 20} if SMOKE else {"init_size": 100, "batch_size": 50}


def main(out: Path) -> None:
    task = paper_task("map-elites", terrain="flat",
                      sim_seconds=0.5 if SMOKE else 20.0,
                      warmup_seconds=0.25 if SMOKE else 2.0)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        with qdmod.Optimizer("map-elites", task, seed=1, executor=client,
                             strategy_params=SIZES) as opt:
            on_dask = opt.run(EVALUATIONS)
            on_dask.save(out)
    with qdmod.Optimizer("map-elites", task, seed=1, strategy_params=SIZES,
                         lineage=False) as opt:
        in_process = opt.run(EVALUATIONS)
    columns = ["evaluations", "best_fitness", "coverage", "qd_score", "num_elites"]
    same = on_dask.metrics[columns].equals(in_process.metrics[columns])
    last = on_dask.metrics.iloc[-1]
    print(f"dask: {int(last.evaluations)} evaluations, best fitness {last.best_fitness:.4f} m, "
          f"{int(last.num_elites)} elites -> {out}")
    print(f"identical to the in-process run: {same}")


if __name__ == "__main__":  # needed: the cluster's worker processes import this file
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("runs/examples/dask"))
