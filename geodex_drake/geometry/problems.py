"""The robust planning problem (paper Problems 3 and 4), built for every step of a
contact trajectory at once; one contact configuration is a trajectory of one step.

The planner chooses the centre c (FE-coordinates) of the trusted-measurement
ellipsoid so that every force in it satisfies the friction pyramids and the
normal-force bounds. Row by row (eq. 13 with the flat ellipsoid S),

    C_fe[r] c - sqrt(C_fe[r]^T S C_fe[r]) >= d_fe[r],   i.e.  C_fe c >= h,

which is linear in c; the planned forces are f = B c + f0 and the cost, the total
normal force, is cost . c plus a constant.

`RobustProblems` builds, with the step axis last and no loop over steps: the
FE-planes (`fe_plane.fe_plane_groups`), the rows from each contact's frame applied
to the plane's basis once, F_i B_i (3 x d) (a row of contact i is K_r F_i B_i,
`constraints.RowLayout`), the ellipsoid's reach against each row, and the cost.
`RobustProblems.problem(t)` is one step's problem as a `RobustProblem`. With contact
uncertainty the rows are tightened (`uncertainty`) and nothing else changes.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from scipy.optimize import nnls

from geodex_drake.geometry.constraints import (FAMILIES, MAX_FORCE, MIN_FORCE, ConstraintSet,
                                               RowLayout, contact_frames)
from geodex_drake.geometry.contacts import ContactTrajectory
from geodex_drake.geometry.ellipsoid import TrustEllipsoid, confidence_scale
from geodex_drake.geometry.fe_plane import FEPlane, fe_plane_groups
from geodex_drake.geometry.lp import (OPTIMAL, UNBOUNDED, LPError, complete_basis, lp_tolerance,
                                      solve_lp)
from geodex_drake.geometry.uncertainty import ContactUncertainty

OBJECTIVES = ("min_normal_force", "max_margin", "min_norm")


class PlanningError(RuntimeError):
    """No plan keeps the whole trust ellipsoid inside the constraints.

    Attributes:
        binding: the constraint families that bind, e.g. ("friction", "min_force").
        best_margin: the largest worst-case margin any plan reaches [N] (< 0), or
            None when the solver that failed does not say (the SOCP, or an LP that
            HiGHS could not decide).
        description: the binding rows, by family and contact.
        step: for a trajectory, the step that failed.
    """

    def __init__(self, message, *, binding=(), best_margin=None, description=""):
        super().__init__(message)
        self.binding = tuple(binding)
        self.best_margin = best_margin
        self.description = description


@dc.dataclass(frozen=True, eq=False)
class Plan:
    """A robust force plan.

    Attributes:
        forces: (n, 3) planned forces on the object [N], in the contacts' frame.
        center: (d,) the ellipsoid centre in this plan's FE-coordinates.
        margins: (m,) each constraint row's worst-case margin over the ellipsoid [N].
        constraints, plane, ellipsoid: the problem the plan solves.
        objective: the objective's name.
        normals: (n, 3) the contact normals.
        active_rows: the rows that define the optimum (the LP basis), which
            warm-start a similar problem.
    """

    forces: np.ndarray
    center: np.ndarray
    margins: np.ndarray
    constraints: ConstraintSet
    plane: FEPlane
    ellipsoid: TrustEllipsoid
    objective: str
    normals: np.ndarray
    active_rows: tuple = ()

    @property
    def min_margin(self) -> float:
        return float(np.min(self.margins))

    def margin_by_family(self) -> dict[str, float]:
        """The smallest worst-case margin of each constraint family present [N]."""
        return {name: float(np.min(self.margins[self.constraints.family == i]))
                for i, name in enumerate(FAMILIES) if np.any(self.constraints.family == i)}

    @property
    def normal_forces(self) -> np.ndarray:
        """(n,) the planned normal components n_i . f_i [N]."""
        return np.einsum("ik,ik->i", self.forces, self.normals)

    @property
    def total_normal_force(self) -> float:
        return float(np.sum(self.normal_forces))


class Group:
    """The problems of the steps whose FE-planes have dimension d, stacked with the
    step axis last: steps (L,) in order, B (3n, d, L), f0 (3n, L), E (d, n_f, L),
    F (n, 3, 3, L) the contact frames, FB (n, 3, d, L) the frames applied to B, h (m, L),
    rhs (m, L) the rows' bounds plus the ellipsoid's reach, cost (d, L) and tol (L,), the
    LP certificate's tolerance.

    The LP's matrix C_fe (m, d) is made only for the steps that are solved (`C_fe`):
    certifying a basis needs its d rows (`basis_rows`) and every row's slack, which is
    the rows applied to the forces in the contacts' frames (`slacks`), O(m) a step
    rather than O(m d)."""

    __slots__ = ("dimension", "steps", "B", "f0", "E", "F", "FB", "h", "rhs", "cost",
                 "tol", "layout")

    def __init__(self, dimension, steps, B, f0, E, F, FB, h, rhs, cost, tol, layout):
        self.dimension, self.steps, self.B, self.f0, self.E = dimension, steps, B, f0, E
        self.F, self.FB, self.h, self.rhs = F, FB, h, rhs
        self.cost, self.tol, self.layout = cost, tol, layout

    def C_fe(self, k) -> np.ndarray:
        """(m, d) the LP's rows at the group's step k."""
        return self.layout.apply(self.FB[..., k])

    def basis_rows(self, rows, k0, k1) -> np.ndarray:
        """(d, d, k1 - k0) the LP's rows `rows` at the group's steps k0..k1-1."""
        rows = np.asarray(rows)
        layout = self.layout
        return np.einsum("rj,rjdl->rdl", layout.K[rows],
                         self.FB[layout.contact[rows], :, :, k0:k1])

    def slacks(self, centers, k0, k1) -> np.ndarray:
        """(m, k1 - k0) C_fe c - h of centres (d, k1 - k0) at steps k0..k1-1: the rows
        applied to the forces B c + f0 in the contacts' frames, minus `rhs`."""
        n = self.F.shape[0]
        forces = self.lift(centers, k0, k1).reshape(n, 3, -1)
        F = self.F[..., k0:k1]
        local = F[:, :, 0] * forces[:, None, 0] + F[:, :, 1] * forces[:, None, 1] \
            + F[:, :, 2] * forces[:, None, 2]
        return self.layout.apply(local) - self.rhs[:, k0:k1]

    def lift(self, centers, k0=0, k1=None) -> np.ndarray:
        """The forces B c + f0 (3n, L) of centres (d, L) at steps k0..k1-1 (all)."""
        k1 = self.B.shape[2] if k1 is None else k1
        return _bmm(self.B[:, :, k0:k1], centers[:, None, :])[:, 0] + self.f0[:, k0:k1]


