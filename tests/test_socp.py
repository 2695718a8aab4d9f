"""The SOCP baseline (Drake MathematicalProgram) against the geometric planner."""

import numpy as np
import pytest

from worst_margins import sampled_worst_margins

from geodex_drake.geometry import PlanningError, plan_forces
from geodex_drake.geometry.examples import SHAPES, moving_grasp, random_grasp
from geodex_drake.socp import SocpPlanner

CLARABEL = SocpPlanner("clarabel")


def assert_robustly_feasible(contacts, forces, min_force=0.5):
    worst = sampled_worst_margins(contacts, forces, min_force=min_force, samples=3000)
    assert worst["friction"] >= -1e-6, worst
    assert worst["min_force"] >= -1e-6, worst
    assert worst["equilibrium"] < 1e-6, worst


def test_both_plans_are_feasible_for_the_same_problem_on_random_grasps():
    rng = np.random.default_rng(5)
    ratios = []
    for shape in SHAPES:
        for fingers in (3, 4, 5):
            for _ in range(4):
                contacts = random_grasp(rng, num_fingers=fingers, shape=shape, com_offset=0.2,
                                        gravity_tilt=0.4)
                try:
                    geometric = plan_forces(contacts)
                except PlanningError:
                    continue
                socp = CLARABEL.solve(contacts)
                assert socp.success and socp.status == "kSolutionFound"
                assert_robustly_feasible(contacts, geometric.forces)
                assert_robustly_feasible(contacts, socp.forces)
                # The SOCP's own (sufficient) tightening holds at its solution.
                n_dot_f = np.einsum("ik,ik->i", socp.forces, contacts.normals)
                tangential = np.linalg.norm(socp.forces - n_dot_f[:, None] * contacts.normals,
                                            axis=1)
                rho = contacts.friction * socp.normal_extents + socp.tangent_extents
                assert np.all(tangential <= contacts.friction * n_dot_f - rho + 1e-6)
                ratios.append(geometric.total_normal_force / socp.total_normal_force)
    assert len(ratios) >= 30
    # Neither formulation dominates: the pyramid is tighter in friction, the SOCP's
    # triangle-inequality tightening in uncertainty. They stay within 40%.
    assert 0.6 < min(ratios) and max(ratios) < 1.4, ratios


def test_geometric_plan_is_cheaper_on_the_benchmark_trajectory():
    ratios = [plan_forces(c).total_normal_force / CLARABEL.solve(c).total_normal_force
              for c in moving_grasp(20)]
    assert 0.8 < np.mean(ratios) < 1.0


def test_scs_is_selectable_and_agrees_with_clarabel():
    contacts = moving_grasp(1)[0]
    clarabel = CLARABEL.solve(contacts)
    scs = SocpPlanner("scs").solve(contacts)
    assert clarabel.solver == "clarabel" and scs.solver == "scs"
    assert scs.status == "kSolutionFound"
    assert scs.total_normal_force == pytest.approx(clarabel.total_normal_force, rel=2e-3)


def test_infeasible_problem_reports_the_solver_status():
    contacts = random_grasp(np.random.default_rng(1), num_fingers=3, friction=0.05)
    plan = SocpPlanner().solve(contacts, max_force=20.0)
    assert not plan.success and plan.forces is None
    with pytest.raises(ValueError, match="the SOCP found no plan"):
        plan.total_normal_force
    assert plan.status in ("kInfeasibleConstraints", "kInfeasibleOrUnbounded")


def test_unknown_solver():
    with pytest.raises(ValueError, match=r"solver must be one of \('clarabel', 'scs'\), got 'gurobi'"):
        SocpPlanner("gurobi")
