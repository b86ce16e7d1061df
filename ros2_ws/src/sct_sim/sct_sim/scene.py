"""The MuJoCo pouring scene: model files, composition and the names the simulation relies on.

The scene is three MJCF files in ``sct_sim/models``:

- ``iiwa14.xml``: the KUKA iiwa 14 arm (also read by pinocchio, see :mod:`sct_sim.robot`);
- ``thermos.xml``: the tool at the flange (gripper stub and thermos with its ``tip`` site);
- ``pouring_scene.xml``: table, mug, balls, floor, lights and cameras; it includes the arm.

MJCF cannot put a body from another file inside an included body, so :func:`build_spec` attaches
the tool to the arm's ``attachment_site`` with the prefix ``thermos_`` (bodies ``thermos_mount``,
``thermos_body``, site ``thermos_tip``).

MuJoCo is imported only by the functions that compile or index the scene: the names, paths and
dimensions here are also used where only pinocchio is installed (the hardware bridge).
"""
from __future__ import annotations

import pathlib
from dataclasses import dataclass

import numpy as np

MODELS_DIR = pathlib.Path(__file__).resolve().parent / 'models'
ROBOT_XML = MODELS_DIR / 'iiwa14.xml'
TOOL_XML = MODELS_DIR / 'thermos.xml'
SCENE_XML = MODELS_DIR / 'pouring_scene.xml'

#: Name prefix given to the tool's elements when it is attached at the flange.
TOOL_PREFIX = 'thermos_'
ARM_JOINTS = tuple(f'joint{i}' for i in range(1, 8))
ARM_ACTUATORS = tuple(f'actuator{i}' for i in range(1, 8))
ARM_BODIES = ('base', 'link1', 'link2', 'link3', 'link4', 'link5', 'link6', 'link7')
TOOL_BODIES = (TOOL_PREFIX + 'mount', TOOL_PREFIX + 'body')
THERMOS_BODY = TOOL_PREFIX + 'body'
FLANGE_SITE = 'attachment_site'
THERMOS_TIP_SITE = TOOL_PREFIX + 'tip'
MUG_BODY = 'mug'
MUG_TIP_SITE = 'mug_tip'
TABLE_BODY = 'table'
FLOOR_GEOM = 'floor'
BALL_BODIES = ('ball1', 'ball2')


@dataclass(frozen=True)
class ContainerShape:
    """Inner volume of a container (a cylinder along its body's z axis), for event detection."""

    inner_radius: float
    """Radius of the bore (m): distance from the axis to the inner face of the wall."""
    bottom: float
    """Height of the inner floor above the body origin (m)."""
    height: float
    """Height of the opening (rim) above the body origin (m)."""


#: Bore of the thermos (thermos.xml): 62 mm, floor at 10 mm, opening at 150 mm.
THERMOS_SHAPE = ContainerShape(inner_radius=0.031, bottom=0.010, height=0.150)
#: Outer radius and length of the thermos (m), tip to bottom.
THERMOS_OUTER_RADIUS = 0.037
THERMOS_LENGTH = 0.150
#: Half-width of the thermos's wall boxes along the ring (m): their outer corners lie
#: hypot(THERMOS_OUTER_RADIUS, THERMOS_WALL_HALF_WIDTH) = 37.66 mm from the axis.
THERMOS_WALL_HALF_WIDTH = 0.007
#: Radius of the centre of the mug's wall boxes, their half thickness and the mug's outer
#: radius (its bottom cylinder) in pouring_scene.xml (m).
MUG_WALL_RADIUS = 0.038
MUG_WALL_HALF_THICKNESS = 0.003
MUG_OUTER_RADIUS = 0.041
#: Bore of the mug (pouring_scene.xml): 70 mm, floor at 10 mm, rim at 95 mm.
MUG_SHAPE = ContainerShape(inner_radius=MUG_WALL_RADIUS - MUG_WALL_HALF_THICKNESS,
                           bottom=0.010, height=0.095)
