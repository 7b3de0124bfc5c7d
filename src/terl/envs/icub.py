"""The iCub right arm reaching around an obstacle (Sec. 3.5, SPEC §7), built in MuJoCo.

The model is built at run time from the pinned ``icub-models`` URDF and the
pinned ``mujoco`` package — no copy of the robot is kept in this project:

1. the URDF's ``package://iCub/`` mesh URIs point to the installed share
   folder; ``discardvisual="false"`` and ``fusestatic="false"`` go into a
   ``<mujoco><compiler/></mujoco>`` element of the URDF itself (MuJoCo's URDF
   parser drops visual geoms at parse time otherwise);
2. every joint but J0-J3 of the right arm is frozen at the paper's value
   (torso yaw -30 deg, wrist prosup -10 deg, wrist pitch -30 deg, all others
   0): its rotation is baked into the child body and the joint removed; the
   root is welded to the world;
3. the shoulder-yaw and elbow limits are widened to iKin's ([-37, 100] deg,
   [5.5, 106] deg) so that the start posture (-90, 100, 90, 6) deg is legal;
4. J0-J3 get PD position actuators (gains ``kp``, critically damped
   kd = 2 sqrt(kp M_ii) at the centre of the action ranges) with gravity
   compensation on every body; integrator ``implicitfast``;
5. three fixed spheres (A obstacle, B and C targets) that collide with
   nothing: touches are detected geometrically after each control step, so the
   spheres never push the arm.

The built model is cached per (versions, config) in ``~/.cache/terl``.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
from pathlib import Path

import numpy as np

from .._source import cache_root

ARM_JOINTS = ("r_shoulder_pitch", "r_shoulder_roll", "r_shoulder_yaw", "r_elbow")
#: Sec. 3.5: fixed joints [deg]; every other non-arm joint is fixed at 0.
FIXED_JOINTS_DEG = {"torso_yaw": -30.0, "r_wrist_prosup": -10.0, "r_wrist_pitch": -30.0}
#: iKin's limits, wider than the URDF's, so that the start posture is legal [deg].
JOINT_RANGE_OVERRIDES_DEG = {"r_shoulder_yaw": (-37.0, 100.0), "r_elbow": (5.5, 106.0)}
HAND_SITE = "r_hand_dh_frame"
HAND_MESH_BODIES = ("r_wrist_1", "r_hand")
SPHERES = ("A", "B", "C")
SPHERE_RGBA = {"A": (0.9, 0.1, 0.1, 1), "B": (0.1, 0.8, 0.1, 1), "C": (0.1, 0.3, 0.9, 1)}
#: bump when build_spec changes: part of the model cache key
BUILDER_VERSION = 2
GL_HELP = ("offscreen rendering needs an OpenGL backend: set MUJOCO_GL=egl (Debian packages "
           "libegl1 libegl-mesa0) or MUJOCO_GL=osmesa (libosmesa6); learning runs do not need it")


class ICubModelError(ValueError):
    """The iCub configuration cannot be built; the message says what and how to fix it."""


def _mujoco():
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"  # headless: GLFW cannot open a window
    try:
        import mujoco
    except (ImportError, AttributeError, OSError, RuntimeError) as err:  # it loads GL on import
        raise RuntimeError(f"importing mujoco failed with MUJOCO_GL="
                           f"{os.environ['MUJOCO_GL']!r} ({type(err).__name__}: {err}): "
                           f"{GL_HELP}") from None
    return mujoco


def urdf_text(variant: str) -> str:
    """The variant's URDF with absolute mesh paths and MuJoCo's compiler options."""
    import icub_models

    names = icub_models.get_robot_names()
    if variant not in names:
        raise ICubModelError(f"icub.variant = {variant!r} is not allowed: icub-models has "
                             f"{', '.join(sorted(names))}")
    path = Path(icub_models.get_model_file(variant))
    share = path.parents[2]  # <prefix>/share/iCub/robots/<variant>/model.urdf
    text = path.read_text().replace("package://iCub/", f"{share}/")
    text, n = re.subn(r"(<robot\b[^>]*>)", r'\1<mujoco><compiler discardvisual="false" '
                      r'fusestatic="false"/></mujoco>', text, count=1)
    if n != 1 or "package://" in text:
        raise ICubModelError(f"unexpected URDF layout in {path}")
    return text


def _freeze_joint(mujoco, spec, joint, angle: float) -> None:
    """Bake a hinge angle into the child body's pose, then delete the joint."""
    body = joint.parent
    axis = np.asarray(joint.axis, float)
    rotation = np.zeros(4)
    mujoco.mju_axisAngle2Quat(rotation, axis / np.linalg.norm(axis), angle)
    pivot = np.asarray(joint.pos, float)
    if pivot.any():  # a rotation about an off-origin pivot also moves the body
        rotated, shift = np.zeros(3), np.zeros(3)
        mujoco.mju_rotVecQuat(rotated, pivot, rotation)
        mujoco.mju_rotVecQuat(shift, pivot - rotated, np.asarray(body.quat, float))
        body.pos = np.asarray(body.pos, float) + shift
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, np.asarray(body.quat, float), rotation)
    body.quat = quat
    spec.delete(joint)


