"""The library of named SCT primitives templates are built from.

Three kinds, each a registry from the YAML ``type`` name to a class:

* input mapping terms (:data:`INPUT_MAPPINGS`): map some action inputs to a displacement of
  the tool (translation and/or rotation, world axes at the tool origin);
* active constraints (:data:`CONSTRAINTS`): project a tool pose onto a constraint set;
* transition distances (:data:`DISTANCES`): scalar functions of the tool pose and the scene.

Every class declares its YAML arguments in ``ARGS`` (name, kind, default, doc); the loader
converts and validates them before the class is built, so a primitive object holds plain floats
and needs no checks at run time.  Angles are written in degrees in YAML (argument names end in
``_deg``) and held in radians.

Inside a step a pose travels as ``(R, p)``: R a 3x3 numpy rotation matrix, p a sequence of
three floats (the tool origin in the base frame).  Constraints return the very same objects
when they do not act, so "did it act" is an identity test.
"""
import math

import numpy as np
import pinocchio as pin

from .geometry import (AXES, distance3, horizontal_direction, rotvec_between,
                       rotvec_towards_vertical, tilt_from_vertical, tilt_rotvec, tilt_towards,
                       up_vector)

REQUIRED = object()

#: Tolerances under which a constraint counts as satisfied (and does not act).
ANGLE_TOL = 1e-9      # rad
POSITION_TOL = 1e-12  # m


class Arg:
    """One YAML argument of a primitive: name, kind, default (REQUIRED if none), doc."""

    __slots__ = ('name', 'kind', 'default', 'doc', 'lo', 'hi')

    def __init__(self, name, kind, default=REQUIRED, doc='', lo=None, hi=None):
        self.name = name
        self.kind = kind
        self.default = default
        self.doc = doc
        self.lo = lo
        self.hi = hi


class Primitive:
    """Base of all primitives: ``TYPE`` (the YAML name), ``ARGS`` and a one-line ``DOC``."""

    TYPE = ''
    ARGS = ()
    DOC = ''
    #: Scene frames the primitive reads (filled by subclasses from their arguments).
    frames = ()

    def __init__(self, name, args, ctx):
        self.name = name
        for key, value in args.items():
            setattr(self, key, value)
        self._up = ctx.up
        self._tool_length = ctx.tool_length
        self._tool_radius = ctx.tool_radius

    def describe(self):
        return f'{self.TYPE}({self.name})'


# --------------------------------------------------------------------------- input mappings

class MappingTerm(Primitive):
    """Part of an Input Mapping: returns (translation or None, rotation vector or None)."""

    inputs = ()

    def contribute(self, a, R, p, scene):
        raise NotImplementedError


class Translation(MappingTerm):
    TYPE = 'translation'
    DOC = ('inputs -> translation of the tool origin along chosen world axes, gain m per step '
           'per unit input, the translation norm limited to max_step (m per step)')
    ARGS = (
        Arg('inputs', 'inputs', doc='action indices, one per axis'),
        Arg('axes', 'axes', doc='world axes (x, y, z), one per input'),
        Arg('gain', 'gain', doc='m per step at input 1 (one number or one per axis)'),
        Arg('max_step', 'positive', None, 'largest translation per step (m); none if omitted'),
    )

    def __init__(self, name, args, ctx):
        super().__init__(name, args, ctx)
        if len(self.axes) != len(self.inputs):
            ctx.error('axes', f'one axis per input ({len(self.inputs)})', ctx.raw('axes'))
        self._terms = tuple(zip(self.inputs, (AXES[a] for a in self.axes),
                                ctx.per_axis('gain', self.gain, len(self.inputs))))

    def contribute(self, a, R, p, scene):
        d = [0.0, 0.0, 0.0]
        for i, axis, gain in self._terms:
            d[axis] += gain * a[i]
        if self.max_step is not None:
            n = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            if n > self.max_step:
                f = self.max_step / n
                d[0] *= f
                d[1] *= f
                d[2] *= f
        return d, None


