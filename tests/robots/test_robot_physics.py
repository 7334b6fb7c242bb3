"""The physics promises of the robot benchmark, in real PyBullet."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from qdmod.robots.controller import BOUNDS, PARAMETERS, WaveController
from qdmod.robots.examples import two_servo_walker
from qdmod.robots.geometry import mass_properties
from qdmod.robots.modules import FRICTION, JOINT_LIMIT, MAX_VELOCITY, RECT_SIZE
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.physics import Physics
from qdmod.robots.simulation import MAX_ROOT_SPEED, World, simulate

TERRAINS = ("flat", "wall", "ripple")


def random_tree(seed: int, size: int) -> Morphology:
    """A random tree: modules of random kind, rotation and controller at random sites."""
    rng = np.random.default_rng(seed)
    morphology = Morphology()
    for _ in range(size - 1):
        sites = morphology.sites()
        site = sites[rng.integers(len(sites))]
        if rng.random() < 0.5:
            params = [rng.uniform(*BOUNDS[name]) for name in PARAMETERS]
            module = Module("servo", int(rng.integers(4)), WaveController(*params))
        else:
            module = Module("rect", int(rng.integers(4)))
        site.parent.children[site.face] = module
    return morphology


def walker() -> Morphology:
    """The hand-built two-servo walker of :mod:`qdmod.robots.examples`."""
    return two_servo_walker()


@pytest.fixture(scope="module")
def worlds():
    made = {name: World(name) for name in TERRAINS}
    yield made
    for world in made.values():
        world.close()


def test_builder_gives_pybullet_the_mass_properties_of_the_boxes(worlds):
    world = worlds["flat"]
    robot = world.add(random_tree(7, 12))
    try:
        c = world.client
        assert robot.n_joints == len(robot.realisation.links) - 1 >= 2
        pieces = robot.built.plan.pieces
        assert len(pieces) == p.getNumJoints(robot.body, physicsClientId=c) + 1
        assert sum(len(q.boxes) for q in pieces) == len(robot.realisation.boxes)
        for piece in pieces:
            mass, com, tensor = mass_properties(piece.local_boxes())
            info = p.getDynamicsInfo(robot.body, piece.index - 1, physicsClientId=c)
            assert info[0] == pytest.approx(mass)
            assert info[1] == FRICTION                  # base link included
            np.testing.assert_allclose(info[3], com, atol=1e-12)
            rot = np.array(p.getMatrixFromQuaternion(info[4])).reshape(3, 3)
            np.testing.assert_allclose(rot @ np.diag(info[2]) @ rot.T, tensor, atol=1e-12)
        for body in world.terrain_bodies:
            assert p.getDynamicsInfo(body, -1, physicsClientId=c)[1] == FRICTION
            if piece.index:   # PyBullet's tree is the plan's, in the plan's order
                joint = p.getJointInfo(robot.body, piece.index - 1, physicsClientId=c)
                assert joint[16] == piece.parent - 1
                assert joint[2] == (p.JOINT_REVOLUTE if piece.revolute else p.JOINT_FIXED)
        # Link frames at rest are the realisation's, moved to the spawn point.
        poses = robot.link_poses()
        for link, pose in zip(robot.realisation.links, poses, strict=True):
            np.testing.assert_allclose(pose[:3], link.frame.position, atol=1e-6)
    finally:
        robot.remove()


def test_collision_shapes_are_made_once(worlds):
    world = worlds["wall"]
    morphology = random_tree(11, 10)
    world.add(morphology).remove()
    made = world.shapes.created
    for _ in range(3):
        world.add(morphology).remove()
    assert world.shapes.created == made


def test_visual_shapes_for_rendering(worlds):
    world = worlds["flat"]
    rects = Morphology()
    rng = np.random.default_rng(5)
    for _ in range(19):                              # a big rigid link of Rects
        sites = rects.sites()
        site = sites[rng.integers(len(sites))]
        site.parent.children[site.face] = Module("rect")
    for morphology in (random_tree(9, 12), rects):
        robot = world.add(morphology, visuals=True)
        links = {v[1] for v in p.getVisualShapeData(robot.body, physicsClientId=world.client)}
        assert links == {piece.index - 1 for piece in robot.built.plan.pieces}
        robot.remove()


@pytest.mark.parametrize("terrain", TERRAINS)
def test_resting_robots_do_not_sink(worlds, terrain):
    world = worlds[terrain]
    plus = Morphology(Module("rect", children={f: Module("rect")
                                               for f in ("front", "left", "right", "back")}))
    holding = Morphology(Module("rect", children={
        "front": Module("servo", 0, WaveController(0.0), {"front": Module("rect")}),
        "back": Module("servo", 2, WaveController(0.0))}))
    expected = world.terrain.spawn_height + RECT_SIZE / 2
    for morphology in (Morphology(), plus, holding):
        robot = world.add(morphology)
        heights = []
        for k in range(3 * 240):
            robot.set_targets([0.0] * robot.n_joints)
            robot.step()
            if k in (239, 3 * 240 - 1):
                heights.append(robot.root_pose()[0][2])
        robot.remove()
        assert heights == pytest.approx([expected] * 2, abs=1e-4)


def arm() -> Morphology:
    """A root with one yawing servo carrying a Rect."""
    return Morphology(Module("rect", children={
        "front": Module("servo", 0, WaveController(0.0), {"front": Module("rect")})}))


def test_joint_limits_are_enforced_by_the_physics(worlds):
    world = worlds["flat"]
    robot = world.add(arm())
    try:
        for target in (3.0, -3.0):
            for _ in range(240):
                robot.set_targets([target])          # far beyond the limit
                robot.step()
            assert robot.joint_positions()[0] == pytest.approx(math.copysign(JOINT_LIMIT,
                                                                             target), abs=0.01)
        # Not only the targets are limited: a motor driving the joint at full speed and
        # torque for a second is stopped by the joint-limit constraint (which acts once
        # the limit is reached, so the impact at 6.2 rad/s overshoots by under 1 degree).
        p.setJointMotorControl2(robot.body, 0, p.VELOCITY_CONTROL, targetVelocity=MAX_VELOCITY,
                                force=1.8, physicsClientId=world.client)
        highest = max(robot.step() or robot.joint_positions()[0] for _ in range(240))
        assert highest <= JOINT_LIMIT + 0.02
        assert robot.joint_positions()[0] == pytest.approx(JOINT_LIMIT, abs=0.01)
    finally:
        robot.remove()


def test_servo_speed_is_capped(worlds):
    world = worlds["flat"]
    robot = world.add(arm())
    try:   # in the air, away from contacts, for a quarter of a second
        p.resetBasePositionAndOrientation(robot.body, [0, 0, 1], [0, 0, 0, 1],
                                          physicsClientId=world.client)
        speeds = []
        for _ in range(60):
            robot.set_targets([3.0])
            robot.step()
            speeds.append(abs(robot.joint_velocities()[0]))
        assert MAX_VELOCITY - 0.05 < max(speeds) <= MAX_VELOCITY + 1e-3
    finally:
        robot.remove()


def test_links_not_directly_joined_collide(worlds):
    # Two yawing servos in a row fold the tip back onto a Rect of the base.
    root = Module("rect", children={"left": Module("rect")})
    root.children["front"] = Module("servo", 0, children={
        "front": Module("servo", 0, children={"front": Module("rect")})})
    world = worlds["flat"]
    robot = world.add(Morphology(root))
    group = {q.index - 1: q.group for q in robot.built.plan.pieces}
    try:
        for _ in range(480):
            robot.set_targets([1.57, 1.57])
            robot.step()
        pairs = {tuple(sorted((group[c[3]], group[c[4]])))
                 for c in p.getContactPoints(robot.body, robot.body,
                                             physicsClientId=world.client)}
        assert pairs == {(0, 2)}                     # the base against the second servo's side
        assert robot.joint_positions().max() < 1.56  # blocked before the targets
    finally:
        robot.remove()


def test_unrealised_modules_are_not_counted(worlds):
    servo = Module("servo", 1, WaveController(0.3), {"right": Module("rect"),
                                                      "left": Module("rect")})
    result = simulate(worlds["flat"], Morphology(Module("rect", children={"front": servo})),
                      sim_seconds=0.5, warmup_seconds=0.1)
    assert result.status == "ok"
    assert result.descriptors == (2, 1)
    assert result.info["unrealised_modules"] == 1


def test_exploding_and_escaping_robots_are_unstable(worlds):
    world = worlds["flat"]
    morphology = random_tree(3, 6)

    def kick(robot, k):
        if k == 100:
            p.applyExternalForce(robot.body, -1, [1e5, 0, 0], [0, 0, 0], p.LINK_FRAME,
                                 physicsClientId=world.client)

    def bury(robot, k):      # deep inside the ground: the contact solver blasts it out
        if k == 50:
            p.resetBasePositionAndOrientation(robot.body, [0, 0, -3], [0, 0, 0, 1],
                                              physicsClientId=world.client)

    def escape(robot, k):
        if k == 50:
            p.resetBasePositionAndOrientation(robot.body, [30, 0, 0.2], [0, 0, 0, 1],
                                              physicsClientId=world.client)

    def corrupt(robot, k):
        if k == 30:
            p.resetBaseVelocity(robot.body, [math.nan, 0, 0], [0, 0, 0],
                                physicsClientId=world.client)

    for hook, message in ((kick, "speed"), (bury, ""), (escape, "left the terrain area"),
                          (corrupt, "not finite")):
        result = simulate(world, morphology, sim_seconds=1.0, warmup_seconds=0.2, on_step=hook)
        assert result.status == "unstable"
        assert math.isnan(result.fitness)
        assert message in result.error
    assert MAX_ROOT_SPEED == 20.0
    assert world.robots == []                        # removed even when unstable
    assert simulate(world, morphology, sim_seconds=0.5).status == "ok"


def test_modules_forced_into_each_other_are_unstable(worlds):
    # A Rect on a yawing servo's moving left face, its joint forced past where the Rect
    # meets the root (1.06 rad): the two are 2.5 cm inside each other.
    world = worlds["flat"]
    swinger = Morphology(Module("rect", children={"front": Module(
        "servo", 0, WaveController(0.0), {"left": Module("rect")})}))

    def force(robot, k):
        if k == 20:
            p.resetJointState(robot.body, robot.joints[0], 1.5, physicsClientId=world.client)

    result = simulate(world, swinger, sim_seconds=0.5, warmup_seconds=0.0, on_step=force)
    assert result.status == "unstable" and math.isnan(result.fitness)
    assert "penetrates two of its links by" in result.error
    assert world.robots == []


def _fitness(world: World, morphology: Morphology) -> float:
    return simulate(world, morphology, sim_seconds=1.5, warmup_seconds=0.5).fitness


GENOMES = {"a": (21, 12), "b": (22, 8), "c": (23, 16)}


@pytest.mark.parametrize("terrain", TERRAINS)
def test_same_genome_same_fitness_after_other_evaluations(worlds, terrain):
    world = worlds[terrain]
    a, b, c = (random_tree(*GENOMES[k]) for k in "abc")
    first = _fitness(world, a)
    others = [_fitness(world, g) for g in (b, c)]
    assert _fitness(world, a) == first
    assert first not in others and first > 0


def test_same_fitness_after_many_evaluations_rebuilds_and_in_a_fresh_world(worlds):
    a = random_tree(*GENOMES["a"])
    first = _fitness(worlds["ripple"], a)
    with World("ripple", rebuild_every=10) as world:
        assert _fitness(world, a) == first
        for seed in range(25):
            simulate(world, random_tree(100 + seed, 20), sim_seconds=0.2, warmup_seconds=0.0)
        assert world.rebuilds == 2 and world.evaluations == 26
        assert _fitness(world, a) == first
    for seed in range(25):
        simulate(worlds["ripple"], random_tree(200 + seed, 20), sim_seconds=0.2,
                 warmup_seconds=0.0)
    assert _fitness(worlds["ripple"], a) == first


def test_rebuild_needs_an_empty_world(worlds):
    world = worlds["flat"]
    robot = world.add(Morphology())
    with pytest.raises(RuntimeError, match="remove the 1 robot"):
        world.rebuild()
    robot.remove()


def test_same_fitness_in_another_process(worlds):
    here = {t: _fitness(worlds[t], random_tree(*GENOMES["a"])) for t in TERRAINS}
    script = f"""
