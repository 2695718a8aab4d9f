"""GeoDEx geometry (paper section III) in numpy/scipy, with no Drake systems.

    from geodex_drake.geometry import ContactSet, estimate_forces, plan_forces
    contacts = ContactSet(positions=P, normals=N, friction=0.9, sigma=0.5, mass=0.3,
                          com=c, gravity=(0, 0, -9.81))
    f_est = estimate_forces(contacts, measured, method="projection")   # (n, 3) [N]
    plan = plan_forces(contacts, min_force=0.5, edges=12)              # plan.forces (n, 3)
    # robust to contact normals 5 deg off and points 2 mm off on a 4 cm sphere as well:
    plan = plan_forces(contacts, contact_uncertainty=dict(normal=np.radians(5),
                                                          position=0.002, curvature=25.0))

docs/design.md, "Where our reading departs from the paper", says where and why this
reading of the paper's section III differs from its equations.
"""

from geodex_drake.geometry.constraints import FAMILIES, ConstraintSet, tangent_bases
from geodex_drake.geometry.contacts import ContactSet, ContactTrajectory, same_contacts, skew
from geodex_drake.geometry.ellipsoid import TrustEllipsoid, confidence_scale, coverage
from geodex_drake.geometry.estimation import (LINEAR_METHODS, METHODS, EstimatorCache,
                                              InfeasibleBoundsError, LinearEstimator,
                                              SaturationAwareEstimate, SaturationAwareEstimator,
                                              check_saturated, estimate_forces)
from geodex_drake.geometry.fe_plane import DegenerateContactsError, FEPlane
from geodex_drake.geometry.lp import LPError, LPResult, solve_lp
from geodex_drake.geometry.planning import (Planner, TrajectoryPlan, plan_forces,
                                            plan_trajectory, plan_trajectory_arrays)
from geodex_drake.geometry.problems import OBJECTIVES, Plan, PlanningError, RobustProblem
from geodex_drake.geometry.uncertainty import ContactUncertainty

__all__ = [
    "FAMILIES", "LINEAR_METHODS", "METHODS", "OBJECTIVES",
    "ConstraintSet", "ContactSet", "ContactTrajectory", "ContactUncertainty",
    "DegenerateContactsError", "EstimatorCache", "FEPlane", "InfeasibleBoundsError", "LPError",
    "LPResult", "LinearEstimator", "Plan", "Planner", "PlanningError", "RobustProblem",
    "SaturationAwareEstimate", "SaturationAwareEstimator", "TrajectoryPlan", "TrustEllipsoid",
    "check_saturated", "confidence_scale", "coverage", "estimate_forces", "plan_forces",
    "plan_trajectory", "plan_trajectory_arrays", "same_contacts", "skew", "solve_lp",
    "tangent_bases",
]
