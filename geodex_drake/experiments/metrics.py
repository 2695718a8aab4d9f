"""How a run is judged: a grasp's figures (force errors, the object's rotation and
displacement in the hand, the lift, the robot's contacts with the object outside the grasp's
fingertips) and a pivot's (the angle's error, the pivot's slip), each against the scenario's
metrics."""

import numpy as np
from pydrake.math import RotationMatrix

from geodex_drake.experiments.result import ExperimentResult
from geodex_drake.station.scenario import Scenario


def _rotation_deg(R_a, R_b) -> float:
    return float(np.degrees(RotationMatrix(R_a.T @ R_b).ToAngleAxis().angle()))


def grasp_metrics(result: ExperimentResult, scenario: Scenario) -> dict:
    """The run's figures (None where there is nothing to judge them by):
    force_error_N / force_error_true_N: the mean of |f_des - f_obs| (the fed-back signal;
        with admittance.error "normal", of its component along the sensed normal, the
        error the controller acts on, so that the estimate and the normal-only raw
        readings are compared alike) and of |f_des - f_true| [N] over the touching pairs
        (sample, finger): the samples
        from metrics.convergence_time to lift_end and the grasp's fingers, where that
        finger touches the object (a nonzero true contact force) and its fingertip reads a
        force (in_contact). A finger that does not touch has no error to measure (the
        desired and observed forces of a finger the sensor does not see are zero), and a
        reading without contact (a taxel's hysteresis after a release) is not one the grasp
        makes, so both are left out rather than counted; None if no pair is left (the
        object was dropped, or never grasped): missing, not 0 N;
    object_rotation_deg: the largest rotation of the object relative to the hand between
        metrics.hold_start and metrics.lift_end [deg];
    object_displacement_m: the largest displacement of the object relative to the hand
        in the same window [m];
    lift_m: how far the object rose with the flange (its highest point in the window
        minus its height at hold_start) [m];
    non_fingertip_contact_N: the largest contact force between the object and a body of
        the robot other than the grasp's fingertips (a phalanx, the palm, another
        fingertip, the arm) in the same window [N]: a force that no reading of the grasp
        accounts for (result.non_fingertip_contact);
    judged: the run lasts to the end of the windows (scenario.duration >=
        metrics.lift_end); a shorter run has only part of them to go by, and is not judged;
    success: judged, and every grasp finger touches the object at the end of that window
        (still grasped; a grasp that never touched, or let go, fails), rotation <=
        max_rotation (if judged), displacement <= max_displacement, and the object
        followed at least min_lift_fraction of the lift (not dropped); for a pivot, judged
        and pivot_metrics' success; and, for both, non_fingertip_contact_N <=
        metrics.max_non_fingertip_contact (None: not judged): a grasp held partly by what
        no sensor sees is no success of the sensed grasp. A run that is not judged is no
        success (False; the summary shows it as n/a, metric_text)."""
    spec = scenario.metrics
    t = result.times
    fingers = [result.hand_fingers.index(f) for f in result.fingers]
    late = (t >= spec.convergence_time) & (t <= spec.lift_end)
    touching = (late[:, None] & result.in_contact[:, fingers]
                & (np.linalg.norm(result.true[:, fingers], axis=2) > 0))  # (K, grasp fingers)

    def error(observed, along_normals=False):
        difference = result.desired[:, fingers] - observed[:, fingers]
        if along_normals:  # the sensed normal: the raw force's direction
            raw = result.raw[:, fingers]
            length = np.linalg.norm(raw, axis=2, keepdims=True)
            normals = np.divide(raw, length, out=np.zeros_like(raw), where=length > 0)
            e = np.abs(np.sum(difference * normals, axis=2))
        else:
            e = np.linalg.norm(difference, axis=2)
        return float(np.mean(e[touching])) if touching.any() else None

    window = (t >= spec.hold_start) & (t <= spec.lift_end)
    relative = [R_h.T @ R_o for R_h, R_o in zip(result.hand_rotation[window],
                                                 result.object_rotation[window])]
    rotation = max((_rotation_deg(relative[0], R) for R in relative), default=None)
    p_HO = np.einsum("kji,kj->ki", result.hand_rotation[window],
                     result.object_position[window] - result.hand_position[window])
    displacement = float(np.max(np.linalg.norm(p_HO - p_HO[0], axis=1))) if window.any() else None
    heights = result.object_position[window, 2]
    lift = float(heights.max() - heights[0]) if window.any() else None
    lifted = spec.lift_height <= 0 or (lift is not None
                                       and lift >= spec.min_lift_fraction * spec.lift_height)
    # Still grasped at the end of the window: every grasp finger touches the object.
    end = np.flatnonzero(window)[-1] if window.any() else None
    grasped = end is not None and bool(np.all(
        result.in_contact[end, fingers] & (np.linalg.norm(result.true[end, fingers], axis=1) > 0)))
    still = (grasped and displacement is not None and displacement <= spec.max_displacement
             and (spec.max_rotation is None or rotation <= spec.max_rotation))
    fed_back = (None if result.observed is None
                else error(result.observed, along_normals=scenario.admittance.error == "normal"))
    touched = (float(np.max(result.non_fingertip_contact[window])) if window.any() else None)
    limit = spec.max_non_fingertip_contact
    untouched = limit is None or (touched is not None and touched <= limit)
    metrics = {"force_error_N": fed_back,
               "force_error_true_N": error(result.true),
               "object_rotation_deg": rotation, "object_displacement_m": displacement,
               "lift_m": lift, "non_fingertip_contact_N": touched,
               "success": bool(still and lifted)}
    if scenario.pivot is not None:
        metrics.update(pivot_metrics(result, scenario))
    judged = scenario.duration >= spec.lift_end
    metrics.update(judged=judged, success=judged and metrics["success"] and untouched)
    return metrics


def pivot_metrics(result: ExperimentResult, scenario: Scenario) -> dict:
    """A pivot's figures: angle_rms_deg, the RMS of the angle's error from the reference
    from metrics.convergence_time on [deg]; final_angle_error_deg, its error at the end;
    pivot_slip_m, how far the pivot point moved from its start at most [m]; success, both
    within the scenario's bounds (metrics.max_angle_rms, max_pivot_slip if judged)."""
    spec = scenario.metrics
    error = result.object_angle_deg - result.object_angle_reference_deg
    late = result.times >= spec.convergence_time
    rms = float(np.sqrt(np.mean(error[late] ** 2))) if late.any() else None
    p_WP = result.object_position + np.einsum("kij,j->ki", result.object_rotation,
                                              np.asarray(scenario.pivot.point, dtype=float))
    slip = float(np.max(np.linalg.norm(p_WP - p_WP[0], axis=1)))
    return {"angle_rms_deg": rms, "final_angle_error_deg": float(abs(error[-1])),
            "pivot_slip_m": slip,
            "success": bool(rms is not None and rms <= spec.max_angle_rms
                            and (spec.max_pivot_slip is None or slip <= spec.max_pivot_slip))}


# The metrics as the summaries show them: (label with its unit, key, how a value reads).
