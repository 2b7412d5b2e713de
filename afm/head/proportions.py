"""Anthropometric parameters of the procedural head, in one documented dataclass.

Frame (MPEG-4 axes, millimetres): +x = the face's own left, +y = up, +z = out of the face.
Origin: x = 0 on the mid-sagittal plane, y = 0 at the height of the pupils, z = 0 at the ear canals
(the tragion plane). That point lies close to the centre of the head (eyes are half-way between chin
and vertex, the ear canal half-way between forehead and back of the head).

Default values are rounded adult averages (both sexes) from standard anthropometric tables
(head breadth and length, face height, the Farkas facial landmark distances, eye and iris sizes);
they are figures only, no geometry is taken from anywhere.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class HeadProportions:
    """Figures that place the head's landmarks. All lengths in mm, heights (y) relative to the pupils."""

    # --- skull ---------------------------------------------------------------------------------------------
    head_breadth: float = 150.0  # euryon-euryon, widest part of the skull above the ears
    head_length: float = 190.0  # glabella-opisthocranion
    vertex_y: float = 120.0  # top of the skull (chin-vertex = vertex_y - chin_y = 230)
    glabella_z: float = 92.0  # most forward point of the forehead between the brows
    hairline_y: float = 74.0  # trichion (11.1), ~55 mm above the brows
    # --- eyes ----------------------------------------------------------------------------------------------
    pupil_distance: float = 63.0  # ES0: interpupillary distance
    eye_radius: float = 12.0  # eyeball radius (24 mm diameter)
    cornea_z: float = 80.0  # z of the front of the eyeball (corneal apex)
    iris_radius: float = 5.9  # visible iris ~ 11.8 mm across
    pupil_radius: float = 1.8  # pupil in ordinary light
    socket_clearance: float = 1.1  # gap between eyeball and the socket skin wrapped behind it
    upper_lid_y: float = 5.0  # upper lid margin above the pupil centre (3.1.y)
    lower_lid_y: float = -6.0  # lower lid margin below the pupil centre (3.3.y); IRISD0 = 11
    inner_canthus_dx: float = 13.6  # medial eye corner, distance from the pupil (fissure ~ 29 mm)
    outer_canthus_dx: float = 15.2  # lateral eye corner
    canthal_tilt: float = 2.0  # lateral corner higher than the medial one
    lid_thickness: float = 2.4  # eyelid thickness over the eyeball
    brow_y: float = 20.0  # eyebrow centre line above the pupils
    # --- nose ----------------------------------------------------------------------------------------------
    nasion_y: float = 9.0  # root of the nose
    nasion_z: float = 85.0
    nose_tip_y: float = -29.0  # pronasale (9.3)
    nose_tip_z: float = 112.0
    subnasale_y: float = -38.0  # 9.15; ENS0 ~ 38
    subnasale_z: float = 94.0
    alar_half_width: float = 17.0  # 9.1/9.2, nose width ~ 34 mm
    # --- mouth ---------------------------------------------------------------------------------------------
    stomion_y: float = -62.0  # mouth slit; MNS0 = subnasale_y - upper lip edge ~ 22
    stomion_z: float = 93.0
    lip_gap: float = 1.5  # distance between the upper and lower lip edges at the middle of the slit
    mouth_half_width: float = 25.0  # outer corners 8.3/8.4: MW0 = 50
    inner_corner_dx: float = 3.0  # inner lip corner (2.4/2.5) this much medial of the outer corner
    upper_vermilion: float = 8.5  # height of the upper red lip at the middle (8.1 above the slit)
    lower_vermilion: float = 9.5  # height of the lower red lip (8.2 below the slit)
    # --- chin, jaw, cheeks ---------------------------------------------------------------------------------
    chin_y: float = -110.0  # menton (2.1)
    pogonion_z: float = 90.0  # chin boss (2.10)
    gonion: tuple[float, float, float] = (
        50.0,
        -86.0,
        8.0,
    )  # jaw corner (2.13), bigonial breadth 100
    cheekbone: tuple[float, float, float] = (46.0, -14.0, 64.0)  # malar eminence (5.3)
    # --- ears ----------------------------------------------------------------------------------------------
    ear_top_y: float = 18.0  # 10.1, level with the brows
    ear_bottom_y: float = -44.0  # 10.5, level with the nose base (ear length 62)
    # --- neck ----------------------------------------------------------------------------------------------
    neck_half_width: float = 56.0
    neck_half_depth: float = 58.0
    neck_centre_z: float = -12.0
    neck_cut_y: float = -190.0  # the skin is open here (the only boundary loop)

    @property
    def eye_centre_l(self) -> tuple[float, float, float]:
        """Centre of the left eyeball (+x)."""
        return (0.5 * self.pupil_distance, 0.0, self.cornea_z - self.eye_radius)

    @property
    def socket_radius(self) -> float:
        return self.eye_radius + self.socket_clearance