import importlib.util, json, sys
spec = importlib.util.spec_from_file_location("t", {str(Path(__file__))!r})
t = importlib.util.module_from_spec(spec); spec.loader.exec_module(t)
out = {{}}
for terrain in t.TERRAINS:
    world = t.World(terrain)
    out[terrain] = t._fitness(world, t.random_tree(*t.GENOMES["a"])).hex()
print(json.dumps(out))
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          check=True, timeout=120)
    there = json.loads(done.stdout.strip().splitlines()[-1])
    assert {t: float.fromhex(v) for t, v in there.items()} == here


def _advance(robot, k: int) -> None:
    """Step ``k`` of a robot's controllers, then one physics step of its world."""
    params = robot.realisation.controllers
    targets = np.clip(params[:, 0] * np.sin(params[:, 1] * k / 240 + params[:, 2])
                      + params[:, 3], -1.57, 1.57)
    robot.set_targets(targets.tolist())
    robot.step()


def test_two_worlds_interleaved_match_separate_runs():
    a, b = random_tree(31, 10), random_tree(32, 10)
    # Different terrains and solver settings: nothing leaks from one client to the other.
    with World("wall") as w1, World("ripple", physics=Physics(solver_iterations=7)) as w2:
        alone = []
        for world, morphology in ((w1, a), (w2, b)):
            robot = world.add(morphology)
            for k in range(300):
                _advance(robot, k)
            alone.append(robot.root_pose()[0].tolist())
            robot.remove()
        ra, rb = w1.add(a), w2.add(b)
        for k in range(300):                         # one step in each world, in turn
            _advance(ra, k)
            _advance(rb, k)
        assert [ra.root_pose()[0].tolist(), rb.root_pose()[0].tolist()] == alone
        assert alone[0] != alone[1]


