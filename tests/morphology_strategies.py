"""Hypothesis strategies for morphology trees, shared by the morphology tests."""

from __future__ import annotations

from hypothesis import strategies as st

from qdmod.robots.controller import BOUNDS, PARAMETERS, WaveController
from qdmod.robots.morphology import Module, Morphology

controllers = st.builds(
    WaveController,
    *(st.floats(BOUNDS[p][0], BOUNDS[p][1], allow_nan=False) for p in PARAMETERS),
)


@st.composite
def leaves(draw: st.DrawFn) -> Module:
    """A random childless module."""
    kind = draw(st.sampled_from(["rect", "servo"]))
    controller = draw(controllers) if kind == "servo" else None
    return Module(kind, draw(st.integers(0, 3)), controller)


@st.composite
def morphologies(draw: st.DrawFn, max_modules: int = 20, max_depth: int = 4) -> Morphology:
    """A random valid tree within the limits (modules added at drawn free sites)."""
    m = Morphology(Module("rect", draw(st.integers(0, 3))))
    for _ in range(draw(st.integers(0, max_modules - 1))):
        sites = m.sites(max_depth)
        if not sites:
            break
        site = sites[draw(st.integers(0, len(sites) - 1))]
        site.parent.children[site.face] = draw(leaves())
    return m
