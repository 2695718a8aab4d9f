"""A seeded fuzz of the planner (`plan_forces` and `plan_trajectory_arrays`) against an
independent formulation of the same robust problem, and of the estimators.

The reference lives here and shares nothing with the planner but the pyramid's
convention (`tangent_bases`, which edges the inscribed pyramid has): forces f in R^{3n}
with the equilibrium as equality constraints, the trust ellipsoid in force space through
the projector onto the equilibrium forces' null space (from numpy's pinv, not the
planner's FE-plane basis), and HiGHS. Every returned plan must be in equilibrium, keep
the whole ellipsoid inside the circular friction cones, the inscribed pyramids and the
normal-force bounds, and cost what HiGHS's optimum costs; every PlanningError must be a
problem HiGHS finds infeasible. Every estimate (each method, readings from 0 to 1e6 N)
must be finite and in equilibrium. Nothing but ValueError and PlanningError may be
raised.

The default run is a short form (CI); `pytest -m slow` runs 100,000 cases.
"""

import numpy as np
import pytest
from scipy import stats
from scipy.optimize import linprog

from geodex_drake.geometry import (ContactSet, ContactTrajectory, DegenerateContactsError,
                                   PlanningError, estimate_forces, plan_forces,
                                   plan_trajectory_arrays, tangent_bases)
from geodex_drake.geometry.examples import SHAPES, surface_point

# Violations beyond these fail the fuzz [N].
TOLERANCE = 1e-7
CONE_DIRECTIONS = 72


def random_case(rng):
    """A grasp of 2-5 fingers on a sphere, cylinder or box, sometimes pressed onto a
    table by two extrinsic contacts, with wide but valid parameters."""
    fingers = int(rng.integers(2, 6))
    shape = SHAPES[int(rng.integers(3))]
    size = rng.uniform(0.01, 0.1)
    azimuths = rng.uniform(0, 2 * np.pi) + 2 * np.pi * (
        np.arange(fingers) + rng.uniform(-0.45, 0.45, fingers)) / fingers
    points, normals = zip(*(surface_point(shape, size, a, h)
                            for a, h in zip(azimuths, rng.uniform(-1, 1, fingers))))
    points, normals = list(points), list(normals)
    is_finger = [True] * fingers
    if rng.uniform() < 0.25:
        for x in (-0.6, 0.6):
            points.append([x * size, rng.uniform(-0.5, 0.5) * size, -size])
            normals.append([0.0, 0.0, 1.0])
            is_finger.append(False)
    tilt, turn = rng.uniform(0, np.pi) * (rng.uniform() < 0.7), rng.uniform(0, 2 * np.pi)
    gravity = 9.81 * -np.array([np.sin(tilt) * np.cos(turn), np.sin(tilt) * np.sin(turn),
                                np.cos(tilt)])
    sigma = np.where(is_finger, rng.uniform(0.01, 2.0), np.inf)
    contacts = ContactSet(positions=np.array(points), normals=np.array(normals),
                          friction=rng.uniform(0.1, 1.5), is_finger=is_finger, sigma=sigma,
                          mass=rng.uniform(0.01, 3.0), com=rng.uniform(-0.5, 0.5, 3) * size,
                          gravity=gravity, torque_tolerance=rng.choice([0.0, 0.005]))
    min_force = rng.uniform(0.0, 3.0)
    options = dict(min_force=min_force, edges=int(rng.integers(3, 17)),
                   max_force=None if rng.uniform() < 0.7 else min_force + rng.uniform(1, 40),
                   confidence=None if rng.uniform() < 0.6 else rng.uniform(0.3, 0.999))
    return contacts, options