class TiltRate(MappingTerm):
    TYPE = 'tilt_rate'
    DOC = ('[a_i a_j 0] -> tilt rate by scalar projection on the horizontal direction from the '
           'tool to the target: rate = gain * ([a_i a_j 0] . h), rotating the up axis towards '
           '(rate > 0) or away from the target')
    ARGS = (
        Arg('inputs', 'inputs', doc='two action indices, read as world x and y'),
        Arg('target', 'frame', doc='scene frame to tilt towards'),
        Arg('gain_deg', 'angle_deg', doc='tilt per step (deg) for a unit projection', lo=0.0),
        Arg('max_rate_deg', 'angle_deg', None, 'largest tilt change per step (deg)', lo=0.0),
        Arg('min_horizontal', 'nonnegative', 0.01,
            'below this horizontal distance (m) the direction falls back to the tool\'s tilt'),
        Arg('band_from_deg', 'angle_deg', None,
            'from this tilt towards the target on (deg, the measured pose) the input range '
            'maps onto the band [band_min_deg, band_max_deg]: the tilt goes on forward',
            lo=0.0, hi=180.0),
        Arg('band_min_deg', 'angle_deg', None, 'slowest forward tilt per step in the band (deg)',
            lo=0.0),
        Arg('band_max_deg', 'angle_deg', None, 'fastest forward tilt per step in the band (deg)',
            lo=0.0),
    )

    def __init__(self, name, args, ctx):
        super().__init__(name, args, ctx)
        if len(self.inputs) != 2:
            ctx.error('inputs', 'exactly two input indices', ctx.raw('inputs'))
        if self.gain_rad <= 0.0:
            ctx.error('gain_deg', 'an angle > 0', ctx.raw('gain_deg'))
        band = (self.band_from_rad, self.band_min_rad, self.band_max_rad)
        if any(b is not None for b in band) and any(b is None for b in band):
            ctx.error('band_from_deg', 'band_from_deg, band_min_deg and band_max_deg together',
                      ctx.raw('band_from_deg'))
        if self.band_min_rad is not None and self.band_max_rad is not None \
                and not 0.0 < self.band_min_rad <= self.band_max_rad:
            ctx.error('band_min_deg', f'an angle > 0 and <= band_max_deg '
                      f'({math.degrees(self.band_max_rad)})', ctx.raw('band_min_deg'))
        self.frames = (self.target,)

    def contribute(self, a, R, p, scene):
        tgt = scene.position(self.target)
        u = up_vector(R, *self._up)
        h = horizontal_direction(p, tgt, u, self.min_horizontal)
        rate = self.gain_rad * (a[self.inputs[0]] * h[0] + a[self.inputs[1]] * h[1])
        m = self.max_rate_rad
        if m is not None:
            rate = m if rate > m else (-m if rate < -m else rate)
        if self.band_from_rad is not None and tilt_towards(u, h) >= self.band_from_rad:
            # Where the contents can leave, the pour goes on within the band: the input's range
            # (the rate's, [-gain, gain] or [-max, max]) maps linearly onto it.
            top = self.gain_rad if m is None else min(m, self.gain_rad)
            s = max(-1.0, min(1.0, rate / top))
            rate = self.band_min_rad + (self.band_max_rad - self.band_min_rad) * 0.5 * (s + 1.0)
        if rate == 0.0:
            return None, None
        return None, tilt_rotvec(h, rate)


