"""ForcePlanner: desired contact forces from the robust planner (geometric or SOCP)."""


import dataclasses as dc

import numpy as np
from pydrake.systems.framework import LeafSystem

from geodex_drake.geometry import (OBJECTIVES, ContactUncertainty, DegenerateContactsError,
                                   PlanningError, confidence_scale, plan_forces, plan_trajectory)
from geodex_drake.geometry.checks import MAX_FORCE_N, choice, integer, positive, real
from geodex_drake.geometry.constraints import check_planner_arguments
from geodex_drake.geometry.planned import PlannedContacts
from geodex_drake.systems.common import (ContactInputs, ObjectParams, Status, UpdatedOutputs,
                                         finger_indices, hand_and_grasp_fingers,
                                         make_contact_set, refuse_unused, scatter_forces)

SOLVERS = ("geometric", "socp")
EDGES = 12  # the paper's friction pyramids


@dc.dataclass
class ContactUncertaintyParams:
    """How far the fingers' true contact geometry may be from the one the planner is
    given (issue 16; geometry.ContactUncertainty, whose module says what is guaranteed):
    position [m], the distance along the surface to the true contact point; normal [rad],
    the normal estimate's own error (the angle to the true normal, beyond what a position
    error turns it); curvature [1/m], a bound on the object surface's curvature near the
    contacts, through which a position error turns the normal (0: it does not). The same
    for every finger; the extrinsic contacts are taken as exact. All 0 (the default): the
    plain plan."""

    position: float = 0.0
    normal: float = 0.0
    curvature: float = 0.0

    def check(self) -> None:
        for name in ("position", "normal", "curvature"):
            real(f"ForcePlannerParams.contact_uncertainty.{name}", getattr(self, name), low=0.0)

    @property
    def normal_bound(self) -> float:
        """normal + curvature * position [rad], the largest angle of a true normal."""
        return self.normal + self.curvature * self.position

    def for_contacts(self, is_finger) -> ContactUncertainty | None:
        """The geometry's ContactUncertainty for contacts (fingers, then extrinsic): these
        bounds at the fingers, 0 at the extrinsic contacts; None when they turn no normal
        (normal + curvature * position is 0), which plans what no uncertainty plans."""
        if self.normal_bound == 0:
            return None
        fingers = np.asarray(is_finger, dtype=bool)
        return ContactUncertainty(**{name: np.where(fingers, getattr(self, name), 0.0)
                                     for name in ("position", "normal", "curvature")})


