"""The G1 as the policy simulator uses it: ``g1_mjlab`` plus floor, PD actuators and sensors.

Built through ``mujoco.MjSpec`` from the gains table in ``assets/sim/g1.toml`` so that the
actuation lives in one place with the physics settings it was tuned with.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from runlab.config import ConfigError
from runlab.robot import G1, load_g1, resolve_model_path
from runlab.sim.actuators import JointActuation, joint_actuation
from runlab.sim.config import SimConfig

FLOOR = "floor"
_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}
_SOLVERS = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}


@dataclass(frozen=True)
class SimModel:
    """The compiled model and the index maps the environment needs."""

    model: mujoco.MjModel
    g1: G1
    actuation: JointActuation
    qpos_adr: np.ndarray  # (29,) qpos address of each joint, MJCF order
    dof_adr: np.ndarray  # (29,) qvel address
    foot_body_ids: np.ndarray  # (2,)
    foot_contact_adr: np.ndarray  # (2,) sensordata address of [found, fx, fy, fz]
    foot_vel_adr: np.ndarray  # (2,) sensordata address of the sole-site linear velocity (world)
    floor_geom: int
    foot_geoms: np.ndarray  # collision geoms of the feet (their friction is randomised)
    nominal_mass: float
    base_body: int  # the body of the free joint (the pelvis): where the training assist pushes
    friction_actuators: np.ndarray  # actuator ids of the motor-friction dampers (frictionloss: [])

    @property
    def num_joints(self) -> int:
        """The PD-actuated joints (actuators 0..28); the policy's targets have this width."""
        return len(self.qpos_adr)


def _choice(table: dict, key: str, value: str):
    if value not in table:
        raise ConfigError(f"sim physics {key} {value!r} is not one of {sorted(table)}")
    return table[value]


def build_spec(cfg: SimConfig) -> tuple[mujoco.MjSpec, JointActuation]:
    sim = cfg.sim
    g1 = load_g1()
    spec = mujoco.MjSpec.from_file(str(resolve_model_path(sim["model"])))
    phys = sim["physics"]
    spec.option.timestep = float(phys["timestep"])
    spec.option.integrator = _choice(_INTEGRATORS, "integrator", phys["integrator"])
    spec.option.solver = _choice(_SOLVERS, "solver", phys["solver"])
    spec.option.cone = _choice(_CONES, "cone", phys["cone"])
    spec.option.iterations = int(phys["iterations"])
    spec.option.ls_iterations = int(phys["ls_iterations"])
    if sim.get("strip_visual_meshes", True):
        for geom in list(spec.geoms):
            if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
                spec.delete(geom)
        for mesh in list(spec.meshes):
            spec.delete(mesh)
    if not phys.get("self_collision", True):
        for geom in spec.geoms:
            if geom.contype or geom.conaffinity:  # collides with the floor, never with itself
                geom.contype, geom.conaffinity = 0, 1
    _apply_contact_model(spec, sim["feet"]["bodies"], sim.get("contacts", {}))
    spec.worldbody.add_geom(
        name=FLOOR,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0, 0, 0.05],
        friction=phys["floor_friction"],
    )
    act = joint_actuation(g1.joint_names, sim["actuation"])
    joints = {j.name: j for j in spec.joints}
    for i, name in enumerate(g1.joint_names):
        joint = joints[name]
        joint.armature = float(act.armature[i])
        actuator = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_position(kp=float(act.kp[i]), kv=float(act.kd[i]))
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = [-float(act.effort[i]), float(act.effort[i])]
    _add_motor_friction(spec, [joints[n] for n in g1.joint_names], sim["actuation"])
    for side, body in zip(("left", "right"), sim["feet"]["bodies"], strict=True):
        sensor = spec.add_sensor(
            name=f"{side}_foot_contact",
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            objname=body,
            reftype=mujoco.mjtObj.mjOBJ_GEOM,
            refname=FLOOR,
        )
        sensor.intprm[0] = 3  # data: found (1) | force (2)
        sensor.intprm[1] = 3  # reduce: net force over all contacts of the foot (world frame)
        sensor.intprm[2] = 1  # one result
    for side, site in zip(("left", "right"), sim["feet"]["sites"], strict=True):
        spec.add_sensor(
            name=f"{side}_foot_vel",
            type=mujoco.mjtSensor.mjSENS_FRAMELINVEL,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=site,
        )
    return spec, act


MOTOR_FRICTION_MODELS = ("damper", "frictionloss")
FRICTION_SUFFIX = "_friction"  # name of a joint's motor-friction damper: the joint's + this


def _add_motor_friction(spec: mujoco.MjSpec, joints: list, actuation: dict) -> None:
    """Motor friction on every joint, after the 29 PD actuators (their ids stay 0..28).

    A damper is an actuator with no gain and a velocity bias, force-limited to the friction: the
    joint feels -F·qvel/v_slip up to ±F, computed with the other actuators and integrated
    implicitly, where dof frictionloss would add a constraint row per dof to every solve."""
    friction = float(actuation["motor_friction"])
    kind = actuation.get("motor_friction_model", "frictionloss")
    if kind not in MOTOR_FRICTION_MODELS:
        raise ConfigError(
            f"sim actuation motor_friction_model {kind!r} is not one of "
            f"{list(MOTOR_FRICTION_MODELS)}"
        )
    if kind == "frictionloss":
        for joint in joints:
            joint.frictionloss = friction
        return
    slip = float(actuation["motor_friction_slip"])
    if slip <= 0:
        raise ConfigError(f"sim actuation motor_friction_slip must be > 0 rad/s, got {slip}")
    for joint in joints:
        damper = spec.add_actuator(
            name=joint.name + FRICTION_SUFFIX, target=joint.name, trntype=mujoco.mjtTrn.mjTRN_JOINT
        )
        damper.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        damper.gainprm[0] = 0.0
        damper.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        damper.biasprm[:3] = [0.0, 0.0, -friction / slip]
        damper.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        damper.forcerange = [-friction, friction]


