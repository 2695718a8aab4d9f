"""RobotContactMonitor: how hard the robot touches the object where no sensor sees it.

The estimator, the planner and the controller account for the object's forces through the
fingertips' readings alone. A phalanx, the palm or the arm pressing the object is a force
nothing senses, so that the sensed forces are then a wrong account of the grasp, however
well they match their plan. This system measures that force from the plant's contact
results, for the metrics (experiments/metrics.py: non_fingertip_contact_N).
"""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import BasicVector, LeafSystem


class RobotContactMonitor(LeafSystem):
    """The contact forces between the object and the robot's bodies other than the
    allowed ones (the grasp's fingertips), from plant.get_contact_results_output_port():
    point-pair and hydroelastic contacts alike. Contacts of the object with bodies outside
    `robot_model_instances` (the table, other objects) and of the robot with anything but
    the object are not counted.

    plant: a finalized MultibodyPlant (registered with a SceneGraph, for the hydroelastic
    contacts' geometries). object_body: the object's Body. robot_model_instances: the
    robot's ModelInstanceIndex values (the arm's and the hand's). allowed_bodies: Bodies
    of those instances whose contact with the object is not counted (the grasp's
    fingertips).

    Outputs: body_forces, one entry per counted body (body_names, in the plant's body
    order): the sum of the magnitudes of its contact forces with the object [N] (a sum of
    magnitudes, so that two contacts of one body never cancel); max_contact_force, a
    1-vector: the largest of them [N] (0 without a counted body or contact).

    .. pydrake_system::
        name: RobotContactMonitor
        input_ports:
        - contact_results
        output_ports:
        - max_contact_force
        - body_forces
    """

    def __init__(self, plant, object_body, robot_model_instances, allowed_bodies=()):
        super().__init__()
        if not plant.is_finalized():
            raise ValueError(f"plant must be finalized, got {plant!r} (not finalized)")
        instances = set(_instances(plant, robot_model_instances))
        if int(object_body.model_instance()) in instances:
            raise ValueError(f"object_body must not belong to the robot_model_instances, got "
                             f"{object_body.name()!r} of model instance "
                             f"{plant.GetModelInstanceName(object_body.model_instance())!r}")
        allowed = _allowed_indices(plant, allowed_bodies, instances)
        counted = [plant.get_body(index) for instance in sorted(instances)
                   for index in plant.GetBodyIndices(ModelInstanceIndex(instance))
                   if int(index) not in allowed]
        counted.sort(key=lambda body: int(body.index()))
        self._slot_of_body = {int(body.index()): slot for slot, body in enumerate(counted)}
        self._slot_of_geometry = {geometry: slot for slot, body in enumerate(counted)
                                  for geometry in plant.GetCollisionGeometriesForBody(body)}
        self._object_body = int(object_body.index())
        self._object_geometries = set(plant.GetCollisionGeometriesForBody(object_body))
        self._body_names = tuple(f"{plant.GetModelInstanceName(body.model_instance())}::"
                                 f"{body.name()}" for body in counted)
        self._contact_results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults()))
        self._max_force = self.DeclareVectorOutputPort(
            "max_contact_force", 1, self._calc_max_force,
            prerequisites_of_calc={self._contact_results.ticket()})
        self._body_forces = self.DeclareVectorOutputPort(
            "body_forces", BasicVector(len(counted)), self._calc_body_forces,
            prerequisites_of_calc={self._contact_results.ticket()})

    def get_contact_results_input_port(self): return self._contact_results
    def get_max_contact_force_output_port(self): return self._max_force
    def get_body_forces_output_port(self): return self._body_forces

    @property
    def body_names(self) -> tuple[str, ...]:
        """The counted bodies, "model_instance::body", in body_forces' order."""
        return self._body_names

    def body_forces(self, results: ContactResults) -> np.ndarray:
        """body_forces [N] for `results` (see the class docstring)."""
        forces = np.zeros(len(self._body_names))
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            bodies = (int(info.bodyA_index()), int(info.bodyB_index()))
            if self._object_body in bodies:
                other = bodies[1] if bodies[0] == self._object_body else bodies[0]
                slot = self._slot_of_body.get(other)
                if slot is not None:
                    forces[slot] += math.hypot(*info.contact_force())  # (a 3-vector's norm)
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            geometries = (surface.id_M(), surface.id_N())
            for ours, other in (geometries, geometries[::-1]):
                slot = self._slot_of_geometry.get(other)
                if ours in self._object_geometries and slot is not None:
                    forces[slot] += math.hypot(*info.F_Ac_W().translational())
        return forces

    def _calc_body_forces(self, context, output):
        output.SetFromVector(self.body_forces(self._contact_results.Eval(context)))

    def _calc_max_force(self, context, output):
        forces = self._body_forces.Eval(context)
        output.SetAtIndex(0, float(np.max(forces)) if len(forces) else 0.0)


def _instances(plant, robot_model_instances) -> list:
    """The model instances as ints, checked: one or more, each of `plant`."""
    instances = [int(i) for i in robot_model_instances]
    if not instances or any(not 0 <= i < plant.num_model_instances() for i in instances):
        raise ValueError(f"robot_model_instances must be one or more model instances of the "
                         f"plant, got {robot_model_instances!r}")
    return instances


def _allowed_indices(plant, allowed_bodies, instances) -> set:
    """The body indices (ints) of `allowed_bodies`, each a body of the robot's instances."""
    allowed = set()
    for body in allowed_bodies:
        if int(body.model_instance()) not in instances:
            raise ValueError(f"allowed_bodies must be bodies of the robot_model_instances, got "
                             f"{body.name()!r} of model instance "
                             f"{plant.GetModelInstanceName(body.model_instance())!r}")
        allowed.add(int(body.index()))
    return allowed