def build_spec(icub):
    """The MjSpec of the scene for an :class:`terl.config.ICubConfig` (kv still 0)."""
    mujoco = _mujoco()
    spec = mujoco.MjSpec.from_string(urdf_text(icub.variant))
    spec.modelname = f"terl_icub_reach_{icub.variant}"
    counts: dict = {}
    for geom in spec.geoms:  # URDF geoms are unnamed; no geom takes part in contacts
        visual = geom.contype == 0 and geom.conaffinity == 0
        kind = "visual" if visual else "collision"
        k = counts[(geom.parent.name, kind)] = counts.get((geom.parent.name, kind), -1) + 1
        geom.name = f"{geom.parent.name}_{kind}{k or ''}"
        geom.group = 1 if visual else 3
        geom.contype = geom.conaffinity = 0
    for joint in list(spec.joints):
        if joint.name not in ARM_JOINTS:
            _freeze_joint(mujoco, spec, joint, math.radians(FIXED_JOINTS_DEG.get(joint.name, 0.0)))
    for name in ARM_JOINTS:
        joint = spec.joint(name)
        if name in JOINT_RANGE_OVERRIDES_DEG:
            joint.range = np.radians(JOINT_RANGE_OVERRIDES_DEG[name])
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    spec.body(HAND_SITE).add_site(name=HAND_SITE, size=[icub.palm_radius], rgba=[1, 1, 0, 0.4],
                                  group=4)
    for body in spec.bodies:
        body.gravcomp = 1.0
    for name, kp, lo, hi in zip(ARM_JOINTS, icub.kp, icub.action_low_deg, icub.action_high_deg):
        actuator = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_position(kp=kp, kv=0.0)
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.ctrlrange = np.radians([min(lo, hi), max(lo, hi)])
    for name in SPHERES:
        spec.worldbody.add_geom(name=f"sphere_{name}", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                                size=[icub.sphere_radius, 0, 0], pos=getattr(icub, f"sphere_{name}"),
                                rgba=SPHERE_RGBA[name], contype=0, conaffinity=0, group=0)
    spec.worldbody.add_light(pos=[-1.0, 0.5, 1.5], dir=[0.6, -0.3, -1.0], diffuse=[0.8, 0.8, 0.8])
    position, target = np.array([-0.85, 0.50, 0.45]), np.array([-0.20, 0.15, 0.12])
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, [0, 0, 1])
    right /= np.linalg.norm(right)
    spec.worldbody.add_camera(name="front", pos=position,
                              xyaxes=np.concatenate([right, np.cross(right, forward)]), fovy=45)
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 960
    spec.option.timestep = icub.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    spec.compiler.fusestatic = True  # after the site exists: ~200 static bodies fused away
    return spec


def arm_addresses(model):
    joints = [model.joint(name).id for name in ARM_JOINTS]
    return np.array([model.jnt_qposadr[j] for j in joints]), \
        np.array([model.jnt_dofadr[j] for j in joints])


