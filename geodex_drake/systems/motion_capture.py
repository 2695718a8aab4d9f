"""MotionCapture: a body's pose as a motion-capture system (an OptiTrack) reports it:
sampled at its frame rate, with a small position and rotation error."""

import dataclasses as dc

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import RandomSource

from geodex_drake.geometry.checks import MAX_LENGTH_M, positive, real
from geodex_drake.systems.common import UpdatedOutputs

NUM_NOISE_DRAWS = 6   # 3 for the position, 3 for the rotation


@dc.dataclass
class MotionCaptureParams:
    """period [s]: the frame period (default 1/120 s, an OptiTrack's 120 Hz).
    position_std [m]: the standard deviation of the position error along each axis of W
    (default 0.4 mm, the paper's stated accuracy taken as a standard deviation).
    angle_std_deg [deg]: the standard deviation of the rotation error about each axis of
    W (default 0.05 deg, the paper's). Zero for both gives the exact pose."""

    period: float = 1 / 120
    position_std: float = 0.0004
    angle_std_deg: float = 0.05

    def check(self) -> None:
        """Raises ValueError naming a field whose value the system cannot use."""
        positive("MotionCaptureParams.period", self.period)
        real("MotionCaptureParams.position_std", self.position_std, low=0.0, high=MAX_LENGTH_M)
        real("MotionCaptureParams.angle_std_deg", self.angle_std_deg, low=0.0, high=180.0)

    @property
    def noisy(self) -> bool:
        """Whether the pose has an error (and so the noise draws are read)."""
        return self.position_std > 0 or self.angle_std_deg > 0


def rotation_exp(w) -> RotationMatrix:
    """The rotation by the rotation vector w [rad] (angle |w| about w / |w|)."""
    w = np.asarray(w, dtype=float)
    angle = np.linalg.norm(w)
    if angle == 0.0:
        return RotationMatrix()
    return RotationMatrix(AngleAxis(angle, w / angle))


class MotionCapture(UpdatedOutputs, LeafSystem):
    """One body's pose X_WB as motion capture measures it.

    .. pydrake_system::
        name: MotionCapture
        input_ports:
        - body_poses
        - noise_draws
        output_ports:
        - pose

    body_poses: the plant's body poses (plant.get_body_poses_output_port()). noise_draws:
    (6,) standard normal draws n, a random input (kGaussian; AddMotionCaptureNoise connects
    a RandomSource resampled every period); read only when params has an error, so it may
    stay unconnected with both standard deviations zero. pose: the abstract RigidTransform
    X_WB, sampled every params.period [s] from t = 0 and held between samples:
    p_WB + position_std n[:3] [m], and R_noise R_WB with R_noise the rotation by the vector
    angle_std n[3:] [rad] (about W's axes). Before the first sample the output gives what
    that sample would give from the inputs now (UpdatedOutputs).
    """

    def __init__(self, plant, body, params: MotionCaptureParams | None = None):
        super().__init__()
        params = MotionCaptureParams() if params is None else dc.replace(params)
        params.check()
        self._params = params
        self._index = int(body.index())
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()] * plant.num_bodies()))
        self._noise = self.DeclareVectorInputPort(
            "noise_draws", NUM_NOISE_DRAWS, random_type=RandomDistribution.kGaussian)
        # The state: the sampled pose, [R_WB row-major (9); p_WB (3)].
        self._sample = self.DeclareDiscreteState(12)
        self._declare_update(params.period, self._update)
        self._output = self.DeclareAbstractOutputPort(
            "pose", lambda: AbstractValue.Make(RigidTransform()), self._calc,
            prerequisites_of_calc={self.all_sources_ticket()})

    def params(self) -> MotionCaptureParams:
        return dc.replace(self._params)

    def get_body_poses_input_port(self): return self._poses
    def get_noise_draws_input_port(self): return self._noise
    def get_pose_output_port(self): return self._output

    def measure(self, X_WB: RigidTransform, draws) -> RigidTransform:
        """X_WB as measured with the standard normal draws (6,)."""
        draws = np.asarray(draws, dtype=float)
        p = X_WB.translation() + self._params.position_std * draws[:3]
        R = rotation_exp(np.radians(self._params.angle_std_deg) * draws[3:]) @ X_WB.rotation()
        return RigidTransform(R, p)

    def _update(self, context, discrete_state):
        X_WB = self._poses.Eval(context)[self._index]
        if self._params.noisy:
            if not self._noise.HasValue(context):
                raise RuntimeError(
                    f"MotionCapture {self.get_name()!r}: input port 'noise_draws' is not "
                    "connected: connect it with AddMotionCaptureNoise(builder, mocap), fix "
                    "its value, or set MotionCaptureParams.position_std and angle_std_deg "
                    "to 0 (the exact pose)")
            X_WB = self.measure(X_WB, self._noise.Eval(context))
        discrete_state.get_mutable_vector(self._sample).SetFromVector(
            np.r_[X_WB.rotation().matrix().ravel(), X_WB.translation()])

    def _calc(self, context, output):
        sample = self._held(context, self._sample)
        output.set_value(RigidTransform(RotationMatrix(sample[:9].reshape(3, 3)), sample[9:]))


def AddMotionCaptureNoise(builder, mocap: MotionCapture) -> RandomSource:
    """Adds the RandomSource (kGaussian, 6 draws, resampled every mocap's period) that feeds
    `mocap`'s noise_draws, named "<mocap's name>_noise_draws", and connects it. Seed a run
    with diagram.SetRandomContext(context, RandomGenerator(seed))."""
    port = mocap.get_noise_draws_input_port()
    source = builder.AddNamedSystem(
        f"{mocap.get_name()}_noise_draws",
        RandomSource(RandomDistribution.kGaussian, port.size(), mocap.params().period))
    builder.Connect(source.get_output_port(0), port)
    return source
