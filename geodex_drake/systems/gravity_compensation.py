"""GravityCompensation: the actuator torques that hold the robot up against gravity."""

from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import MatrixGain


class GravityCompensation(Diagram):
    """u = -B^T tau_g(q): fed to plant.get_actuation_input_port(), it cancels gravity
    on the actuated joints, as the real FR3 does internally, so that the joint PDs
    hold their desired positions without a gravity sag.

    .. pydrake_system::
        name: GravityCompensation
        input_ports:
        - plant_state
        output_ports:
        - actuation

    plant_state: [q; v] (plant.get_state_output_port()). actuation: (num_actuators,)
    [N*m], in actuator order. Drake's InverseDynamics (gravity compensation mode) and a
    MatrixGain B^T: it is evaluated at every plant step, so it is C++ throughout.
    """

    def __init__(self, plant):
        super().__init__()
        builder = DiagramBuilder()
        inverse_dynamics = builder.AddNamedSystem("inverse_dynamics", InverseDynamics(
            plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
        select = builder.AddNamedSystem("actuated_joints",
                                        MatrixGain(plant.MakeActuationMatrix().T))
        builder.Connect(inverse_dynamics.get_output_port_generalized_force(),
                        select.get_input_port())
        builder.ExportInput(inverse_dynamics.get_input_port_estimated_state(), "plant_state")
        builder.ExportOutput(select.get_output_port(), "actuation")
        builder.BuildInto(self)
        self.set_name("gravity_compensation")

    def get_plant_state_input_port(self): return self.GetInputPort("plant_state")
    def get_actuation_output_port(self): return self.GetOutputPort("actuation")