def _critical_damping(mujoco, model, icub) -> np.ndarray:
    """kd = 2 sqrt(kp M_ii), M at the centre of the action ranges (diagonal approximation)."""
    data = mujoco.MjData(model)
    qadr, dadr = arm_addresses(model)
    data.qpos[qadr] = np.radians(0.5 * (np.array(icub.action_low_deg) + icub.action_high_deg))
    mujoco.mj_forward(model, data)
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)
    return 2.0 * np.sqrt(np.array(icub.kp) * np.diag(mass)[dadr])


def _cache_path(icub) -> Path:
    import icub_models
    import mujoco

    from ..config import _plain
    key = repr((BUILDER_VERSION, mujoco.__version__, getattr(icub_models, "__version__", ""),
                sorted((k, _plain(v)) for k, v in vars(icub).items())))
    return cache_root() / f"icub-{hashlib.sha256(key.encode()).hexdigest()[:16]}.mjb"


def build_model(icub, cache: bool = True):
    """The compiled MjModel of the scene (from the cache when built before)."""
    mujoco = _mujoco()
    path = _cache_path(icub)
    if cache and path.exists():
        return mujoco.MjModel.from_binary_path(str(path))
    spec = build_spec(icub)
    model = spec.compile()
    for name, kp, kv in zip(ARM_JOINTS, icub.kp, _critical_damping(mujoco, model, icub)):
        spec.actuator(name).set_to_position(kp=kp, kv=float(kv))
    model = spec.compile()
    _check_ranges(model, icub)
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        mujoco.mj_saveModel(model, str(tmp), None)
        os.replace(tmp, path)
    return model


def _check_ranges(model, icub) -> None:
    """Action ranges and start posture must lie within the (widened) joint limits."""
    for i, name in enumerate(ARM_JOINTS):
        lo, hi = np.degrees(model.jnt_range[model.joint(name).id])
        for field, value in (("action_low_deg", icub.action_low_deg[i]),
                             ("action_high_deg", icub.action_high_deg[i]),
                             ("start_posture_deg", icub.start_posture_deg[i])):
            if not lo - 1e-9 <= value <= hi + 1e-9:
                raise ICubModelError(f"icub.{field}[{i}] = {value} deg is not allowed: {name} "
                                     f"is limited to [{lo:.1f}, {hi:.1f}] deg in the model")


def closest_posture(scene, point, starts: int = 8, seed: int = 0):
    """(posture [deg] within the action ranges, hand-frame distance [m]) nearest ``point``.

    A coarse grid over the action ranges, then bounded L-BFGS-B from the best
    ``starts`` grid points.
    """
    from scipy.optimize import minimize

    mujoco, model, data = scene.mujoco, scene.model, scene.data

    def distance(q_rad):
        data.qpos[scene.qadr] = q_rad
        mujoco.mj_kinematics(model, data)
        return float(np.linalg.norm(data.site_xpos[scene.site] - point))

    axes = [np.linspace(lo, hi, 9) for lo, hi in zip(scene.low, scene.high)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 4)
    order = np.argsort([distance(q) for q in grid])
    bounds = list(zip(scene.low, scene.high))
    best = min((minimize(distance, grid[i], method="L-BFGS-B", bounds=bounds)
                for i in order[:starts]), key=lambda r: r.fun)
    scene.reset()
    return np.degrees(best.x), float(best.fun)


def check_spheres_reachable(scene) -> None:
    """Every sphere must be touchable from a posture within the action ranges."""
    reach = scene.icub.sphere_radius + scene.icub.palm_radius
    for name, centre in zip(SPHERES, scene.centres):
        posture, gap = closest_posture(scene, centre)
        if gap > reach:
            raise ICubModelError(
                f"icub.sphere_{name} = {centre.tolist()} is not allowed: outside the reachable "
                f"workspace (the hand frame comes no closer than {gap * 100:.1f} cm within the "
                f"action ranges, at {np.round(posture, 1).tolist()} deg; a touch needs "
                f"{reach * 100:.2f} cm)")


