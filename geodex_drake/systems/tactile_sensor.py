"""TactileSensorModel: the tactile fingertips of the Allegro hand (paper IV-A) as a sampled Drake
system that reads a MultibodyPlant's contact results.

The numerics are plain numpy in geodex_drake.sensing (taxel_forces: contact -> ideal taxel
forces; error_model: ideal forces -> readings); this module extracts the data from Drake's
ContactResults, moves it into each fingertip frame F and keeps the state.
"""

import copy
import warnings

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.common.value import AbstractValue
from pydrake.geometry import (Box, Capsule, Convex, Cylinder, HalfSpace, Mesh, QueryObject,
                              Sphere)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import InputPort, LeafSystem, OutputPort
from pydrake.systems.primitives import RandomSource

from geodex_drake.models.taxels import TaxelLayout
from geodex_drake.sensing.error_model import (
    NUM_DRAWS_PER_TAXEL,
    ErrorModelSettings,
    TaxelErrorParameters,
    apply_error_model,
    finger_biases,
    offset_finger_readings,
    map_taxel_parameter_draws,
    saturate_finger_totals,
    saturated_taxels,
    touching_taxels,
    unresponsive_taxels,
)
from geodex_drake.sensing.skin_pressure import (SkinPress, SkinSamples, convex_planes,
                                                skin_on_shapes_load)
from geodex_drake.sensing.taxel_forces import (
    TaxelLoad,
    integrate_faces_on_taxels,
    load_mismatch,
    spread_point_force_on_taxels,
    taxel_summary,
)
from geodex_drake.systems.common import UpdatedOutputs, check_hand_fingers
from geodex_drake.systems.tactile_params import (  # all three exported from here too
    SENSOR_PRESETS,  # noqa: F401
    TAXELS_PER_FINGER,  # noqa: F401
    TactileSensorParams,
)