@dc.dataclass
class ForcePlannerParams:
    """solver: "geometric" (the ellipsoid LP) or "socp" (Drake + Clarabel, for
    comparison). objective, min_force [N], max_force [N] (None: no upper bound),
    edges, confidence (None: the paper's 1 sigma): as for geometry.plan_forces; edges
    None is the paper's 12. sigma [N]: the tactile reading's standard deviation the plan
    is robust to. period [s]: how often the planner checks its inputs; it replans only
    when the touching fingers change or a contact moved more than replan_distance [m] or
    turned more than replan_angle [rad] (not with a trajectory, which is planned once
    along its own contacts).
    contact_uncertainty: the fingers' contact position and normal uncertainty the plan is
    robust to as well (`ContactUncertaintyParams`; 0: none), e.g.
    `--set planner.contact_uncertainty.normal=0.087`; the margin output is then the
    tightened rows' (geometry.uncertainty). extrinsic_min_force [N]: the smallest normal
    force each extrinsic contact (e.g. a pivot's table contacts) carries in the plan
    (geometry.plan_forces; 0: free).

    The SOCP minimises the total normal force over exact (circular) friction cones: it
    takes objective "min_normal_force" only and no edges. A trajectory (pivoting) is
    planned with the geometric planner. `check` rejects what would be ignored.
    """

    solver: str = "geometric"
    objective: str = "min_normal_force"
    min_force: float = 0.5
    max_force: float | None = None
    edges: int | None = None
    confidence: float | None = None
    sigma: float = 0.5
    period: float = 0.05
    replan_distance: float = 0.002
    replan_angle: float = 0.05
    contact_uncertainty: ContactUncertaintyParams = dc.field(
        default_factory=ContactUncertaintyParams)
    extrinsic_min_force: float = 0.0

    def check(self, *, trajectory: bool = False) -> None:
        """Raises ValueError naming a field whose value, or a pair of fields whose
        combination, the planner cannot honour, or that it would not use; `trajectory`:
        for the trajectory mode."""
        choice("ForcePlannerParams.solver", self.solver, SOLVERS)
        choice("ForcePlannerParams.objective", self.objective, OBJECTIVES)
        for name in ("period", "sigma", "replan_distance", "replan_angle"):
            positive(f"ForcePlannerParams.{name}", getattr(self, name))
        if self.edges is not None and (isinstance(self.edges, bool)
                                       or int(self.edges) != self.edges or self.edges < 3):
            raise ValueError(f"ForcePlannerParams.edges must be an integer >= 3 or None, got "
                             f"{self.edges!r}")
        try:  # the geometry's own checks; their messages start with the argument's name
            options = self.planner_options()
            check_planner_arguments(options["min_force"], options["edges"], options["max_force"])
            real("extrinsic_min_force", self.extrinsic_min_force, low=0.0, high=MAX_FORCE_N)
            confidence_scale(self.confidence, 1)  # checks it (the count scales it only)
        except ValueError as error:
            raise ValueError(f"ForcePlannerParams.{error}") from None
        if self.objective == "max_margin" and self.max_force is None:
            raise ValueError("ForcePlannerParams.objective='max_margin' needs "
                             "ForcePlannerParams.max_force, got None")
        if not isinstance(self.contact_uncertainty, ContactUncertaintyParams):
            raise ValueError(f"ForcePlannerParams.contact_uncertainty must be a "
                             f"ContactUncertaintyParams, got {self.contact_uncertainty!r}")
        self.contact_uncertainty.check()
        if trajectory:
            refuse_unused("ForcePlannerParams.", self, ForcePlannerParams(),
                          "a trajectory (pivoting) is planned along its own contacts, never "
                          "replanned from the sensed ones",
                          names=("replan_distance", "replan_angle"))
        if self.solver != "socp":
            return
        if self.contact_uncertainty.normal_bound > 0:
            raise ValueError(f"ForcePlannerParams.contact_uncertainty={self.contact_uncertainty!r}"
                             f" is not supported with solver='socp' (its cones are the given "
                             f"normals'): use solver='geometric'")
        if self.objective != "min_normal_force":
            raise ValueError(f"ForcePlannerParams.objective={self.objective!r} is not supported "
                             f"with solver='socp' (it minimises the total normal force: "
                             f"'min_normal_force')")
        if self.edges is not None:
            raise ValueError(f"ForcePlannerParams.edges={self.edges!r} is not supported with "
                             f"solver='socp' (its friction cones are exact; leave edges None)")
        if trajectory:
            raise ValueError("ForcePlannerParams.solver='socp' is not supported with a "
                             "trajectory (pivoting): the trajectory is planned with "
                             "solver='geometric'")
        if self.extrinsic_min_force != 0:
            raise ValueError(f"ForcePlannerParams.extrinsic_min_force="
                             f"{self.extrinsic_min_force!r} is not supported with solver='socp'"
                             f": use solver='geometric'")

    def planner_options(self) -> dict:
        return dict(min_force=self.min_force, edges=EDGES if self.edges is None else self.edges,
                    max_force=self.max_force, confidence=self.confidence,
                    extrinsic_min_force=self.extrinsic_min_force)


