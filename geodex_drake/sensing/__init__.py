"""The tactile fingertip's numerics as plain numpy (no Drake): loads from contact onto taxels
(``taxel_forces``), the per-taxel error model of paper IV-A (``error_model``), and what a
finger's joint effort says of its contact force (``effort``).
``geodex_drake.systems.tactile_sensor.TactileSensorModel`` is the Drake wrapper."""

from geodex_drake.sensing.effort import effort_contact_force, understated_readings
from geodex_drake.sensing.error_model import (
    NUM_DRAWS_PER_TAXEL,
    ErrorModelSettings,
    TaxelErrorParameters,
    apply_error_model,
    finger_biases,
    map_taxel_parameter_draws,
    offset_finger_readings,
    saturate_finger_totals,
    saturated_taxels,
    touching_taxels,
    unresponsive_taxels,
)
from geodex_drake.sensing.taxel_forces import (
    TaxelLoad,
    integrate_faces_on_taxels,
    load_mismatch,
    nearest_taxels,
    point_contact_weights,
    spread_point_force_on_taxels,
    taxel_summary,
)

__all__ = [
    "NUM_DRAWS_PER_TAXEL",
    "ErrorModelSettings",
    "TaxelErrorParameters",
    "TaxelLoad",
    "apply_error_model",
    "effort_contact_force",
    "finger_biases",
    "offset_finger_readings",
    "integrate_faces_on_taxels",
    "load_mismatch",
    "nearest_taxels",
    "map_taxel_parameter_draws",
    "point_contact_weights",
    "saturate_finger_totals",
    "saturated_taxels",
    "spread_point_force_on_taxels",
    "taxel_summary",
    "touching_taxels",
    "understated_readings",
    "unresponsive_taxels",
]