class Twist(MappingTerm):
    TYPE = 'twist'
    DOC = ('six inputs -> tool velocity for one step: linear (world axes, m per step) and '
           'angular (rotation vector, world axes, about the pivot: the tool origin unless '
           'given)')
    ARGS = (
        Arg('inputs', 'inputs', doc='six action indices: vx, vy, vz, wx, wy, wz'),
        Arg('linear_gain', 'gain', doc='m per step at input 1 (one number or three)'),
        Arg('angular_gain_deg', 'gain', doc='deg per step at input 1 (one number or three)'),
        Arg('max_linear', 'positive', None, 'largest translation per step (m)'),
        Arg('max_angular_deg', 'angle_deg', None, 'largest rotation per step (deg)', lo=0.0),
        Arg('pivot', 'vector3', (0.0, 0.0, 0.0),
            'point in the tool frame (m) that the angular velocity turns about and the linear '
            'one moves, e.g. the end effector holding the tool; the tool origin by default'),
    )

    def __init__(self, name, args, ctx):
        super().__init__(name, args, ctx)
        self._pivot = np.array(self.pivot, dtype=float) if any(self.pivot) else None
        if len(self.inputs) != 6:
            ctx.error('inputs', 'exactly six input indices', ctx.raw('inputs'))
        self._lin = ctx.per_axis('linear_gain', self.linear_gain, 3)
        self._ang = tuple(math.radians(g) for g in
                          ctx.per_axis('angular_gain_deg', self.angular_gain_deg, 3))

    def contribute(self, a, R, p, scene):
        i = self.inputs
        d = [self._lin[0] * a[i[0]], self._lin[1] * a[i[1]], self._lin[2] * a[i[2]]]
        w = [self._ang[0] * a[i[3]], self._ang[1] * a[i[4]], self._ang[2] * a[i[5]]]
        if self.max_linear is not None:
            n = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            if n > self.max_linear:
                d = [c * self.max_linear / n for c in d]
        n = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
        if self.max_angular_rad is not None and n > self.max_angular_rad:
            w = [c * self.max_angular_rad / n for c in w]
        if n == 0.0:
            return d, None
        w = np.array(w)
        if self._pivot is not None:
            # Turning by Q about the pivot c = p + R pivot moves the tool origin by (I - Q) R pivot.
            r = R @ self._pivot
            t = r - pin.exp3(w) @ r
            d = [d[0] + t[0], d[1] + t[1], d[2] + t[2]]
        return d, w


# --------------------------------------------------------------------------- constraints

class ConstraintPrimitive(Primitive):
    """A projection (R, p) -> (R', p').

    `changes` / `depends` are subsets of {'xy', 'z', 'orientation'} (what the projection
    moves / reads), used to check the order of a state's constraints.  A *lift* moves only z
    upwards, to ``required_z(R, p, scene)``: the lowest tool height the constraint allows at
    that xy and orientation; a state solves its lifts jointly with earlier orientation
    constraints that read z (sct_core.template.SctState).
    """

    changes = frozenset()
    depends = frozenset()
    lift = False

    def required_z(self, R, p, scene):
        raise NotImplementedError

    def project(self, R, p, scene):
        raise NotImplementedError

    def violation(self, R, p, scene):
        """How far (m or rad) the pose is outside the constraint set; 0 when inside."""
        raise NotImplementedError


_XY = frozenset({'xy'})
_Z = frozenset({'z'})
_POS = frozenset({'xy', 'z'})
_ORI = frozenset({'orientation'})
_Z_ORI = frozenset({'z', 'orientation'})
_XY_ORI = frozenset({'xy', 'orientation'})
_ALL = frozenset({'xy', 'z', 'orientation'})
NO_REQUIREMENT = -math.inf


def _tool_drop(u, length, radius):
    """How far the lowest point of the tool cylinder lies below its tip (m).

    The tool is a cylinder of `length` from the tip along -u (u the up axis) and `radius`:
    its lowest point is ``radius * |u_h| + length * max(u_z, 0)`` below the tip.
    """
    return radius * math.hypot(u[0], u[1]) + length * max(u[2], 0.0)


class KeepUpright(ConstraintPrimitive):
    TYPE = 'keep_upright'
    DOC = 'the tool up axis is world +z (minimal rotation; the heading about z is kept)'
    ARGS = ()
    changes = _ORI
    depends = _ORI

    def project(self, R, p, scene):
        u = up_vector(R, *self._up)
        if tilt_from_vertical(u) <= ANGLE_TOL:
            return R, p
        return pin.exp3(rotvec_towards_vertical(u)) @ R, p

    def violation(self, R, p, scene):
        return tilt_from_vertical(up_vector(R, *self._up))