#: Radius of a ball (m).
BALL_RADIUS = 0.020


def build_spec() -> 'mujoco.MjSpec':
    """The complete pouring scene as an editable MjSpec (arm, tool at the flange, world)."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    tool = mujoco.MjSpec.from_file(str(TOOL_XML))
    spec.site(FLANGE_SITE).attach_body(tool.body('mount'), TOOL_PREFIX, '')
    return spec


def mug_shape(scale: float = 1.0) -> ContainerShape:
    """The bore of the mug widened by `scale` about its axis (scale_mug)."""
    return ContainerShape(inner_radius=MUG_WALL_RADIUS * scale - MUG_WALL_HALF_THICKNESS,
                          bottom=MUG_SHAPE.bottom, height=MUG_SHAPE.height)


def scale_mug(spec: 'mujoco.MjSpec', scale: float) -> None:
    """Widen (scale > 1) or narrow the mug of `spec` about its axis: the ring of wall boxes
    moves out and each box widens along the ring (so the ring stays closed), the bottom
    widens, the handle moves out with the wall; heights and wall thickness stay.  For studies
    of how the mug's width decides pours; 1 leaves the scene as it is."""
    import mujoco

    if scale == 1.0:
        return
    for g in spec.body(MUG_BODY).geoms:
        if g.type == mujoco.mjtGeom.mjGEOM_CYLINDER:        # the bottom
            g.size = [g.size[0] * scale, g.size[1], g.size[2]]
        elif g.frame is not None:                            # a wall box of the ring
            g.pos = [g.pos[0] * scale, g.pos[1], g.pos[2]]
            g.size = [g.size[0], g.size[1] * scale, g.size[2]]
        else:                                                # the handle, on +x
            g.pos = [g.pos[0] + MUG_OUTER_RADIUS * (scale - 1.0), g.pos[1], g.pos[2]]


def build_model() -> 'mujoco.MjModel':
    """Compile the complete pouring scene."""
    return build_spec().compile()


class SceneIndex:
    """Ids and addresses of the scene elements in a compiled model, looked up once by name."""

    def __init__(self, model: 'mujoco.MjModel'):
        import mujoco

        def body(name):
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)

        def site(name):
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)

        for name in ARM_BODIES + TOOL_BODIES + (MUG_BODY, TABLE_BODY) + BALL_BODIES:
            if body(name) < 0:
                raise ValueError(f'scene model has no body {name!r}')
        joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in ARM_JOINTS]
        actuators = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
                     for a in ARM_ACTUATORS]
        if min(joints) < 0 or min(actuators) < 0:
            raise ValueError('scene model lacks an arm joint or actuator '
                             f'(joints {joints}, actuators {actuators})')
        #: qpos / qvel addresses of the 7 arm joints, in chain order.
        self.arm_qpos = np.array([model.jnt_qposadr[j] for j in joints])
        self.arm_qvel = np.array([model.jnt_dofadr[j] for j in joints])
        self.arm_actuators = np.array(actuators)
        self.joint_range = model.jnt_range[joints].copy()
        self.ctrl_range = model.actuator_ctrlrange[actuators].copy()
        self.kp = model.actuator_gainprm[actuators, 0].copy()
        self.kv = -model.actuator_biasprm[actuators, 2].copy()
        self.thermos_tip = site(THERMOS_TIP_SITE)
        self.mug_tip = site(MUG_TIP_SITE)
        self.flange = site(FLANGE_SITE)
        if min(self.thermos_tip, self.mug_tip, self.flange) < 0:
            raise ValueError('scene model lacks the thermos_tip, mug_tip or attachment_site site')
        self.thermos_body = body(THERMOS_BODY)
        self.mug_body = body(MUG_BODY)
        self.link7 = body('link7')
        self.mug_mocap = model.body_mocapid[self.mug_body]
        if self.mug_mocap < 0:
            raise ValueError('the mug body must be a mocap body')
        self.ball_bodies = np.array([body(b) for b in BALL_BODIES])
        ball_joints = [model.body_jntadr[b] for b in self.ball_bodies]
        #: qpos (7 each: position, quaternion) and qvel (6 each) addresses of the balls.
        self.ball_qpos = np.array([model.jnt_qposadr[j] for j in ball_joints])
        self.ball_qvel = np.array([model.jnt_dofadr[j] for j in ball_joints])

        robot_bodies = {body(b) for b in ARM_BODIES + TOOL_BODIES}
        table = body(TABLE_BODY)
        floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
        geom_body = model.geom_bodyid
        collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
        ids = np.arange(model.ngeom)
        #: Collision geoms of the arm and its tool.
        self.robot_geoms = ids[collides & np.isin(geom_body, list(robot_bodies))]
        #: Collision geoms the arm and tool must not touch (table, mug), and the floor.
        self.table_geoms = ids[collides & (geom_body == table)]
        self.mug_geoms = ids[collides & (geom_body == self.mug_body)]
        self.floor_geom = floor
        self.ball_geoms = np.array([ids[geom_body == b][0] for b in self.ball_bodies])
        # Lookup tables from geom id to a role, so a contact list is classified with numpy.
        self.geom_is_robot = np.zeros(model.ngeom, bool)
        self.geom_is_robot[self.robot_geoms] = True
        self.geom_is_obstacle = np.zeros(model.ngeom, bool)
        self.geom_is_obstacle[self.table_geoms] = True
        self.geom_is_obstacle[self.mug_geoms] = True
        self.geom_is_ground = np.zeros(model.ngeom, bool)
        self.geom_is_ground[self.table_geoms] = True
        if floor >= 0:
            self.geom_is_ground[floor] = True
        self.geom_body = geom_body.copy()