class ProblemRows:
    """What the robust rows of one kind of contact set (number and kinds of contacts,
    friction, sensors) need at every configuration, for one set of planner options:
    the rows' layout, the fingers and the ellipsoid's weights. A `Planner` builds it
    once per kind and reuses it.

    Attributes: layout (`RowLayout`), row_norms (m,), fingers (n_f,), sigma (n_f,) [N],
    scale (the ellipsoid's radius in sigma), weights (n_f,) scale * sigma [N],
    normal_bounds ((n,) [rad], or None without contact uncertainty; `uncertainty`).
    """

    __slots__ = ("layout", "row_norms", "fingers", "sigma", "scale", "weights",
                 "normal_bounds", "default_rows")

    def __init__(self, contacts, *, min_force: float = 0.5, edges: int = 12,
                 max_force: float | None = None, confidence: float | None = None,
                 contact_uncertainty=None, extrinsic_min_force: float = 0.0):
        uncertainty = ContactUncertainty.of(contact_uncertainty)
        bounds = None if uncertainty is None else uncertainty.normal_bounds(contacts)
        self.normal_bounds = bounds if bounds is not None and np.any(bounds > 0) else None
        self.layout = RowLayout.build(contacts, min_force=min_force, edges=edges,
                                      max_force=max_force, normal_bounds=self.normal_bounds,
                                      extrinsic_min_force=extrinsic_min_force)
        self.row_norms = self.layout.row_norms
        self.fingers = contacts.finger_indices
        self.sigma = contacts.sigma[self.fingers]
        self.scale = confidence_scale(confidence, len(self.fingers))
        self.weights = self.scale * self.sigma
        # The cold start's rows, when every contact has a minimum-force row (the
        # module's default_start): those rows, in order.
        minimum = np.flatnonzero(self.layout.family == MIN_FORCE)
        self.default_rows = tuple(minimum.tolist()) \
            if len(minimum) == contacts.num_contacts else None

    def default_start(self, C_fe):
        """The LP's start without a warm start, for the LP matrix C_fe (m, d) of one
        step, when every contact has a minimum-force row (every contact is a finger, or
        the extrinsic ones have a minimum force): those rows, completed to d independent
        rows by the first friction rows that add to their span. The cost, the total
        normal force, is the sum of the minimum-force rows, so this basis is dual
        feasible (duals 1 and 0) and the simplex starts there, whatever the FE-plane's
        coordinates. Else None (HiGHS solves it)."""
        rows, d = self.default_rows, C_fe.shape[1]
        if rows is None or len(rows) > d:
            return None
        if len(rows) == d:
            return rows
        rows = complete_basis(C_fe, rows, np.flatnonzero(self.layout.family != MIN_FORCE))
        return None if rows is None else tuple(rows)

    def problem(self, contacts, *, tolerance: float = 1e-9) -> "RobustProblem":
        """The robust LP of one ContactSet of this kind: RobustProblems' arithmetic for
        one step, in few numpy calls (`Planner.plan`'s path). Raises
        DegenerateContactsError if the contacts cannot balance the weight."""
        plane = FEPlane.from_contacts(contacts)
        layout, n, d = self.layout, contacts.num_contacts, plane.dimension
        frames = contact_frames(contacts.normals)           # (n, 3, 3)
        FB = frames @ plane.B.reshape(n, 3, d)              # F_i B_i
        NB = FB[:, 0]                                       # (n, d): n_i^T B_i
        E = NB[self.fingers].T                              # (d, n_f)
        reach = layout.apply(FB @ (E * self.weights))       # (m, n_f)
        h = layout.bounds + np.sqrt(np.einsum("mf,mf->m", reach, reach)) \
            - layout.apply(frames @ plane.f0.reshape(n, 3, 1))[:, 0]
        cost = NB.sum(axis=0)
        constraints = ConstraintSet(layout.directions(frames), layout.contact, layout.bounds,
                                    layout.family, n)
        return RobustProblem(plane=plane, constraints=constraints,
                             ellipsoid=TrustEllipsoid(E=E, sigma=self.sigma, scale=self.scale),
                             C_fe=layout.apply(FB), h=h, row_norms=self.row_norms,
                             normals=contacts.normals, cost=cost,
                             tol=float(lp_tolerance(cost, h, tolerance)),
                             normal_bounds=self.normal_bounds)