def test_recording_does_not_change_the_result(worlds):
    world = worlds["flat"]
    morphology = random_tree(41, 9)
    plain = simulate(world, morphology, sim_seconds=1.0, warmup_seconds=0.25)
    recorded = simulate(world, morphology, sim_seconds=1.0, warmup_seconds=0.25,
                        record_every=8)
    assert recorded.fitness == plain.fitness
    traj = recorded.trajectory
    n_links = len(world.add(morphology).realisation.links)
    world.robots[0].remove()
    assert traj.link_poses.shape == (len(traj.times), n_links, 7)
    assert traj.times[0] == 0 and traj.times[-1] == pytest.approx(1.25)
    assert plain.trajectory is None


def test_two_servo_walker_walks_forward(worlds):
    result = simulate(worlds["flat"], walker())
    assert result.status == "ok"
    assert result.descriptors == (3, 2)
    dx, dy = result.info["displacement"]
    assert dx > 0.3 and abs(dy) < 0.1              # about 0.65 m forward
    assert result.fitness > 0.3


def _surface(world: World, x: float, y: float) -> float:
    """Height of the terrain under (x, y), by a ray cast from above."""
    hit = p.rayTest([x, y, 5.0], [x, y, -5.0], physicsClientId=world.client)[0]
    return hit[3][2]