def _ramp(d, start, end, top):
    """0 at d >= start, `top` at d <= end, linear in between."""
    if d >= start:
        return 0.0
    if d <= end:
        return top
    return top * (start - d) / (start - end)


class TiltTowards(ConstraintPrimitive):
    TYPE = 'tilt_towards'
    DOC = ('the tool tilts towards the target by an angle that is a function of the distance '
           'from the tool origin to the target: 0 at start_distance and beyond, max_tilt_deg at '
           'end_distance and closer, linear in between; the orientation is fully set (upright '
           'then tilted, heading about z kept)')
    ARGS = (
        Arg('target', 'frame', doc='scene frame to tilt towards'),
        Arg('start_distance', 'positive', doc='distance (m) where tilting starts (tilt 0)'),
        Arg('end_distance', 'nonnegative', doc='distance (m) where the tilt reaches its maximum'),
        Arg('max_tilt_deg', 'angle_deg', doc='tilt (deg) at end_distance', lo=0.0, hi=180.0),
        Arg('min_horizontal', 'nonnegative', 0.01,
            'below this horizontal distance (m) the direction falls back to the tool\'s tilt'),
    )
    changes = _ORI
    depends = _ALL

    def __init__(self, name, args, ctx):
        super().__init__(name, args, ctx)
        if not self.start_distance > self.end_distance:
            ctx.error('start_distance', f'a distance > end_distance ({self.end_distance})',
                      ctx.raw('start_distance'))
        self.frames = (self.target,)

    def tilt_at(self, d):
        return _ramp(d, self.start_distance, self.end_distance, self.max_tilt_rad)

    def _desired(self, R, p, scene):
        tgt = scene.position(self.target)
        u = up_vector(R, *self._up)
        h = horizontal_direction(p, tgt, u, self.min_horizontal)
        theta = self.tilt_at(distance3(p, tgt))
        s = math.sin(theta)
        return u, h, theta, (h[0] * s, h[1] * s, math.cos(theta))

    def project(self, R, p, scene):
        u, h, theta, want = self._desired(R, p, scene)
        if _angle(u, want) <= ANGLE_TOL:
            return R, p
        rv = rotvec_towards_vertical(u)
        if rv is not None:
            R = pin.exp3(rv) @ R
        if theta != 0.0:
            R = pin.exp3(tilt_rotvec(h, theta)) @ R
        return R, p

    def violation(self, R, p, scene):
        u, _, _, want = self._desired(R, p, scene)
        return _angle(u, want)


def _angle(u, v):
    """Angle between two unit vectors (robust near 0 and pi)."""
    cx = u[1] * v[2] - u[2] * v[1]
    cy = u[2] * v[0] - u[0] * v[2]
    cz = u[0] * v[1] - u[1] * v[0]
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz),
                      u[0] * v[0] + u[1] * v[1] + u[2] * v[2])


