"""Robust force planning (paper Problems 3 and 4): one solve path for a contact
configuration and for a trajectory of them (a configuration is a trajectory of one
step).

Objectives:
- "min_normal_force" (default): minimise the total normal force sum_i n_i . f_i
  over all contacts (an LP). Problem 3's "min 0" leaves the centre arbitrary; this
  is the usual reading, and Problem 4's cost as a linear objective.
- "max_margin": maximise the smallest worst-case margin (an LP). The margin of a
  row is its slack in force units, (C f - d)_r / ||u_r|| [N]. Needs `max_force`,
  since squeezing harder would otherwise grow it without bound.
- "min_norm": minimise ||f|| (Problem 4 read as min ||B c + f0||), a least-distance
  QP solved exactly by non-negative least squares (Lawson and Hanson).

Along a trajectory each step starts its LP from the previous step's optimal rows:
row r means the same constraint (same contact, family and pyramid edge) at every
step of contacts that keep their number and kinds, so the previous optimum's rows
usually are the next one's. For the default objective nothing loops over the steps
in Python except where those rows change:

- every step's problem is built at once (`problems.RobustProblems`; one configuration's
  directly, `problems.ProblemRows.problem`, and a `Planner` keeps each kind of contacts'
  rows);
- the rows carried over are certified on a whole run of steps at once
  (`lp.check_basis`: d x d inverses, feasibility and dual signs, the slacks from the
  forces in the contacts' frames);
- only the first step where they fail is solved (`lp.solve_lp`, warm-started from
  them; certified, HiGHS where the simplex cannot be trusted), and so is the step
  after it; once a step keeps its rows, the checks resume in batches;
- every plan is checked in equilibrium against the contacts themselves
  (`ContactSet.net_wrench`), independently of the FE-plane it was planned on;
- infeasible steps raise (or report) a PlanningError naming the binding constraint
  families and the best reachable margin (by HiGHS).

With `contact_uncertainty` (issue 16) the same LPs are solved with tightened friction
and normal-force rows, robust to every contact normal within the given bounds as well
as to every trusted reading error; `uncertainty` derives them and says what is
guaranteed (the cones and force bounds) and what is not (equilibrium at moved contact
positions).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from geodex_drake.geometry.checks import MAX_FORCE_N, real
from geodex_drake.geometry.constraints import check_planner_arguments
from geodex_drake.geometry.contacts import ContactSet, ContactTrajectory, same_contacts
from geodex_drake.geometry.ellipsoid import confidence_scale
from geodex_drake.geometry.lp import OPTIMAL, LPError, check_basis, solve_lp
from geodex_drake.geometry.problems import (OBJECTIVES, Plan, PlanningError, ProblemRows,
                                            RobustProblems)
from geodex_drake.geometry.uncertainty import ContactUncertainty

# After a carried-over basis fails, the next batched check covers 4 times the run it
# just accepted, and at least _MIN_WINDOW steps (for large FE-planes, whose batched
# d x d inverses cost more, about that run, at least _LARGE_WINDOW: `_window`); a run
# that passes doubles it.
_MIN_WINDOW = 256
_LARGE_WINDOW = 16
_SMALL_LP = 8  # the largest FE-plane dimension d the windows treat as small
# A plan is in equilibrium when the net force (and the net torque beyond the
# contacts' torque_tolerance) is at most this fraction of the weight (at least 1 N),
# plus the rounding of summing its forces.
EQUILIBRIUM_TOLERANCE = 1e-9


def plan_forces(contacts: ContactSet, *, min_force: float = 0.5, edges: int = 12,
                objective: str = "min_normal_force", confidence: float | None = None,
                max_force: float | None = None, contact_uncertainty=None,
                extrinsic_min_force: float = 0.0, warm_start=None) -> Plan:
    """The robust force plan for one contact configuration.

    Args:
        contacts: contacts (fingers and extrinsic) and the object's mass properties.
        min_force: the smallest normal force a finger may apply [N].
        edges: sides of each inscribed friction pyramid (the paper uses 12).
        objective: "min_normal_force" (default), "max_margin" or "min_norm".
        confidence: None for the paper's 1 sigma ellipsoid, or the probability the
            ellipsoid should hold (see `ellipsoid.confidence_scale`).
        max_force: optional largest normal force a finger may apply [N].
        contact_uncertainty: None (the contacts are exact), or how far the true normals
            and positions may be from the given ones: a `ContactUncertainty` or a
            mapping {position [m], normal [rad], curvature [1/m]}, each a scalar or one
            per contact. The plan then holds the friction cones and the normal-force
            bounds for every normal within normal + curvature * position of the given
            one, at every trusted reading error (`uncertainty` says what is and is not
            guaranteed).
        extrinsic_min_force: the smallest normal force each extrinsic contact must
            carry [N], at every trusted reading error; 0 (the default) leaves it free.
            In a pivot, the table then carries the object's weight rather than the
            fingers' friction, which the minimum-normal-force plan otherwise uses.
        warm_start: constraint rows (e.g. a previous plan's `active_rows` for the
            same kind of contact set) to start the LP from.
    Raises:
        PlanningError: no plan is robust to the trusted measurement errors (and the
            contact uncertainty).
        DegenerateContactsError: the contacts cannot balance the weight.
        ValueError: a bad argument (it is named), e.g. a contact uncertainty whose
            normal bound reaches the friction angle atan(friction).
    """
    return _planner(objective, min_force, edges, max_force, confidence, contact_uncertainty,
                    extrinsic_min_force).plan(contacts, warm_start=warm_start)


def plan_trajectory(steps: ContactTrajectory | Sequence[ContactSet], *, min_force: float = 0.5,
                    edges: int = 12, objective: str = "min_normal_force",
                    confidence: float | None = None, max_force: float | None = None,
                    contact_uncertainty=None, extrinsic_min_force: float = 0.0,
                    errors: str = "raise") -> list[Plan | Exception]:
    """Robust plans for a sequence of contact configurations.

    Args:
        steps: a ContactTrajectory, or ContactSets (consecutive sets that share
            their contacts, `contacts.same_contacts`, are batched).
        errors: "raise" to raise the first failing step's PlanningError or
            DegenerateContactsError (its `step` attribute says which step), or
            "return" to put the error in that step's place and go on.
        Other arguments: as for `plan_forces`, the same at every step.
    Returns a list with one Plan (or error) per step; for the default objective
    it is `list(plan_trajectory_arrays(...))`.
    """
    return _planner(objective, min_force, edges, max_force, confidence, contact_uncertainty,
                    extrinsic_min_force).plan_trajectory(steps, errors=errors)


def plan_trajectory_arrays(steps: ContactTrajectory | Sequence[ContactSet], *,
                           min_force: float = 0.5, edges: int = 12,
                           confidence: float | None = None, max_force: float | None = None,
                           contact_uncertainty=None, extrinsic_min_force: float = 0.0,
                           errors: str = "raise") -> "TrajectoryPlan":
    """Minimum-normal-force robust plans for a trajectory, as a `TrajectoryPlan`:
    the plans of `plan_trajectory` as stacked arrays, a step's Plan made on demand.

    Args:
        steps: a ContactTrajectory, or ContactSets that share their contacts (else
            ValueError).
        errors, other arguments: as for `plan_trajectory`.
    """
    return _planner("min_normal_force", min_force, edges, max_force, confidence,
                    contact_uncertainty, extrinsic_min_force).plan_trajectory_arrays(
                        steps, errors=errors)


class Planner:
    """Robust force plans (the module docstring) for one set of planner options, keeping
    what the set-up would repeat between calls: the rows of each kind of contact set it
    has planned (`problems.ProblemRows`: the rows' layout, the fingers, the ellipsoid's
    weights), so that a plan of a known kind costs a few numpy calls and one small solve.
    `plan_forces`, `plan_trajectory` and `plan_trajectory_arrays` call a Planner's
    methods (one Planner per set of options, kept), and so do the ForcePlanner system's
    plans, which go through `plan_forces`.

        planner = Planner(min_force=0.5, edges=12)
        plan = planner.plan(contacts)
        plan = planner.plan(moved_contacts, warm_start=plan.active_rows)
        plans = planner.plan_trajectory_arrays(trajectory)   # a TrajectoryPlan

    Args: as for `plan_forces` (they are checked here; ValueError names a bad one).
    """

    def __init__(self, *, min_force: float = 0.5, edges: int = 12,
                 objective: str = "min_normal_force", confidence: float | None = None,
                 max_force: float | None = None, contact_uncertainty=None,
                 extrinsic_min_force: float = 0.0):
        _check_options(objective, "raise")
        min_force, edges, max_force = check_planner_arguments(min_force, edges, max_force)
        confidence_scale(confidence, 1)  # checks it
        self.objective = objective
        self.options = dict(min_force=min_force, edges=edges, max_force=max_force,
                            confidence=confidence,
                            contact_uncertainty=ContactUncertainty.of(contact_uncertainty),
                            extrinsic_min_force=real("extrinsic_min_force", extrinsic_min_force,
                                                     low=0.0, high=MAX_FORCE_N))
        self._rows = {}

    def rows(self, contacts) -> ProblemRows:
        """The ProblemRows of the contacts' kind (number, kinds, friction and sensors of
        the contacts), built on first use and kept (the last _MAX_KINDS kinds)."""
        key = (contacts.is_finger.tobytes(), contacts.friction.tobytes(),
               contacts.sigma.tobytes())
        rows = self._rows.get(key)
        if rows is None:
            rows = ProblemRows(contacts, **self.options)
            if len(self._rows) >= _MAX_KINDS:
                self._rows.pop(next(iter(self._rows)))
            self._rows[key] = rows
        return rows

    def problems(self, contacts) -> RobustProblems:
        """The robust LPs of a ContactSet (one step) or of a ContactTrajectory."""
        return RobustProblems(contacts, rows=self.rows(contacts))

    def plan(self, contacts: ContactSet, *, warm_start=None) -> Plan:
        """The robust force plan for one contact configuration (as `plan_forces`);
        warm_start: constraint rows to start the LP from (a previous plan's active_rows
        for the same kind of contacts)."""
        if not isinstance(contacts, ContactSet):
            raise ValueError(f"contacts must be a ContactSet, got {contacts!r}")
        rows = self.rows(contacts)
        try:
            problem = rows.problem(contacts)
            plan = problem.solve(self.objective, warm_start=warm_start,
                                 fallback_basis=lambda: rows.default_start(problem.C_fe))
            if not _in_equilibrium(contacts, plan.forces[None])[0]:
                raise _equilibrium_error(contacts, plan.forces)
        except (PlanningError, ValueError) as error:  # DegenerateContactsError is one
            raise _at_step(error, 0) from None
        return plan

    def plan_trajectory(self, steps, *, errors: str = "raise") -> list:
        """Plans for a sequence of contact configurations (as `plan_trajectory`)."""
        _check_options(self.objective, errors)
        plans = []
        for trajectory in _trajectories(steps):
            plans.extend(_plan_run(self.problems(trajectory), self.objective, errors,
                                   offset=len(plans)))
        return plans

    def plan_trajectory_arrays(self, steps, *, errors: str = "raise") -> "TrajectoryPlan":
        """The plans as stacked arrays (as `plan_trajectory_arrays`); the default
        objective only."""
        if self.objective != "min_normal_force":
            raise ValueError(f"plan_trajectory_arrays plans the objective 'min_normal_force', "
                             f"this Planner's is {self.objective!r}")
        _check_options(self.objective, errors)
        if not isinstance(steps, ContactTrajectory):
            steps = ContactTrajectory.from_contact_sets(_contact_sets(steps))
        return _plan_arrays(self.problems(steps), errors)


# The kinds of contact sets a Planner keeps rows for, and the option sets the module's
# functions keep a Planner for.
_MAX_KINDS = 16
_PLANNERS = {}


def _planner(objective, min_force, edges, max_force, confidence, contact_uncertainty,
             extrinsic_min_force) -> Planner:
    """The kept Planner of these options (a new one for options not seen before)."""
    uncertainty = ContactUncertainty.of(contact_uncertainty)
    options = dict(min_force=min_force, edges=edges, objective=objective, confidence=confidence,
                   max_force=max_force, contact_uncertainty=uncertainty,
                   extrinsic_min_force=extrinsic_min_force)
    key = (objective, min_force, edges, max_force, confidence, extrinsic_min_force,
           None if uncertainty is None else tuple(
               (value.shape, value.tobytes()) for value in (
                   np.asarray(getattr(uncertainty, name), dtype=float)
                   for name in ("position", "normal", "curvature"))))
    try:
        planner = _PLANNERS.get(key)
    except TypeError:  # an unhashable (bad) argument: the Planner says what is wrong
        return Planner(**options)
    if planner is None:
        planner = Planner(**options)
        if len(_PLANNERS) >= _MAX_KINDS:
            _PLANNERS.pop(next(iter(_PLANNERS)))
        _PLANNERS[key] = planner
    return planner


class TrajectoryPlan(Sequence):
    """The robust plans of every step of a trajectory, as stacked arrays.

    Indexing gives step k's `Plan` (built on demand) or, for a step that has no
    plan, its error (PlanningError or DegenerateContactsError, with `step` set); a
    slice gives a list. Iterating gives what `plan_trajectory` returns.

    Attributes:
        ok: (T,) True where the step has a plan.
        forces: (T, n, 3) planned forces [N]; zero where not ok.
        margins: (T, m) each row's worst-case margin [N]; zero where not ok.
        active_rows: (T, d) the LP basis rows of each step; -1 where not ok (and
            beyond a step's own dimension when the steps' FE-planes differ in it).
        errors: {step: error} for the steps that are not ok.
        objective: the objective's name.
    """

    def __init__(self, problems: RobustProblems, ok, forces, margins, centers, bases, errors):
        self._problems = problems
        self._centers = centers   # per group (d, L)
        self._bases = bases       # per group (L, d)
        self.ok, self.forces, self.margins = ok, forces, margins
        self.errors = errors
        self.objective = "min_normal_force"
        d_max = max((g.dimension for g in problems.groups), default=0)
        self.active_rows = np.full((problems.num_steps, d_max), -1)
        for group, basis in zip(problems.groups, bases):
            self.active_rows[group.steps, :group.dimension] = basis
        self.active_rows[~ok] = -1
        for array in (self.ok, self.forces, self.margins, self.active_rows):
            array.setflags(write=False)

    def __len__(self):
        return self._problems.num_steps

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        k = int(k)
        if k < 0:
            k += len(self)
        if not 0 <= k < len(self):
            raise IndexError(f"step {k} out of range for {len(self)} steps")
        if not self.ok[k]:
            return self.errors[k]
        p = self._problems
        g, position = p.where[k], p.position[k]
        return Plan(forces=self.forces[k].copy(), center=self._centers[g][:, position].copy(),
                    margins=self.margins[k].copy(), constraints=p.constraints(k),
                    plane=p.plane(k), ellipsoid=p.ellipsoid(k), objective=self.objective,
                    normals=p.normals[k],
                    active_rows=tuple(int(i) for i in self._bases[g][position] if i >= 0))

    @property
    def normal_forces(self) -> np.ndarray:
        """(T, n) the planned normal components n_i . f_i [N]; zero where not ok."""
        return np.einsum("tik,tik->ti", self.forces, self._problems.normals)

    @property
    def total_normal_force(self) -> np.ndarray:
        """(T,) the total planned normal force [N]; zero where not ok."""
        return self.normal_forces.sum(axis=1)

    @property
    def min_margin(self) -> np.ndarray:
        """(T,) the smallest worst-case margin of each plan [N]; zero where not ok."""
        return self.margins.min(axis=1)

    def __repr__(self):
        return (f"TrajectoryPlan(num_steps={len(self)}, ok={int(self.ok.sum())}, "
                f"objective={self.objective!r})")


def _check_options(objective, errors):
    if errors not in ("raise", "return"):
        raise ValueError(f"errors must be 'raise' or 'return', got {errors!r}")
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")


def _plan_run(problems, objective, errors, *, offset=0, warm_start=None) -> list:
    """The plans of one run of problems (RobustProblems), as a list; errors carry their
    step + offset."""
    if objective == "min_normal_force" and problems.num_steps > 1:
        return list(_plan_arrays(problems, errors, offset=offset, warm_start=warm_start))
    plans = []
    for t in range(problems.num_steps):
        try:
            problem = problems.problem(t)
            plan = problem.solve(objective, warm_start=warm_start,
                                 fallback_basis=functools.partial(problems.default_start, t))
            contacts = problems.contacts(t)
            if not _in_equilibrium(contacts, plan.forces[None])[0]:
                raise _equilibrium_error(contacts, plan.forces)
        except (PlanningError, ValueError) as error:  # DegenerateContactsError is one
            _at_step(error, offset + t)
            if errors == "raise":
                raise error from None
            plans.append(error)
            continue
        warm_start = plan.active_rows or None
        plans.append(plan)
    return plans


def _at_step(error, step):
    error.step = step
    return error


def _plan_arrays(problems: RobustProblems, errors, *, offset=0, warm_start=None) -> TrajectoryPlan:
    """The minimum-normal-force plans of every step of `problems` (the module docstring)."""
    T, n = problems.num_steps, problems.num_contacts
    m = len(problems.row_norms)
    groups = problems.groups
    centers = [np.zeros((g.dimension, len(g.steps))) for g in groups]
    bases = [np.full((len(g.steps), g.dimension), -1) for g in groups]
    slacks = [np.zeros((m, len(g.steps))) for g in groups]
    ok = np.zeros(T, dtype=bool)
    found = {t: error for t, error in problems.errors.items()}
    where, position = problems.where, problems.position
    if len(groups) == 1 and not found:
        run_end = np.full(T, T)
    else:  # run_end[t]: the end of the run of consecutive steps in t's group
        ends = np.append(np.flatnonzero(np.diff(where) != 0) + 1, T)
        run_end = np.repeat(ends, np.diff(ends, prepend=0))

    # After a solve changed the basis, the next step is solved alone too (a warm
    # start that holds costs one d x d check there); once a step keeps its basis, the
    # following ones are checked in batches.
    t, basis, window, probe = 0, warm_start, _first_window(
        max((g.dimension for g in groups), default=0), T), True
    while t < T:
        g = where[t]
        if g < 0:
            t += 1
            continue
        group, k = groups[g], position[t]
        if not probe and basis is not None and len(basis) == group.dimension:
            stop = min(int(run_end[t]), t + window)
            accepted = _check_run(group, k, k + stop - t, basis, centers[g], slacks[g])
            bases[g][k:k + accepted] = basis
            ok[t:t + accepted] = True
            if t + accepted == stop:
                t, window = stop, 2 * window
                continue
            t += accepted
            k += accepted
            window = _window(group.dimension, accepted)
        cost, C_fe, h = problems.lp(t)
        warm = basis is not None and len(basis) == group.dimension
        try:
            result = solve_lp(cost, C_fe, h, basis=basis if warm else None,
                              fallback_basis=functools.partial(problems.default_start, t))
        except LPError:
            result = None
        if result is None or result.status != OPTIMAL:
            found[t] = problems.problem(t).infeasible()
            probe = True
        else:
            probe = result.basis is None or result.basis != basis
            basis = result.basis
            centers[g][:, k] = result.x
            if basis is not None:
                bases[g][k] = basis
            slacks[g][:, k] = C_fe @ result.x - h
            ok[t] = True
        t += 1

    forces = np.zeros((3 * n, T))
    margins = np.zeros((m, T))
    for group, center, slack in zip(groups, centers, slacks):
        forces[:, group.steps] = group.lift(center)
        margins[:, group.steps] = slack / problems.row_norms[:, None]
    forces = forces.T.reshape(T, n, 3)
    margins = np.ascontiguousarray(margins.T)
    for t in np.flatnonzero(ok & ~_in_equilibrium(problems.trajectory, forces)):
        found[int(t)] = _equilibrium_error(problems.contacts(t), forces[t])
    ok[list(found)] = False
    forces[~ok] = 0.0
    margins[~ok] = 0.0
    for t, error in found.items():
        _at_step(error, offset + t)
    if errors == "raise" and found:
        raise found[min(found)]
    return TrajectoryPlan(problems, ok, forces, margins, centers, bases, found)


def _first_window(dimension, steps) -> int:
    """The steps the first batched check covers: all of them for small LPs, and
    _LARGE_WINDOW for large ones, where a d x d inverse for each step beyond the
    basis's first run would be wasted (the window then doubles while the basis holds)."""
    return steps if dimension <= _SMALL_LP else _LARGE_WINDOW