def test_wall_terrain_layout(worlds):
    world, t = worlds["wall"], worlds["wall"].terrain
    ditch = t.platform_half_size + t.ditch_width / 2
    wall = t.wall_distance + t.wall_thickness / 2
    for angle in np.linspace(0, 2 * np.pi, 16, endpoint=False):
        c, s = np.cos(angle), np.sin(angle)
        k = 1 / max(abs(c), abs(s))                  # along a ray, out to the square rings
        assert _surface(world, 0.3 * c, 0.3 * s) == pytest.approx(t.platform_height)
        assert _surface(world, ditch * k * c, ditch * k * s) == pytest.approx(-t.ditch_depth)
        assert _surface(world, 0.9 * k * c, 0.9 * k * s) == pytest.approx(0.0, abs=1e-12)
        assert _surface(world, wall * k * c, wall * k * s) == pytest.approx(t.wall_height)
        assert _surface(world, 3 * c, 3 * s) == pytest.approx(0.0, abs=1e-12)
    assert t.spawn_height == t.platform_height


def test_ripple_rings_are_closed_and_rise_outwards(worlds):
    world, t = worlds["ripple"], worlds["ripple"].terrain
    heights = [t.height(i) for i in range(t.rings)]
    assert all(np.diff(heights) > 0)
    angles = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    for i in range(t.rings):
        # Horizontal rays from the centre, just under the ring's top, all hit ring i.
        z = heights[i] - 0.002
        inner = t.radius(i - 1) + t.thickness if i else 0.0
        starts = [[inner * np.cos(a), inner * np.sin(a), z] for a in angles]
        ends = [[3 * t.radius(i) * np.cos(a), 3 * t.radius(i) * np.sin(a), z] for a in angles]
        hits = p.rayTestBatch(starts, ends, physicsClientId=world.client)
        distances = [np.hypot(*h[3][:2]) for h in hits]
        assert all(h[0] >= 0 for h in hits)
        assert min(distances) > t.radius(i) - t.thickness
        assert max(distances) < t.radius(i)
    assert _surface(world, 0.0, 0.0) == 0.0


def test_terrain_parameters_are_checked():
    from qdmod.robots.terrains import make_terrain

    assert make_terrain("ripple", rings=3).rings == 3
    with pytest.raises(ValueError, match="unknown terrain 'hills'"):
        make_terrain("hills")
    with pytest.raises(ValueError, match="unknown parameter"):
        make_terrain("wall", moat=1.0)
    with pytest.raises(ValueError, match="wall_distance"):
        make_terrain("wall", wall_distance=0.1)
    with pytest.raises(ValueError, match="must be finite"):
        make_terrain("flat", extent=math.inf)