class TactileSensorModel(UpdatedOutputs, LeafSystem):
    """Tactile fingertips (the layout's one-dimensional taxels on each, 42 in the packaged
    layout of paper IV-A) sampled from a MultibodyPlant's contact results, with the paper's
    per-taxel error model.

    .. pydrake_system::
        name: TactileSensorModel
        input_ports:
        - contact_results
        - body_poses
        - taxel_parameter_draws
        - noise_draws
        - finger_bias_draws (optional)
        - finger_noise_draws (optional)
        - unresponsive_taxel_draws (optional)
        - geometry_query (optional)
        output_ports:
        - taxel_forces
        - finger_forces
        - contact_points_W
        - contact_normals_W
        - in_contact
        - saturated
        - true_contact_forces_W
        - true_finger_forces

    k = len(hand_fingers) fingertips (the hand's sensed fingers, in port order; default the
    layout's, layout.fingers: thumb, index, middle, ring for the packaged layout), each the
    body layout.frame_name(finger) (in model_instance, when given), N = layout.num_taxels
    taxels each; stacked vectors are finger-major (finger 0's N taxels, then finger 1's, ...).

    Inputs:
      contact_results: abstract ContactResults (plant.get_contact_results_output_port()).
      body_poses: abstract std::vector<RigidTransform> X_WB of every body, indexed by
        BodyIndex (plant.get_body_poses_output_port()).
      taxel_parameter_draws: 5 k N uniform draws in [0, 1) (random input, kUniform), rows
        [threshold, hysteresis, force-error magnitude, force-error sign, noise level] of (k, N)
        each; latched into state at the first update and mapped into the params' ranges.
        Needed unless every effect that uses it (threshold, hysteresis, force error, noise) is
        off.
      noise_draws: k N standard normal draws (random input, kGaussian), one per taxel per
        update. Needed only when noise is on.
      finger_bias_draws: 2 k uniform draws (kUniform), rows [magnitude, sign] of the
        per-fingertip bias, latched at the first update; needed with finger_bias_range.
      finger_noise_draws: k standard normal draws (kGaussian) per update; needed with
        finger_noise_std > 0.
      unresponsive_taxel_draws: k N uniform draws (kUniform), (k, N) finger-major, latched at
        the first update: a fingertip's round(fraction * N) taxels of the lowest draws are
        dead; needed with unresponsive_taxel_fraction.
      AddTactileRandomSources(builder, sensor) connects them to RandomSource systems, so that
      diagram.SetRandomContext(context, RandomGenerator(seed)) seeds a run.
      geometry_query: optional abstract QueryObject (scene_graph.get_query_output_port()):
        the shapes and poses a point contact's skin pressure is computed from (below).

    Outputs (all read the discrete state, updated every ``params.period``; before the first
    update, what that update would give from the inputs now: UpdatedOutputs):
      taxel_forces: k N taxel readings after the error model [N].
      finger_forces: k raw normal force per fingertip, the sum of its readings [N].
      contact_points_W: 3k centre of pressure per fingertip (reading-weighted mean taxel
        position) in W [m]; the fingertip origin Fo when the finger reads nothing.
      contact_normals_W: 3k unit contact normal per fingertip in W, the normalised
        reading-weighted mean taxel normal: it points out of the skin INTO the touched object;
        the pad normal (+x of F) when the finger reads nothing.
      in_contact: k, 1.0 where a taxel of the finger reads at least its activation threshold
        or the saturation level, whichever is lower (the least a load reads; with the
        threshold off: > 0), else 0.0. A hysteresis residual below that, the phantom reading
        of a taxel after its release, is no contact (it still counts in finger_forces,
        contact_points_W and contact_normals_W).
      saturated: k, 1.0 where a taxel of the finger reads at its saturation level
        (``params.saturation``, or the finger's ``finger_taxel_saturation`` if lower), or
        where the finger touches and its total reading is at its ``finger_saturation``
        level (in both, the reading before saturation was at least that, and was clipped),
        else 0.0; always 0.0 with no saturation on. The finger's reading then understates
        its load by an unknown amount: it is a lower bound. A finger whose total was clipped
        counts as in_contact.
      true_contact_forces_W: 3k ground truth, the net contact force each fingertip applies ON
        the other bodies (friction included), in W [N].
      true_finger_forces: k error-free normal force per fingertip, the sum of its ideal taxel
        forces [N].
    Hysteresis (paper IV-A: "taxels that lose contact ... might output a small value"; IV-C:
    the offset "went down"): a released taxel keeps reading its offset h_i (0-0.2 N drawn),
    decaying linearly to exactly 0 over ``hysteresis_decay_time`` T (1 s), noise on top. So a
    fingertip lifted off the object reads phantom forces for up to T, the decaying sum of its
    loaded taxels' offsets [N], and exactly 0 from T on. in_contact ignores a phantom below
    its taxel's threshold (0.1-0.5 N). One above it cannot be told from a load: with the
    paper's ranges 1 taxel in 16 has h_i > theta_i, and noise lifts a residual near its
    threshold over it (the phantoms measured after a release: docs/results.md, "The tactile
    model's phantom readings").

    Taxel forces: with hydroelastic contact, each contact surface between a fingertip skin and
    another geometry is integrated onto the taxels, face by face (pressure at the face centroid
    x area, to the taxel whose Voronoi patch holds the centroid), and by default scaled so the
    surface's taxels sum to its net normal force F . n_mean, with F the solved contact force the
    fingertip applies on the object (HydroelasticContactInfo.F_Ac_W, signed) and n_mean the
    unit pressure-weighted mean face normal pointing out of the skin (for a flat press: the
    surface normal, so the taxels sum to the force normal to it). With point contact and the
    geometry_query input, the normal force f_Bc_W . n (summed over a fingertip's point
    contacts with one geometry, as the multipoint skin's spheres make several) is shaped by
    the skin's pressure on the touched shape (sensing/skin_pressure.py: a Box, Sphere,
    Cylinder, Capsule, HalfSpace, or
    a Mesh or Convex as its convex hull, as Drake's point contact takes it); without the
    input, or for another shape (a warning names it, once per geometry), it is spread over
    the taxels within ``point_contact_radius``. Every collision geometry of a fingertip body
    counts as its skin. See geodex_drake/sensing/ for the equations.

    Timing: the sensor samples its inputs at its own updates. A discrete plant with
    ``use_sampled_output_ports`` (the default) reports at time t the contact results of the step
    that ended at t (geometry at t - h, h the plant step) while body_poses are those at t; the
    contact surface is mapped into F with the newer pose, an error of one plant step of
    fingertip motion (0.05 mm at 5 cm/s), well below the 6 mm taxel spacing.
    Its cost grows with the contact surface's faces (docs/results.md, "Simulation speed:
    where the time goes").
    """

    def __init__(self, plant, *, params: TactileSensorParams, layout: TaxelLayout | None = None,
                 hand_fingers=None, model_instance=None):
        super().__init__()
        self._keep_checked_arguments(plant, params, layout, hand_fingers)
        self._prepare_error_model()
        self._find_fingertips(plant, model_instance)
        # For point contacts with geometry_query: the skin's samples, and each pair of
        # geometries' pressed shape (see _pressed_shape), found on first use.
        self._skin_samples = SkinSamples.of(self._layout, self._p.skin_sample_spacing)
        self._pressed_shapes = {}
        self._warned = set()  # the geometries a warning named (_warn_once)
        self._mapped_draws = None  # (the draws' bytes, their parameters): _map_draws
        self._declare_inputs()
        self._declare_state()
        self._declare_update(self._p.period, self._update)
        self._declare_outputs()
        self.set_name("tactile_sensor")

    # ---- construction ------------------------------------------------------------------------
    def _keep_checked_arguments(self, plant, params, layout, hand_fingers) -> None:
        """Checks the constructor's arguments and keeps params (a private copy), the layout
        and the hand's fingers (in the caller's order: the order of the ports)."""
        if not isinstance(params, TactileSensorParams):
            raise ValueError(f"params must be a TactileSensorParams, got {type(params).__name__}")
        params.check()
        self._p = copy.deepcopy(params)  # private copy; YAML configs are mutable
        layout = TaxelLayout.load() if layout is None else layout
        if not isinstance(layout, TaxelLayout):
            raise ValueError(f"layout must be a TaxelLayout, got {type(layout).__name__}")
        layout.check()
        self._layout = layout
        self._num_taxels = layout.num_taxels
        self._fingers = check_hand_fingers(
            layout.fingers if hand_fingers is None else hand_fingers)
        for finger in self._fingers:
            layout.frame_name(finger)  # a ValueError naming a finger the layout lacks
        self._num_fingers = len(self._fingers)
        if not plant.is_finalized():
            raise ValueError("TactileSensorModel needs a finalized MultibodyPlant")
        for name in ("finger_saturation", "finger_taxel_saturation",
                     "unresponsive_taxel_fraction"):
            for finger in getattr(self._p, name):
                if finger not in self._fingers:
                    raise ValueError(f"TactileSensorParams.{name} names {finger!r}, not a "
                                     f"finger of this sensor {self._fingers}")

    def _prepare_error_model(self) -> None:
        """The error model's settings, with the saturation levels: each taxel's (a number
        while no fingertip has its own) and each fingertip's total (inf: none) [N]; and
        each fingertip's count of dead taxels."""
        saturation = self._p.enable_saturation
        taxel_levels = self._p.saturation
        if self._p.finger_taxel_saturation:
            saturation = True
            levels = np.full((self._num_fingers, self._num_taxels),
                             self._p.saturation if self._p.enable_saturation else np.inf)
            for finger, level in self._p.finger_taxel_saturation.items():
                k = self._fingers.index(finger)
                levels[k] = np.minimum(levels[k], level)
            taxel_levels = levels
        self._finger_levels = np.array([self._p.finger_saturation.get(finger, np.inf)
                                        for finger in self._fingers], dtype=float)
        self._unresponsive_counts = np.array([
            self._p.unresponsive_count(finger, self._num_taxels) for finger in self._fingers])
        self._settings = ErrorModelSettings(
            threshold=self._p.enable_threshold, hysteresis=self._p.enable_hysteresis,
            force_error=self._p.enable_force_error, noise=self._p.enable_noise,
            saturation=saturation, saturation_level=taxel_levels,
            hysteresis_decay_time=self._p.hysteresis_decay_time)

    def _find_fingertips(self, plant, model_instance) -> None:
        """Finds each fingertip's body and skin (its collision geometries) in the plant, read
        once (no plant context is kept)."""
        bodies = []
        self._model_instance = model_instance
        self._finger_of_geometry = {}
        self._finger_of_body = {}
        for k, finger in enumerate(self._fingers):
            name = self._layout.frame_name(finger)
            if model_instance is None:
                if not plant.HasBodyNamed(name):
                    raise ValueError(f"the plant has no fingertip body {name!r} (finger {finger})")
                body = plant.GetBodyByName(name)
            else:
                if not plant.HasBodyNamed(name, model_instance):
                    raise ValueError(f"the plant has no fingertip body {name!r} in model "
                                     f"instance {model_instance}")
                body = plant.GetBodyByName(name, model_instance)
            geometries = plant.GetCollisionGeometriesForBody(body)
            if not geometries:
                raise ValueError(f"fingertip body {name!r} has no collision geometry (skin)")
            for geometry in geometries:
                self._finger_of_geometry[geometry] = k
            self._finger_of_body[int(body.index())] = k
            bodies.append(body)
        self._body_indices = [int(body.index()) for body in bodies]

    def _declare_inputs(self) -> None:
        """The input ports, in the order of the class docstring: the plant's contact results
        and body poses, the random draws, the optional geometry query."""
        kf, n = self._num_fingers, self._num_taxels
        self._contact_results_input = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults()))
        self._body_poses_input = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self._parameter_draws_input = self.DeclareVectorInputPort(
            "taxel_parameter_draws", NUM_DRAWS_PER_TAXEL * kf * n,
            random_type=RandomDistribution.kUniform)
        self._noise_draws_input = self.DeclareVectorInputPort(
            "noise_draws", kf * n, random_type=RandomDistribution.kGaussian)
        self._finger_bias_draws_input = self.DeclareVectorInputPort(
            "finger_bias_draws", 2 * kf, random_type=RandomDistribution.kUniform)
        self._finger_noise_draws_input = self.DeclareVectorInputPort(
            "finger_noise_draws", kf, random_type=RandomDistribution.kGaussian)
        self._unresponsive_draws_input = self.DeclareVectorInputPort(
            "unresponsive_taxel_draws", kf * n, random_type=RandomDistribution.kUniform)
        self._geometry_query_input = self.DeclareAbstractInputPort(
            "geometry_query", AbstractValue.Make(QueryObject()))

    def _declare_state(self) -> None:
        """The discrete state: what the outputs read (written by every update), the
        hysteresis residuals and the latched draws."""
        kf, n = self._num_fingers, self._num_taxels
        self._taxel_state = self.DeclareDiscreteState(kf * n)
        self._finger_force_state = self.DeclareDiscreteState(kf)
        self._point_state = self.DeclareDiscreteState(3 * kf)
        self._normal_state = self.DeclareDiscreteState(3 * kf)
        self._in_contact_state = self.DeclareDiscreteState(kf)
        self._saturated_state = self.DeclareDiscreteState(kf)
        self._true_force_state = self.DeclareDiscreteState(3 * kf)
        self._true_finger_force_state = self.DeclareDiscreteState(kf)
        self._residual_state = self.DeclareDiscreteState(kf * n)
        self._draws_state = self.DeclareDiscreteState(NUM_DRAWS_PER_TAXEL * kf * n)
        self._finger_draws_state = self.DeclareDiscreteState(2 * kf)
        self._unresponsive_draws_state = self.DeclareDiscreteState(kf * n)
        self._latched_state = self.DeclareDiscreteState(1)

    def _declare_outputs(self) -> None:
        """The output ports, each reading its discrete state (UpdatedOutputs)."""
        self._taxel_forces_output = self._declare_state_output(
            "taxel_forces", self._taxel_state)
        self._finger_forces_output = self._declare_state_output(
            "finger_forces", self._finger_force_state)
        self._contact_points_output = self._declare_state_output(
            "contact_points_W", self._point_state)
        self._contact_normals_output = self._declare_state_output(
            "contact_normals_W", self._normal_state)
        self._in_contact_output = self._declare_state_output(
            "in_contact", self._in_contact_state)
        self._saturated_output = self._declare_state_output(
            "saturated", self._saturated_state)
        self._true_contact_forces_output = self._declare_state_output(
            "true_contact_forces_W", self._true_force_state)
        self._true_finger_forces_output = self._declare_state_output(
            "true_finger_forces", self._true_finger_force_state)

    # ---- ports -------------------------------------------------------------------------------
    def get_contact_results_input_port(self) -> InputPort:
        return self._contact_results_input

    def get_body_poses_input_port(self) -> InputPort:
        return self._body_poses_input

    def get_taxel_parameter_draws_input_port(self) -> InputPort:
        return self._parameter_draws_input

    def get_noise_draws_input_port(self) -> InputPort:
        return self._noise_draws_input

    def get_finger_bias_draws_input_port(self) -> InputPort:
        return self._finger_bias_draws_input

    def get_finger_noise_draws_input_port(self) -> InputPort:
        return self._finger_noise_draws_input

    def get_unresponsive_taxel_draws_input_port(self) -> InputPort:
        return self._unresponsive_draws_input

    def get_geometry_query_input_port(self) -> InputPort:
        return self._geometry_query_input

    def get_taxel_forces_output_port(self) -> OutputPort:
        return self._taxel_forces_output

    def get_finger_forces_output_port(self) -> OutputPort:
        return self._finger_forces_output

    def get_contact_points_output_port(self) -> OutputPort:
        return self._contact_points_output

    def get_contact_normals_output_port(self) -> OutputPort:
        return self._contact_normals_output

    def get_in_contact_output_port(self) -> OutputPort:
        return self._in_contact_output

    def get_saturated_output_port(self) -> OutputPort:
        return self._saturated_output

    def get_true_contact_forces_output_port(self) -> OutputPort:
        return self._true_contact_forces_output

    def get_true_finger_forces_output_port(self) -> OutputPort:
        return self._true_finger_forces_output

    # ---- accessors ---------------------------------------------------------------------------
    def params(self) -> TactileSensorParams:
        """A copy of the parameters."""
        return copy.deepcopy(self._p)

    def layout(self) -> TaxelLayout:
        return self._layout

    def hand_fingers(self) -> tuple:
        """The sensed fingers, in port order."""
        return self._fingers

    def model_instance(self):
        """The model instance the fingertip bodies were looked up in (None: any)."""
        return self._model_instance

    def uses_unresponsive_draws(self) -> bool:
        """True when a fingertip has dead taxels (unresponsive_taxel_fraction), so that the
        unresponsive_taxel_draws input is read."""
        return bool(self._unresponsive_counts.any())

    def taxel_parameters(self, context) -> TaxelErrorParameters:
        """The per-taxel error characteristics latched in ``context`` (arrays (k, N) [N]);
        before the first update, those of all-zero draws (each range's low end)."""
        draws = context.get_discrete_state(self._draws_state).value()
        return self._map_draws(draws)

    def unresponsive_taxels(self, context) -> np.ndarray:
        """The dead taxels latched in ``context``, bool (k, N); none before the first
        update or without unresponsive_taxel_fraction."""
        latched = context.get_discrete_state(self._latched_state).value()[0] > 0.5
        draws = context.get_discrete_state(self._unresponsive_draws_state).value()
        dead = self._dead_taxels(draws)
        if dead is None or not latched:
            return np.zeros((self._num_fingers, self._num_taxels), dtype=bool)
        return dead

    def _dead_taxels(self, draws) -> np.ndarray | None:
        if not self.uses_unresponsive_draws():
            return None
        return unresponsive_taxels(
            np.reshape(draws, (self._num_fingers, self._num_taxels)), self._unresponsive_counts)

    def _map_draws(self, draws) -> TaxelErrorParameters:
        """The parameters of these draws: a memo of the last draws' (the draws are
        latched, so an update maps the same ones), read-only arrays."""
        u = np.asarray(draws, dtype=float)
        key = u.tobytes()
        if self._mapped_draws is None or self._mapped_draws[0] != key:
            parameters = map_taxel_parameter_draws(
                u.reshape(NUM_DRAWS_PER_TAXEL, self._num_fingers, self._num_taxels),
                threshold_range=self._p.activation_threshold_range,
                hysteresis_range=self._p.hysteresis_range,
                force_error_range=self._p.force_error_range,
                noise_std_range=self._p.noise_std_range)
            for array in vars(parameters).values():
                array.setflags(write=False)
            self._mapped_draws = (key, parameters)
        return self._mapped_draws[1]

    # ---- update ------------------------------------------------------------------------------
    def _update(self, context, discrete_state):
        kf, n = self._num_fingers, self._num_taxels
        poses = self._body_poses_input.Eval(context)
        X_WF = [poses[i] for i in self._body_indices]
        R_WF = np.array([X.rotation().matrix() for X in X_WF])
        p_WF = np.array([X.translation() for X in X_WF])
        results = self._contact_results_input.Eval(context)
        query = (self._geometry_query_input.Eval(context)
                 if self._geometry_query_input.HasValue(context) else None)
        loads, true_forces_W = self._taxel_loads(results, R_WF, p_WF, query)
        ideal = np.array([load.forces for load in loads])

        # Error model.
        draws = context.get_discrete_state(self._draws_state).value()
        latched = context.get_discrete_state(self._latched_state).value()[0] > 0.5
        finger_draws = context.get_discrete_state(self._finger_draws_state).value()
        dead_draws = context.get_discrete_state(self._unresponsive_draws_state).value()
        if (self._p.uses_parameter_draws or self._p.uses_finger_bias
                or self.uses_unresponsive_draws()) and not latched:
            if self._p.uses_parameter_draws:
                draws = self._required_input(self._parameter_draws_input, context)
                discrete_state.get_mutable_vector(self._draws_state).SetFromVector(
                    np.clip(draws, 0.0, 1.0))
            if self._p.uses_finger_bias:
                finger_draws = self._required_input(self._finger_bias_draws_input, context)
                discrete_state.get_mutable_vector(self._finger_draws_state).SetFromVector(
                    np.clip(finger_draws, 0.0, 1.0))
            if self.uses_unresponsive_draws():
                dead_draws = self._required_input(self._unresponsive_draws_input, context)
                discrete_state.get_mutable_vector(self._unresponsive_draws_state).SetFromVector(
                    np.clip(dead_draws, 0.0, 1.0))
            discrete_state.get_mutable_vector(self._latched_state).SetFromVector([1.0])
        if self._p.enable_noise:
            noise = self._required_input(self._noise_draws_input, context).reshape(kf, n)
        else:
            noise = np.zeros((kf, n))
        mismatch = load_mismatch(ideal, np.array([load.covered_areas for load in loads]),
                                 np.array([load.load_normals for load in loads]), self._layout)
        residual = context.get_discrete_state(self._residual_state).value().reshape(kf, n)
        parameters = self._map_draws(draws)
        readings, residual = apply_error_model(
            ideal, mismatch, residual, parameters, noise, self._p.period, self._settings,
            unresponsive=self._dead_taxels(dead_draws))
        offsets = np.zeros(kf)
        if self._p.uses_finger_bias:
            offsets += finger_biases(np.reshape(finger_draws, (2, kf)),
                                     self._p.finger_bias_range)
        if self._p.finger_noise_std > 0:
            offsets += self._p.finger_noise_std * self._required_input(
                self._finger_noise_draws_input, context)
        if offsets.any():
            loaded = touching_taxels(readings, parameters, self._settings).any(axis=1)
            readings = offset_finger_readings(
                readings, offsets, loaded,
                self._settings.saturation_level if self._settings.saturation else None)
        # A fingertip whose total is clipped (finger_saturation) while it touches is
        # saturated, and still touches (the clip may scale a taxel below its threshold).
        clipped = np.zeros(kf, dtype=bool)
        if np.isfinite(self._finger_levels).any():
            touching = touching_taxels(readings, parameters, self._settings).any(axis=1)
            readings, clipped = saturate_finger_totals(readings, self._finger_levels)
            clipped &= touching

        finger_forces, p_WC, n_W = taxel_summary(readings, R_WF, p_WF, self._layout)
        in_contact = touching_taxels(readings, parameters, self._settings).any(axis=1) | clipped
        saturated = saturated_taxels(readings, self._settings).any(axis=1) | clipped
        discrete_state.get_mutable_vector(self._taxel_state).SetFromVector(readings.reshape(-1))
        discrete_state.get_mutable_vector(self._finger_force_state).SetFromVector(finger_forces)
        discrete_state.get_mutable_vector(self._point_state).SetFromVector(p_WC.reshape(-1))
        discrete_state.get_mutable_vector(self._normal_state).SetFromVector(n_W.reshape(-1))
        discrete_state.get_mutable_vector(self._in_contact_state).SetFromVector(
            in_contact.astype(float))
        discrete_state.get_mutable_vector(self._saturated_state).SetFromVector(
            saturated.astype(float))
        discrete_state.get_mutable_vector(self._true_force_state).SetFromVector(
            true_forces_W.reshape(-1))
        discrete_state.get_mutable_vector(self._true_finger_force_state).SetFromVector(
            ideal.sum(axis=1))
        discrete_state.get_mutable_vector(self._residual_state).SetFromVector(
            residual.reshape(-1))

    def _required_input(self, port, context) -> np.ndarray:
        if not port.HasValue(context):
            raise RuntimeError(
                f"TactileSensorModel input port '{port.get_name()}' is not connected: connect "
                "it with AddTactileRandomSources(builder, sensor), fix its value, or switch off "
                "the effects that need it (TactileSensorParams.ideal())")
        return np.asarray(port.Eval(context), dtype=float)

    def _taxel_loads(self, results, R_WF, p_WF, query=None):
        """Ideal taxel loads (one TaxelLoad per finger) and the net force each fingertip applies
        on the other bodies, in W [N], from the contact results (and, for point contacts,
        the shapes of `query`, a QueryObject, if given)."""
        layout, kf = self._layout, self._num_fingers
        loads = [TaxelLoad.zeros(self._num_taxels) for _ in range(kf)]
        true_forces_W = np.zeros((kf, 3))
        finger_of_geometry = self._finger_of_geometry
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            k_M = finger_of_geometry.get(surface.id_M())
            k_N = finger_of_geometry.get(surface.id_N())
            if k_M is None and k_N is None:
                continue
            centroids_W, areas, pressures, normals_W = _surface_faces(surface)
            F_Ac_W = info.F_Ac_W().translational()  # on the body of M, by the body of N
            weights = np.maximum(pressures, 0.0) * areas
            # Face normals point out of N and into M: out of the skin is -n when the skin is M.
            for k, sign in ((k_M, -1.0), (k_N, 1.0)):
                if k is None:
                    continue
                f_on_object_W = sign * F_Ac_W
                true_forces_W[k] += f_on_object_W
                n_out_W = sign * normals_W
                total = None
                if self._p.scale_to_solver_force:
                    total = _net_normal_force(f_on_object_W, n_out_W, weights, areas)
                R, p = R_WF[k], p_WF[k]
                loads[k] += integrate_faces_on_taxels(
                    layout, (centroids_W - p) @ R, areas, pressures, n_out_W @ R,
                    total_normal_force=total,
                    project_onto_taxel_normals=self._p.project_onto_taxel_normals)
        finger_of_body = self._finger_of_body
        # (finger, touched geometry) -> [its point contacts' normal force, the pressed shape]:
        # one skin patch per touched geometry, however many point contacts press it (the
        # multipoint skin's spheres, fingertip_contact.py).
        pressing = {}
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            k_A = finger_of_body.get(int(info.bodyA_index()))
            k_B = finger_of_body.get(int(info.bodyB_index()))
            if k_A is None and k_B is None:
                continue
            pair = info.point_pair()
            nhat_BA_W = pair.nhat_BA_W  # from B into A
            f_Bc_W = info.contact_force()  # on B, by A
            p_WC = info.contact_point()
            # Skin A: the object is B, out of the skin is -nhat_BA_W; skin B: the reverse.
            for k, n_out_W, f_on_object_W, skin, touched in (
                    (k_A, -nhat_BA_W, f_Bc_W, pair.id_A, pair.id_B),
                    (k_B, nhat_BA_W, -f_Bc_W, pair.id_B, pair.id_A)):
                if k is None:
                    continue
                true_forces_W[k] += f_on_object_W
                R, p = R_WF[k], p_WF[k]
                normal_force = float(f_on_object_W @ n_out_W)
                pressed = None if query is None else self._pressed_shape(query, skin, touched)
                if pressed is None:
                    loads[k] += spread_point_force_on_taxels(
                        layout, (p_WC - p) @ R, normal_force, n_out_W @ R,
                        radius=self._p.point_contact_radius)
                    continue
                pressing.setdefault((k, touched), [0.0, pressed])[0] += normal_force
        presses = []  # all the pressed fingertips at once (skin_on_shapes_load)
        poses = {}    # each touched geometry's (R_WG, p_WG), looked up once
        for (k, touched), (normal_force, (shape, size, stiffness)) in pressing.items():
            if touched not in poses:
                X_WG = query.GetPoseInWorld(touched)
                poses[touched] = (X_WG.rotation().matrix(), X_WG.translation())
            R_WG, p_WG = poses[touched]
            presses.append(SkinPress(shape, size, R_WG.T @ R_WF[k], R_WG.T @ (p_WF[k] - p_WG),
                                     normal_force, stiffness))
        for (k, _), load in zip(pressing, skin_on_shapes_load(layout, self._skin_samples,
                                                               presses)):
            loads[k] += load
        return loads, true_forces_W

    def _pressed_shape(self, query, skin, touched):
        """(shape, size, E / r [Pa/m]) for the skin pressure of `skin` on the geometry
        `touched`, or None: a shape skin_pressure does not know, or a skin without a
        hydroelastic_modulus, either of which a warning names (once per geometry): that
        contact is then spread over the taxels (point_contact_radius). Looked up once per
        pair of geometries."""
        key = (skin, touched)
        if key not in self._pressed_shapes:
            inspector = query.inspector()
            modulus = inspector.GetProximityProperties(skin).GetPropertyOrDefault(
                "hydroelastic", "hydroelastic_modulus", 0.0)
            drake_shape = inspector.GetShape(touched)
            shape = _shape_and_size(drake_shape)
            if shape is None:
                self._warn_once(touched, f"TactileSensorModel: the skin pressure model does "
                                f"not know the shape {type(drake_shape).__name__} of geometry "
                                f"{inspector.GetName(touched)!r}; a fingertip's point contact "
                                f"with it is spread over the taxels within "
                                f"point_contact_radius (the cruder model)")
            if not modulus > 0:
                self._warn_once(skin, f"TactileSensorModel: the fingertip skin geometry "
                                f"{inspector.GetName(skin)!r} has no hydroelastic_modulus; "
                                f"its point contacts are spread over the taxels within "
                                f"point_contact_radius (the cruder model)")
            self._pressed_shapes[key] = (
                None if shape is None or not modulus > 0
                else (*shape, float(modulus) / self._layout.radius))
        return self._pressed_shapes[key]

    def _warn_once(self, geometry, message: str) -> None:
        """warnings.warn(message) the first time for `geometry` (a GeometryId)."""
        if geometry not in self._warned:
            self._warned.add(geometry)
            warnings.warn(message, stacklevel=2)