def _window(dimension, accepted) -> int:
    """The steps the next batched check covers, after a run of `accepted` steps kept
    their basis: for small LPs 4 times that run (at least _MIN_WINDOW), since a check
    costs little a step; for large ones (d > _SMALL_LP, where each step's check is a d x d
    inverse) about that run (at least _LARGE_WINDOW), which is about how long the next
    one lasts, so that few inverses are made for steps beyond it."""
    if dimension <= _SMALL_LP:
        return max(_MIN_WINDOW, 4 * accepted)
    return max(_LARGE_WINDOW, accepted)


def _check_run(group, k0, k1, basis, centers, slacks) -> int:
    """Certifies `basis` on the group's problems k0..k1-1; stores the centres and
    slacks of the leading run where it is optimal and returns that run's length."""
    try:
        good, x, slack = check_basis(group.basis_rows(basis, k0, k1), group.h[basis, k0:k1],
                                     group.cost[:, k0:k1], group.tol[k0:k1],
                                     lambda x: group.slacks(x, k0, k1), basis)
    except np.linalg.LinAlgError:  # an exactly singular basis matrix: solve there
        return 0
    accepted = int(np.argmin(good)) if not good.all() else k1 - k0
    centers[:, k0:k0 + accepted] = x[:, :accepted]
    slacks[:, k0:k0 + accepted] = slack[:, :accepted]
    return accepted