class TiltBound(ConstraintPrimitive):
    TYPE = 'tilt_bound'
    DOC = ('bound on the tilt: the angle of the up axis from vertical is at most max_deg; if '
           'min_deg is given the signed tilt towards the target is at least min_deg (no tilting '
           'away from it)')
    ARGS = (
        Arg('target', 'frame', doc='scene frame the signed tilt is measured towards'),
        Arg('max_deg', 'angle_deg', doc='largest tilt from vertical (deg)', lo=0.0, hi=180.0),
        Arg('min_deg', 'angle_deg', None, 'smallest signed tilt towards the target (deg)',
            lo=-180.0, hi=180.0),
        Arg('min_horizontal', 'nonnegative', 0.01,
            'below this horizontal distance (m) the direction falls back to the tool\'s tilt'),
    )
    changes = _ORI
    depends = _XY_ORI   # the direction to the target uses xy only

    def __init__(self, name, args, ctx):
        super().__init__(name, args, ctx)
        if self.min_rad is not None and self.min_rad > self.max_rad:
            ctx.error('min_deg', f'an angle <= max_deg ({math.degrees(self.max_rad)})',
                      ctx.raw('min_deg'))
        self.frames = (self.target,)

    def project(self, R, p, scene):
        u = up_vector(R, *self._up)
        h = None
        if self.min_rad is not None:
            h = horizontal_direction(p, scene.position(self.target), u, self.min_horizontal)
            a = tilt_towards(u, h)
            if a < self.min_rad - ANGLE_TOL:           # tilted away: rotate about z x h
                R = pin.exp3(tilt_rotvec(h, self.min_rad - a)) @ R
                u = up_vector(R, *self._up)
        tf = tilt_from_vertical(u)
        if tf > self.max_rad + ANGLE_TOL:              # too far: back towards vertical
            if h is not None and math.hypot(u[0], u[1]) < 1e-9:
                # straight down: any axis is minimal; go back on the target's side
                rv = tilt_rotvec(h, self.max_rad - tf)
            else:
                rv = rotvec_towards_vertical(u, tf - self.max_rad)
            R = pin.exp3(rv) @ R
            u = up_vector(R, *self._up)
        if h is not None and tilt_towards(u, h) < self.min_rad - ANGLE_TOL:
            # A sideways component made the two bounds interact: go to the tilt
            # min(max(min, -max), max) towards the target, without sideways component.
            m = min(max(self.min_rad, -self.max_rad), self.max_rad)
            want = (h[0] * math.sin(m), h[1] * math.sin(m), math.cos(m))
            R = pin.exp3(rotvec_between(u, want, (-h[1], h[0], 0.0))) @ R
        return R, p

    def violation(self, R, p, scene):
        u = up_vector(R, *self._up)
        v = max(0.0, tilt_from_vertical(u) - self.max_rad)
        if self.min_rad is not None:
            h = horizontal_direction(p, scene.position(self.target), u, self.min_horizontal)
            v += max(0.0, self.min_rad - tilt_towards(u, h))
        return v


_BODY_DOC = ("'tip': the tool origin; 'tool': the whole tool cylinder of the template's "
             "tool.length and tool.radius")


class MinHeight(ConstraintPrimitive):
    TYPE = 'min_height'
    DOC = ('the tip (or the whole tool) stays at least `clearance` above a horizontal plane at '
           'z = height (base frame), or at z = (frame origin z + offset) when `frame` is given; '
           'a pose below is lifted (z only)')
    ARGS = (
        Arg('height', 'number', None, 'plane height (m) in the base frame'),
        Arg('frame', 'frame', None, 'scene frame whose origin height (+ offset) is the plane'),
        Arg('offset', 'number', 0.0, 'added to the frame height (m)'),
        Arg('clearance', 'nonnegative', 0.0, 'distance (m) kept above the plane'),
        Arg('body', 'body', 'tip', _BODY_DOC),
    )
    changes = _Z
    lift = True

    def __init__(self, name, args, ctx):
        super().__init__(name, args, ctx)
        if (self.height is None) == (self.frame is None):
            ctx.error('height', 'exactly one of `height` or `frame`',
                      {'height': self.height, 'frame': self.frame})
        self.frames = (self.frame,) if self.frame else ()
        self.depends = _Z_ORI if self.body == 'tool' else _Z

    def floor(self, scene):
        base = self.height if self.frame is None else scene.position(self.frame)[2] + self.offset
        return base + self.clearance

    def required_z(self, R, p, scene):
        z = self.floor(scene)
        if self.body == 'tool':
            z += _tool_drop(up_vector(R, *self._up), self._tool_length, self._tool_radius)
        return z

    def project(self, R, p, scene):
        z = self.required_z(R, p, scene)
        if p[2] >= z - POSITION_TOL:
            return R, p
        return R, (p[0], p[1], z)

    def violation(self, R, p, scene):
        return max(0.0, self.required_z(R, p, scene) - p[2])


