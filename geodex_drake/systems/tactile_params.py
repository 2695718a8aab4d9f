"""The tactile sensor's parameters (TactileSensorParams) and its named error levels
(SENSOR_PRESETS), apart from the Drake system that uses them (systems/tactile_sensor.py).

Plain Python and numpy, no pydrake: a scenario file or the command line reads, fills and
checks them without loading Drake. geodex_drake.systems.tactile_sensor exports them too.
"""

import dataclasses as dc

from geodex_drake.geometry.checks import boolean, integer, interval, positive, real

# The packaged layout's taxels per fingertip (the tactile fingertip of paper IV-A), for the
# docs; a sensor's count is its layout's (TaxelLayout.num_taxels).
TAXELS_PER_FINGER = 42

# The unit of each field that must be finite and > 0, named in its error.
_UNITS = {"period": "s", "saturation": "N", "hysteresis_decay_time": "s",
          "point_contact_radius": "m", "skin_sample_spacing": "m"}

# Every error effect off: TactileSensorParams.ideal() and the "ideal" preset.
_ERRORS_OFF = dict(enable_threshold=False, enable_hysteresis=False, enable_force_error=False,
                   enable_noise=False, enable_saturation=False)


@dc.dataclass
class TactileSensorParams:
    """Parameters of TactileSensorModel (defaults: the ranges and saturation of paper IV-A's
    characterisation; the sampling, hysteresis decay and contact spreading, which the paper
    does not give, are the model's own). Plain fields, so a scenario YAML fills them with
    yaml_load_typed. Ranges are [low, high] per taxel, drawn uniformly once per taxel from
    the Context's random source.

    period: sensor sampling period [s] (the plant's time step to sample every step).
    saturation: calibrated upper limit of a taxel reading [N]; a taxel at it is reported on
        the ``saturated`` output.
    activation_threshold_range: below its threshold a taxel reads 0 [N].
    hysteresis_range: offset a taxel keeps reading on release [N].
    hysteresis_decay_time: time for a released taxel's offset to decay (linearly) to 0 [s]
        (the paper gives no time: its hysteresis "went down" after a while, IV-C; ours: 1 s).
    force_error_range: magnitude of a taxel's partial-contact / off-axis bias [N]; its sign
        is drawn per taxel, and it is scaled by how far the load is from full, on-axis contact.
    noise_std_range: standard deviation of a reading's gaussian noise [N].
    enable_threshold, enable_hysteresis, enable_force_error, enable_noise, enable_saturation:
        switch each effect on or off.
    finger_bias_range: a per-fingertip bias on top of the taxels' errors [N]: each
        fingertip's loaded readings are scaled so that their sum moves by a bias drawn
        once per fingertip (magnitude uniform in [low, high], sign +-1 evenly), never
        below 0. The paper's simulation level (SENSOR_PRESETS["paper"]: a steady offset
        per fingertip, the pattern of the paper's Fig. 8; docs/notes/closed_loop.md);
        [0, 0] is off.
    finger_noise_std: white gaussian noise on each loaded fingertip's sum, per sample,
        applied the same way [N]; 0 is off.
    finger_saturation: finger name -> the level [N] at which that fingertip's total
        reading saturates (a faulty fingertip, the paper's failures in section V: "the raw
        measurement was saturated at a certain level despite the torque applied by the
        finger joint"): above it, its readings are scaled to sum to the level (centre of
        pressure and normal kept), after every other error, and the fingertip is reported
        on ``saturated``. An absolute level: the sensor knows nothing of the plan. {}: none.
    finger_taxel_saturation: finger name -> a saturation level [N] for each taxel of that
        fingertip, in place of ``saturation`` where lower (with enable_saturation off, it
        applies alone). {}: none.
    unresponsive_taxel_fraction: finger name -> the fraction in [0, 1] of that fingertip's
        N taxels that are dead (N = the layout's taxels per fingertip, 42 in the packaged
        layout), reading 0 whatever the load: round(fraction * N) taxels,
        chosen by uniform draws once per fingertip from the Context's random source
        (``unresponsive_taxel_draws``, latched like the taxels' parameters). {}: none.
    The per-finger mappings name fingers of the sensor's hand (TactileSensorModel refuses a
    name that is not among its hand_fingers); check() checks only their values.
    point_contact_radius: without the geometry_query input (or for a shape the skin
        model does not know), a point contact is spread over the taxels within it [m].
    skin_sample_spacing: with the geometry_query input, a point contact's taxel loads come
        from the skin's pressure field over the object (sensing/skin_pressure.py), the
        skin cut in cells of about this size [m].
    scale_to_solver_force: hydroelastic taxel forces are shaped by the pressure field and scaled
        to sum to the normal component of Drake's solved contact force (True), or are the bare
        pressure integral at the contact surface (False). The two differ while a contact
        settles, by the discrete solver's dissipation: 10% 0.5 s after the index fingertip lands
        with the hand's weight, 2.5% after 1 s.
    project_onto_taxel_normals: a face's force counts only along the taxel normal
        (p A max(0, n_face . n_taxel)); off by default, so the taxels sum to the net normal force.
    """

    period: float = 0.01
    saturation: float = 20.0
    activation_threshold_range: list[float] = dc.field(default_factory=lambda: [0.1, 0.5])
    hysteresis_range: list[float] = dc.field(default_factory=lambda: [0.0, 0.2])
    hysteresis_decay_time: float = 1.0
    force_error_range: list[float] = dc.field(default_factory=lambda: [0.1, 0.5])
    noise_std_range: list[float] = dc.field(default_factory=lambda: [0.01, 0.03])
    enable_threshold: bool = True
    enable_hysteresis: bool = True
    enable_force_error: bool = True
    enable_noise: bool = True
    enable_saturation: bool = True
    finger_bias_range: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    finger_noise_std: float = 0.0
    finger_saturation: dict[str, float] = dc.field(default_factory=dict)
    finger_taxel_saturation: dict[str, float] = dc.field(default_factory=dict)
    unresponsive_taxel_fraction: dict[str, float] = dc.field(default_factory=dict)
    point_contact_radius: float = 0.008
    skin_sample_spacing: float = 7.5e-4
    scale_to_solver_force: bool = True
    project_onto_taxel_normals: bool = False

    @classmethod
    def ideal(cls, **overrides) -> "TactileSensorParams":
        """Every error effect off: the readings are the ideal taxel forces."""
        return cls(**{**_ERRORS_OFF, **overrides})

    def check(self) -> None:
        """Raises ValueError naming the first bad field, its value and what is supported
        (geodex_drake.geometry.checks)."""
        for name, unit in _UNITS.items():
            positive(f"TactileSensorParams.{name} [{unit}]", getattr(self, name))
        for name in ("activation_threshold_range", "hysteresis_range", "force_error_range",
                     "noise_std_range", "finger_bias_range"):
            interval(f"TactileSensorParams.{name}", getattr(self, name), low=0.0, unit="N")
        real("TactileSensorParams.finger_noise_std [N]", self.finger_noise_std, low=0.0)
        for name in ("enable_threshold", "enable_hysteresis", "enable_force_error",
                     "enable_noise", "enable_saturation", "scale_to_solver_force",
                     "project_onto_taxel_normals"):
            boolean(f"TactileSensorParams.{name}", getattr(self, name))
        for name in ("finger_saturation", "finger_taxel_saturation"):
            for finger, level in self._per_finger(name, "a positive finite number [N]"):
                positive(f"TactileSensorParams.{name}.{finger} [N]", level)
        for finger, fraction in self._per_finger("unresponsive_taxel_fraction",
                                                 "a number in [0, 1]"):
            real(f"TactileSensorParams.unresponsive_taxel_fraction.{finger}", fraction,
                 low=0.0, high=1.0)

    def _per_finger(self, name: str, what: str):
        """The items of the mapping field `name` (finger name -> `what`), each finger name
        checked to be a non-empty string as it comes (which fingers the hand has, the
        sensor checks)."""
        value = getattr(self, name)
        if not isinstance(value, dict):
            raise ValueError(f"TactileSensorParams.{name} must be a mapping of finger name "
                             f"to {what}, got {value!r}")
        for finger, item in value.items():
            if not isinstance(finger, str) or not finger:
                raise ValueError(f"TactileSensorParams.{name} names {finger!r}, not a "
                                 f"finger name (a non-empty string)")
            yield finger, item

    @property
    def uses_parameter_draws(self) -> bool:
        return (self.enable_threshold or self.enable_hysteresis or self.enable_force_error
                or self.enable_noise)

    @property
    def uses_finger_bias(self) -> bool:
        return self.finger_bias_range[1] > 0

    def unresponsive_count(self, finger: str, num_taxels: int) -> int:
        """How many of the finger's num_taxels taxels are dead (unresponsive_taxel_fraction):
        round(fraction * num_taxels)."""
        num_taxels = integer("num_taxels", num_taxels, low=1, high=10 ** 6)
        return round(self.unresponsive_taxel_fraction.get(finger, 0.0) * num_taxels)