class ForcePlanner(ContactInputs, UpdatedOutputs, LeafSystem):
    """Plans the contact forces that hold the object robustly to the sensor's error.

    .. pydrake_system::
        name: ForcePlanner
        input_ports:
        - contact_points_W
        - contact_normals_W
        - in_contact
        - X_WO
        - extrinsic_points_W (when num_extrinsic > 0)
        - extrinsic_normals_W (when num_extrinsic > 0)
        output_ports:
        - desired_forces_W
        - margin
        - status

    Inputs (absent in trajectory mode): as for ForceEstimator, one slot per finger of
    hand_fingers (n of them, default models.taxels.FINGERS), planning for `fingers` (the
    grasp's, default all of hand_fingers); contacts in W [m], normals into the object,
    X_WO the object's pose (it places the COM).
    desired_forces_W: (3 (n + num_extrinsic),) the planned force ON the object at each
        finger (zero for fingers not touching or not in the grasp), then at each extrinsic
        contact, in W [N].
    margin: (1,) the plan's smallest worst-case constraint margin over the trusted
        measurement ellipsoid [N] (>= 0 for a robust plan; the best reachable, < 0, when
        INFEASIBLE). Never NaN: 0 until a plan, and the last value while there
        is no new one (TOO_FEW_CONTACTS, DEGENERATE; in trajectory mode a failed step
        without a best margin reads 0).
    status: (1,) a `Status`: OK, TOO_FEW_CONTACTS, DEGENERATE, INFEASIBLE or NOT_PLANNED.
        When a plan fails, the last good desired forces are held.

    Trajectory mode (`trajectory` given, for pivoting): the whole force trajectory is
    planned at construction with plan_trajectory, and the outputs follow it in time
    (the step whose time was last reached); there are no inputs.

    Before the first update the outputs give what that update would (UpdatedOutputs).
    """

    def __init__(self, *, params: ForcePlannerParams, object_params: ObjectParams,
                 num_extrinsic: int = 0, trajectory: PlannedContacts | None = None,
                 fingers=None, hand_fingers=None):
        super().__init__()
        params.check(trajectory=trajectory is not None)
        object_params.check()
        bound, friction_angle = params.contact_uncertainty.normal_bound, \
            float(np.arctan(object_params.finger_friction))
        if not bound < friction_angle:
            raise ValueError(f"ForcePlannerParams.contact_uncertainty="
                             f"{params.contact_uncertainty!r} leaves no friction cone: "
                             f"normal + curvature * position = "
                             f"{bound:.6g} rad must be < atan(ObjectParams.finger_friction "
                             f"{object_params.finger_friction:g}) = {friction_angle:.6g} rad")
        self._params = dc.replace(params)
        self._hand_fingers, self._fingers = hand_and_grasp_fingers(hand_fingers, fingers)
        self._object = dc.replace(object_params)
        self._num_extrinsic = integer("num_extrinsic", num_extrinsic, low=0, high=10 ** 6)
        self._socp = None
        if params.solver == "socp":
            from geodex_drake.socp import SocpPlanner
            self._socp = SocpPlanner("clarabel")
        n = len(self._hand_fingers)
        size = 3 * (n + self._num_extrinsic)

        desired = self.DeclareDiscreteState(size)
        margin = self.DeclareDiscreteState(1)
        status = self.DeclareDiscreteState([float(Status.NOT_PLANNED)])
        # The contacts of the last plan: touching flags, points, normals, COM.
        self._planned_index = self.DeclareDiscreteState(n + 6 * n + 6 * self._num_extrinsic + 3)
        if trajectory is not None:
            self._schedule = self._plan_schedule(trajectory)
            self._declare_update(self._params.period, self._follow_schedule)
        else:
            self._declare_contact_inputs(self._num_extrinsic, self._hand_fingers)
            self._declare_update(self._params.period, self._replan)
        self._desired_output = self._declare_state_output("desired_forces_W", desired)
        self._margin_output = self._declare_state_output("margin", margin)
        self._status_output = self._declare_state_output("status", status)

    # Port getters (and the contact inputs' from ContactInputs; None in trajectory mode).
    def get_desired_forces_output_port(self): return self._desired_output
    def get_margin_output_port(self): return self._margin_output
    def get_status_output_port(self): return self._status_output

    def _contacts_now(self, context):
        """(touching finger indices, the contact set's key vector, the ContactSet inputs)."""
        touching, inputs = self._read_contacts(context, self._fingers)
        flags = np.zeros(len(self._hand_fingers))
        flags[touching] = 1.0
        com_W = inputs["X_WO"] @ np.asarray(self._object.com, dtype=float)
        key = np.concatenate([flags, inputs["points_W"], inputs["normals_W"],
                              inputs["extrinsic_points_W"], inputs["extrinsic_normals_W"], com_W])
        return touching, key, inputs

    def _needs_plan(self, context, key) -> bool:
        if context.get_discrete_state(2).value()[0] == Status.NOT_PLANNED:
            return True
        last = context.get_discrete_state(self._planned_index).value()
        n = len(self._hand_fingers)
        if not np.array_equal(last[:n], key[:n]):
            return True
        moved = np.abs(key - last)
        positions = np.r_[moved[n:4 * n], moved[7 * n:7 * n + 3 * self._num_extrinsic],
                          moved[-3:]]
        normals = np.r_[moved[4 * n:7 * n], moved[7 * n + 3 * self._num_extrinsic:-3]]
        return (positions.max(initial=0.0) > self._params.replan_distance
                or normals.max(initial=0.0) > self._params.replan_angle)

    def _replan(self, context, discrete_state):
        touching, key, inputs = self._contacts_now(context)
        if not self._needs_plan(context, key):
            return
        discrete_state.get_mutable_vector(self._planned_index).SetFromVector(key)
        status_vector = discrete_state.get_mutable_vector(2)
        if len(touching) < 2:
            status_vector.SetFromVector([float(Status.TOO_FEW_CONTACTS)])
            return
        try:
            contacts = make_contact_set(finger_indices=touching, object_params=self._object,
                                        sigma=self._params.sigma, **inputs)
            forces, margin = self._solve(contacts)
        except DegenerateContactsError:
            status_vector.SetFromVector([float(Status.DEGENERATE)])
            return
        except PlanningError as error:
            status_vector.SetFromVector([float(Status.INFEASIBLE)])
            if error.best_margin is not None:
                discrete_state.get_mutable_vector(1).SetFromVector([error.best_margin])
            return
        discrete_state.get_mutable_vector(0).SetFromVector(
            scatter_forces(forces, touching, self._num_extrinsic, len(self._hand_fingers)))
        discrete_state.get_mutable_vector(1).SetFromVector([margin])
        status_vector.SetFromVector([float(Status.OK)])

    def _solve(self, contacts):
        """(forces (k, 3), margin) of one plan; raises PlanningError."""
        if self._socp is None:
            uncertainty = self._params.contact_uncertainty.for_contacts(contacts.is_finger)
            plan = plan_forces(contacts, objective=self._params.objective,
                               contact_uncertainty=uncertainty, **self._params.planner_options())
            return plan.forces, plan.min_margin
        p = self._params
        plan = self._socp.solve(contacts, min_force=p.min_force, max_force=p.max_force,
                                confidence=p.confidence)
        if not plan.success:
            raise PlanningError(f"the SOCP found no robust plan: {plan.status}")
        n_dot_f = np.einsum("ik,ik->i", plan.forces, contacts.normals)
        tangential = np.linalg.norm(plan.forces - n_dot_f[:, None] * contacts.normals, axis=1)
        cone = (contacts.friction * (n_dot_f - plan.normal_extents) - plan.tangent_extents
                - tangential) / np.hypot(contacts.friction, 1.0)
        fingers = contacts.finger_indices
        minimum = n_dot_f[fingers] - plan.normal_extents[fingers] - p.min_force
        return plan.forces, float(min(cone.min(), minimum.min()))

    def _plan_schedule(self, trajectory: PlannedContacts):
        """Plans the whole trajectory: (times, desired (T, size), margins (T,), status (T,))."""
        if not isinstance(trajectory, PlannedContacts):
            raise ValueError(f"trajectory must be a PlannedContacts, got "
                             f"{type(trajectory).__name__}")
        k, n_e = len(self._fingers), self._num_extrinsic
        if (trajectory.num_fingers, trajectory.num_extrinsic) != (k, n_e):
            raise ValueError(f"trajectory has {trajectory.num_fingers} finger and "
                             f"{trajectory.num_extrinsic} extrinsic contacts; the planner has "
                             f"{k} fingers {list(self._fingers)} and num_extrinsic={n_e}")
        times = trajectory.times
        steps = trajectory.contact_trajectory(
            finger_friction=self._object.finger_friction,
            extrinsic_friction=self._object.extrinsic_friction, sigma=self._params.sigma,
            mass=self._object.mass, gravity=self._object.gravity,
            torque_tolerance=self._object.torque_tolerance)
        uncertainty = self._params.contact_uncertainty.for_contacts(steps.is_finger)
        plans = plan_trajectory(steps, objective=self._params.objective, errors="return",
                                contact_uncertainty=uncertainty, **self._params.planner_options())
        indices = finger_indices(self._fingers, self._hand_fingers)
        n = len(self._hand_fingers)
        desired = np.zeros((len(times), 3 * (n + n_e)))
        margins = np.zeros(len(times))
        status = np.full(len(times), float(Status.OK))
        for t, plan in enumerate(plans):
            if isinstance(plan, Exception):
                status[t] = Status.INFEASIBLE if isinstance(plan, PlanningError) \
                    else Status.DEGENERATE
                desired[t] = desired[t - 1] if t else 0.0
                margins[t] = getattr(plan, "best_margin", None) or 0.0
                continue
            desired[t] = scatter_forces(plan.forces, indices, n_e, n)
            margins[t] = plan.min_margin
        return times, desired, margins, status

    def _follow_schedule(self, context, discrete_state):
        times, desired, margins, status = self._schedule
        step = max(int(np.searchsorted(times, context.get_time(), side="right")) - 1, 0)
        discrete_state.get_mutable_vector(0).SetFromVector(desired[step])
        discrete_state.get_mutable_vector(1).SetFromVector([margins[step]])
        discrete_state.get_mutable_vector(2).SetFromVector([status[step]])

    @property
    def schedule(self):
        """Trajectory mode: (times, desired_forces_W (T, size), margins (T,), status (T,))."""
        return self._schedule