def _in_equilibrium(contacts, forces) -> np.ndarray:
    """(K,) True where the forces (K, n, 3) balance the weight on the contacts
    themselves (a ContactTrajectory of K steps, or a ContactSet and K = 1) to
    EQUILIBRIUM_TOLERANCE, independently of the FE-plane they were planned on."""
    wrench = contacts.net_wrench(forces).reshape(-1, 2, 3)   # (K, force and torque, 3)
    force, torque = np.sqrt(np.einsum("kij,kij->ik", wrench, wrench))
    gravity = np.atleast_2d(contacts.gravity)
    weight = contacts.mass * np.sqrt(np.einsum("ki,ki->k", gravity, gravity))
    tolerance = EQUILIBRIUM_TOLERANCE * np.maximum(weight, 1.0) \
        + 1e-14 * np.abs(forces).sum(axis=(1, 2))
    return (force <= tolerance) & (torque <= tolerance + contacts.torque_tolerance)


def _equilibrium_error(contacts, forces) -> PlanningError:
    wrench = contacts.net_wrench(forces)
    return PlanningError(
        f"the plan fails its equilibrium check (net force {np.linalg.norm(wrench[:3]):.3g} N, "
        f"net torque {np.linalg.norm(wrench[3:]):.3g} N*m): the contacts are numerically "
        f"degenerate")


def _contact_sets(steps) -> list:
    steps = list(steps)
    for k, step in enumerate(steps):
        if not isinstance(step, ContactSet):
            raise ValueError(f"steps[{k}] must be a ContactSet, got {step!r}")
    return steps


def _trajectories(steps):
    """Splits a sequence of ContactSets into runs that can be batched."""
    if isinstance(steps, ContactTrajectory):
        yield steps
        return
    steps = _contact_sets(steps)
    start = 0
    for k in range(1, len(steps) + 1):
        if k == len(steps) or not same_contacts(steps[k], steps[start]):
            yield ContactTrajectory.from_contact_sets(steps[start:k])
            start = k
