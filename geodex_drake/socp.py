"""The SOCP baseline: the same robust planning problem as
`geometry.plan_forces`, stated over the contact forces with Drake's
MathematicalProgram and circular friction cones (Lorentz cones).

    minimise   sum_i n_i . f_i                       (total normal force)
    subject to A^T f = -g                            (equilibrium)
               ||P_t f_i|| <= mu_i (n_i . f_i) - rho_i   (tightened friction cone)
               n_i . f_i >= f_min + s_i              (fingers)
               n_i . f_i <= f_max - s_i              (fingers, if f_max is given)

The tightening makes every force of the trusted-measurement ellipsoid around f
feasible (a sufficient condition, by the triangle inequality): s_i is the
ellipsoid's extent along n_i and tau_i its extent across the tangent plane, both
in force space, and rho_i = mu_i s_i + tau_i. P_t projects onto the tangent plane.

Solved with Clarabel (default) or SCS. The program is rebuilt on each call, as
the paper's comparison does.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram, ScsSolver

from geodex_drake.geometry import ContactSet, FEPlane, TrustEllipsoid, tangent_bases

SOLVERS = {"clarabel": ClarabelSolver, "scs": ScsSolver}


@dc.dataclass(frozen=True, eq=False)
class SocpPlan:
    """The SOCP's answer.

    Attributes:
        status: the solver's SolutionResult, e.g. "kSolutionFound", "kInfeasibleConstraints".
        forces: (n, 3) planned forces on the object [N], or None unless status is
            kSolutionFound.
        normals: (n, 3) the contact normals.
        normal_extents, tangent_extents: s_i and tau_i [N].
    """

    status: str
    solver: str
    forces: np.ndarray | None
    normals: np.ndarray
    normal_extents: np.ndarray
    tangent_extents: np.ndarray

    @property
    def success(self) -> bool:
        return self.forces is not None

    @property
    def total_normal_force(self) -> float:
        """sum_i n_i . f_i [N]; only for a successful plan."""
        if not self.success:
            raise ValueError(f"the SOCP found no plan ({self.status}): no total normal force")
        return float(np.sum(self.forces * self.normals))


def ellipsoid_extents(contacts: ContactSet, plane: FEPlane, ellipsoid: TrustEllipsoid):
    """(s, tau): per contact, the force-space ellipsoid's extent along the normal
    and its largest extent across the tangent plane [N]."""
    n = contacts.num_contacts
    # Force-space generators of the ellipsoid, per contact: (n, 3, n_fingers).
    F = (plane.B @ (ellipsoid.E * (ellipsoid.scale * ellipsoid.sigma))).reshape(n, 3, -1)
    t1, t2 = tangent_bases(contacts.normals)
    s = np.linalg.norm(np.einsum("ik,ikj->ij", contacts.normals, F), axis=1)
    tangential = np.stack([np.einsum("ik,ikj->ij", t1, F), np.einsum("ik,ikj->ij", t2, F)],
                          axis=1)
    tau = np.linalg.norm(tangential, ord=2, axis=(1, 2))
    return s, tau


class SocpPlanner:
    """Plans robust contact forces with an SOCP (see the module docstring)."""

    def __init__(self, solver: str = "clarabel"):
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {tuple(SOLVERS)}, got {solver!r}")
        self._solver_name = solver
        self._solver = SOLVERS[solver]()

    def solve(self, contacts: ContactSet, *, min_force: float = 0.5,
              max_force: float | None = None, confidence: float | None = None) -> SocpPlan:
        plane = FEPlane.from_contacts(contacts)
        ellipsoid = TrustEllipsoid.build(contacts, plane, confidence=confidence)
        s, tau = ellipsoid_extents(contacts, plane, ellipsoid)
        normals, mu = contacts.normals, contacts.friction
        t1, t2 = tangent_bases(normals)

        prog = MathematicalProgram()
        f = prog.NewContinuousVariables(3 * contacts.num_contacts, "f")
        prog.AddLinearEqualityConstraint(contacts.equilibrium_matrix(),
                                         -contacts.gravity_wrench, f)
        for i in range(contacts.num_contacts):
            f_i = f[3 * i:3 * i + 3]
            rho = mu[i] * s[i] + tau[i]
            # [mu n.f - rho, t1.f, t2.f] in the Lorentz cone.
            prog.AddLorentzConeConstraint(np.vstack([mu[i] * normals[i], t1[i], t2[i]]),
                                          np.array([-rho, 0.0, 0.0]), f_i)
            if contacts.is_finger[i]:
                upper = np.inf if max_force is None else max_force - s[i]
                prog.AddLinearConstraint(normals[i][None, :], [min_force + s[i]], [upper], f_i)
        prog.AddLinearCost(normals.ravel(), 0.0, f)
        result = self._solver.Solve(prog)
        status = result.get_solution_result().name
        forces = result.GetSolution(f).reshape(-1, 3) if result.is_success() else None
        return SocpPlan(status=status, solver=self._solver_name, forces=forces,
                        normals=normals, normal_extents=s, tangent_extents=tau)

