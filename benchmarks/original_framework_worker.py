"""qdmod robots built and timed in the original framework (nordmoen/gym-rem).

This script runs in the *original framework's* environment (built by
``benchmarks/original_env.sh``: Python 3.11, gym 0.17.3, numpy < 2, pybullet,
gym-rem from source); it imports only the standard library, numpy, gym-rem and
pybullet, never qdmod. :mod:`benchmarks.original_framework` starts it and sends it
qdmod genomes (the JSON documents of :mod:`qdmod.robots.encoding`, schema version 1).
For each one it builds the same tree of gym-rem modules (:func:`convert`), spawns it
with gym-rem's own ``ModularEnv.reset`` (its overlap test, its multibody builder, its
physics settings) and runs the paper's protocol (:func:`evaluate`): 2 s of warm-up then
20 s measured at gym-rem's 1/240 s step, one ``env.step(action)`` per step with the
targets of the sine controllers computed in Python, as the paper's experiments drove
gym-rem.

How a qdmod genome becomes a gym-rem tree
-----------------------------------------
Both frameworks give each module a local frame. qdmod (``qdmod/robots/modules.py``):
a module extends along its +X away from its parent, +Z is its "up"; a Rect offers the
faces front (+X), left (+Y), right (-Y) and top (+Z), the root also back (-X); a servo's
faces are on its moving part: front (+X), left (+Y), right (-Y); its joint turns about
its +Z. A child's frame is the face frame (X along the face's outward normal, Z the
parent's Z on a side face, the parent's -X on the top face) turned by ``rotation``
quarter turns about X. gym-rem (``gym_rem/morph/three``): a Rect's parent is at its
-z face and it offers x+, y+, x-, y- and z+; the root's offers are the same, with +z
up; a Servo extends along its +x (its parent at -x), offers x+ (its end), z+ and z-,
and its joint turns about its +z (the z faces lie on the joint axis).

:func:`convert` computes every module's qdmod orientation (joints at 0) with qdmod's
conventions, re-implemented here in :func:`qdmod_rotations` (the test
``tests/benchmarks/test_original_framework.py`` checks them against qdmod's
``realise``), turns it into the orientation the gym-rem module must have, and attaches
each gym-rem module by *trying every free connection of its parent and every ``theta``
0..3* and keeping the one whose gym-rem orientation (as gym-rem computes it) is that
orientation. So faces and quarter turns are never looked up in a hand-written table,
and gym-rem's own composition of rotations is what decides. The correspondence of
local axes:

* **root Rect**: the same axes (qdmod front = gym-rem x+, left = y+, right = y-,
  top = z+, back = x-);
* **other Rects**: qdmod X (away from the parent) = gym-rem z, qdmod Y = x, qdmod Z =
  y; so front = z+, left = x+, right = x-, top = y+ (gym-rem's y- is the bottom face,
  which qdmod does not have). A cube with isotropic inertia in both frameworks: only
  where its children go matters, and it is exact;
* **servos**: the same axes (qdmod X = gym-rem x, the joint axis qdmod Z = gym-rem z),
  so front = x+ and a joint angle turns the moving part the same way in both (checked:
  a target of +1 rad turns the moving part by +1 rad about +z in both). qdmod's servo
  side faces (left, right, normal to the joint axis) have no gym-rem counterpart, whose
  side faces (z+, z-) lie *on* the joint axis. ``servo_sides`` chooses what to give up
  for a servo with a child on its left or right face:

  - ``"shape"`` (the default): the servo is turned a quarter turn about its long axis
    (qdmod's +Y becomes gym-rem's +z), so left = z+ and right = z-: every module is
    where qdmod puts it (up to the spacing), but that servo's joint axis lies along
    qdmod's left direction instead of its up direction;
  - ``"axis"``: the servo keeps its joint axis and its left child goes on z+, its
    right child on z- (its +Z, -Z): the joint is qdmod's, the side branch is turned a
    quarter turn about the servo's long axis (and may then meet the ground and be
    dropped by gym-rem).

  The number of servos affected is reported per robot (``servos_with_side_children``).

**Controllers**: qdmod's ``theta(t) = A sin(w t + phi) + o`` clipped to +-1.57 rad,
``t = k / 240`` s at step ``k`` from the start of the warm-up, exactly as qdmod's
``simulate``; gym-rem's ``act`` clips the targets to its joint limit (+-1.57) again and
sends them with gym-rem's servo settings (position control, force 1.8 N m, maximum
velocity 6.2 rad/s, pybullet's default position gain). The controller parameters ride
on the gym-rem Servo objects (attribute ``qdmod_controller``), so the servos gym-rem
drops take theirs along, and the targets follow gym-rem's joint order (its
movable joints, matched to the servos by position: :func:`joint_servos`).

What stays the original's: its geometry (a servo 0.103 m long whose 0.061 x 0.055 x
0.055 plate is fixed to the parent and whose 0.055 x 0.061 x 0.061 body moves about an
axis through its own centre; a Rect through a servo 0.142 m from its parent Rect where
qdmod's is 0.177 m; the URDFs' 1 kg m2 inertias are not used, pybullet computes the
built multibody's from the boxes), its overlap test (axis-aligned bounding boxes of the
modules spawned one by one; a module that overlaps one already spawned or the ground is
dropped with its subtree), its physics settings (contact ERP 0, pybullet's default 50
solver iterations with cone friction, self-collision without parent pairs, the root's
friction left at 0.5) and its per-step work (``env.step`` reads every joint's state and
the root's pose). So the cost is the original's cost on the same *trees*; fitnesses are
not comparable in metres.

Fitness is qdmod's: the root's horizontal straight-line displacement from the end of
the warm-up to the end. The original framework has no instability check.

Usage (in the original's environment)::

    python benchmarks/original_framework_worker.py --serve      # JSON lines, stdin/stdout
    python benchmarks/original_framework_worker.py robots.jsonl [--sim-seconds 20]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from collections.abc import Iterator
from typing import IO, Any

import numpy as np

#: gym-rem's step (s), which its ``ModularEnv`` takes from pybullet's default.
TIMESTEP = 1.0 / 240.0
#: qdmod's joint limit (rad): controller targets are clipped to it.
JOINT_LIMIT = 1.57
#: What to give up for a servo with a side child (see the module docstring).
SERVO_SIDES = ("shape", "axis")
#: qdmod's faces: outward normals in the module's (moving part's) frame.
QDMOD_FACES: dict[str, dict[str, tuple[float, float, float]]] = {
    "rect": {"front": (1.0, 0.0, 0.0), "left": (0.0, 1.0, 0.0), "right": (0.0, -1.0, 0.0),
             "top": (0.0, 0.0, 1.0), "back": (-1.0, 0.0, 0.0)},
    "servo": {"front": (1.0, 0.0, 0.0), "left": (0.0, 1.0, 0.0), "right": (0.0, -1.0, 0.0)},
}
#: qdmod's face order (``free_face_names``): the order children are walked in.
FACE_ORDER = {"rect": ("front", "left", "right", "top", "back"),
              "servo": ("front", "left", "right")}
SIDE_FACES = ("left", "right")
#: qdmod local axes -> gym-rem local axes of a non-root Rect: X -> z, Y -> x, Z -> y.
RECT_AXES = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def rotation_about_x(quarter_turns: int) -> np.ndarray:
    """``(3, 3)`` rotation by ``quarter_turns * 90`` degrees about X, exactly."""
    c, s = [(1, 0), (0, 1), (-1, 0), (0, -1)][quarter_turns % 4]
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def face_frame(normal: tuple[float, float, float]) -> np.ndarray:
    """The face frame of qdmod: columns X (the outward normal), Y, Z of an unturned child."""
    x = np.asarray(normal, dtype=float)
    z = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.5 else np.array([-1.0, 0.0, 0.0])
    return np.column_stack([x, np.cross(z, x), z])


def walk(node: dict[str, Any], path: str = "root"
         ) -> Iterator[tuple[str, dict[str, Any], str | None, str | None]]:
    """``(path, node, parent path, face)`` of every node, parents first, qdmod's face order.

    Paths are qdmod's (``"root.front.left"``).
    """
    stack: list[tuple[str, dict[str, Any], str | None, str | None]] = [(path, node, None, None)]
    while stack:
        here, n, parent, face = stack.pop()
        yield here, n, parent, face
        faces = [f for f in FACE_ORDER[n["type"]] if f in n["children"]]
        for f in reversed(faces):
            stack.append((f"{here}.{f}", n["children"][f], here, f))


def qdmod_rotations(root: dict[str, Any], servo_sides: str | None = None
                    ) -> dict[str, np.ndarray]:
    """Every module's orientation in qdmod's robot frame, joints at 0, by path.

    ``root`` is the ``"root"`` node of a qdmod genome document. With ``servo_sides``
    None these are qdmod's own (``realise(...).modules[i].frame.rotation``); with
    ``"axis"`` a child on a servo's left (right) face and its subtree are turned a
    quarter turn about the servo's X so that the child looks along the servo's +Z (-Z),
    where gym-rem's servo has its side faces (see the module docstring).
    """
    out = {"root": np.eye(3)}
    for path, node, parent, face in walk(root):
        if parent is None or face is None:
            continue
        parent_node = _node_at(root, parent)
        turn = np.eye(3)
        if servo_sides == "axis" and parent_node["type"] == "servo" and face in SIDE_FACES:
            turn = rotation_about_x(1)  # +Y -> +Z, -Y -> -Z
        out[path] = (out[parent] @ turn @ face_frame(QDMOD_FACES[parent_node["type"]][face])
                     @ rotation_about_x(node["rotation"]))
    return out


def _node_at(root: dict[str, Any], path: str) -> dict[str, Any]:
    node = root
    for face in path.split(".")[1:]:
        node = node["children"][face]
    return node


def gym_rotation(kind: str, is_root: bool, qdmod_rotation: np.ndarray,
                 has_side_child: bool, servo_sides: str) -> np.ndarray:
    """The orientation (gym-rem local -> robot frame) the gym-rem module must have.

    ``qdmod_rotation`` is the module's qdmod orientation (:func:`qdmod_rotations`); the
    local axes correspond as the module docstring says.
    """
    if kind == "rect":
        return qdmod_rotation if is_root else qdmod_rotation @ RECT_AXES.T
    if servo_sides == "shape" and has_side_child:
        return qdmod_rotation @ rotation_about_x(-1)  # gym-rem +z along qdmod's +Y
    return qdmod_rotation


def convert(document: dict[str, Any], servo_sides: str = "shape") -> tuple[Any, dict[str, Any]]:
    """The gym-rem tree of a qdmod genome document, and facts about the conversion.

    Parameters
    ----------
    document : dict
        A qdmod genome (``{"format": "qdmod.morphology", "version": 1, "root": ...}``).
    servo_sides : {"shape", "axis"}
        What to give up for a servo with a side child (see the module docstring).

    Returns
    -------
    root : gym_rem.morph.three.Rect
        The root of the gym-rem tree; each Servo carries ``qdmod_controller``
        ``(amplitude, frequency, phase, offset)``.
    facts : dict
        ``modules``, ``servos`` (converted), ``servos_with_side_children`` and
        ``thetas``, the gym-rem ``theta`` and connection chosen per qdmod path.
    """
    from gym_rem.morph.three import Rect, Servo

    if document.get("format") != "qdmod.morphology" or document.get("version") != 1:
        raise ValueError("expected a qdmod.morphology document of version 1")
    if servo_sides not in SERVO_SIDES:
        raise ValueError(f"servo_sides must be one of {SERVO_SIDES}, got {servo_sides!r}")
    tree = document["root"]
    if tree["type"] != "rect":
        raise ValueError("the root must be a rect")
    rotations = qdmod_rotations(tree, servo_sides if servo_sides == "axis" else None)
    built: dict[str, Any] = {}
    chosen: dict[str, str] = {}
    turned = 0
    for path, node, parent, _face in walk(tree):
        side_child = node["type"] == "servo" and any(f in node["children"] for f in SIDE_FACES)
        turned += side_child
        target = gym_rotation(node["type"], parent is None, rotations[path], side_child,
                              servo_sides)
        if parent is None:
            module = Rect(0)
            if not np.allclose(module.orientation._mat, target):
                raise AssertionError("the root's orientation does not match")  # cannot happen
            built[path] = module
            continue
        module, connection = _attach(built[parent], Rect if node["type"] == "rect" else Servo,
                                     target)
        if module is None:
            raise ValueError(f"{path}: no gym-rem connection and theta give the module's "
                             f"orientation")
        if node["type"] == "servo":
            c = node["controller"]
            module.qdmod_controller = (c["amplitude"], c["frequency"], c["phase"], c["offset"])
        built[path] = module
        chosen[path] = f"{connection}, theta {module.theta}"
    servos = sum(1 for m in built.values() if isinstance(m, Servo))
    facts = {"modules": len(built), "servos": servos, "servos_with_side_children": turned,
             "thetas": chosen}
    return built["root"], facts


def _attach(parent: Any, kind: type, target: np.ndarray) -> tuple[Any, str | None]:
    """A new ``kind`` module attached to ``parent`` with orientation ``target``.

    Every free connection of ``parent`` and every ``theta`` is tried; returns the module
    and the connection's name, or ``(None, None)``.
    """
    for connection in parent.available:
        for theta in range(4):
            module = kind(theta)
            parent[connection] = module
            if np.allclose(module.orientation._mat, target, atol=1e-9):
                return module, connection.name
            del parent[connection]
    return None, None


#: Farthest (m) a servo's moving link may be from the servo module's centre to match it.
MATCH_DISTANCE = 0.02


def joint_servos(env: Any, servos: list[Any]) -> list[Any]:
    """The kept servos in the order of gym-rem's movable joints (its action vector).

    pybullet's ``createMultiBody`` numbers links depth first, while gym-rem lists its
    modules breadth first, so the two orders differ once the tree branches. Each
    movable joint is matched to the servo whose centre (as gym-rem placed it for its
    overlap test) is nearest to the joint's moving link (about 1 mm away; other servos
    are at least 5 cm away).

    Raises
    ------
    AssertionError
        If the joints and the servos cannot be matched one to one within
        :data:`MATCH_DISTANCE`.
    """
    client, body = env.client, env.multi_id
    if len(servos) != len(env._joint_ids):
        raise AssertionError("gym-rem's joints and the kept servos differ in number")
    centres = np.array([s.position for s in servos]).reshape(-1, 3)
    order = []
    for joint in env._joint_ids:
        link = np.array(client.getLinkState(body, joint, computeForwardKinematics=1)[4])
        distance = np.linalg.norm(centres - link, axis=1)
        nearest = int(np.argmin(distance))
        if distance[nearest] > MATCH_DISTANCE or nearest in order:
            raise AssertionError(f"joint {joint}: no servo of its own within "
                                 f"{MATCH_DISTANCE} m")
        order.append(nearest)
    return [servos[i] for i in order]


class Original:
    """One gym-rem environment, kept for every evaluation (as a worker process would)."""

    def __init__(self) -> None:
        from gym_rem.envs import Env3D

        self.env = Env3D()

    def evaluate(self, document: dict[str, Any], sim_seconds: float = 20.0,
                 warmup_seconds: float = 2.0, servo_sides: str = "shape") -> dict[str, Any]:
        """Converts, builds and simulates one qdmod genome; returns its timings and fitness.

        Parameters
        ----------
        document : dict
            The qdmod genome document.
        sim_seconds, warmup_seconds : float
            Measured and warm-up durations (s).
        servo_sides : {"shape", "axis"}
            See :func:`convert`.

        Returns
        -------
        dict
            ``modules``, ``servos`` (kept by gym-rem), ``converted_modules``,
            ``converted_servos``, ``servos_with_side_children``, ``steps``,
            ``convert_s`` (building the gym-rem tree, not timed as the original's),
            ``reset_s`` (gym-rem's ``reset``: overlap test and multibody),
            ``loop_s`` (the steps, targets included), ``wall_time`` (reset + loop),
            ``us_per_step`` (``wall_time`` per step), ``loop_us_per_step``,
            ``cpu_time`` (this process's CPU time over reset + loop) and
            ``cpu_us_per_step``,
            ``fitness`` (m) and ``status`` ("ok", or "non-finite").
        """
        from gym_rem.morph.three import Servo

        start = time.perf_counter()
        root, facts = convert(document, servo_sides)
        converted = time.perf_counter()
        cpu_start = time.process_time()
        env = self.env
        env.reset(morphology=root)
        reset = time.perf_counter()
        kept = list(env.morphology)
        servos = [m for m in kept if isinstance(m, Servo)]
        params = np.array([m.qdmod_controller for m in joint_servos(env, servos)],
                          dtype=np.float64).reshape(-1, 4)
        amplitude, frequency, phase, offset = params.T
        n_warm = round(warmup_seconds / TIMESTEP)
        n_total = n_warm + round(sim_seconds / TIMESTEP)
        client, body = env.client, env.multi_id
        origin = np.zeros(3)
        for k in range(n_total):
            if k == n_warm:
                origin = np.array(client.getBasePositionAndOrientation(body)[0])
            t = k * TIMESTEP
            action = np.clip(amplitude * np.sin(frequency * t + phase) + offset,
                             -JOINT_LIMIT, JOINT_LIMIT)
            env.step(action)
        if n_warm == n_total:
            origin = np.array(client.getBasePositionAndOrientation(body)[0])
        end = np.array(client.getBasePositionAndOrientation(body)[0])
        done = time.perf_counter()
        cpu = time.process_time() - cpu_start
        fitness = math.hypot(*(end[:2] - origin[:2]))
        wall = done - converted
        return {
            "modules": len(kept),
            "servos": len(params),
            "converted_modules": facts["modules"],
            "converted_servos": facts["servos"],
            "servos_with_side_children": facts["servos_with_side_children"],
            "steps": n_total,
            "convert_s": converted - start,
            "reset_s": reset - converted,
            "loop_s": done - reset,
            "wall_time": wall,
            "us_per_step": 1e6 * wall / max(n_total, 1),
            "loop_us_per_step": 1e6 * (done - reset) / max(n_total, 1),
            "cpu_time": cpu,
            "cpu_us_per_step": 1e6 * cpu / max(n_total, 1),
            "fitness": fitness if math.isfinite(fitness) else None,
            "status": "ok" if math.isfinite(fitness) else "non-finite",
        }


def environment() -> dict[str, str]:
    """Versions of this environment: Python, gym, numpy, pybullet, gym-rem's commit."""
    import gym
    import gym_rem
    import pybullet

    source = os.path.dirname(os.path.dirname(os.path.abspath(gym_rem.__file__)))
    commit_file = os.path.join(source, "COMMIT")
    commit = open(commit_file).read().strip() if os.path.exists(commit_file) else "unknown"
    from importlib.metadata import version

    return {"python": platform.python_version(), "gym": gym.__version__,
            "numpy": np.__version__, "pybullet": version("pybullet"),
            "pybullet_api": str(pybullet.getAPIVersion()), "gym_rem": version("gym_rem"),
            "gym_rem_commit": commit, "gym_rem_source": source}


def serve(requests: IO[str], replies: IO[str]) -> None:
    """Answers JSON-line requests until end of input.

    A request is ``{"cmd": "environment"}`` or ``{"cmd": "evaluate", "genome": {...},
    "sim_seconds": 20, "warmup_seconds": 2, "servo_sides": "shape"}``; each reply is
    one JSON line, ``{"ok": true, "result": ...}`` or ``{"ok": false, "error": ...}``.
    """
    original: Original | None = None
    for line in requests:
        if not line.strip():
            continue
        try:
            request = json.loads(line)
            if request["cmd"] == "environment":
                result: Any = environment()
            elif request["cmd"] == "evaluate":
                original = original or Original()
                result = original.evaluate(request["genome"],
                                           float(request.get("sim_seconds", 20.0)),
                                           float(request.get("warmup_seconds", 2.0)),
                                           request.get("servo_sides", "shape"))
            else:
                raise ValueError(f"unknown command {request['cmd']!r}")
            reply = {"ok": True, "result": result}
        except Exception as exc:  # report it and go on with the next request
            reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        replies.write(json.dumps(reply) + "\n")
        replies.flush()


def main(argv: list[str] | None = None) -> int:
    """Serves requests (``--serve``) or evaluates every robot of a robots file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robots", nargs="?", help="robots.jsonl of benchmarks.original_framework")
    parser.add_argument("--serve", action="store_true", help="answer JSON lines on stdin")
    parser.add_argument("--sim-seconds", type=float, default=20.0)
    parser.add_argument("--warmup-seconds", type=float, default=2.0)
    parser.add_argument("--servo-sides", choices=SERVO_SIDES, default="shape")
    args = parser.parse_args(argv)
    # pybullet and gym-rem print to the C stdout: keep it for replies only.
    replies = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    if args.serve:
        serve(sys.stdin, replies)
        return 0
    if not args.robots:
        parser.error("give a robots file or --serve")
    original = Original()
    with open(args.robots) as lines:
        for line in lines:
            robot = json.loads(line)
            result = original.evaluate(robot["genome"], args.sim_seconds, args.warmup_seconds,
                                       args.servo_sides)
            replies.write(json.dumps({"robot": robot["robot"], **result}) + "\n")
            replies.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
