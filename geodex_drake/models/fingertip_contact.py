"""How a plant models the tactile fingertips' contact: the skin's compliant hydroelastic
pressure field (the models' default) at a chosen mesh resolution, point contact, or a bed
of point contacts over the skin ("multipoint").

The hand model declares the skin (collision ``tactile_skin`` of each ``<finger>_tip`` body)
compliant hydroelastic: modulus 5e5 Pa, tetrahedra of about 3 mm. ``SetFingertipContact``
replaces those proximity properties before the plant is finalized, so one model file
serves every choice. What each costs and keeps (docs/notes/simulation_speed.md): the contact surfaces of the 3 mm skin are most of a plant step; a
coarser skin is cheaper but moves the contact (its facets sit inside the capsule); point
contact is cheapest, and the tactile model then rebuilds the skin's pressure patch from
the geometry for the taxels (sensing/skin_pressure.py), so the readings keep their pattern.
Point contact has no torsional friction (one contact point); "multipoint" has it: the skin
becomes small spheres on its surface, each a point contact whose stiffness is the fine
skin's pressure law over its cell of the surface, so a press makes a patch of contact
points that carries the same force and resists a twist about the normal.

Importing this module does not import pydrake.
"""

import dataclasses as dc
import math

from geodex_drake.geometry.checks import choice, real
from geodex_drake.models.taxels import TaxelLayout, check_fingers

FINGERTIP_CONTACT_MODELS = ("hydroelastic", "point", "multipoint")

# The hand model's skin modulus [Pa] (models/allegro/allegro_hand_right.sdf).
SKIN_HYDROELASTIC_MODULUS = 5.0e5
# The load [N] at which the point contact's stiffness matches the skin's secant stiffness.
POINT_STIFFNESS_LOAD = 3.0
# The multipoint skin's default spacing of its contact points [m] (our choice: a 1 N press
# of the 12 mm skin's apex on a flat, a patch of radius 4.4 mm, touches the apex's point and
# the ring of 6 around it at 2.9 mm; the twist of tests/test_contact_fidelity.py at 4 mm
# turned the flat 2.5 times as far as the fine skin did).
MULTIPOINT_SPACING = 0.003
# The radius of each of the multipoint skin's spheres [m] (our choice: small against the
# skin's radius, so that their outer points trace the skin's surface within 0.5 mm).
MULTIPOINT_SPHERE_RADIUS = 5e-4


@dc.dataclass
class FingertipContact:
    """The fingertip skins' contact model (a scenario's ``fingertip_contact``).

    model: "hydroelastic" (the compliant skin), "point" or "multipoint".
    resolution_hint: the compliant skin's tetrahedron size [m] (hydroelastic only; None
        keeps the model's 0.003).
    point_contact_stiffness: the skin's point-contact stiffness [N/m] (point only; None:
        2170, our choice: the hydroelastic skin's secant stiffness F / depth = sqrt(pi E F)
        pressed with F = 3 N on a flat, so that a finger sits where the fine skin would
        put it at the grasps' forces; at 1 N and 5 N the fine skin's secant is 1250 and
        2800 N/m).
    point_spacing: the multipoint skin's spacing of contact points over the capsule's
        surface [m] (multipoint only; None: MULTIPOINT_SPACING). Each point is a sphere of
        MULTIPOINT_SPHERE_RADIUS whose outer point lies on the skin's surface, with the
        point-contact stiffness E a / r of the fine skin's pressure law (E / r) x depth
        over its cell of area a (E the skin's hydroelastic modulus, r its radius): a press
        of depth d on a flat then carries pi E d^2, as the fine skin does, at every load.
    """

    model: str = "hydroelastic"
    resolution_hint: float | None = None
    point_contact_stiffness: float | None = None
    point_spacing: float | None = None

    def check(self) -> None:
        """Raises ValueError naming the first bad field and its value."""
        choice("fingertip_contact.model", self.model, FINGERTIP_CONTACT_MODELS)
        for name, low, high, unit in (("resolution_hint", 5e-4, 0.05, "m"),
                                      ("point_contact_stiffness", 1.0, 1e7, "N/m"),
                                      ("point_spacing", 5e-4, 0.01, "m")):
            if getattr(self, name) is not None:
                real(f"fingertip_contact.{name} [{unit}] (or null)", getattr(self, name),
                     low=low, high=high)
        if self.model != "hydroelastic" and self.resolution_hint is not None:
            raise ValueError(f"fingertip_contact.resolution_hint={self.resolution_hint!r} is "
                             f"for the hydroelastic skin; point contact has no mesh")
        if self.model != "point" and self.point_contact_stiffness is not None:
            raise ValueError(f"fingertip_contact.point_contact_stiffness="
                             f"{self.point_contact_stiffness!r} is for model 'point'")
        if self.model != "multipoint" and self.point_spacing is not None:
            raise ValueError(f"fingertip_contact.point_spacing={self.point_spacing!r} is for "
                             f"model 'multipoint'")

    @property
    def is_model_default(self) -> bool:
        """True when it changes nothing in the model files."""
        return self.model == "hydroelastic" and self.resolution_hint is None

    @property
    def is_point_contact(self) -> bool:
        """True when the plant gives the skins point contact ("point" or "multipoint"), so
        that the tactile model rebuilds the pressure patch from the geometry."""
        return self.model in ("point", "multipoint")

    def stiffness(self) -> float:
        """The point-contact stiffness it gives the skin [N/m] (model "point")."""
        if self.point_contact_stiffness is not None:
            return float(self.point_contact_stiffness)
        return math.sqrt(math.pi * SKIN_HYDROELASTIC_MODULUS * POINT_STIFFNESS_LOAD)

    def spacing(self) -> float:
        """The multipoint skin's spacing of contact points [m]."""
        return MULTIPOINT_SPACING if self.point_spacing is None else float(self.point_spacing)