def _shape_and_size(shape):
    """The skin_pressure name and size of a Drake shape, or None if it has none. A Mesh or
    a Convex is its convex hull (Drake's GetConvexHull, scaled): exact for a convex mesh,
    the hull's planes for a concave one (its pockets are filled)."""
    if isinstance(shape, (Mesh, Convex)):
        try:
            hull = shape.GetConvexHull()
        except RuntimeError:  # a mesh Drake cannot read or hull
            return None
        faces = range(hull.num_faces())
        return "convex", convex_planes(
            [hull.face_normal(f) for f in faces],
            [hull.vertex(hull.element(f).vertex(0)) for f in faces])
    if isinstance(shape, Box):
        return "box", (shape.width(), shape.depth(), shape.height())
    if isinstance(shape, Sphere):
        return "sphere", (shape.radius(),)
    if isinstance(shape, Cylinder):
        return "cylinder", (shape.radius(), shape.length())
    if isinstance(shape, Capsule):
        return "capsule", (shape.radius(), shape.length())
    if isinstance(shape, HalfSpace):
        return "half_space", ()
    return None


def _net_normal_force(f_on_object_W, n_out_W, weights, areas) -> float:
    """F . n_mean [N], n_mean the unit mean of the faces' outward normals weighted by
    pressure x area (by area when there is no pressure yet); 0 if negative or undefined."""
    n_mean_W = weights @ n_out_W
    length = np.linalg.norm(n_mean_W)
    if length <= 0:
        n_mean_W = areas @ n_out_W
        length = np.linalg.norm(n_mean_W)
    if length <= 0:
        return 0.0
    return max(0.0, float(f_on_object_W @ n_mean_W) / length)


