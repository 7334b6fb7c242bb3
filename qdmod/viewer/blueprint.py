"""The default layout of a qdmod recording in the Rerun viewer.

Left column: the archive heatmap (with the new elites of the batch as white dots; a
second tab shows the raw fitness tensor, values on hover) above four metric plots.
Every series has its own name and colour (:data:`qdmod.viewer.colours.SERIES_STYLE`,
logged with the recording as ``rr.SeriesLines``); the plots have no legend, which
Rerun can only draw over the data: a plot's title names its series and their colours
(the legend can be turned back on in the view's properties).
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
from qdmod.viewer.colours import SERIES_STYLE
from qdmod.viewer.lineage_graph import HEIGHT, WIDTH

#: The metric plots: (title, metric columns).
METRIC_PLOTS = (
    ("fitness", ("best_fitness", "batch_best_fitness", "mean_fitness")),
    ("coverage", ("coverage", "coverage_reachable")),
    ("QD-score", ("qd_score",)),
    ("elites", ("num_elites",)),
)


def plot_title(title: str, columns: tuple[str, ...]) -> str:
    """A metric plot's title: ``title`` and, for several series, their names and colours.

    ``plot_title("coverage", ("coverage", "coverage_reachable"))`` is
    ``"coverage: all cells green, reachable yellow"``; short enough (under 45
    characters) not to be cut in a quarter of a 1600-pixel window.
    """
    if len(columns) == 1:
        return title
    return f"{title}: " + ", ".join(f"{SERIES_STYLE[c].title_name} {SERIES_STYLE[c].colour_name}"
                                    for c in columns)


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
        rrb.TimeSeriesView(origin="metrics", name=plot_title(title, columns),
                           contents=[f"$origin/{column}" for column in columns],
                           axis_x=rrb.TimeAxis(link="Independent", view_range=everything),
                           plot_legend=rrb.PlotLegend(visible=False))
        for title, columns in METRIC_PLOTS
    ], grid_columns=2)
    # The layout's box; twice as tall when the lineage has the column to itself, so
    # that the layout starts at the top of the view there too.
    bottom = HEIGHT / 2 if genome is not None else HEIGHT * 1.5
    lineage = rrb.GraphView(
        origin="lineage", name="lineage of the best",
        visual_bounds=rrb.VisualBounds2D(x_range=(-WIDTH / 2, WIDTH / 2),
                                         y_range=(-HEIGHT / 2, bottom)),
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