class Reference:
    """The robust problem over forces, built from the contacts alone."""

    def __init__(self, contacts, *, min_force, edges, max_force, confidence):
        self.contacts, self.min_force, self.max_force = contacts, min_force, max_force
        n = contacts.num_contacts
        arms = contacts.positions - contacts.com
        self.A_T = np.zeros((6, 3 * n))
        for i in range(n):
            self.A_T[:3, 3 * i:3 * i + 3] = np.eye(3)
            self.A_T[3:, 3 * i:3 * i + 3] = np.cross(np.eye(3), arms[i])  # f -> arm x f
        self.g = np.r_[contacts.mass * contacts.gravity, np.zeros(3)]
        # With a torque tolerance (ContactSet), the wrench that the least-squares force
        # leaves (the force rows weighted 1e4 over the torque rows) stays unbalanced.
        weights = np.r_[np.full(3, 1e4), np.ones(3)][:, None]
        f_ls = np.linalg.lstsq(weights * self.A_T, -weights[:, 0] * self.g, rcond=None)[0]
        self.unbalanced = self.A_T @ f_ls + self.g
        P = np.eye(3 * n) - np.linalg.pinv(self.A_T) @ self.A_T
        fingers = contacts.finger_indices
        scale = 1.0 if confidence is None else np.sqrt(stats.chi2.ppf(confidence, len(fingers)))
        N_f = np.zeros((3 * n, len(fingers)))
        for j, i in enumerate(fingers):
            N_f[3 * i:3 * i + 3, j] = contacts.normals[i]
        self.spread = P @ N_f * (scale * contacts.sigma[fingers])  # the ellipsoid's axes
        t1, t2 = tangent_bases(contacts.normals)
        theta = 2 * np.pi * np.arange(edges) / edges
        rows, bounds = [], []
        for i in range(n):
            for c, s in zip(np.cos(theta), np.sin(theta)):
                rows.append(self._row(i, contacts.friction[i] * np.cos(np.pi / edges)
                                      * contacts.normals[i] - c * t1[i] - s * t2[i]))
                bounds.append(0.0)
        for i in fingers:
            rows.append(self._row(i, contacts.normals[i]))
            bounds.append(min_force)
            if max_force is not None:
                rows.append(self._row(i, -contacts.normals[i]))
                bounds.append(-max_force)
        self.C, self.d = np.array(rows), np.array(bounds)
        self.cost = np.concatenate(contacts.normals)

    def _row(self, i, u):
        row = np.zeros(3 * self.contacts.num_contacts)
        row[3 * i:3 * i + 3] = u
        return row

    def reach(self, rows):
        """How far the ellipsoid around a plan reaches against each row (k, 3n)."""
        return np.linalg.norm(rows @ self.spread, axis=-1)

    def highs(self):
        """HiGHS on min cost.f s.t. A^T f + g = the unbalanced wrench (zero without a
        torque tolerance), C f - reach >= d: (status, optimum). Its dual simplex first,
        its interior-point method where that reports numerical trouble (status 4)."""
        for method in ("highs-ds", "highs-ipm"):
            result = linprog(self.cost, A_ub=-self.C, b_ub=-(self.d + self.reach(self.C)),
                             A_eq=self.A_T, b_eq=self.unbalanced - self.g,
                             bounds=[(None, None)] * len(self.cost), method=method)
            if result.status in (0, 2):
                break
        return result.status, result.fun

    def violations(self, forces) -> list[str]:
        """What a plan's forces (n, 3) violate, independently of the planner."""
        f = np.ravel(forces)
        c = self.contacts
        weight = np.linalg.norm(self.g[:3])
        problems = []
        wrench = self.A_T @ f + self.g
        rounding = 1e-14 * np.abs(f).sum()
        if np.linalg.norm(wrench[:3]) > 1e-9 * max(1.0, weight) + rounding:
            problems.append(f"net force {np.linalg.norm(wrench[:3]):.3g} N")
        if np.linalg.norm(wrench[3:]) > 1e-9 * max(1.0, weight) + rounding + c.torque_tolerance:
            problems.append(f"net torque {np.linalg.norm(wrench[3:]):.3g} N*m")
        worst = (self.C @ f - self.reach(self.C) - self.d).min()
        if worst < -TOLERANCE:
            problems.append(f"a pyramid or force bound by {worst:.3g} N")
        # The circular cones, which contain the pyramids: mu n.f >= t.f for every
        # tangent t, over the whole ellipsoid (the worst f for each t is linear).
        t1, t2 = tangent_bases(c.normals)
        angles = 2 * np.pi * np.arange(CONE_DIRECTIONS) / CONE_DIRECTIONS
        for i in range(c.num_contacts):
            u = (c.friction[i] * c.normals[i] - np.cos(angles)[:, None] * t1[i]
                 - np.sin(angles)[:, None] * t2[i])
            rows = np.zeros((CONE_DIRECTIONS, len(f)))
            rows[:, 3 * i:3 * i + 3] = u
            cone = (rows @ f - self.reach(rows)).min()
            if cone < -TOLERANCE:
                problems.append(f"contact {i}'s friction cone by {cone:.3g} N")
        return problems


def check_case(contacts, options, outcome, summary):
    """Judges one planner outcome (a Plan or an exception) against the reference."""
    if isinstance(outcome, DegenerateContactsError):
        summary["degenerate"] += 1
        return
    reference = Reference(contacts, **options)
    status, optimum = reference.highs()
    if isinstance(outcome, PlanningError):
        summary["infeasible"] += 1
        assert status == 2, f"PlanningError on a problem HiGHS solves ({status}): {outcome}"
        assert outcome.binding and outcome.best_margin is not None and outcome.best_margin < 0
        return
    assert not isinstance(outcome, Exception), f"{type(outcome).__name__}: {outcome}"
    summary["planned"] += 1
    problems = reference.violations(outcome.forces)
    assert not problems, f"the plan violates {problems}"
    assert status == 0, f"a plan where HiGHS says status {status}"
    cost = reference.cost @ np.ravel(outcome.forces)
    assert cost == pytest.approx(optimum, rel=1e-6, abs=1e-6)


