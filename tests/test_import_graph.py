"""qdmod's import graph, read from the source (issue 30, measured): no import circles,
at most 5 arrows running back up a floor.

The graph, the rooms and the floors are :mod:`benchmarks.import_graph`'s (its
``LAYERS`` is the order of the floors); ``python -m benchmarks.import_graph --list``
prints the figures and every offending import.
"""

from __future__ import annotations

import pytest

from benchmarks.import_graph import LAYERS, build, circle_arrows, circles, figures, room

#: Arrows running from a lower floor to a higher one, at most (issue 30).
MOST_ARROWS_BACK_UP = 5

GRAPH = build()


def _listed(found: list[list[str]], by_room: bool = False) -> str:
    return "\n".join(" <-> ".join(c) + "\n" + "\n".join(
        "    " + a.text() for a in circle_arrows(GRAPH, c, by_room=by_room)) for c in found)


def test_every_room_stands_on_one_floor() -> None:
    placed = [r for rooms in LAYERS for r in rooms]
    assert len(placed) == len(set(placed)), "a room stands on two floors"
    assert GRAPH.rooms() <= set(placed), sorted(GRAPH.rooms() - set(placed))


def test_the_graph_sees_deferred_and_type_only_imports() -> None:
    arrows = {(a.source, a.target): a for a in GRAPH.arrows}
    # deferred: Locomotion.genome_view imports its viewer when asked
    assert arrows["qdmod.robots.locomotion", "qdmod.robots.rerun_view"].deferred
    assert any(a.type_only for a in GRAPH.arrows)
    assert all(room(m) != "logging" for m in GRAPH.modules)  # aliases are no rooms
    assert "qdmod.checkpoint" not in GRAPH.modules


@pytest.mark.parametrize(("pair", "run_time"), [
    (("qdmod.lineage._write_batches", "qdmod.lineage.batch_rows"), False),  # circle 3
    (("qdmod.robots.locomotion", "qdmod.robots.rerun_view"), False),  # circle 4
    # circle 1: callbacks still name the Optimizer for the type checker
    (("qdmod.optimizer", "qdmod.callbacks"), True),
])
def test_the_circles_the_issue_names_are_broken(pair: tuple[str, str], run_time: bool,
                                                ) -> None:
    together = [c for c in circles(GRAPH.edges(run_time=run_time)) if set(pair) <= set(c)]
    assert not together, _listed(together)


def test_errors_import_nothing_of_qdmod() -> None:  # circle 2
    assert not [a.text() for a in GRAPH.arrows if a.source == "qdmod.errors"]


def test_no_import_circle_between_modules() -> None:
    found = circles(GRAPH.edges())
    assert not found, f"{len(found)} import circles:\n{_listed(found)}"


def test_no_import_circle_between_rooms() -> None:
    found = circles(GRAPH.room_edges())
    assert not found, f"{len(found)} import circles between rooms:\n" \
                      f"{_listed(found, by_room=True)}"


def test_few_arrows_run_back_up() -> None:
    upward = GRAPH.upward()
    pairs = {(a.source, a.target) for a in upward}
    assert len(pairs) <= MOST_ARROWS_BACK_UP, (
        f"{len(pairs)} imports run from a lower floor to a higher one:\n"
        + "\n".join(a.text() for a in upward))


def test_the_figures_print(capsys: pytest.CaptureFixture[str]) -> None:
    from benchmarks.import_graph import main

    main([])
    assert f"{'modules':38} {figures(GRAPH)['modules']:5d}" in capsys.readouterr().out
