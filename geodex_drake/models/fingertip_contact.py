"""How a plant models the tactile fingertips' contact: the skin's compliant hydroelastic
pressure field (the models' default) at a chosen mesh resolution, or point contact.

The hand model declares the skin (collision ``tactile_skin`` of each ``<finger>_tip`` body)
compliant hydroelastic: modulus 5e5 Pa, tetrahedra of about 3 mm. ``SetFingertipContact``
replaces those proximity properties before the plant is finalized, so one model file
serves every choice. What each costs and keeps (docs/notes/simulation_speed.md): the contact surfaces of the 3 mm skin are most of a plant step; a
coarser skin is cheaper but moves the contact (its facets sit inside the capsule); point
contact is cheapest, and the tactile model then rebuilds the skin's pressure patch from
the geometry for the taxels (sensing/skin_pressure.py), so the readings keep their pattern.

Importing this module does not import pydrake.
"""

import dataclasses as dc
import math

from geodex_drake.geometry.checks import choice, real
from geodex_drake.models.taxels import TaxelLayout, check_fingers

FINGERTIP_CONTACT_MODELS = ("hydroelastic", "point")

# The hand model's skin modulus [Pa] (models/allegro/allegro_hand_right.sdf).
SKIN_HYDROELASTIC_MODULUS = 5.0e5
# The load [N] at which the point contact's stiffness matches the skin's secant stiffness.
POINT_STIFFNESS_LOAD = 3.0


@dc.dataclass
class FingertipContact:
    """The fingertip skins' contact model (a scenario's ``fingertip_contact``).

    model: "hydroelastic" (the compliant skin) or "point".
    resolution_hint: the compliant skin's tetrahedron size [m] (hydroelastic only; None
        keeps the model's 0.003).
    point_contact_stiffness: the skin's point-contact stiffness [N/m] (point only; None:
        2170, our choice: the hydroelastic skin's secant stiffness F / depth = sqrt(pi E F)
        pressed with F = 3 N on a flat, so that a finger sits where the fine skin would
        put it at the grasps' forces; at 1 N and 5 N the fine skin's secant is 1250 and
        2800 N/m).
    """

    model: str = "hydroelastic"
    resolution_hint: float | None = None
    point_contact_stiffness: float | None = None

    def check(self) -> None:
        """Raises ValueError naming the first bad field and its value."""
        choice("fingertip_contact.model", self.model, FINGERTIP_CONTACT_MODELS)
        for name, low, high, unit in (("resolution_hint", 5e-4, 0.05, "m"),
                                      ("point_contact_stiffness", 1.0, 1e7, "N/m")):
            if getattr(self, name) is not None:
                real(f"fingertip_contact.{name} [{unit}] (or null)", getattr(self, name),
                     low=low, high=high)
        if self.model == "point" and self.resolution_hint is not None:
            raise ValueError(f"fingertip_contact.resolution_hint={self.resolution_hint!r} is "
                             f"for the hydroelastic skin; point contact has no mesh")
        if self.model == "hydroelastic" and self.point_contact_stiffness is not None:
            raise ValueError(f"fingertip_contact.point_contact_stiffness="
                             f"{self.point_contact_stiffness!r} is for model 'point'")

    @property
    def is_model_default(self) -> bool:
        """True when it changes nothing in the model files."""
        return self.model == "hydroelastic" and self.resolution_hint is None

    def stiffness(self) -> float:
        """The point-contact stiffness it gives the skin [N/m]."""
        if self.point_contact_stiffness is not None:
            return float(self.point_contact_stiffness)
        return math.sqrt(math.pi * SKIN_HYDROELASTIC_MODULUS * POINT_STIFFNESS_LOAD)


def SetFingertipContact(plant, scene_graph, contact: FingertipContact, *, fingers=None,
                        model_instance=None, layout: TaxelLayout | None = None) -> list:
    """Gives the fingertip skins of `fingers` (default: all of the layout's; every
    collision geometry of each finger's fingertip body, layout.frame_name(finger), in
    `model_instance` if given) the contact model `contact`. layout: the hand's sensed
    fingertips (default: the packaged Allegro layout). Call it after the hand is added
    and before ``plant.Finalize()``. Returns the geometry ids it changed ([] when
    `contact` is the model's default).

    Raises ValueError for a bad `contact`, a finalized plant or a missing fingertip."""
    from pydrake.geometry import ProximityProperties, RoleAssign

    if not isinstance(contact, FingertipContact):
        raise ValueError(f"contact must be a FingertipContact, got {type(contact).__name__}")
    contact.check()
    layout = TaxelLayout.load() if layout is None else layout
    fingers = layout.fingers if fingers is None else check_fingers(fingers, known=layout.fingers)
    if plant.is_finalized():
        raise ValueError("SetFingertipContact must be called before plant.Finalize()")
    if contact.is_model_default:
        return []
    inspector = scene_graph.model_inspector()
    changed = []
    for name in (layout.frame_name(finger) for finger in fingers):
        if model_instance is None:
            found = plant.HasBodyNamed(name)
        else:
            found = plant.HasBodyNamed(name, model_instance)
        if not found:
            raise ValueError(f"the plant has no fingertip body {name!r}")
        body = (plant.GetBodyByName(name) if model_instance is None
                else plant.GetBodyByName(name, model_instance))
        for geometry in plant.GetCollisionGeometriesForBody(body):
            properties = ProximityProperties(inspector.GetProximityProperties(geometry))
            if contact.model == "point":
                if properties.HasProperty("hydroelastic", "compliance_type"):
                    properties.RemoveProperty("hydroelastic", "compliance_type")
                properties.UpdateProperty("material", "point_contact_stiffness",
                                          contact.stiffness())
            else:
                properties.UpdateProperty("hydroelastic", "resolution_hint",
                                          float(contact.resolution_hint))
            scene_graph.AssignRole(plant.get_source_id(), geometry, properties,
                                   RoleAssign.kReplace)
            changed.append(geometry)
    return changed