FOOT_MODELS = ("capsules", "points")
FLOOR_CONTACTS = ("all", "feet")


def _apply_contact_model(spec: mujoco.MjSpec, feet: list[str], cfg: dict) -> None:
    """The soles' collision geometry and which geoms touch the floor (``[contacts]``).

    ``feet = "points"`` replaces each sole's capsules by spheres at the corners of their support
    polygon (one contact each instead of two per capsule); ``floor = "feet"`` leaves only the
    soles colliding, as a feet-only training scene does (a fall ends the episode before a knee
    or hand would land).
    """
    feet_model = cfg.get("feet", "capsules")
    floor = cfg.get("floor", "all")
    if feet_model not in FOOT_MODELS:
        raise ConfigError(f"sim contacts.feet {feet_model!r} is not one of {list(FOOT_MODELS)}")
    if floor not in FLOOR_CONTACTS:
        raise ConfigError(f"sim contacts.floor {floor!r} is not one of {list(FLOOR_CONTACTS)}")
    bodies = {b.name: b for b in spec.bodies}
    missing = [name for name in feet if name not in bodies]
    if missing:
        raise ConfigError(f"sim feet.bodies: no body named {missing} in the model")
    foot_bodies = {bodies[name] for name in feet}

    def colliding(geom) -> bool:
        return bool(geom.contype or geom.conaffinity)

    if floor == "feet":
        for geom in spec.geoms:
            if colliding(geom) and geom.parent not in foot_bodies and geom.parent != spec.worldbody:
                geom.contype = geom.conaffinity = 0
    if feet_model == "capsules":
        return
    points = np.asarray(cfg.get("foot_points", []), dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 3:
        raise ConfigError(
            "sim contacts.foot_points must list at least three [x, y, z] sole points "
            f"(foot body frame), got shape {points.shape}"
        )
    mirrored = points * [1.0, -1.0, 1.0]
    if not all(np.abs(points - p).max(1).min() < 1e-9 for p in mirrored):
        raise ConfigError(
            "sim contacts.foot_points must be symmetric about the foot's x axis (one set "
            "serves both feet): add the mirror image of each point"
        )
    radius = float(cfg.get("foot_point_radius", 0.0))
    if radius <= 0:
        raise ConfigError(f"sim contacts.foot_point_radius must be positive, got {radius}")
    for name in feet:
        body = bodies[name]
        old = [g for g in body.geoms if colliding(g)]
        if not old:
            raise ConfigError(f"sim contacts: foot body {name!r} has no collision geoms")
        template = old[0]
        contype, conaffinity = template.contype, template.conaffinity
        friction, condim = list(template.friction), template.condim
        for geom in old:
            spec.delete(geom)
        for k, (x, y, z) in enumerate(points):
            sphere = body.add_geom(
                name=f"{name}_sole{k}",
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[radius, 0, 0],
                pos=[x, y, z],
            )
            sphere.contype, sphere.conaffinity = contype, conaffinity
            sphere.friction, sphere.condim = friction, condim
            sphere.group = template.group


def build_sim_model(cfg: SimConfig) -> SimModel:
    spec, act = build_spec(cfg)
    model = spec.compile()
    g1 = load_g1()
    jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in g1.joint_names]
    feet = [
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in cfg.sim["feet"]["bodies"]
    ]

    def sensor_adr(name: str) -> int:
        return int(model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)])

    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR)
    foot_geoms = np.array(
        [
            g
            for g in range(model.ngeom)
            if model.geom_bodyid[g] in feet and (model.geom_contype[g] or model.geom_conaffinity[g])
        ],
        dtype=np.int64,
    )
    return SimModel(
        model=model,
        g1=g1,
        actuation=act,
        qpos_adr=np.array([model.jnt_qposadr[j] for j in jids]),
        dof_adr=np.array([model.jnt_dofadr[j] for j in jids]),
        foot_body_ids=np.array(feet),
        foot_contact_adr=np.array([sensor_adr(f"{s}_foot_contact") for s in ("left", "right")]),
        foot_vel_adr=np.array([sensor_adr(f"{s}_foot_vel") for s in ("left", "right")]),
        floor_geom=floor,
        foot_geoms=foot_geoms,
        nominal_mass=float(model.body_mass.sum()),
        base_body=int(model.jnt_bodyid[0]),
        friction_actuators=np.array(
            [
                a
                for a in range(model.nu)
                if (model.actuator(a).name or "").endswith(FRICTION_SUFFIX)
            ],
            dtype=np.int64,
        ),
    )


def lowest_foot_point(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> float:
    """Height of the lowest point of the feet's capsules/spheres after ``mj_forward``."""
    low = np.inf
    for g in geoms:
        z, r = data.geom_xpos[g, 2], model.geom_size[g, 0]
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            axis_z = data.geom_xmat[g].reshape(3, 3)[2, 2]
            z -= abs(axis_z) * model.geom_size[g, 1]
        low = min(low, z - r)
    return float(low)
