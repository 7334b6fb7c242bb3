"""A run's life outside the loop: the callbacks its arguments ask for, and resuming it.

:class:`qdmod.Optimizer` only loops (ask, evaluate, tell, callbacks). What makes a run
persistent lives here: :func:`~qdmod.run.own_callbacks.own_callbacks` turns the
Optimizer's ``lineage=`` and ``checkpoint_every=`` arguments into the lineage recorder
and the checkpointer (ordinary :class:`~qdmod.Callback` objects), and
:mod:`qdmod.run.resume` builds an Optimizer from a run folder, from its checkpoint or,
for a run stopped before its first one, from its ``config.json``;
:mod:`qdmod.run.arguments` checks the arguments a run is built from, each bad one a
clear error naming it.
"""
