"""The robot task's drawing in the Rerun viewer.

The best robot's boxes per link on its terrain, and its gait, re-simulated
(:meth:`Locomotion.genome_view <qdmod.robots.locomotion.Locomotion.genome_view>` returns
a :class:`RobotView`).

Entities (under ``robot/``):

``robot/terrain``
    The terrain's static boxes and its ground plane as a thin slab, cut to a square of
    half side ``view`` metres around the start (the wall terrain's ground reaches 25 m).
``robot/links/<i>``
    One ``rr.Transform3D`` per link of the realisation (link 0 is the base), its world
    pose over the replay on the ``sim_time`` timeline: position and quaternion as
    PyBullet computes them (the simulation is deterministic, so the replay is the
    evaluation).
``robot/links/<i>/boxes``
    The link's boxes in the link frame (``Link.local_boxes()``). Rect boxes are blue,
    servo base boxes orange and servo moving boxes yellow (the colours of the
    simulator's own rendering). Each box is labelled ``"<module index> <part>"``: a
    servo is one module with two boxes (its base in its parent's link, its moving box
    in its own), so the set of module indices is the set of realised modules.
``robot/trail``
    The path of the base link's origin over the replay.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from qdmod.optional import optional_import
from qdmod.robots.builder import COLOURS
from qdmod.robots.geometry import Realisation, realise
from qdmod.robots.morphology import Morphology
from qdmod.robots.simulation import SimulationResult
from qdmod.robots.terrains import Terrain, make_terrain
from qdmod.task import GenomeView

with optional_import("rerun", extra="rerun", purpose="the robot's drawing in the Rerun viewer"):
    import rerun as rr
    import rerun.blueprint as rrb

#: Colour of the terrain's boxes and ground (RGBA).
TERRAIN_COLOUR = (128, 122, 110, 255)
GROUND_COLOUR = (92, 98, 90, 255)


@dataclass(frozen=True)
class LinkBoxes:
    """The boxes of one link, in the link's frame, as ``rr.Boxes3D`` takes them.

    Attributes
    ----------
    centres, half_sizes : numpy.ndarray
        ``(n, 3)``.
    quaternions : numpy.ndarray
        ``(n, 4)`` ``(x, y, z, w)``.
    colours : numpy.ndarray
        ``(n, 4)`` uint8.
    labels : list of str
        ``"<module index> <part>"`` per box.
    """

    centres: np.ndarray
    half_sizes: np.ndarray
    quaternions: np.ndarray
    colours: np.ndarray
    labels: list[str]


def link_boxes(realisation: Realisation) -> list[LinkBoxes]:
    """One :class:`LinkBoxes` per link of ``realisation``, in link order."""
    out = []
    for link in realisation.links:
        local = link.local_boxes()
        out.append(LinkBoxes(
            centres=np.array([frame.position for frame, _, _ in local]).reshape(-1, 3),
            half_sizes=np.array([half for _, half, _ in local]).reshape(-1, 3),
            quaternions=np.array([frame.quaternion() for frame, _, _ in local]).reshape(-1, 4),
            colours=np.round(np.array([COLOURS[b.part] for b in link.boxes]) * 255)
            .astype(np.uint8).reshape(-1, 4),
            labels=[f"{b.module} {b.part}" for b in link.boxes],
        ))
    return out


def _yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))


def terrain_boxes(terrain: Terrain, view: float = 2.5
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Centres, half sizes, quaternions and colours of the terrain near the start.

    The ground plane becomes a slab 1 cm thick whose top is the plane; axis-aligned
    boxes are cut to the square ``|x|, |y| <= view``; turned boxes (the ripple rings)
    are kept whole when their centre lies in it.
    """
    centres = [(0.0, 0.0, terrain.plane_height - 0.005)]
    halves = [(view, view, 0.005)]
    turns = [(0.0, 0.0, 0.0, 1.0)]
    colours = [GROUND_COLOUR]
    for box in terrain.boxes():
        centre = np.array(box.center, dtype=np.float64)
        half = np.array(box.half_extents, dtype=np.float64)
        if box.yaw == 0.0:
            low = np.maximum(centre[:2] - half[:2], -view)
            high = np.minimum(centre[:2] + half[:2], view)
            if np.any(high <= low):
                continue
            centre[:2], half[:2] = (low + high) / 2, (high - low) / 2
        elif np.any(np.abs(centre[:2]) > view):
            continue
        centres.append(tuple(centre))
        halves.append(tuple(half))
        turns.append(_yaw_quaternion(box.yaw))
        colours.append(TERRAIN_COLOUR)
    return (np.array(centres), np.array(halves), np.array(turns),
            np.array(colours, dtype=np.uint8))