def check_estimates(contacts, rng, summary):
    """Every method's estimate from random readings (zeros, a few N, up to 1e6 N) is
    finite and balances the weight (up to the contacts' torque tolerance)."""
    scale = rng.choice([0.0, 10.0, 10.0 ** rng.uniform(0, 6)])
    readings = rng.uniform(0, 1, contacts.num_fingers) * scale
    weight = contacts.mass * np.linalg.norm(contacts.gravity)
    for method in ("projection", "normal_consistent", "extrinsic_qp"):
        try:
            f_est = estimate_forces(contacts, readings, method=method)
        except DegenerateContactsError:
            return
        summary["estimates"] += 1
        assert np.all(np.isfinite(f_est)), (method, readings)
        wrench = contacts.net_wrench(f_est)
        tolerance = 1e-9 * max(1.0, weight) + 1e-14 * np.abs(f_est).sum()
        assert np.linalg.norm(wrench[:3]) <= tolerance, (method, wrench)
        assert np.linalg.norm(wrench[3:]) <= tolerance + contacts.torque_tolerance, (method, wrench)


def plan_or_error(contacts, options):
    try:
        return plan_forces(contacts, **options)
    except (PlanningError, ValueError) as error:
        return error


def moving(contacts, rng, steps):
    """The contacts of `contacts` sliding and turning a little over `steps` steps, with
    gravity tilting."""
    drift = rng.normal(scale=0.1 * np.abs(contacts.positions).max(), size=(1, *contacts.positions.shape))
    phase = np.linspace(0, 1, steps)[:, None, None]
    positions = contacts.positions + phase * drift
    normals = contacts.normals + phase * rng.normal(scale=0.1, size=(1, *contacts.normals.shape))
    normals[:, ~contacts.is_finger] = contacts.normals[~contacts.is_finger]
    gravity = contacts.gravity + phase[:, :, 0] * rng.normal(scale=2.0, size=(1, 3))
    return ContactTrajectory(positions=positions, normals=normals, friction=contacts.friction,
                             is_finger=contacts.is_finger, sigma=contacts.sigma,
                             mass=contacts.mass, com=contacts.com, gravity=gravity,
                             torque_tolerance=contacts.torque_tolerance)


def run_fuzz(cases, steps=20, seed=2026):
    """Half the cases as single grasps (each also estimated by every method), half as
    trajectories of `steps` steps."""
    summary = {"planned": 0, "infeasible": 0, "degenerate": 0, "estimates": 0}
    rng = np.random.default_rng(seed)
    for _ in range(cases // 2):
        contacts, options = random_case(rng)
        check_case(contacts, options, plan_or_error(contacts, options), summary)
        check_estimates(contacts, rng, summary)
    for _ in range(cases // 2 // steps):
        contacts, options = random_case(rng)
        trajectory = moving(contacts, rng, steps)
        result = plan_trajectory_arrays(trajectory, errors="return", **options)
        for k in range(steps):
            check_case(trajectory.step(k), options, result[k], summary)
    return summary


def test_fuzz_short():
    summary = run_fuzz(2_000)
    print(summary)
    # Not vacuous: every kind of outcome occurs.
    assert summary["planned"] > 500 and summary["infeasible"] > 100, summary
    assert summary["degenerate"] > 100 and summary["estimates"] > 2_000, summary


@pytest.mark.slow
def test_fuzz_100k():
    summary = run_fuzz(100_000, seed=7)
    print(summary)
    assert summary["planned"] > 25_000 and summary["infeasible"] > 5_000, summary


# Seeded 3-finger cylinder grasps (horizontal normals, tilted gravity) on which the
# hand-written simplex once returned "plans" of 1e10-1e12 N out of equilibrium, or
# raised RuntimeError; HiGHS proves each infeasible. Seed -> HiGHS's best margin [N].
REGRESSIONS = {395: -0.6223, 403: -0.6631, 591: -0.4816, 1191: -0.8198, 2178: -0.4886}


@pytest.mark.parametrize("seed", sorted(REGRESSIONS))
def test_infeasible_cylinder_grasps_raise_with_highs_best_margin(seed):
    from geodex_drake.geometry.examples import random_grasp

    rng = np.random.default_rng(seed)
    contacts = random_grasp(rng, num_fingers=3, shape="cylinder", friction=rng.uniform(0.1, 1.5),
                            sigma=rng.uniform(0.01, 3), com_offset=rng.uniform(0, 1),
                            gravity_tilt=rng.uniform(0, np.pi))
    options = dict(min_force=rng.uniform(0, 3), edges=12, max_force=None, confidence=None)
    assert Reference(contacts, **options).highs()[0] == 2
    with pytest.raises(PlanningError) as raised:
        plan_forces(contacts, **options)
    assert raised.value.best_margin == pytest.approx(REGRESSIONS[seed], abs=1e-4)
    assert raised.value.binding
    trajectory = ContactTrajectory.from_contact_sets([contacts] * 3)
    result = plan_trajectory_arrays(trajectory, errors="return", **options)
    assert not result.ok.any()
    assert [e.best_margin for e in result.errors.values()] == pytest.approx(
        [REGRESSIONS[seed]] * 3, abs=1e-4)
