"""Grasp configurations by Drake's inverse kinematics, reproducibly.

The IK is a local solver: where it lands depends on where it starts. SolveGrasp therefore
solves from several deterministic starts (the nominal, the answer of a relaxed problem
without the orientation and clearance constraints, and seeded perturbations of both),
re-checks every answer itself (every constraint within CHECK_TOLERANCE, no self-collision)
and returns the accepted answer closest to the nominal. The answer is the best of all
starts, not the first start that converged, so it does not hang on the order in which the
starts happen to succeed; `start_seed` draws other perturbed starts.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import SnoptSolver, Solve, SolverOptions

from geodex_drake.models.robot import HAND, HAND_ROOT
from geodex_drake.models.taxels import TaxelLayout, check_fingers

POSITION_TOLERANCE = 1e-4  # [m] each fingertip's position target, on each axis
CHECK_TOLERANCE = 1e-5     # a constraint's largest violation in an accepted answer [its units]
START_SPREAD = 0.3         # [rad] the standard deviation of the perturbed starts' joints
HAND_BASE_HEIGHT = 0.06    # [m] the hand's base (hand_root) above the table top (W z = 0)
# SNOPT's major iterations per solve (its default: 1000): a start that has not converged by
# then rarely does, and the bound keeps a hopeless start from costing much of the search.
MAJOR_ITERATIONS = 200


class InverseKinematicsError(RuntimeError):
    """No configuration found by inverse kinematics (a grasp, or an arm motion): the
    targets are out of reach or conflict. Its message says what was asked and what could
    not be met (for a grasp: which finger misses which contact point, and by how much)."""


@dc.dataclass(frozen=True)
class _Target:
    """One finger's target: its fingertip frame F, the contact point p_WC and normal n_W
    (into the object) in W, and where F's origin must be (p_WFo, the skin's centre
    outside the object, `squeeze` deep)."""

    finger: str
    frame: object
    p_WC: np.ndarray
    n_W: np.ndarray
    p_WFo: np.ndarray


@dc.dataclass(frozen=True)
class _Attempt:
    """One solve of the full problem: its answer q, whether the solver and our check both
    accept it, its cost (the squared distance to the nominal [rad^2, m^2]) and the
    constraints it violates (description -> largest violation)."""

    q: np.ndarray
    accepted: bool
    cost: float
    violated: dict
    self_colliding: bool = False


def SolveGrasp(plant, plant_context, *, object_body, fingers, contact_points_O,
               contact_normals_O, squeeze: float = 0.0005, pad_alignment: float = 0.35,
               hand_direction_W=(0.0, 0.0, -1.0), hand_alignment: float = 0.6,
               clearance: float = 0.03, nominal=None, attempts: int = 10, start_seed: int = 0,
               fixed_position_indices=(), link_clearance: float | None = None,
               avoid_bodies=(), layout: TaxelLayout | None = None, hand_root: str = HAND_ROOT,
               hand_model_instance=None, self_collision_instances=()) -> np.ndarray:
    """Plant positions q (the arm's, if any, and the hand's; the object stays where
    `plant_context` has it) that put each finger's skin on its contact point, `squeeze`
    [m] deep, with its pad normal (+x of the fingertip frame) within `pad_alignment` [rad]
    of the contact normal, and the hand pointing along `hand_direction_W` (hand_root's
    +z, toward the fingers) within `hand_alignment` [rad]; the hand's other sensed
    fingertips at least `clearance` [m] and its base HAND_BASE_HEIGHT above the table top
    (W z = 0). With the hand welded in place (no arm) the last two concern positions that
    cannot move: they hold or the IK fails, saying so.

    contact_points_O, contact_normals_O: (k, 3) in the object body's frame O, normals
    into the object, one per finger of `fingers` (in that order). layout: the hand's
    fingertip frames (its sensed fingers) and the skin's radius (default:
    TaxelLayout.load()). hand_root: the hand's base frame. hand_model_instance: the hand
    (default: the model instance named models.robot.HAND).

    Minimises the squared distance to `nominal` (default: the positions in
    `plant_context`). The positions at `fixed_position_indices` (e.g. the arm's) stay at
    their values in `plant_context`. With `link_clearance` [m], every collision geometry
    of the hand except the grasp's fingertip skins keeps that distance from the object and
    from each body in `avoid_bodies` (e.g. the table); `plant_context` must then belong to
    a Diagram with the plant's SceneGraph. With `self_collision_instances` (model
    instances, e.g. the arm), an answer in which their bodies' collision geometries
    overlap (the arm through itself) is rejected (the SceneGraph is needed then too).

    The starts: the nominal, the answer of the relaxed problem (the fingertips' positions
    alone) from the nominal, and `attempts` - 1 seeded perturbations of the nominal (each
    joint by a normal draw of START_SPREAD [rad], within the joint limits, from
    numpy's default_rng(start_seed)), each also through its relaxed answer. Every answer
    is re-checked (each constraint within CHECK_TOLERANCE, no self-collision; whatever the
    solver's status, which can say that it could not improve a point that meets every
    constraint) and the accepted answer of the least cost is returned; another
    `start_seed` changes the perturbed starts only. Raises InverseKinematicsError if no start gives an accepted
    answer, naming each finger that misses its contact point (the point in W and how far
    its fingertip stayed at the closest answer) and the other constraints violated there.
    """
    if isinstance(attempts, bool) or not isinstance(attempts, (int, np.integer)) or attempts < 1:
        raise ValueError(f"attempts must be an integer >= 1, got {attempts!r}")
    if isinstance(start_seed, bool) or not isinstance(start_seed, (int, np.integer)) \
            or start_seed < 0:
        raise ValueError(f"start_seed must be an integer >= 0, got {start_seed!r}")
    layout = layout if layout is not None else TaxelLayout.load()
    hand = (hand_model_instance if hand_model_instance is not None
            else plant.GetModelInstanceByName(HAND))
    fingers = list(fingers)
    check_fingers(fingers, known=layout.fingers)  # validates; the order pairs the points
    targets = _targets(plant, plant_context, hand, layout, object_body, fingers,
                       contact_points_O, contact_normals_O, squeeze)
    q_now = plant.GetPositions(plant_context)
    fixed = np.unique(np.r_[_free_body_position_indices(object_body),
                            np.asarray(fixed_position_indices, dtype=int)]).astype(int)
    q_nominal = q_now.copy() if nominal is None else np.array(nominal, dtype=float)
    q_nominal[fixed] = q_now[fixed]

    def program(relaxed: bool):
        ik = InverseKinematics(plant, plant_context, with_joint_limits=True)
        _add_finger_positions(ik, plant, targets)
        if not relaxed:
            _add_finger_pads(ik, plant, targets, pad_alignment)
            _add_hand_pose(ik, plant, plant.GetFrameByName(hand_root, hand),
                           hand_direction_W, hand_alignment)
            _add_fingertip_clearance(ik, plant, hand, layout, fingers, clearance)
            if link_clearance is not None:
                _keep_links_clear(ik, plant, hand, layout, fingers,
                                  [object_body, *avoid_bodies], link_clearance)
        prog = ik.get_mutable_prog()
        q = ik.q()
        prog.AddBoundingBoxConstraint(q_now[fixed], q_now[fixed], q[fixed]) \
            .evaluator().set_description("fixed positions")
        prog.AddQuadraticErrorCost(np.eye(len(q)), q_nominal, q)
        return prog, q

    collides = (None if not self_collision_instances else
                lambda q: _self_colliding(plant, plant_context, q, self_collision_instances))
    tried = _search(program(relaxed=False), program(relaxed=True),
                    _starts(plant, q_nominal, fixed, attempts, start_seed), q_nominal, collides)
    plant.SetPositions(plant_context, q_now)
    accepted = [attempt for attempt in tried if attempt.accepted]
    if accepted:
        return min(accepted, key=lambda attempt: attempt.cost).q.copy()
    raise InverseKinematicsError(_failure_message(plant, plant_context, targets, tried,
                                                  attempts, start_seed, q_now))


def _targets(plant, plant_context, hand, layout, object_body, fingers, points_O, normals_O,
             squeeze) -> list[_Target]:
    points = np.reshape(np.asarray(points_O, dtype=float), (-1, 3))
    normals = np.reshape(np.asarray(normals_O, dtype=float), (-1, 3))
    if len(points) != len(fingers) or len(normals) != len(fingers):
        raise ValueError(f"one contact point and normal per finger: {len(fingers)} fingers, "
                         f"{len(points)} points, {len(normals)} normals")
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    if not np.all(np.isfinite(points)) or not np.all(np.isfinite(normals)) \
            or np.any(lengths == 0):
        raise ValueError(f"contact_points_O and contact_normals_O must be finite, the normals "
                         f"nonzero, got {points.tolist()} and {normals.tolist()}")
    X_WO = object_body.EvalPoseInWorld(plant_context)
    targets = []
    for finger, p_OC, n_O in zip(fingers, points, normals / lengths):
        p_OFo = p_OC - (layout.radius - squeeze) * n_O  # the skin's centre, outside
        targets.append(_Target(finger, plant.GetFrameByName(layout.frame_name(finger), hand),
                               X_WO @ p_OC, X_WO.rotation() @ n_O, X_WO @ p_OFo))
    return targets


def _add_finger_positions(ik, plant, targets) -> None:
    """Each fingertip frame's origin at its target, within POSITION_TOLERANCE a side (in
    W: the object does not move)."""
    for target in targets:
        ik.AddPositionConstraint(target.frame, np.zeros(3), plant.world_frame(),
                                 target.p_WFo - POSITION_TOLERANCE,
                                 target.p_WFo + POSITION_TOLERANCE) \
            .evaluator().set_description(f"{target.finger} position")


def _add_finger_pads(ik, plant, targets, pad_alignment) -> None:
    for target in targets:
        ik.AddAngleBetweenVectorsConstraint(plant.world_frame(), target.n_W, target.frame,
                                            [1.0, 0.0, 0.0], 0.0, pad_alignment) \
            .evaluator().set_description(f"{target.finger} pad alignment")


def _add_hand_pose(ik, plant, hand_root, direction_W, alignment) -> None:
    """The hand pointing along direction_W within `alignment` [rad] (pi: any direction),
    its base HAND_BASE_HEIGHT above the table top."""
    world = plant.world_frame()
    if alignment < np.pi:
        ik.AddAngleBetweenVectorsConstraint(world, np.asarray(direction_W, float), hand_root,
                                            [0.0, 0.0, 1.0], 0.0, alignment) \
            .evaluator().set_description("hand alignment")
    ik.AddPositionConstraint(hand_root, np.zeros(3), world, [-np.inf, -np.inf, HAND_BASE_HEIGHT],
                             np.full(3, np.inf)).evaluator().set_description("hand base height")


def _add_fingertip_clearance(ik, plant, hand, layout, fingers, clearance) -> None:
    """The hand's sensed fingertips outside the grasp at least `clearance` [m] above the
    table top (W z = 0)."""
    for finger in layout.fingers:
        if finger not in fingers:
            ik.AddPositionConstraint(plant.GetFrameByName(layout.frame_name(finger), hand),
                                     np.zeros(3), plant.world_frame(),
                                     [-np.inf, -np.inf, clearance], np.full(3, np.inf)) \
                .evaluator().set_description(f"{finger} clearance")


def _keep_links_clear(ik, plant, hand, layout, fingers, bodies, distance) -> None:
    """Adds distance >= `distance` between the hand's collision geometries (but the
    grasp's fingertip skins) and those of `bodies`."""
    skins = {plant.GetBodyByName(layout.frame_name(f), hand).index() for f in fingers}
    links = [g for index in plant.GetBodyIndices(hand) if index not in skins
             for g in plant.GetCollisionGeometriesForBody(plant.get_body(index))]
    others = [g for body in bodies for g in plant.GetCollisionGeometriesForBody(body)]
    for link in links:
        for other in others:
            ik.AddDistanceConstraint((link, other), distance, np.inf) \
                .evaluator().set_description("link clearance")


