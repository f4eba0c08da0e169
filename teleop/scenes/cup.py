"""A hollow sport-stacking cup built from convex pieces, so that cups really nest.

MuJoCo collides every geom as a convex shape, so a hollow cup cannot be one
mesh. The wall is two rings of thin boxes: a cone from the mouth up (each box
tilted to the cone's half angle) and a short upright band at the closed end,
where the fingers hold it (a squeeze on a tilted wall pushes the cup out of the
grip; on the upright band it does not). A disc closes the top (the cup stands
mouth down, as at the start of a Sport Stacking 3-stack) and a post under it
sets how cups nest: the walls of an upper cup around those of the one below,
`NEST_PITCH_M` higher, its post standing on the lower one's top. Wall on wall,
with friction above tan(half angle), nested cups would stick as a press fit.

The body frame has its origin at the centre of the mouth (the rim, on the
table when the cup stands) and its z axis pointing from the mouth to the top.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

CUP_HEIGHT_M = 0.095  # paper 000's cups; the issue: "about 9.5 cm tall"
CUP_MOUTH_RADIUS_M = 0.035  # issue: "mouth about 7 cm wide" (outer face apothem)
CUP_TOP_RADIUS_M = 0.025  # closed end about 5 cm wide, as sport-stacking cups
CUP_BAND_M = 0.014  # upright band at the closed end: the grip zone
CUP_WALL_M = 0.0025  # wall thickness
CUP_SEGMENTS = 16  # boxes around each ring; fingers along X meet two faces at a corner:
# flush on one face, a held cup creeps down the fingers (MuJoCo's box-box contact points shift)
CUP_DISC_M = 0.003  # thickness of the closed top
CUP_MASS_KG = 0.02  # a plastic sport-stacking cup weighs about 15-25 g
CUP_FRICTION = 0.4  # plastic on plastic and on the table mat
CUP_POST_HALF_M = 0.008  # the post under the top: a square column 16 mm wide
NEST_CLEARANCE_M = 0.0008  # radial gap between nested walls

CONE_HEIGHT_M = CUP_HEIGHT_M - CUP_BAND_M
CUP_HALF_ANGLE_RAD = math.atan((CUP_MOUTH_RADIUS_M - CUP_TOP_RADIUS_M) / CONE_HEIGHT_M)
# The lower cup's band must fit inside the upper cup's cone with the clearance:
# (pitch - band) tan(half angle) = wall / cos(half angle) + clearance.
NEST_PITCH_M = CUP_BAND_M + (CUP_WALL_M / math.cos(CUP_HALF_ANGLE_RAD) + NEST_CLEARANCE_M) / math.tan(
    CUP_HALF_ANGLE_RAD)


def outer_radius(height: float) -> float:
    """Apothem of the outer faces [m] at `height` [m] above the rim."""
    if height >= CONE_HEIGHT_M:
        return CUP_TOP_RADIUS_M
    return CUP_MOUTH_RADIUS_M - height * math.tan(CUP_HALF_ANGLE_RAD)


def _ring(z0: float, z1: float, alpha: float) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """Half sizes and (centre, quat wxyz) of the boxes of a ring of wall from z0 to z1 [m], leaning in by alpha.

    Each box is as wide as the polygon's side at the ring's top: a wider one
    would stick out past the corners there and, the cone being shallow, lift a
    nested cup by many times as much. The price, slits at the lower corners, is
    hidden by wider twins that are drawn but never collide (see `add_cup`).
    """
    height = z1 - z0
    mid_radius = outer_radius((z0 + z1) / 2)
    side = 2 * outer_radius(z1) * math.tan(math.pi / CUP_SEGMENTS)
    half = np.array([CUP_WALL_M / 2, side / 2 - 0.0001, height / math.cos(alpha) / 2])
    frames = []
    for k in range(CUP_SEGMENTS):
        phi = 2 * math.pi * (k + 0.5) / CUP_SEGMENTS  # a corner, not a face, towards +X
        normal = np.array([math.cos(alpha) * math.cos(phi), math.cos(alpha) * math.sin(phi), math.sin(alpha)])
        tangent = np.array([-math.sin(phi), math.cos(phi), 0.0])
        slant = np.cross(normal, tangent)  # up along the face
        face_centre = np.array([mid_radius * math.cos(phi), mid_radius * math.sin(phi), (z0 + z1) / 2])
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.column_stack([normal, tangent, slant]).reshape(-1))
        frames.append((face_centre - normal * CUP_WALL_M / 2, quat))
    return half, frames


def _rings() -> list[tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]]:
    return [_ring(0.0, CONE_HEIGHT_M, CUP_HALF_ANGLE_RAD), _ring(CONE_HEIGHT_M, CUP_HEIGHT_M, 0.0)]


def _volume() -> float:
    walls = sum(CUP_SEGMENTS * 8 * float(np.prod(half)) for half, _ in _rings())
    disc = 4 * 2 * (CUP_TOP_RADIUS_M - CUP_WALL_M) ** 2 * CUP_DISC_M
    post = (2 * CUP_POST_HALF_M) ** 2 * (NEST_PITCH_M - CUP_DISC_M)
    return walls + disc + post


def add_cup(parent: mujoco.MjsBody, name: str, pos: np.ndarray, rgba: tuple[float, float, float, float],
            contype: int = 1, conaffinity: int = 3) -> mujoco.MjsBody:
    """Add a free cup body `name` standing mouth down at `pos` [m].

    Geoms: `name/cone<k>` and `name/band<k>` (walls, geom group 3, not drawn),
    `name/top<k>` and `name/post`, plus unnamed drawn twins of the walls.
    """
    body = parent.add_body(name=name, pos=list(map(float, pos)))
    body.add_freejoint(name=f"{name}/free")
    common = {"rgba": list(rgba), "friction": [CUP_FRICTION, 0.005, 0.0001], "density": CUP_MASS_KG / _volume(),
              "contype": contype, "conaffinity": conaffinity}
    mouth_side = 2 * CUP_MOUTH_RADIUS_M * math.tan(math.pi / CUP_SEGMENTS)
    for label, (half, frames) in zip(("cone", "band"), _rings(), strict=True):
        drawn = half + [-0.00005, (mouth_side if label == "cone" else half[1] * 2 + 0.0004) / 2 - half[1], 0.0]
        for k, (centre, quat) in enumerate(frames):
            pose = {"pos": centre.tolist(), "quat": quat.tolist()}
            body.add_geom(name=f"{name}/{label}{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=half.tolist(), group=3,
                          **pose, **common)
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=drawn.tolist(), rgba=list(rgba), contype=0,
                          conaffinity=0, density=0.0, **pose)
    # The top and the post are boxes too: MuJoCo's box-box collider is exact, while a
    # thin cylinder under a box's edge (a cup put on top of two others) can get a
    # sideways contact normal from the general convex collider and throw the cup off.
    top_half = (CUP_TOP_RADIUS_M - CUP_WALL_M) / math.sqrt(2)  # four squares: a 16-point star inside the band
    for k in range(4):
        yaw = math.pi / 8 * k
        body.add_geom(name=f"{name}/top{k}", type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=[top_half, top_half, CUP_DISC_M / 2], pos=[0.0, 0.0, CUP_HEIGHT_M - CUP_DISC_M / 2],
                      quat=[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)], **common)
    post = NEST_PITCH_M - CUP_DISC_M
    body.add_geom(name=f"{name}/post", type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[CUP_POST_HALF_M, CUP_POST_HALF_M, post / 2],
                  pos=[0.0, 0.0, CUP_HEIGHT_M - CUP_DISC_M - post / 2], **common)
    return body