class MaxHeight(ConstraintPrimitive):
    TYPE = 'max_height'
    DOC = ('the tip stays at most at z = (frame origin z + offset): a pose above that ceiling is '
           'lowered (z only).  Lifts listed after it win where they need more height, so the '
           'ceiling never pushes the tool into what they keep it out of')
    ARGS = (
        Arg('frame', 'frame', doc='scene frame whose origin height (+ offset) is the ceiling'),
        Arg('offset', 'number', 0.0, 'added to the frame height (m)'),
    )
    changes = _Z
    depends = _Z

    def __init__(self, name, args, ctx):
        super().__init__(name, args, ctx)
        self.frames = (self.frame,)

    def ceiling(self, scene):
        return scene.position(self.frame)[2] + self.offset

    def project(self, R, p, scene):
        z = self.ceiling(scene)
        if p[2] <= z + POSITION_TOL:
            return R, p
        return R, (p[0], p[1], z)

    def violation(self, R, p, scene):
        return max(0.0, p[2] - self.ceiling(scene))


class RadialBand(ConstraintPrimitive):
    TYPE = 'radial_band'
    DOC = ('the tip\'s horizontal distance from the vertical axis through a scene frame\'s '
           'origin stays within [min_radius, max_radius]: a tip outside is moved radially onto '
           'the band (xy only; the direction from the axis, and so the direction to the '
           'frame, is kept)')
    ARGS = (
        Arg('frame', 'frame', doc='scene frame whose vertical axis the band is around'),
        Arg('min_radius', 'nonnegative', 0.0, 'smallest horizontal distance from the axis (m)'),
        Arg('max_radius', 'positive', doc='largest horizontal distance from the axis (m)'),
    )
    changes = _XY
    depends = _XY

    def __init__(self, name, args, ctx):
        super().__init__(name, args, ctx)
        if not self.max_radius >= self.min_radius:
            ctx.error('max_radius', f'a distance >= min_radius ({self.min_radius})',
                      ctx.raw('max_radius'))
        self.frames = (self.frame,)

    def project(self, R, p, scene):
        c = scene.position(self.frame)
        dx, dy = p[0] - c[0], p[1] - c[1]
        rho = math.hypot(dx, dy)
        if self.min_radius - POSITION_TOL <= rho <= self.max_radius + POSITION_TOL:
            return R, p
        target = min(max(rho, self.min_radius), self.max_radius)
        if rho < 1e-12:           # on the axis: out against the tool's own tilt, else +x
            u = up_vector(R, *self._up)
            n = math.hypot(u[0], u[1])
            dx, dy, rho = (-u[0] / n, -u[1] / n, 1.0) if n > 1e-9 else (1.0, 0.0, 1.0)
        f = target / rho
        return R, (c[0] + dx * f, c[1] + dy * f, p[2])

    def violation(self, R, p, scene):
        c = scene.position(self.frame)
        rho = math.hypot(p[0] - c[0], p[1] - c[1])
        return max(0.0, self.min_radius - rho, rho - self.max_radius)


