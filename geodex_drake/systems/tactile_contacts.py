"""TactileContacts: the tactile fingertips' readings, summarised per fingertip in W, from the
readings alone and the robot's measured joint state (what a controller has on hardware)."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from geodex_drake.models.taxels import TaxelLayout
from geodex_drake.sensing.taxel_forces import taxel_summary
from geodex_drake.systems.common import check_hand_fingers


class TactileContacts(LeafSystem):
    """The paper's per-fingertip summary of the taxel readings (the raw normal force, the
    centre of pressure and the contact normal, sensing.taxel_forces.taxel_summary), with
    each fingertip's pose from the plant model's kinematics at the measured state: the
    controller's side of the tactile fingertips, which never sees the plant's contacts.

    .. pydrake_system::
        name: TactileContacts
        input_ports:
        - taxel_forces
        - in_contact
        - saturated
        - plant_state
        output_ports:
        - finger_forces
        - contact_points_W
        - contact_normals_W
        - in_contact
        - saturated

    k = len(hand_fingers) fingertips (default layout.fingers), each the frame
    layout.frame_name(finger) of hand_model_instance (default: looked up by name alone), N =
    layout.num_taxels taxels each, stacked finger-major.

    taxel_forces: k N taxel readings [N]. in_contact, saturated: k flags of the fingertips'
    electronics (TactileSensorModel's in simulation; on hardware, the sensor driver's),
    passed through. plant_state: [q; v] of `plant` (the measured joint state and the
    object's pose, RobotModelState), for the fingertips' poses X_WF.
    finger_forces: k sums of the readings [N]. contact_points_W: 3k reading-weighted mean
    taxel positions in W [m] (the fingertip origin where a finger reads nothing).
    contact_normals_W: 3k unit reading-weighted mean taxel normals in W, pointing out of
    the skin INTO the touched object (the pad normal, +x of F, where a finger reads
    nothing). The outputs have no state: they follow the inputs.
    """

    def __init__(self, plant, *, layout: TaxelLayout | None = None, hand_fingers=None,
                 hand_model_instance=None):
        super().__init__()
        layout = TaxelLayout.load() if layout is None else layout
        if not isinstance(layout, TaxelLayout):
            raise ValueError(f"layout must be a TaxelLayout, got {type(layout).__name__}")
        layout.check()
        self._layout = layout
        self._fingers = check_hand_fingers(layout.fingers if hand_fingers is None
                                           else hand_fingers)
        self._plant = plant
        self._frames = [self._fingertip_frame(plant, finger, hand_model_instance)
                        for finger in self._fingers]
        self._scratch = plant.CreateDefaultContext()
        k, n = len(self._fingers), layout.num_taxels
        self._taxels = self.DeclareVectorInputPort("taxel_forces", k * n)
        self._in_contact_input = self.DeclareVectorInputPort("in_contact", k)
        self._saturated_input = self.DeclareVectorInputPort("saturated", k)
        self._state = self.DeclareVectorInputPort(
            "plant_state", plant.num_positions() + plant.num_velocities())
        self._summary = self.DeclareCacheEntry(
            "summary", ValueProducer(allocate=lambda: AbstractValue.Make(object()),
                                     calc=self._calc_summary),
            prerequisites_of_calc={self.input_port_ticket(self._taxels.get_index()),
                                   self.input_port_ticket(self._state.get_index())})
        self._finger_forces = self._declare_summary_output("finger_forces", k, 0)
        self._points = self._declare_summary_output("contact_points_W", 3 * k, 1)
        self._normals = self._declare_summary_output("contact_normals_W", 3 * k, 2)
        self._in_contact = self.DeclareVectorOutputPort(
            "in_contact", k, lambda context, out: out.SetFromVector(
                self._in_contact_input.Eval(context)))
        self._saturated = self.DeclareVectorOutputPort(
            "saturated", k, lambda context, out: out.SetFromVector(
                self._saturated_input.Eval(context)))
        self.set_name("tactile_contacts")

    def _fingertip_frame(self, plant, finger, instance):
        """The fingertip frame of `finger`; a ValueError names it if the plant lacks it."""
        name = self._layout.frame_name(finger)
        found = (plant.HasFrameNamed(name) if instance is None
                 else plant.HasFrameNamed(name, instance))
        if not found:
            raise ValueError(f"the plant has no fingertip frame {name!r} (finger {finger!r})")
        return (plant.GetFrameByName(name) if instance is None
                else plant.GetFrameByName(name, instance))

    def get_taxel_forces_input_port(self): return self._taxels
    def get_in_contact_input_port(self): return self._in_contact_input
    def get_saturated_input_port(self): return self._saturated_input
    def get_plant_state_input_port(self): return self._state
    def get_finger_forces_output_port(self): return self._finger_forces
    def get_contact_points_output_port(self): return self._points
    def get_contact_normals_output_port(self): return self._normals
    def get_in_contact_output_port(self): return self._in_contact
    def get_saturated_output_port(self): return self._saturated

    def _declare_summary_output(self, name, size, part):
        return self.DeclareVectorOutputPort(
            name, size, lambda context, out: out.SetFromVector(
                np.ravel(self._summary.Eval(context)[part])),
            prerequisites_of_calc={self._summary.ticket()})

    def _calc_summary(self, context, value):
        self._plant.SetPositionsAndVelocities(self._scratch, self._state.Eval(context))
        poses = [frame.CalcPoseInWorld(self._scratch) for frame in self._frames]
        R_WF = np.array([X.rotation().matrix() for X in poses])
        p_WF = np.array([X.translation() for X in poses])
        readings = np.reshape(self._taxels.Eval(context), (len(self._frames), -1))
        value.set_value(taxel_summary(readings, R_WF, p_WF, self._layout))