class RobustProblems:
    """The robust LPs of every step of a ContactTrajectory (or of one ContactSet, a
    trajectory of one step).

    Attributes: layout (the rows, `RowLayout`), row_norms (m,), normals (T, n, 3),
    fingers, sigma (n_f,), scale, groups (list of Group by dimension), errors
    ({step: DegenerateContactsError}), where (T,) the group of each step (-1 for an
    error) and position (T,) its index in its group, normal_bounds ((n,) [rad], or None
    without contact uncertainty; `uncertainty`).
    """

    def __init__(self, trajectory, *, min_force: float = 0.5, edges: int = 12,
                 max_force: float | None = None, confidence: float | None = None,
                 contact_uncertainty=None, extrinsic_min_force: float = 0.0,
                 tolerance: float = 1e-9, rows: ProblemRows | None = None):
        """rows: the ProblemRows of these contacts' kind and these options (a Planner's),
        or None to build them (the options are then used; else `rows` holds them)."""
        self.trajectory = trajectory
        self._directions = None
        if rows is None:
            rows = ProblemRows(trajectory, min_force=min_force, edges=edges,
                               max_force=max_force, confidence=confidence,
                               contact_uncertainty=contact_uncertainty,
                               extrinsic_min_force=extrinsic_min_force)
        self.rows = rows
        layout = self.layout = rows.layout
        self.normal_bounds = rows.normal_bounds
        self.row_norms, self.fingers = rows.row_norms, rows.fingers
        self.sigma, self.scale = rows.sigma, rows.scale
        normals = trajectory.normals
        self.normals = normals if normals.ndim == 3 else normals[None]
        T, n = self.normals.shape[:2]
        self.num_steps, self.num_contacts = T, n
        planes, self.errors = fe_plane_groups(trajectory)

        # Rows in the contacts' frame coordinates (layout.apply): C_fe = K (F B) (made
        # where needed, Group.C_fe), d_fe = bounds - K (F f0), the reach =
        # ||K (F B) E diag(r sigma)||.
        frames = np.ascontiguousarray(np.moveaxis(contact_frames(self.normals), 0, -1))
        self.frames = frames                                # (n, 3, 3, T)
        self.where = np.full(T, -1)
        self.position = np.zeros(T, dtype=int)
        self.groups = []
        fingers, weights = self.fingers, rows.weights[:, None]
        for index, (d, (steps, B, f0)) in enumerate(planes.items()):
            L = len(steps)
            F = frames if L == T else frames[..., steps]     # (n, 3, 3, L)
            FB = np.einsum("nijl,njdl->nidl", F, B.reshape(n, 3, d, L))  # F_i B_i
            Ff0 = np.einsum("nijl,njl->nil", F, f0.reshape(n, 3, L))     # (n, 3, L)
            NB = FB[:, 0]                                   # (n, d, L): n_i^T B_i
            E = np.ascontiguousarray(np.swapaxes(NB[fingers], 0, 1))
            reach = layout.apply(np.einsum("nidl,dfl->nifl", FB, E * weights))
            rhs = layout.bounds[:, None] + np.sqrt(np.einsum("mfl,mfl->ml", reach, reach))
            h = rhs - layout.apply(Ff0)
            cost = np.sum(NB, axis=0)                       # B^T (stacked normals)
            self.groups.append(Group(d, steps, B, f0, E, F, FB, h, rhs, cost,
                                     lp_tolerance(cost, h, tolerance), layout))
            self.where[steps] = index
            self.position[steps] = np.arange(L)

    def contacts(self, step):
        """The ContactSet of one step."""
        trajectory = self.trajectory
        return trajectory.step(step) if trajectory.positions.ndim == 3 else trajectory

    def lp(self, step):
        """(cost, C_fe, h) of one step's LP (contiguous copies)."""
        group, k = self.groups[self.where[step]], self.position[step]
        return (np.ascontiguousarray(group.cost[:, k]), group.C_fe(k),
                np.ascontiguousarray(group.h[:, k]))

    def default_start(self, step):
        """Step `step`'s cold start (`ProblemRows.default_start`), or None."""
        rows = self.rows.default_rows
        if rows is not None and len(rows) == self.groups[self.where[step]].dimension:
            return rows  # (no LP matrix needed)
        return self.rows.default_start(self.lp(step)[1])

    def plane(self, step) -> FEPlane:
        group, k = self.groups[self.where[step]], self.position[step]
        return FEPlane(B=np.ascontiguousarray(group.B[:, :, k]),
                       f0=np.ascontiguousarray(group.f0[:, k]),
                       rank=3 * self.num_contacts - group.dimension)

    def constraints(self, step) -> ConstraintSet:
        layout = self.layout
        if self._directions is None:  # every step's rows (T, m, 3), made on first use
            self._directions = layout.directions(np.moveaxis(self.frames, -1, 0))
        return ConstraintSet(self._directions[step], layout.contact, layout.bounds,
                             layout.family, self.num_contacts)

    def ellipsoid(self, step) -> TrustEllipsoid:
        group = self.groups[self.where[step]]
        return TrustEllipsoid(E=np.ascontiguousarray(group.E[:, :, self.position[step]]),
                              sigma=self.sigma, scale=self.scale)

    def problem(self, step) -> "RobustProblem":
        """Step `step`'s problem; raises its DegenerateContactsError if it has none."""
        if step in self.errors:
            raise self.errors[step]
        group, k = self.groups[self.where[step]], self.position[step]
        cost, C_fe, h = self.lp(step)
        return RobustProblem(plane=self.plane(step), constraints=self.constraints(step),
                             ellipsoid=self.ellipsoid(step), C_fe=C_fe, h=h,
                             row_norms=self.row_norms, normals=self.normals[step], cost=cost,
                             tol=float(group.tol[k]), normal_bounds=self.normal_bounds)