def capsule_surface_points(radius: float, length: float, spacing: float):
    """Points spread over the surface of a capsule (radius [m], `length` [m] between its
    caps' centres, its axis along z, centred at the origin), about `spacing` [m] apart:
    rings along the cylinder and over each hemisphere, each ring's points evenly spaced.
    Returns (points (n, 3) [m], outward unit normals (n, 3), areas (n,) [m^2]): each
    point's share of the surface, the areas summing to the capsule's area exactly.

    Raises ValueError for a radius or spacing not > 0, a negative length, or a spacing
    above the radius."""
    import numpy as np

    radius, spacing = real("radius [m]", radius, low=0.0), real("spacing [m]", spacing, low=0.0)
    length = real("length [m]", length, low=0.0)
    if not (radius > 0 and spacing > 0) or spacing > radius:
        raise ValueError(f"capsule_surface_points needs 0 < spacing <= radius, got "
                         f"spacing={spacing!r}, radius={radius!r}")
    normals, heights, areas = [], [], []

    def ring(count, z, cos_polar, sin_polar, area):
        phase = math.pi / count * (len(heights) % 2)  # alternate rings are staggered
        angles = phase + 2 * math.pi * np.arange(count) / count
        normals.append(np.column_stack([sin_polar * np.cos(angles), sin_polar * np.sin(angles),
                                        np.full(count, cos_polar)]))
        heights.append(np.full(count, z))
        areas.append(np.full(count, area / count))

    rings = round(length / spacing)
    for i in range(rings):
        z = -length / 2 + (i + 0.5) * length / rings
        ring(max(1, round(2 * math.pi * radius / spacing)), z, 0.0, 1.0,
             2 * math.pi * radius * length / rings)
    # Each hemisphere: a cap at the pole (polar angle 0 to step / 2) and bands of width
    # `step` centred at j step, the last one ending at the equator.
    bands = max(1, round(math.pi / 2 * radius / spacing + 0.5))
    step = math.pi / (2 * bands - 1)
    for side in (1.0, -1.0):
        for j in range(bands):
            low, high = max(0.0, (j - 0.5) * step), (j + 0.5) * step
            area = 2 * math.pi * radius ** 2 * (math.cos(low) - math.cos(high))
            polar = j * step
            count = max(1, round(2 * math.pi * radius * math.sin(polar) / spacing))
            ring(count, side * length / 2, side * math.cos(polar), math.sin(polar), area)
    normals = np.concatenate(normals)
    points = radius * normals
    points[:, 2] += np.concatenate(heights)
    return points, normals, np.concatenate(areas)


