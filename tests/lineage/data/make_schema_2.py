"""Wrote schema-2/ with qdmod's schema-2 lineage code (run from the checkout's root).

Kept to say how the fixture was made; it needs that code (commit 0d58563), not today's.
"""

import shutil
from pathlib import Path

import qdmod
from qdmod.lineage import LineageStore

out = Path("tests/lineage/data/schema-2")
shutil.rmtree(out, ignore_errors=True)
out.mkdir(parents=True)
# A GA run with genomes, stopped after batch 5, checkpointed after batch 4.
run = out / "ga-stopped"
with qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=3), seed=4, run_dir=run,
                     checkpoint_every=2, lineage_genomes=True,
                     strategy_params={"init_size": 20, "batch_size": 20}) as opt:
    opt.budget = 200
    for _ in range(5):
        opt.step()
# The same store as the schema-2 code read it: what the migration must give back.
store = LineageStore(run / "lineage.sqlite", readonly=True)
store.individuals(genomes=True).to_csv(out / "ga-stopped-individuals.csv", index=False)
store.events().to_csv(out / "ga-stopped-events.csv", index=False)
store.close()
# (The -wal and -shm files the reader left were removed by hand; the WAL was empty.)
