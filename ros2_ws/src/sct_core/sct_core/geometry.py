"""SE(3) helpers shared by the SCT primitives: poses, scene frames, tool axis, tilt geometry.

Every pose is a ``pinocchio.SE3`` expressed in the robot base frame (the "world" of the
template).  Rotations are built only with pinocchio (``pin.exp3`` / ``pin.log3``); the small
float helpers here compute dot products, horizontal directions and angles, never rotation
matrices.

Conventions
-----------
* World +z points up (against gravity); the table is a horizontal plane.
* The *tool* is the controlled frame (the thermos tip for pouring).  Its *up axis* is the
  tool-frame axis that points out of the container opening (``tool.up_axis`` in the template,
  e.g. ``+z``).  "Upright" means that axis equals world +z.
* *Tilting towards a target* rotates the up axis towards the horizontal direction ``h`` from the
  tool to the target, about the horizontal axis ``k = z x h`` through the tool origin.  The
  *tilt towards the target* is the signed angle ``atan2(u . h, u . z)`` of the up axis ``u`` in
  the vertical plane that contains ``h``; the *tilt from vertical* is ``acos(u . z)``.
* A displacement ``dH`` (Eq. 1) is expressed in the frame at the tool origin with world axes
  (pinocchio's LOCAL_WORLD_ALIGNED convention); :func:`displace` applies it (Eq. 2).
"""
import math

import numpy as np
import pinocchio as pin

AXES = {'x': 0, 'y': 1, 'z': 2}
_IDENTITY3 = np.eye(3)


def parse_axis(text):
    """'+z', '-x', 'y' ... -> (index, sign).  Raises ValueError naming the bad value."""
    if not isinstance(text, str) or not text:
        raise ValueError(f'axis must be one of +x, -x, +y, -y, +z, -z, got {text!r}')
    sign = 1.0
    name = text
    if text[0] in '+-':
        sign = -1.0 if text[0] == '-' else 1.0
        name = text[1:]
    if name not in AXES:
        raise ValueError(f'axis must be one of +x, -x, +y, -y, +z, -z, got {text!r}')
    return AXES[name], sign


def pose(position=(0.0, 0.0, 0.0), rotation=None, rpy=None):
    """Build a pin.SE3 from a position and a rotation matrix or roll-pitch-yaw angles."""
    if rotation is None:
        rotation = pin.rpy.rpyToMatrix(*rpy) if rpy is not None else _IDENTITY3
    return pin.SE3(np.asarray(rotation, dtype=float), np.asarray(position, dtype=float))


def displace(H, dH):
    """Apply a displacement given at the tool origin with world axes (Eq. 2).

    Equals ``A * dH * A.inverse() * H`` with ``A = SE3(I, H.translation)``: the tool origin
    moves by ``dH.translation`` (world axes) and the tool rotates by ``dH.rotation`` about its
    own origin (world axes).
    """
    return pin.SE3(dH.rotation @ H.rotation, H.translation + dH.translation)


def up_vector(R, index, sign):
    """The tool's up axis (a column of R, signed) as three floats."""
    c = R[:, index]
    return sign * float(c[0]), sign * float(c[1]), sign * float(c[2])


def tilt_from_vertical(u):
    """Angle between the unit vector u and world +z (rad, in [0, pi])."""
    return math.atan2(math.hypot(u[0], u[1]), u[2])


def rotvec_towards_vertical(u, angle=None):
    """Rotation vector that turns unit vector u towards +z by `angle` (all the way if None).

    The rotation is about the horizontal axis ``u x z``; for u pointing straight down the
    axis is world x (any horizontal axis is a minimal rotation then).
    """
    s = math.hypot(u[0], u[1])
    full = math.atan2(s, u[2])
    if angle is None:
        angle = full
    if s < 1e-12:
        if u[2] > 0.0:
            return None
        return np.array([angle, 0.0, 0.0])
    f = angle / s
    return np.array([u[1] * f, -u[0] * f, 0.0])


