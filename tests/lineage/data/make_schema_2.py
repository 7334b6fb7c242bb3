"""Writes tests/lineage/data/schema-2: stores written by qdmod's schema-2 lineage code."""
import shutil, sys
from pathlib import Path
import qdmod
from qdmod.lineage import LineageStore
out = Path("tests/lineage/data/schema-2")
shutil.rmtree(out, ignore_errors=True); out.mkdir(parents=True)
# 1. a GA run with genomes, stopped after batch 5, checkpointed after batch 4
run = out / "ga-stopped"
with qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=3), seed=4, run_dir=run, checkpoint_every=2,
                     lineage_genomes=True, strategy_params={"init_size": 20, "batch_size": 20}) as opt:
    opt.budget = 200
    for _ in range(5):
        opt.step()
# the same store read by the schema-2 code: what the migration must give back
store = LineageStore(run / "lineage.sqlite", readonly=True)
store.individuals(genomes=True).to_csv(out / "ga-stopped-individuals.csv", index=False)
store.events().to_csv(out / "ga-stopped-events.csv", index=False)
store.close()
