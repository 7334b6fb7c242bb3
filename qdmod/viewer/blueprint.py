"""The default layout of a qdmod recording in the Rerun viewer.

Left column: the archive heatmap (with the new elites of the batch as white dots; a
second tab shows the raw fitness tensor, values on hover) above four metric plots.
Right column: the lineage graph of the current best (tabs: a summary of the best and
a log line per new best) and, for a task that draws its genomes, the view of the best
genome that its :class:`~qdmod.task.GenomeView` gives (the robot task: the best robot
in 3D). The time panel starts on the "evaluations" timeline.
"""

from __future__ import annotations

from qdmod.optional import optional_import

with optional_import("rerun", extra="rerun", purpose="the Rerun viewer (qdmod.viewer)"):
    import rerun as rr
    import rerun.blueprint as rrb

from qdmod.descriptor_space import DescriptorSpace
from qdmod.viewer.lineage_graph import HEIGHT, WIDTH

#: The metric plots: (title, metric columns).
METRIC_PLOTS = (
    ("fitness", ("best_fitness", "mean_fitness", "batch_best_fitness")),
    ("coverage", ("coverage", "coverage_reachable")),
    ("QD-score", ("qd_score",)),
    ("elites", ("num_elites",)),
)


def _tensor_view(space: DescriptorSpace) -> rrb.TensorView:
    selection = None
    if space.dim >= 2:
        selection = rrb.TensorSliceSelection(
            width=rr.TensorDimensionSelection(0),
            height=rr.TensorDimensionSelection(1, invert=True),
        )
    return rrb.TensorView(
        origin="archive/fitness", name="archive fitness (values)",
        slice_selection=selection,
        scalar_mapping=rrb.TensorScalarMapping(colormap="viridis"),
    )


def default_blueprint(space: DescriptorSpace, genome: rrb.View | None = None
                      ) -> rrb.Blueprint:
    """The layout described in the module docstring.

    Parameters
    ----------
    space : DescriptorSpace
        The task's descriptor space (names the tensor dimensions).
    genome : rerun.blueprint.View, optional
        The view of the best genome (:meth:`qdmod.task.GenomeView.blueprint`), added
        under the lineage; none by default.
    """
    heatmap = rrb.Spatial2DView(
        origin="archive", name="archive",
        contents=["+ $origin/**", "- $origin/fitness"],
    )
    everything = rr.TimeRange(start=rr.TimeRangeBoundary.infinite(),
                              end=rr.TimeRangeBoundary.infinite())
    plots = rrb.Grid(*[
        rrb.TimeSeriesView(origin="metrics", name=title,
                           contents=[f"$origin/{column}" for column in columns],
                           axis_x=rrb.TimeAxis(link="Independent", view_range=everything))
        for title, columns in METRIC_PLOTS
    ], grid_columns=2)
    margin = 40.0
    lineage = rrb.GraphView(
        origin="lineage", name="lineage of the best",
        visual_bounds=rrb.VisualBounds2D(x_range=(-WIDTH / 2 - margin, WIDTH / 2 + margin),
                                         y_range=(-HEIGHT / 2 - margin, HEIGHT / 2 + margin)),
        force_link=rrb.archetypes.ForceLink(enabled=False),
        force_many_body=rrb.archetypes.ForceManyBody(enabled=False),
        force_position=rrb.archetypes.ForcePosition(enabled=False),
        force_collision_radius=rrb.archetypes.ForceCollisionRadius(enabled=False),
        force_center=rrb.archetypes.ForceCenter(enabled=False),
    )
    right: list[rrb.Container | rrb.View] = [rrb.Tabs(
        lineage,
        rrb.TextDocumentView(origin="best", name="best"),
        rrb.TextLogView(origin="events", name="new bests"),
    )]
    if genome is not None:
        right.append(genome)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Tabs(heatmap, _tensor_view(space)), plots, row_shares=[3, 2]),
            rrb.Vertical(*right),
            column_shares=[1, 1],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline="evaluations"),
        collapse_panels=False,
    )