def scene_obstacles(model: 'mujoco.MjModel') -> 'SceneObstacles':
    """The table, mug and floor of a compiled pouring scene as the clearance filter describes
    them (:class:`sct_sim.safety_filter.SceneObstacles`): the numbers are read from the model,
    so the filter's scene is the simulated one."""
    import mujoco

    from sct_sim.safety_filter import SceneObstacles

    def geom(name):
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if g < 0:
            raise ValueError(f'scene model has no geom {name!r}')
        return g

    table = geom('table_top')
    table_body = model.geom_bodyid[table]
    centre = model.body_pos[table_body] + model.geom_pos[table]
    half = model.geom_size[table]
    mug_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, MUG_BODY)
    bottom = geom('mug_bottom')
    radius = float(model.geom_size[bottom][0])
    tip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, MUG_TIP_SITE)
    # The handle: the mug's collision geoms lying outside its radius (boxes, axis-aligned).
    handle = [g for g in range(model.ngeom)
              if model.geom_bodyid[g] == mug_body and model.geom_contype[g]
              and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
              and model.geom_pos[g][0] - model.geom_size[g][0] > radius - 0.005
              and abs(model.geom_pos[g][1]) < 1e-9]
    if handle:
        pos, size = model.geom_pos[handle], model.geom_size[handle]
        mug_handle = (float(np.max(pos[:, 0] + size[:, 0])), float(2 * np.max(size[:, 1])),
                      float(np.min(pos[:, 2] - size[:, 2])), float(np.max(pos[:, 2] + size[:, 2])))
    else:
        mug_handle = (0.0, 0.0, 0.0, 0.0)
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    return SceneObstacles(
        table_top=float(centre[2] + half[2]), table_center=(float(centre[0]), float(centre[1])),
        table_size=(float(2 * half[0]), float(2 * half[1])), table_thickness=float(2 * half[2]),
        mug_radius=radius, mug_height=float(model.site_pos[tip][2]), mug_handle=mug_handle,
        floor_height=float(model.geom_pos[floor][2]) if floor >= 0 else -1.0,
        check_floor=floor >= 0)