def _starts(plant, q_nominal, fixed, attempts, seed):
    """The nominal, then attempts - 1 perturbations of it drawn from default_rng(seed)
    (the fixed positions kept)."""
    rng = np.random.default_rng(seed)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    yield q_nominal.copy()
    for _ in range(attempts - 1):
        start = np.clip(q_nominal + rng.normal(scale=START_SPREAD, size=len(q_nominal)),
                        lower, upper)
        start[fixed] = q_nominal[fixed]
        yield start


def _search(full, relaxed, starts, q_nominal, collides) -> list[_Attempt]:
    """The full problem from each start, and from the relaxed problem's answer from it."""
    tried = []
    for start in starts:
        tried.append(_solve(full, start, q_nominal, collides))
        relaxed_answer = _solve_relaxed(relaxed, start)
        if relaxed_answer is not None:
            tried.append(_solve(full, relaxed_answer, q_nominal, collides))
    return tried


def _solve(problem, start, q_nominal, collides) -> _Attempt:
    """The full problem from `start`, its answer checked by us."""
    prog, q = problem
    prog.SetInitialGuess(q, start)
    answer = Solve(prog, solver_options=_solver_options()).GetSolution(q)
    violated = _violations(prog, answer)
    cost = float(np.sum((answer - q_nominal) ** 2))
    if violated:
        return _Attempt(answer, False, cost, violated)
    if collides is not None and collides(answer):
        return _Attempt(answer, False, cost, {}, self_colliding=True)
    return _Attempt(answer, True, cost, {})