def rotvec_between(u, v, fallback_axis):
    """Rotation vector of the minimal rotation taking unit vector u to unit vector v; for
    opposite vectors, half a turn about `fallback_axis` (a unit vector normal to u)."""
    cx = u[1] * v[2] - u[2] * v[1]
    cy = u[2] * v[0] - u[0] * v[2]
    cz = u[0] * v[1] - u[1] * v[0]
    s = math.sqrt(cx * cx + cy * cy + cz * cz)
    angle = math.atan2(s, u[0] * v[0] + u[1] * v[1] + u[2] * v[2])
    if s < 1e-12:
        return np.array(fallback_axis) * angle if angle > 1.0 else np.zeros(3)
    f = angle / s
    return np.array([cx * f, cy * f, cz * f])


def tilt_rotvec(h, angle):
    """Rotation vector tilting world +z by `angle` towards the horizontal unit direction h."""
    return np.array([-h[1] * angle, h[0] * angle, 0.0])


def upright_rotation(R, index, sign):
    """Rotation matrix R' closest to R (minimal rotation) whose up axis is world +z."""
    rv = rotvec_towards_vertical(up_vector(R, index, sign))
    if rv is None:
        return R
    return pin.exp3(rv) @ R


class Scene:
    """Poses of the named scene frames (e.g. 'mug_tip') in the robot base frame.

    Built once per measured robot state; positions are cached as float tuples so the
    primitives read them cheaply.
    """

    __slots__ = ('_poses', '_positions')

    def __init__(self, poses=None):
        self._poses = {}
        self._positions = {}
        for name, H in (poses or {}).items():
            self.set(name, H)

    def set(self, name, H):
        if not isinstance(H, pin.SE3):
            raise ValueError(f'scene frame {name!r} must be a pinocchio.SE3, '
                             f'got {type(H).__name__}')
        self._poses[name] = H
        t = H.translation
        self._positions[name] = (float(t[0]), float(t[1]), float(t[2]))

    def names(self):
        return tuple(self._poses)

    def __contains__(self, name):
        return name in self._poses

    def pose(self, name):
        try:
            return self._poses[name]
        except KeyError:
            raise ValueError(f'scene has no frame {name!r} '
                             f'(frames: {sorted(self._poses)})') from None

    def position(self, name):
        try:
            return self._positions[name]
        except KeyError:
            raise ValueError(f'scene has no frame {name!r} '
                             f'(frames: {sorted(self._poses)})') from None


def horizontal_direction(p, target, u, min_horizontal):
    """Horizontal unit direction from point p towards the point target, as (hx, hy).

    Where the horizontal distance is below `min_horizontal` (the tool is above or below the
    target) the direction is ill-defined; it falls back to the horizontal part of the tool's
    up axis u (the direction the tool already tilts to, so a tilt keeps its direction), and for
    an upright tool to the horizontal direction from the base origin to the target, and
    finally to world +x.
    """
    dx = target[0] - p[0]
    dy = target[1] - p[1]
    n = math.hypot(dx, dy)
    if n >= min_horizontal and n > 0.0:
        return dx / n, dy / n
    n = math.hypot(u[0], u[1])
    if n > 1e-9:
        return u[0] / n, u[1] / n
    n = math.hypot(target[0], target[1])
    if n > 1e-9:
        return target[0] / n, target[1] / n
    return 1.0, 0.0


def tilt_towards(u, h):
    """Signed tilt (rad) of up axis u towards horizontal unit direction h: atan2(u.h, u.z)."""
    return math.atan2(u[0] * h[0] + u[1] * h[1], u[2])


def distance3(a, b):
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


def pose_in_frame(frame, H):
    """H expressed in `frame` (both in the base frame): frame^-1 * H."""
    return frame.actInv(H)


def observation(frame, H):
    """6-D observation: position and rotation vector (log3) of H in `frame`."""
    rel = frame.actInv(H)
    out = np.empty(6)
    out[:3] = rel.translation
    out[3:] = pin.log3(rel.rotation)
    return out


def rpy_in_frame(frame, H):
    """Roll, pitch, yaw (pin.rpy.matrixToRpy) of H's rotation expressed in `frame`."""
    return pin.rpy.matrixToRpy(frame.rotation.T @ H.rotation)


def wrap_angle(a):
    """Wrap an angle to (-pi, pi]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def rotation_angle(Ra, Rb):
    """Angle (rad) of the rotation between two rotation matrices."""
    return float(np.linalg.norm(pin.log3(Ra.T @ Rb)))