class AboveObject(ConstraintPrimitive):
    TYPE = 'above_object'
    DOC = ('keep out of a vertical cylinder around a scene frame: within `radius` of its axis '
           'the tip (or the whole tool) is at least `clearance` above the frame origin.  For '
           'the tip a pose inside is moved to the nearest point outside (lifted, or pushed out '
           'radially); for the tool it is lifted')
    ARGS = (
        Arg('frame', 'frame', doc='scene frame at the top centre of the object (e.g. mug_tip)'),
        Arg('radius', 'positive', doc='radius (m) of the kept-out cylinder'),
        Arg('clearance', 'nonnegative', 0.0, 'height (m) kept above the frame origin'),
        Arg('body', 'body', 'tip', _BODY_DOC),
        Arg('lift_only', 'flag', False, 'for the tip: always lift it out (never push it out '
            'sideways), e.g. where another constraint holds its horizontal position'),
    )

    def __init__(self, name, args, ctx):
        super().__init__(name, args, ctx)
        self.frames = (self.frame,)
        if self.body == 'tool':
            self.changes, self.depends, self.lift = _Z, _ALL, True
        elif self.lift_only:
            self.changes, self.depends, self.lift = _Z, _POS, True
        else:
            self.changes, self.depends, self.lift = _POS, _POS, False

    # -- tip: nearest point outside the cylinder

    def _inside(self, p, scene):
        c = scene.position(self.frame)
        lift = c[2] + self.clearance - p[2]
        if lift <= POSITION_TOL:
            return None
        dx = p[0] - c[0]
        dy = p[1] - c[1]
        rho = math.hypot(dx, dy)
        push = self.radius - rho
        if push <= POSITION_TOL:
            return None
        return c, lift, push, dx, dy, rho

    # -- tool: the lowest tool height over the cylinder

    def required_z(self, R, p, scene):
        """Lowest tip height at which the tip (body: tip) or no point of the tool cylinder
        (body: tool) is inside.

        A point of the tool lies on a disc of radius r around q(s) = tip - s u (s in
        [0, L]) with normal u: it is at most r|u_h| below q(s) and at most r closer to the
        axis.  So it suffices that q(s) is at least `clearance + r|u_h|` above the frame
        origin for every s whose q(s) is within radius + r of the axis: an interval of s,
        on which the height of q(s) is linear, so its ends decide.
        """
        c = scene.position(self.frame)
        if self.body != 'tool':
            inside = math.hypot(p[0] - c[0], p[1] - c[1]) < self.radius - POSITION_TOL
            return c[2] + self.clearance if inside else NO_REQUIREMENT
        u = up_vector(R, *self._up)
        r, length = self._tool_radius, self._tool_length
        big = self.radius + r
        ax = p[0] - c[0]
        ay = p[1] - c[1]
        bx, by = u[0], u[1]          # q_xy(s) - c = a - s b
        bb = bx * bx + by * by
        aa = ax * ax + ay * ay
        if bb < 1e-18:
            if aa >= big * big:
                return NO_REQUIREMENT
            s_lo, s_hi = 0.0, length
        else:
            ab = ax * bx + ay * by
            disc = ab * ab - bb * (aa - big * big)
            if disc <= 0.0:
                return NO_REQUIREMENT
            root = math.sqrt(disc)
            s_lo = max(0.0, (ab - root) / bb)
            s_hi = min(length, (ab + root) / bb)
            if s_lo > s_hi:
                return NO_REQUIREMENT
        # q_z(s) = tip_z - s u_z >= top  <=>  tip_z >= top + s u_z
        top = c[2] + self.clearance + r * math.sqrt(bb)
        return top + max(s_lo * u[2], s_hi * u[2])

    def project(self, R, p, scene):
        if self.lift:
            z = self.required_z(R, p, scene)
            if p[2] >= z - POSITION_TOL:
                return R, p
            return R, (p[0], p[1], z)
        inside = self._inside(p, scene)
        if inside is None:
            return R, p
        c, lift, push, dx, dy, rho = inside
        if push < lift and rho > 1e-9:
            f = self.radius / rho
            return R, (c[0] + dx * f, c[1] + dy * f, p[2])
        return R, (p[0], p[1], c[2] + self.clearance)

    def violation(self, R, p, scene):
        if self.lift:
            return max(0.0, self.required_z(R, p, scene) - p[2])
        inside = self._inside(p, scene)
        return 0.0 if inside is None else min(inside[1], inside[2])


class WorkspaceBox(ConstraintPrimitive):
    TYPE = 'workspace_box'
    DOC = 'the tool origin stays inside an axis-aligned box of the base frame'
    ARGS = (
        Arg('min', 'vector3', doc='lower corner [x, y, z] (m)'),
        Arg('max', 'vector3', doc='upper corner [x, y, z] (m)'),
    )
    changes = _POS
    depends = _POS

    def __init__(self, name, args, ctx):
        super().__init__(name, args, ctx)
        if not all(lo < hi for lo, hi in zip(self.min, self.max)):
            ctx.error('max', f'each coordinate > min {list(self.min)}', ctx.raw('max'))

    def project(self, R, p, scene):
        lo, hi = self.min, self.max
        if (lo[0] <= p[0] <= hi[0] and lo[1] <= p[1] <= hi[1] and lo[2] <= p[2] <= hi[2]):
            return R, p
        return R, tuple(min(max(p[i], lo[i]), hi[i]) for i in range(3))

    def violation(self, R, p, scene):
        return max(max(0.0, self.min[i] - p[i], p[i] - self.max[i]) for i in range(3))


