"""Wrote schema-3/ with qdmod's schema-3 lineage code (run from the checkout's root).

Kept to say how the fixture was made; it needs that code (commit 8bbe06f, where the
``individuals`` table names its descriptor columns ``descriptor_0`` ...), not today's.
"""

import shutil
from pathlib import Path

import qdmod
from qdmod.lineage import LineageStore

out = Path("tests/lineage/data/schema-3")
shutil.rmtree(out, ignore_errors=True)
out.mkdir(parents=True)
# A GA run with genomes, stopped after batch 3, checkpointed after batch 2.
run = out / "ga-stopped"
with qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=3), seed=4, run_dir=run,
                     checkpoint_every=2, lineage_genomes=True,
                     strategy_params={"init_size": 10, "batch_size": 10}) as opt:
    opt.budget = 100
    for _ in range(3):
        opt.step()
# The store as the schema-3 code read it: what the migration must give back.
with LineageStore(run / "lineage.sqlite", readonly=True) as store:
    store.individuals(genomes=True).to_csv(out / "ga-stopped-individuals.csv", index=False)
    store.events().to_csv(out / "ga-stopped-events.csv", index=False)
for leftover in run.glob("lineage.sqlite-*"):  # an empty WAL, if a reader left one
    leftover.unlink()
(run / "run.lock").unlink(missing_ok=True)