class RobotTask(Protocol):
    """What :class:`RobotView` reads of its task.

    :class:`~qdmod.robots.locomotion.Locomotion` is one; a protocol, so that this module
    need not import the task that imports it.
    """

    @property
    def terrain(self) -> str:
        """The terrain's name (:func:`~qdmod.robots.terrains.make_terrain`)."""

    @property
    def terrain_params(self) -> dict[str, float]:
        """The terrain's parameters."""

    @property
    def timestep(self) -> float:
        """The physics step (s)."""

    @property
    def physics(self) -> object:
        """The physics settings (a PyBullet one has ``servo_base_length``)."""

    def simulate(self, genome: Morphology, record_every: int | None = None
                 ) -> SimulationResult:
        """One simulation of ``genome``, recording link poses every ``record_every``."""


class RobotView(GenomeView):
    """The robot task's :class:`~qdmod.task.GenomeView`.

    It draws the entities of the module docstring, in a 3D view looking at the start.

    Parameters
    ----------
    task : RobotTask
        The task whose robots are drawn (its terrain, and its simulation for the
        gait): a :class:`~qdmod.robots.locomotion.Locomotion`.
    replay_fps : float
        Recorded frames per simulated second of a replay.
    terrain_view : float
        Half side (m) of the square of terrain drawn around the start.
    """

    entity_path = "robot"
    title = "best robot"

    def __init__(self, task: RobotTask, replay_fps: float = 30.0,
                 terrain_view: float = 2.5) -> None:
        self.task = task
        self.replay_fps = float(replay_fps)
        self.terrain_view = float(terrain_view)

    def blueprint(self) -> rrb.Spatial3DView:
        """A 3D view of ``robot``, looking at the start from above and behind."""
        return rrb.Spatial3DView(
            origin=self.entity_path, name=self.title,
            eye_controls=rrb.EyeControls3D(position=(0.45, -0.6, 0.4),
                                           look_target=(0.0, 0.0, 0.05)),
        )

    def log_scene(self, recording: rr.RecordingStream) -> None:
        """Z up, and the terrain around the start (``robot/terrain``), static."""
        terrain = make_terrain(self.task.terrain, **self.task.terrain_params)
        centres, halves, turns, colours = terrain_boxes(terrain, self.terrain_view)
        recording.log("robot", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        recording.log("robot/terrain", rr.Boxes3D(centers=centres, half_sizes=halves,
                                                  quaternions=turns, colors=colours,
                                                  fill_mode="solid"), static=True)

    def log_genome(self, genome: Morphology, recording: rr.RecordingStream,
                   timelines: dict[str, int]) -> list[str]:
        """Re-simulates ``genome`` and logs its boxes, gait and trail.

        Returns its body and replay lines for the summary of the best.
        """
        task = self.task
        every = max(1, round(1.0 / (task.timestep * self.replay_fps)))
        result = task.simulate(genome, record_every=every)
        realisation = realise(genome, servo_base_length=getattr(
            task.physics, "servo_base_length", None))  # a MuJoCo task's physics has none
        recording.log("robot/links", rr.Clear(recursive=True))
        for i, boxes in enumerate(link_boxes(realisation)):
            recording.log(f"robot/links/{i}/boxes", rr.Boxes3D(
                centers=boxes.centres, half_sizes=boxes.half_sizes,
                quaternions=boxes.quaternions, colors=boxes.colours, labels=boxes.labels,
                show_labels=False, fill_mode="solid"))
        trajectory = result.trajectory
        if trajectory is not None and len(trajectory.times):
            poses = trajectory.link_poses
            n = len(trajectory.times)
            indexes = [rr.TimeColumn("sim_time", duration=trajectory.times)]
            indexes += [rr.TimeColumn(timeline, sequence=np.full(n, value))
                        for timeline, value in timelines.items()]
            for i in range(poses.shape[1]):
                recording.send_columns(
                    f"robot/links/{i}", indexes=indexes,
                    columns=rr.Transform3D.columns(translation=poses[:, i, :3],
                                                   quaternion=poses[:, i, 3:]))
            recording.log("robot/trail", rr.LineStrips3D(
                [poses[:, 0, :3]], colors=[(255, 255, 255)], radii=rr.Radius.ui_points(1.0)))
        rects, servos = realisation.counts
        status = result.status if result.error is None else f"{result.status} ({result.error})"
        return [f"* body: {rects} rect and {servos} servo modules, "
                f"{len(realisation.links)} links",
                f"* replay: {status}, {result.fitness:.4g} m"]