def _solve_relaxed(problem, start) -> np.ndarray | None:
    """The relaxed problem's answer from `start`, None if it failed."""
    prog, q = problem
    prog.SetInitialGuess(q, start)
    answer = Solve(prog, solver_options=_solver_options()).GetSolution(q)
    return None if _violations(prog, answer) else answer


def _solver_options() -> SolverOptions:
    options = SolverOptions()
    options.SetOption(SnoptSolver().solver_id(), "Major iterations limit", MAJOR_ITERATIONS)
    return options


def _violations(prog, x) -> dict:
    """Description -> the largest violation, for each constraint of `prog` that x
    violates by more than CHECK_TOLERANCE."""
    violated = {}
    for binding in prog.GetAllConstraints():
        evaluator = binding.evaluator()
        value = np.atleast_1d(prog.EvalBinding(binding, x))
        excess = np.max(np.r_[evaluator.lower_bound() - value,
                              value - evaluator.upper_bound(), 0.0])
        if excess > CHECK_TOLERANCE:
            name = evaluator.get_description() or type(evaluator).__name__
            violated[name] = max(excess, violated.get(name, 0.0))
    return violated


def _failure_message(plant, plant_context, targets, tried, attempts, seed, q_now) -> str:
    """Which finger misses which contact point at the closest answer (the one whose
    fingertips are nearest their targets), and what else is violated there."""
    def miss(q):
        plant.SetPositions(plant_context, q)
        return [float(np.linalg.norm(t.frame.CalcPoseInWorld(plant_context).translation()
                                     - t.p_WFo)) for t in targets]

    misses = [miss(attempt.q) for attempt in tried]
    best = int(np.argmin([max(m) for m in misses]))
    plant.SetPositions(plant_context, q_now)
    parts = [f"{t.finger} cannot reach its contact point p_WC = "
             f"{np.round(t.p_WC, 4).tolist()} m (its fingertip stays {1e3 * d:.1f} mm "
             f"from the target)" for t, d in zip(targets, misses[best])
             if d > np.sqrt(3) * POSITION_TOLERANCE + CHECK_TOLERANCE]
    others = sorted(name for name in tried[best].violated if not name.endswith(" position"))
    if others:
        parts.append(f"{'also ' if parts else 'every fingertip on its point, but '}violated "
                     f"there: {', '.join(others)}")
    rejected = sum(attempt.self_colliding for attempt in tried)
    if rejected:
        parts.append(f"{rejected} answers rejected for self-collision")
    return (f"no grasp with {[t.finger for t in targets]} found by IK from {len(tried)} "
            f"starts ({attempts} attempts, start_seed {seed}): " + "; ".join(parts or [
                "no answer passed the check"]))


def _self_colliding(plant, plant_context, q, instances) -> bool:
    """Whether, at positions q, two collision geometries of the bodies of `instances` that
    may collide (SceneGraph's candidates: not filtered) overlap. (A check of the IK's
    answer rather than a constraint in it: distance constraints between the arm's own
    shapes made the IK's answer differ from one call to the next.)"""
    saved = plant.GetPositions(plant_context)
    plant.SetPositions(plant_context, q)
    query = plant.get_geometry_query_input_port().Eval(plant_context)
    geometries = {g for instance in instances for index in plant.GetBodyIndices(instance)
                  for g in plant.GetCollisionGeometriesForBody(plant.get_body(index))}
    overlapping = any(pair.id_A in geometries and pair.id_B in geometries
                      for pair in query.ComputePointPairPenetration())
    plant.SetPositions(plant_context, saved)
    return overlapping


def _free_body_position_indices(body) -> np.ndarray:
    start = body.floating_positions_start()
    return np.arange(start, start + 7)