# --------------------------------------------------------------------------- distances

class DistancePrimitive(Primitive):
    """A transition distance d = f_q(s) (Eq. 4) of the tool pose and the scene."""

    unit = ''

    def value(self, R, p, scene):
        raise NotImplementedError


class FrameDistance(DistancePrimitive):
    TYPE = 'frame_distance'
    DOC = ('Euclidean distance (m) between the tool origin and a scene frame origin, or a '
           'point given by `offset` in that frame')
    ARGS = (Arg('target', 'frame', doc='scene frame (e.g. mug_tip)'),
            Arg('offset', 'vector3', (0.0, 0.0, 0.0), 'point [x, y, z] in the target frame (m)'))
    unit = 'm'

    def __init__(self, name, args, ctx):
        super().__init__(name, args, ctx)
        self.frames = (self.target,)
        self._offset = np.array(self.offset) if any(self.offset) else None

    def value(self, R, p, scene):
        if self._offset is None:
            return distance3(p, scene.position(self.target))
        return distance3(p, scene.pose(self.target).act(self._offset).tolist())


class RingDistance(DistancePrimitive):
    TYPE = 'ring_distance'
    DOC = ('distance (m) from the tool origin to a horizontal circle of `radius` around the '
           'vertical axis through a scene frame\'s origin, `height` above it: a region that '
           'is the same from every side of the frame')
    ARGS = (Arg('target', 'frame', doc='scene frame (e.g. mug_tip)'),
            Arg('radius', 'nonnegative', doc='radius of the circle (m)'),
            Arg('height', 'number', 0.0, 'height of the circle above the frame origin (m)'))
    unit = 'm'

    def __init__(self, name, args, ctx):
        super().__init__(name, args, ctx)
        self.frames = (self.target,)

    def value(self, R, p, scene):
        c = scene.position(self.target)
        rho = math.hypot(p[0] - c[0], p[1] - c[1])
        return math.hypot(rho - self.radius, p[2] - c[2] - self.height)


class TiltAngle(DistancePrimitive):
    TYPE = 'tilt_angle'
    DOC = ('signed tilt (rad) of the tool up axis towards a target (the paper\'s d = alpha); '
           'with goal_deg, the remaining tilt goal - alpha, which decreases as the tool tilts '
           'towards the target')
    ARGS = (
        Arg('target', 'frame', doc='scene frame the tilt is measured towards'),
        Arg('goal_deg', 'angle_deg', None, 'if given, d = goal - alpha', lo=-180.0, hi=180.0),
        Arg('min_horizontal', 'nonnegative', 0.01,
            'below this horizontal distance (m) the direction falls back to the tool\'s tilt'),
    )
    unit = 'rad'

    def __init__(self, name, args, ctx):
        super().__init__(name, args, ctx)
        self.frames = (self.target,)

    def value(self, R, p, scene):
        u = up_vector(R, *self._up)
        h = horizontal_direction(p, scene.position(self.target), u, self.min_horizontal)
        a = tilt_towards(u, h)
        return a if self.goal_rad is None else self.goal_rad - a


def _registry(*classes):
    return {c.TYPE: c for c in classes}


INPUT_MAPPINGS = _registry(Translation, TiltRate, Twist)
CONSTRAINTS = _registry(KeepUpright, TiltTowards, TiltBound, MinHeight, MaxHeight, RadialBand,
                        AboveObject, WorkspaceBox)
DISTANCES = _registry(FrameDistance, RingDistance, TiltAngle)