# Named sensor error levels (Scenario.sensor, `--sensor`; docs/scenarios.md, "Sensor
# presets"): fields of TactileSensorParams set over the scenario's (a field the scenario's
# own tactile section sets is kept).
SENSOR_PRESETS = {
    # No errors: the readings are the ideal taxel forces.
    "ideal": dict(_ERRORS_OFF),
    # The hardware characterisation of section IV-A (the defaults).
    "hardware": {},
    # The paper's simulation (IV-B: "a tactile sensing noise variance of 0.5 N") on top:
    # a constant per-fingertip bias of up to 0.5 N, a steady offset per finger that the
    # loop cannot remove, as in the paper's Fig. 8 (white noise of that size gives jitter
    # about the targets instead; docs/notes/closed_loop.md).
    "paper": dict(finger_bias_range=[0.0, 0.5]),
    # The paper's failures (section V: a fingertip "saturated at a certain level despite the
    # torque applied by the finger joint", an error "beyond the modeled noise levels") on
    # top of "paper", the level the scenarios' planner models (sigma 0.5 N): the thumb, the
    # first finger of every grasp and the one that opposes the others (the largest planned
    # normal force: 3.5 N in the wrench grasp with an ideal sensor, 3.4-3.8 N at the paper
    # level), reads at most 2 N in total, and 4 of its 42 taxels (0.1) are dead. 2 N is an
    # absolute level, below the thumb's planned force in the wrench grasp and above the
    # planner's 1.5 N minimum: the thumb's reading is clipped (and flagged on `saturated`)
    # whenever it carries its planned load.
    "saturating": dict(finger_bias_range=[0.0, 0.5], finger_saturation={"thumb": 2.0},
                       unresponsive_taxel_fraction={"thumb": 0.1}),
}