def _surface_faces(surface):
    """Face centroids (n, 3) in W [m], areas (n,) [m^2], pressures at the centroids (n,) [Pa]
    and unit normals (n, 3) in W (out of N, into M) of a ContactSurface."""
    count = surface.num_faces()
    field = surface.tri_e_MN() if surface.is_triangle() else surface.poly_e_MN()
    centroid, area, normal = surface.centroid, surface.area, surface.face_normal
    evaluate = field.EvaluateCartesian
    centroids = [centroid(f) for f in range(count)]
    pressures = np.fromiter((evaluate(f, c) for f, c in enumerate(centroids)), float, count)
    areas = np.fromiter((area(f) for f in range(count)), float, count)
    normals = np.array([normal(f) for f in range(count)], dtype=float).reshape(count, 3)
    return np.array(centroids, dtype=float).reshape(count, 3), areas, pressures, normals


def AddTactileRandomSources(builder, sensor: TactileSensorModel, *,
                            parameter_sampling_interval: float = 3600.0):
    """Adds the RandomSource systems that feed ``sensor``'s random inputs and connects them:
    uniform draws for the per-taxel parameters (latched by the sensor at its first update, so
    their own resampling, every ``parameter_sampling_interval`` [s], is never used) and
    gaussian noise draws resampled every sensor period. Seed a run with
    ``diagram.SetRandomContext(context, RandomGenerator(seed))``. When the sensor's params
    use them, the per-fingertip errors' draws are connected too (finger_bias_draws, uniform
    and latched like the taxels'; finger_noise_draws, gaussian every period), and the dead
    taxels' (unresponsive_taxel_draws, uniform and latched). Returns the taxels' two sources
    (parameter draws, noise draws)."""
    if not parameter_sampling_interval > 0:
        raise ValueError(f"parameter_sampling_interval must be positive, got "
                         f"{parameter_sampling_interval!r}")
    name = sensor.get_name()
    draws_port = sensor.get_taxel_parameter_draws_input_port()
    noise_port = sensor.get_noise_draws_input_port()
    parameter_source = builder.AddNamedSystem(
        f"{name}_taxel_parameter_draws",
        RandomSource(RandomDistribution.kUniform, draws_port.size(), parameter_sampling_interval))
    noise_source = builder.AddNamedSystem(
        f"{name}_noise_draws",
        RandomSource(RandomDistribution.kGaussian, noise_port.size(), sensor.params().period))
    builder.Connect(parameter_source.get_output_port(0), draws_port)
    builder.Connect(noise_source.get_output_port(0), noise_port)
    # The per-fingertip errors' sources come after, so that the taxels' draws of a seed
    # are the same with them or without.
    params = sensor.params()
    if params.uses_finger_bias:
        port = sensor.get_finger_bias_draws_input_port()
        builder.Connect(builder.AddNamedSystem(f"{name}_finger_bias_draws", RandomSource(
            RandomDistribution.kUniform, port.size(), parameter_sampling_interval))
            .get_output_port(0), port)
    if params.finger_noise_std > 0:
        port = sensor.get_finger_noise_draws_input_port()
        builder.Connect(builder.AddNamedSystem(f"{name}_finger_noise_draws", RandomSource(
            RandomDistribution.kGaussian, port.size(), params.period)).get_output_port(0), port)
    # Last, so that every other draw of a seed is the same with dead taxels or without.
    if sensor.uses_unresponsive_draws():
        port = sensor.get_unresponsive_taxel_draws_input_port()
        builder.Connect(builder.AddNamedSystem(f"{name}_unresponsive_taxel_draws", RandomSource(
            RandomDistribution.kUniform, port.size(), parameter_sampling_interval))
            .get_output_port(0), port)
    return parameter_source, noise_source