def SetFingertipContact(plant, scene_graph, contact: FingertipContact, *, fingers=None,
                        model_instance=None, layout: TaxelLayout | None = None) -> list:
    """Gives the fingertip skins of `fingers` (default: all of the layout's; every
    collision geometry of each finger's fingertip body, layout.frame_name(finger), in
    `model_instance` if given) the contact model `contact`. layout: the hand's sensed
    fingertips (default: the packaged Allegro layout). Call it after the hand is added
    and before ``plant.Finalize()``. Returns the geometry ids it changed ([] when
    `contact` is the model's default); for "multipoint", the skins' (which keep their
    shape and lose their proximity role) and the contact spheres' it added to the body.

    Raises ValueError for a bad `contact`, a finalized plant or a missing fingertip, and
    for "multipoint" a skin that is not a capsule or has no hydroelastic modulus."""
    from pydrake.geometry import ProximityProperties, Role, RoleAssign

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
        if contact.model == "multipoint":
            # The inspector's ids: the plant's list refers into storage that registering
            # on the body reallocates.
            for geometry in inspector.GetGeometries(
                    plant.GetBodyFrameIdOrThrow(body.index()), Role.kProximity):
                changed += AddSkinContactPoints(plant, scene_graph, body, geometry,
                                                contact.spacing(),
                                                lowest_z=-layout.body_length)
            continue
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


def AddSkinContactPoints(plant, scene_graph, body, skin, spacing: float, *,
                         lowest_z: float | None = None) -> list:
    """Replaces the capsule skin geometry `skin` of `body` (not yet finalized) by point
    contacts over its surface: spheres of MULTIPOINT_SPHERE_RADIUS, their outer points
    `spacing` [m] apart on the capsule (capsule_surface_points), those at z >= lowest_z
    [m] in the body's frame (None: all; SetFingertipContact keeps the taxel layout's
    sensing surface, the tip's cap and the cylinder, z >= -body_length in the fingertip
    frame: the other cap lies inside the finger's link), each with the skin's
    proximity properties but point contact of stiffness E a / r (E the skin's
    hydroelastic modulus [Pa], a the point's share of the surface [m^2], r the capsule's
    radius [m]): the fine skin's pressure (E / r) x depth over that share. The skin keeps
    its shape and loses its proximity role (the spheres collide in its place), and keeps
    its hydroelastic modulus for the tactile model. Returns [skin, the spheres' ids].

    Raises ValueError for a skin that is not a capsule or has no hydroelastic modulus."""
    from pydrake.geometry import (Capsule, CollisionFilterDeclaration, GeometrySet,
                                  ProximityProperties, Role, Sphere)
    from pydrake.math import RigidTransform

    inspector = scene_graph.model_inspector()
    shape = inspector.GetShape(skin)
    if not isinstance(shape, Capsule):
        raise ValueError(f"fingertip_contact.model 'multipoint' needs a capsule skin; geometry "
                         f"{inspector.GetName(skin)!r} is a {type(shape).__name__}")
    properties = ProximityProperties(inspector.GetProximityProperties(skin))
    modulus = properties.GetPropertyOrDefault("hydroelastic", "hydroelastic_modulus", 0.0)
    if not modulus > 0:
        raise ValueError(f"fingertip_contact.model 'multipoint' needs the skin's hydroelastic "
                         f"modulus; geometry {inspector.GetName(skin)!r} has none")
    if properties.HasProperty("hydroelastic", "compliance_type"):
        properties.RemoveProperty("hydroelastic", "compliance_type")
    radius = shape.radius()
    points, normals, areas = capsule_surface_points(radius, shape.length(), spacing)
    centres = points - MULTIPOINT_SPHERE_RADIUS * normals
    X_BG = inspector.GetPoseInFrame(skin)
    if lowest_z is not None:
        kept = (X_BG @ points.T)[2] >= lowest_z - 1e-9
        centres, areas = centres[kept], areas[kept]
    sphere = Sphere(MULTIPOINT_SPHERE_RADIUS)
    # The spheres inherit the skin's collision filters (the model file's filter groups):
    # read before registering them, which clears the body's.
    filtered = [other for other in inspector.GetAllGeometryIds(Role.kProximity)
                if other != skin and inspector.CollisionFiltered(skin, other)]
    added = []
    for i, (centre, area) in enumerate(zip(centres, areas)):
        point_properties = ProximityProperties(properties)
        point_properties.UpdateProperty("material", "point_contact_stiffness",
                                        float(modulus * area / radius))
        added.append(plant.RegisterCollisionGeometry(
            body, X_BG @ RigidTransform(centre), sphere,
            f"{inspector.GetName(skin)}_point_{i}", point_properties))
    if filtered:  # the skin's filters, which registering on its body would lose
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeBetween(GeometrySet(added),
                                                        GeometrySet(filtered)))
    scene_graph.RemoveRole(plant.get_source_id(), skin, Role.kProximity)
    return [skin, *added]