def touch_outcome(touched: str | None, target: str) -> str | None:
    """'target', 'obstacle' (A), 'other' (the other target) or None (no touch)."""
    if touched is None:
        return None
    return "obstacle" if touched == "A" else "target" if touched == target else "other"


def touch_reward(outcome: str | None, icub) -> float:
    """Sec. 3.5: +1 for the target, ``icub.obstacle_reward`` for A, 0 otherwise."""
    return {"target": 1.0, "obstacle": icub.obstacle_reward}.get(outcome, 0.0)


class ICubScene:
    """The arm plant: reset to a posture, one 10 ms control step, touch outcome."""

    def __init__(self, icub, model=None):
        mujoco = _mujoco()
        self.mujoco, self.icub = mujoco, icub
        self.model = model if model is not None else build_model(icub)
        self.data = mujoco.MjData(self.model)
        self.qadr, self.dadr = arm_addresses(self.model)
        self.low = np.radians(icub.action_low_deg)
        self.high = np.radians(icub.action_high_deg)
        self.site = self.model.site(HAND_SITE).id
        self.centres = np.array([getattr(icub, f"sphere_{n}") for n in SPHERES])
        self.sphere_geoms = [self.model.geom(f"sphere_{n}").id for n in SPHERES]
        self.hand_geoms = [self.model.geom(f"{b}_collision").id for b in HAND_MESH_BODIES]

    def reset(self, posture_deg=None) -> np.ndarray:
        """Zero velocity at ``posture_deg`` (default: the start posture); returns angles [rad]."""
        mujoco = self.mujoco
        mujoco.mj_resetData(self.model, self.data)
        q = np.radians(self.icub.start_posture_deg if posture_deg is None else posture_deg)
        self.data.qpos[self.qadr] = q
        self.data.ctrl[:] = np.clip(q, self.low, self.high)
        mujoco.mj_forward(self.model, self.data)
        return self.data.qpos[self.qadr].copy()

    def desired_angles(self, action) -> np.ndarray:
        """Action in [0, 1]^4 (clipped) mapped linearly onto the action ranges [rad]."""
        return self.low + np.minimum(np.maximum(action, 0.0), 1.0) * (self.high - self.low)

    def step(self, action):
        """One control step; returns (angles [rad], velocities [rad/s], touched sphere or None)."""
        mujoco = self.mujoco
        self.data.ctrl[:] = self.desired_angles(action)
        mujoco.mj_step(self.model, self.data, self.icub.substeps)
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.qpos[self.qadr].copy(), self.data.qvel[self.dadr].copy(), self.touched()

    def hand(self) -> np.ndarray:
        return self.data.site_xpos[self.site].copy()

    def touched(self) -> str | None:
        """The sphere touched now (the nearest if several), or None."""
        if self.icub.touch == "palm":
            offset = self.centres - self.data.site_xpos[self.site]
            gaps = np.sqrt((offset * offset).sum(axis=1)) - self.icub.sphere_radius \
                - self.icub.palm_radius
        else:
            gaps = np.array([min(self.mujoco.mj_geomDistance(self.model, self.data, h, s, 0.05,
                                                             None) for h in self.hand_geoms)
                             for s in self.sphere_geoms])
        k = int(np.argmin(gaps))
        return SPHERES[k] if gaps[k] <= 0.0 else None

    def render(self, width: int = 640, height: int = 480, camera: str = "front") -> np.ndarray:
        """An rgb_array frame; fails with a message naming the fix when no GL backend works."""
        try:
            renderer = self.mujoco.Renderer(self.model, height, width)
        except Exception as err:  # the GL error types differ per backend
            raise RuntimeError(f"{GL_HELP} (MUJOCO_GL={os.environ.get('MUJOCO_GL', 'unset')}: "
                               f"{err})") from None
        try:
            renderer.update_scene(self.data, camera=camera)
            return renderer.render().copy()
        finally:
            renderer.close()