@dc.dataclass(frozen=True, eq=False)
class RobustProblem:
    """The robust planning LP for one contact configuration: C_fe c >= h, where
    h = d_fe + the ellipsoid's reach against each row, and the cost
    `cost` . c (+ a constant) is the total normal force."""

    plane: FEPlane
    constraints: ConstraintSet
    ellipsoid: TrustEllipsoid
    C_fe: np.ndarray        # (m, d)
    h: np.ndarray           # (m,) [N]
    row_norms: np.ndarray   # (m,) ||u_r||, to express slacks as margins in N
    normals: np.ndarray     # (n, 3)
    cost: np.ndarray        # (d,)
    tol: float = 1e-9       # the LP certificate's tolerance [N]
    normal_bounds: np.ndarray | None = None  # (n,) [rad]: the rows are tightened for them

    @classmethod
    def build(cls, contacts, *, min_force: float = 0.5, edges: int = 12,
              max_force: float | None = None, confidence: float | None = None,
              contact_uncertainty=None, extrinsic_min_force: float = 0.0):
        """The problem of one ContactSet; raises DegenerateContactsError if its
        contacts cannot balance the weight."""
        return RobustProblems(ContactTrajectory.from_contact_sets([contacts]),
                              min_force=min_force, edges=edges, max_force=max_force,
                              confidence=confidence, contact_uncertainty=contact_uncertainty,
                              extrinsic_min_force=extrinsic_min_force).problem(0)

    def margins(self, center) -> np.ndarray:
        """Worst-case margin of every row at this centre [N]."""
        return (self.C_fe @ center - self.h) / self.row_norms

    def best_margin(self):
        """max t s.t. C_fe c - t ||u|| >= h: (status, t, c, the rows binding at the
        optimum), by HiGHS (certified)."""
        G = np.hstack([self.C_fe, -self.row_norms[:, None]])
        w = np.zeros(G.shape[1])
        w[-1] = -1.0
        result = solve_lp(w, G, self.h)
        if result.status != OPTIMAL:
            return result.status, None, None, ()
        if result.basis is None:  # HiGHS's optimum is not at a vertex: its tight rows
            binding = tuple(np.flatnonzero(np.abs(G @ result.x - self.h) <= self.tol).tolist())
        else:
            binding = tuple(r for r, y in zip(result.basis, result.duals) if y > 1e-9)
        return OPTIMAL, float(result.x[-1]), result.x[:-1], binding

    def infeasible(self) -> PlanningError:
        """The PlanningError of this (infeasible) problem, with its best margin."""
        try:
            status, margin, _, binding = self.best_margin()
        except LPError as error:
            status, margin, binding = str(error), None, ()
        if status != OPTIMAL or not margin < 0:
            return PlanningError(
                f"the robust planning LP could not be decided for these contacts (best-margin "
                f"LP: {status if margin is None else f'margin {margin:.4g} N'}); the contacts "
                f"are numerically degenerate", best_margin=None)
        families = tuple(dict.fromkeys(FAMILIES[self.constraints.family[r]] for r in binding))
        description = self.constraints.describe_rows(binding)
        note = "" if self.normal_bounds is None else (
            f" (tightened for contact normals up to {np.degrees(self.normal_bounds.max()):.3g} "
            f"deg off, the contact uncertainty)")
        return PlanningError(
            f"no force plan keeps the whole trust ellipsoid (scale {self.ellipsoid.scale:.3g} "
            f"sigma) inside the constraints{note}: the best reachable worst-case margin is "
            f"{margin:.4g} N, bound by {description}",
            binding=families, best_margin=margin, description=description)

    def solve(self, objective: str = "min_normal_force", *, warm_start=None,
              fallback_basis=None) -> Plan:
        """The plan of `objective` (see planning.plan_forces); raises PlanningError.
        warm_start, fallback_basis: rows to start the LP from (`lp.solve_lp`)."""
        if objective == "min_normal_force":
            try:
                result = solve_lp(self.cost, self.C_fe, self.h, basis=warm_start,
                                  fallback_basis=fallback_basis)
            except LPError:
                raise self.infeasible() from None
            if result.status != OPTIMAL:  # infeasible (or unbounded: normal forces are >= 0)
                raise self.infeasible()
            return self.plan(result.x, objective, result.basis or ())
        if objective == "max_margin":
            if not np.any(self.constraints.family == MAX_FORCE):
                raise ValueError("objective 'max_margin' needs max_force: without an upper "
                                 "bound, squeezing harder grows every margin without limit")
            try:
                status, margin, center, binding = self.best_margin()
            except LPError:
                raise self.infeasible() from None
            if status == UNBOUNDED:
                raise ValueError("objective 'max_margin' is unbounded for these contacts")
            if status != OPTIMAL or margin < 0:
                raise self.infeasible()
            return self.plan(center, objective, binding)
        if objective == "min_norm":
            return self.plan(self._least_distance(), objective)
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")

    def _least_distance(self) -> np.ndarray:
        """argmin ||c|| s.t. C_fe c >= h, by NNLS (Lawson and Hanson, ch. 23)."""
        d = self.plane.dimension
        scale = max(1.0, float(np.max(np.abs(self.h))))
        E = np.vstack([self.C_fe.T, self.h / scale])
        target = np.zeros(d + 1)
        target[-1] = 1.0
        u, _ = nnls(E, target, maxiter=50 * E.shape[1])
        residual = E @ u - target
        if abs(residual[-1]) < 1e-10:
            raise self.infeasible()
        center = -residual[:d] / residual[-1] * scale
        if not np.all(self.C_fe @ center - self.h >= -self.tol):
            raise self.infeasible()  # NNLS's answer is not feasible: let HiGHS explain
        return center

    def plan(self, center, objective, active_rows=()) -> Plan:
        """The Plan at this centre."""
        forces = self.plane.lift(center).reshape(-1, 3)
        return Plan(forces=forces, center=center, margins=self.margins(center),
                    constraints=self.constraints, plane=self.plane, ellipsoid=self.ellipsoid,
                    objective=objective, normals=self.normals, active_rows=tuple(active_rows))


def _bmm(A, B):
    """(p, d, L) x (d, q, L) -> (p, q, L): a product per step (the last axis)."""
    if A.shape[1] <= 8:
        return np.einsum("pdl,dql->pql", A, B)
    product = np.moveaxis(A, -1, 0) @ np.moveaxis(B, -1, 0)
    return np.ascontiguousarray(np.moveaxis(product, 0, -1))
