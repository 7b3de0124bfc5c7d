"""The iCub right arm reaching around an obstacle (Sec. 3.5, docs/spec.md §7), built in MuJoCo.

The model is built at run time from the installed ``icub-models`` URDF and the
installed ``mujoco`` package (MuJoCo 3.3 to 4.0, D77) — no copy of the robot is kept in
this project:

1. the URDF's ``package://iCub/`` mesh URIs point to the installed share
   folder; ``discardvisual="false"``, ``fusestatic="false"`` and ``strippath="false"`` go
   into a ``<mujoco><compiler/></mujoco>`` element of the URDF itself (MuJoCo's URDF
   parser drops visual geoms at parse time otherwise, and MuJoCo 3.3's strips the meshes'
   folders);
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
   spheres never push the arm;
6. for learning, a *lean* model: only the geoms the task needs (the three
   spheres and the hand's two collision hulls) and no meshes but theirs; the
   inertias come from the URDF's ``<inertial>`` tags, so its dynamics are the full
   model's, bit for bit (tested). Rendering uses the full model (``visual=True``).

MuJoCo 3.3 (Meta-World 3.1.1's pin) differs from 4.0 where this builder meets it (D77):
its MjSpec has no ``delete`` (elements delete themselves), no ``set_to_position``, and
``mj_fullM`` takes (m, dst, M); its URDF import drops an inertial origin's rpy (the
tensor is turned here, :func:`urdf_turns_inertials`); and its compiler fuses no static body
in a model with actuators, so the model keeps them (~210 bodies welded to the world). The
dynamics then agree with 4.0's to ~1e-9, not bit for bit.

The built model is cached per (versions, config, lean or full) in ``~/.cache/terl``.

The plant's control step, reset and touch check are compiled functions
(:func:`scene_step`, :func:`scene_reset`, :func:`touched_sphere`) that call
MuJoCo's C library through ``ctypes`` (:func:`c_api`) on the raw ``mjModel`` /
``mjData`` of the Python bindings: the compiled iCub trial loop
(:mod:`terl.engine.icub`) steps the physics with no Python between sub-steps or
control steps, and :class:`ICubScene` (the Gymnasium env's plant) calls the same
functions.
"""

from __future__ import annotations

import copy
import ctypes
import functools
import hashlib
import math
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .._jit import jit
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
BUILDER_VERSION = 4
GL_HELP = (
    "offscreen rendering needs an OpenGL backend: set MUJOCO_GL=egl (Debian packages "
    "libegl1 libegl-mesa0) or MUJOCO_GL=osmesa (libosmesa6); learning runs do not need it"
)


class ICubModelError(ValueError):
    """The iCub configuration cannot be built; the message says what and how to fix it."""


def _mujoco():
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"  # headless: GLFW cannot open a window
    try:
        import mujoco
    except (ImportError, AttributeError, OSError, RuntimeError) as err:  # it loads GL on import
        raise RuntimeError(
            f"importing mujoco failed with MUJOCO_GL="
            f"{os.environ['MUJOCO_GL']!r} ({type(err).__name__}: {err}): "
            f"{GL_HELP}"
        ) from None
    return mujoco


def urdf_text(variant: str) -> str:
    """The variant's URDF with absolute mesh paths and MuJoCo's compiler options."""
    import icub_models

    names = icub_models.get_robot_names()
    if variant not in names:
        raise ICubModelError(
            f"icub.variant = {variant!r} is not allowed: icub-models has {', '.join(sorted(names))}"
        )
    path = Path(icub_models.get_model_file(variant))
    share = path.parents[2]  # <prefix>/share/iCub/robots/<variant>/model.urdf
    text = path.read_text().replace("package://iCub/", f"{share}/")
    text, n = re.subn(
        r"(<robot\b[^>]*>)",
        r'\1<mujoco><compiler discardvisual="false" '
        r'fusestatic="false" strippath="false"/></mujoco>',
        text,
        count=1,
    )
    if n != 1 or "package://" in text:
        raise ICubModelError(f"unexpected URDF layout in {path}")
    return text


#: a one-link URDF whose inertial frame is pitched 90 deg: its tensor diag(1, 2, 2.5) is
#: diag(2.5, 2, 1) in the body frame (URDF: the tensor is given in the inertial origin's frame)
_RPY_PROBE = (
    '<robot name="probe"><link name="base"/><link name="l"><inertial>'
    '<origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/><mass value="1"/>'
    '<inertia ixx="1" iyy="2" izz="2.5" ixy="0" ixz="0" iyz="0"/></inertial></link>'
    '<joint name="j" type="revolute"><parent link="base"/><child link="l"/>'
    '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>'
    "</joint></robot>"
)


@functools.lru_cache(maxsize=1)
def urdf_turns_inertials() -> bool:
    """Whether this MuJoCo's URDF import turns an ``<inertial>`` tensor by its origin's rpy,
    as the URDF format says: MuJoCo 4.0's does, 3.3's drops the rpy (D77)."""
    mujoco = _mujoco()
    model = mujoco.MjSpec.from_string(_RPY_PROBE).compile()
    body = model.body("l").id
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, model.body_iquat[body])
    rotation = rotation.reshape(3, 3)
    return bool((rotation @ np.diag(model.body_inertia[body]) @ rotation.T)[0, 0] > 2.0)


def _turn_inertials(mujoco, spec, text: str) -> None:
    """What :func:`urdf_turns_inertials` finds missing: each link's tensor with a nonzero
    inertial rpy turned into the body frame here, I' = R I R^T (R: URDF's fixed-axis
    roll-pitch-yaw, MuJoCo's ``XYZ``)."""
    for link in ET.fromstring(text).iter("link"):
        origin = link.find("inertial/origin")
        rpy = [float(x) for x in origin.get("rpy", "0 0 0").split()] if origin is not None else []
        if not any(rpy):
            continue
        body = spec.body(link.get("name"))
        quat, rotation = np.zeros(4), np.zeros(9)
        mujoco.mju_euler2Quat(quat, np.array(rpy), "XYZ")
        mujoco.mju_quat2Mat(rotation, quat)
        rotation = rotation.reshape(3, 3)
        ixx, iyy, izz, ixy, ixz, iyz = body.fullinertia
        tensor = (
            rotation @ np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]) @ rotation.T
        )
        body.fullinertia = tensor[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]
        body.iquat = [1.0, 0.0, 0.0, 0.0]


def _delete(spec, element) -> None:
    """Remove ``element`` (a joint, geom or mesh) from ``spec``: ``MjSpec.delete`` where the
    bindings have it (MuJoCo 4.0), else the element's own ``delete()`` (MuJoCo 3.3, whose
    MjSpec has no ``delete``; 4.0's elements have none), D77."""
    if hasattr(spec, "delete"):
        spec.delete(element)
    else:
        element.delete()


def _set_position_gains(mujoco, actuator, kp: float, kv: float) -> None:
    """A PD position actuator: force kp (target - q) - kv qdot.  ``set_to_position`` where the
    bindings have it (MuJoCo 4.0), else its fields set by hand (MuJoCo 3.3 has no such method;
    the compiled models' gains and biases are the same, D77)."""
    if hasattr(actuator, "set_to_position"):
        actuator.set_to_position(kp=kp, kv=kv)
        return
    actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    actuator.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    actuator.gainprm[0] = kp
    actuator.biasprm[1] = -kp
    actuator.biasprm[2] = -kv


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
    _delete(spec, joint)


def _strip_to_task_geoms(spec) -> None:
    """Item 6 of the module docstring: drop every geom but the spheres and the hand's
    collision hulls, and every mesh no kept geom uses."""
    keep = {f"{body}_collision" for body in HAND_MESH_BODIES}
    for geom in list(spec.geoms):
        if geom.name not in keep:
            _delete(spec, geom)
    used = {geom.meshname for geom in spec.geoms}
    for mesh in list(spec.meshes):
        if mesh.name not in used:
            _delete(spec, mesh)


def build_spec(icub, visual: bool = True):
    """The MjSpec of the scene for an :class:`terl.config.ICubConfig` (kv still 0);
    ``visual=False``: the lean model (item 6 of the module docstring)."""
    mujoco = _mujoco()
    text = urdf_text(icub.variant)
    spec = mujoco.MjSpec.from_string(text)
    if not urdf_turns_inertials():
        _turn_inertials(mujoco, spec, text)
    spec.modelname = f"terl_icub_reach_{icub.variant}"
    counts: dict = {}
    for geom in spec.geoms:  # URDF geoms are unnamed; no geom takes part in contacts
        is_visual = geom.contype == 0 and geom.conaffinity == 0
        kind = "visual" if is_visual else "collision"
        k = counts[(geom.parent.name, kind)] = counts.get((geom.parent.name, kind), -1) + 1
        geom.name = f"{geom.parent.name}_{kind}{k or ''}"
        geom.group = 1 if is_visual else 3
        geom.contype = geom.conaffinity = 0
    if not visual:
        _strip_to_task_geoms(spec)
    for joint in list(spec.joints):
        if joint.name not in ARM_JOINTS:
            _freeze_joint(mujoco, spec, joint, math.radians(FIXED_JOINTS_DEG.get(joint.name, 0.0)))
    for name in ARM_JOINTS:
        joint = spec.joint(name)
        if name in JOINT_RANGE_OVERRIDES_DEG:
            joint.range = np.radians(JOINT_RANGE_OVERRIDES_DEG[name])
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    spec.body(HAND_SITE).add_site(
        name=HAND_SITE, size=[icub.palm_radius, 0, 0], rgba=[1, 1, 0, 0.4], group=4
    )
    for body in spec.bodies:
        body.gravcomp = 1.0
    for name, kp, lo, hi in zip(ARM_JOINTS, icub.kp, icub.action_low_deg, icub.action_high_deg):
        actuator = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        _set_position_gains(mujoco, actuator, kp, 0.0)
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.ctrlrange = np.radians([min(lo, hi), max(lo, hi)])
    for name in SPHERES:
        spec.worldbody.add_geom(
            name=f"sphere_{name}",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[icub.sphere_radius, 0, 0],
            pos=getattr(icub, f"sphere_{name}"),
            rgba=SPHERE_RGBA[name],
            contype=0,
            conaffinity=0,
            group=0,
        )
    spec.worldbody.add_light(pos=[-1.0, 0.5, 1.5], dir=[0.6, -0.3, -1.0], diffuse=[0.8, 0.8, 0.8])
    position, target = np.array([-0.85, 0.50, 0.45]), np.array([-0.20, 0.15, 0.12])
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, [0, 0, 1])
    right /= np.linalg.norm(right)
    spec.worldbody.add_camera(
        name="front",
        pos=position,
        xyaxes=np.concatenate([right, np.cross(right, forward)]),
        fovy=45,
    )
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 960
    spec.option.timestep = icub.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    # after the site exists: ~200 static bodies fused away (MuJoCo 3.3 fuses none in a model
    # with actuators: they stay, welded to the world, D77)
    spec.compiler.fusestatic = True
    return spec


def arm_addresses(model):
    joints = [model.joint(name).id for name in ARM_JOINTS]
    return np.array([model.jnt_qposadr[j] for j in joints]), np.array(
        [model.jnt_dofadr[j] for j in joints]
    )


def _critical_damping(mujoco, model, icub) -> np.ndarray:
    """kd = 2 sqrt(kp M_ii), M at the centre of the action ranges (diagonal approximation)."""
    data = mujoco.MjData(model)
    qadr, dadr = arm_addresses(model)
    data.qpos[qadr] = np.radians(0.5 * (np.array(icub.action_low_deg) + icub.action_high_deg))
    mujoco.mj_forward(model, data)
    mass = np.zeros((model.nv, model.nv))
    try:
        mujoco.mj_fullM(model, data, mass)  # MuJoCo 4.0: (m, d, dst)
    except TypeError:
        mujoco.mj_fullM(model, mass, data.qM)  # MuJoCo 3.3: (m, dst, M)
    return 2.0 * np.sqrt(np.array(icub.kp) * np.diag(mass)[dadr])


def _cache_path(icub, visual: bool) -> Path:
    """The cached model's file: keyed by the builder, the installed ``mujoco`` and
    ``icub-models`` (a binary model is MuJoCo's own format and version), the config and
    ``visual``, so two environments never share a model (D77)."""
    from importlib.metadata import version

    import mujoco

    from ..config import _plain

    key = repr(
        (
            BUILDER_VERSION,
            mujoco.__version__,
            version("icub-models"),
            sorted((k, _plain(v)) for k, v in vars(icub).items()),
            visual,
        )
    )
    return cache_root() / f"icub-{hashlib.sha256(key.encode()).hexdigest()[:16]}.mjb"


def build_model(icub, cache: bool = True, visual: bool = False):
    """The compiled MjModel of the scene (from the cache when built before): the lean
    learning model, or with ``visual=True`` the full one with every mesh (rendering)."""
    mujoco = _mujoco()
    path = _cache_path(icub, visual)
    if cache and path.exists():
        return mujoco.MjModel.from_binary_path(str(path))
    spec = build_spec(icub, visual)
    model = spec.compile()
    for name, kp, kv in zip(ARM_JOINTS, icub.kp, _critical_damping(mujoco, model, icub)):
        _set_position_gains(mujoco, spec.actuator(name), kp, float(kv))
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
        for field, value in (
            ("action_low_deg", icub.action_low_deg[i]),
            ("action_high_deg", icub.action_high_deg[i]),
            ("start_posture_deg", icub.start_posture_deg[i]),
        ):
            if not lo - 1e-9 <= value <= hi + 1e-9:
                raise ICubModelError(
                    f"icub.{field}[{i}] = {value} deg is not allowed: {name} "
                    f"is limited to [{lo:.1f}, {hi:.1f}] deg in the model"
                )


#: posture_searches' results by (icub config, visual, point, starts), for scenes whose model
#: their config built: the hand's kinematics depend on nothing else
_SEARCHES: dict = {}


def posture_searches(scene, point, starts: int):
    """Bounded L-BFGS-B on the hand frame's distance to ``point`` from the ``starts`` points of
    a 9^4 grid over the action ranges nearest it: the ``scipy.optimize`` results (``x`` in
    rad, ``fun`` in m); the scene is reset afterwards.  A process searches each (scene
    config, point, starts) once: a run's check of its spheres and its report's scene
    geometry ask for the same points."""
    key = (scene.icub, scene.visual, tuple(map(float, point)), int(starts))
    results = _SEARCHES.get(key) if scene.built else None
    if results is None:
        results = _search_postures(scene, point, starts)
        if scene.built:
            _SEARCHES[key] = results
    scene.reset()
    return copy.deepcopy(results)


def _search_postures(scene, point, starts: int):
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
    return [minimize(distance, grid[i], method="L-BFGS-B", bounds=bounds) for i in order[:starts]]


def closest_posture(scene, point, starts: int = 8, seed: int = 0):
    """(posture [deg] within the action ranges, hand-frame distance [m]) nearest ``point``:
    the best of :func:`posture_searches`."""
    best = min(posture_searches(scene, point, starts), key=lambda r: r.fun)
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
                f"{reach * 100:.2f} cm)"
            )


#: touch codes of :func:`touched_sphere`: the index into SPHERES, or NO_TOUCH
NO_TOUCH = -1
OBSTACLE = 0  #: SPHERES[0] = A


def touch_outcome(touched: str | None, target: str) -> str | None:
    """'target', 'obstacle' (A), 'other' (the other target) or None (no touch)."""
    if touched is None:
        return None
    return "obstacle" if touched == "A" else "target" if touched == target else "other"


@jit
def touch_reward(touched, target, obstacle_reward):
    """Sec. 3.5: +1 for the target, ``obstacle_reward`` for A, 0 otherwise (sphere codes:
    :data:`NO_TOUCH` or an index into :data:`SPHERES`)."""
    if touched == target:
        return 1.0
    if touched == OBSTACLE:
        return obstacle_reward
    return 0.0


class CApi(NamedTuple):
    """The functions of MuJoCo's C library the compiled plant calls (ctypes; ``mjModel*``
    and ``mjData*`` passed as integer addresses, ``MjModel._address``)."""

    step: object  #: mj_step(m, d)
    kinematics: object  #: mj_kinematics(m, d)
    forward: object  #: mj_forward(m, d)
    reset_data: object  #: mj_resetData(m, d)
    geom_distance: object  #: mj_geomDistance(m, d, geom1, geom2, distmax, fromto=NULL)


@functools.lru_cache(maxsize=1)
def mujoco_library() -> ctypes.CDLL:
    """The ``libmujoco`` shipped with the ``mujoco`` package (the one its bindings use)."""
    folder = Path(_mujoco().__file__).parent
    library = next(
        iter(
            sorted(folder.glob("libmujoco.so*"))
            + sorted(folder.glob("libmujoco*.dylib"))
            + sorted(folder.glob("mujoco*.dll"))
        ),
        None,
    )
    if library is None:
        raise RuntimeError(f"the mujoco package in {folder} ships no libmujoco shared library")
    return ctypes.CDLL(str(library))


@functools.lru_cache(maxsize=1)
def c_api() -> CApi:
    """:class:`CApi` from :func:`mujoco_library`.

    Also turns MuJoCo's profiling timers off in this process (D69): the Python
    bindings set ``mjcb_time``, and reading the clock at every timer of ``mj_step`` was
    ~15 % of an iCub control step.  The timers only fill ``MjData.timer``, which terl never
    reads; the dynamics do not change.  ``mujoco.set_mjcb_time`` sets a clock again.
    """
    lib = mujoco_library()
    ctypes.c_void_p.in_dll(lib, "mjcb_time").value = None
    pointer = ctypes.c_size_t

    def function(name, restype, *argtypes):
        f = getattr(lib, name)
        f.argtypes, f.restype = [pointer, pointer, *argtypes], restype
        return f

    return CApi(
        function("mj_step", None),
        function("mj_kinematics", None),
        function("mj_forward", None),
        function("mj_resetData", None),
        function(
            "mj_geomDistance", ctypes.c_double, ctypes.c_int, ctypes.c_int, ctypes.c_double, pointer
        ),
    )


class ScenePlant(NamedTuple):
    """What the compiled plant functions read and write: the raw model and data, views of
    the data's arrays and the scene's constants."""

    model: int  #: mjModel* address
    data: int  #: mjData* address
    ctrl: np.ndarray  #: data.ctrl (the 4 PD targets [rad])
    qpos: np.ndarray  #: data.qpos
    hand: np.ndarray  #: data.site_xpos[HAND_SITE] (3,) [m]
    qadr: np.ndarray  #: qpos address of J0-J3
    dadr: np.ndarray  #: qvel address of J0-J3
    low: np.ndarray  #: action 0 [rad]
    high: np.ndarray  #: action 1 [rad]
    start: np.ndarray  #: start posture [rad]
    centres: np.ndarray  #: (3, 3) sphere centres A, B, C [m]
    reach: float  #: sphere radius + palm radius [m]
    palm: bool  #: touch = "palm" (else the hand meshes)
    hand_geoms: np.ndarray  #: geom ids of the hand's collision hulls
    sphere_geoms: np.ndarray  #: geom ids of A, B, C
    substeps: int


@jit
def desired_angles(plant, action, out):
    """Action in [0, 1]^4 (clipped) mapped linearly onto the action ranges [rad]."""
    for j in range(out.shape[0]):
        a = min(max(action[j], 0.0), 1.0)
        out[j] = plant.low[j] + a * (plant.high[j] - plant.low[j])


@jit
def touched_sphere(api, plant):
    """The sphere touched now (the nearest if several): its index in SPHERES, or NO_TOUCH.

    Palm: the palm sphere's gap to each sphere; hand_mesh: MuJoCo's distance between
    the hand's collision hulls and each sphere (within 5 cm)."""
    best, best_gap = NO_TOUCH, 0.0
    for k in range(plant.centres.shape[0]):
        if plant.palm:
            dx = plant.centres[k, 0] - plant.hand[0]
            dy = plant.centres[k, 1] - plant.hand[1]
            dz = plant.centres[k, 2] - plant.hand[2]
            gap = math.sqrt(dx * dx + dy * dy + dz * dz) - plant.reach
        else:
            gap = 0.05
            for h in plant.hand_geoms:
                gap = min(
                    gap,
                    api.geom_distance(plant.model, plant.data, h, plant.sphere_geoms[k], 0.05, 0),
                )
        if gap <= 0.0 and (best == NO_TOUCH or gap < best_gap):
            best, best_gap = k, gap
    return best


@jit
def scene_reset(api, plant, posture, theta):
    """Zero velocity at ``posture`` [rad], the actuators holding it (clipped into the
    action ranges); J0-J3 into ``theta``."""
    api.reset_data(plant.model, plant.data)
    for j in range(posture.shape[0]):
        plant.qpos[plant.qadr[j]] = posture[j]
        plant.ctrl[j] = min(max(posture[j], plant.low[j]), plant.high[j])
    api.forward(plant.model, plant.data)
    for j in range(theta.shape[0]):
        theta[j] = plant.qpos[plant.qadr[j]]


@jit
def scene_step(api, plant, action, theta):
    """One 10 ms control step under ``action`` (``plant.substeps`` MuJoCo steps, then the
    kinematics for the hand); J0-J3 into ``theta``; returns :func:`touched_sphere`."""
    desired_angles(plant, action, plant.ctrl)
    for _ in range(plant.substeps):
        api.step(plant.model, plant.data)
    api.kinematics(plant.model, plant.data)
    for j in range(theta.shape[0]):
        theta[j] = plant.qpos[plant.qadr[j]]
    return touched_sphere(api, plant)


def scene_plant(model, data, icub) -> ScenePlant:
    """The :class:`ScenePlant` of a built model and its data."""
    qadr, dadr = arm_addresses(model)
    f = np.float64
    return ScenePlant(
        model._address,
        data._address,
        data.ctrl,
        data.qpos,
        data.site_xpos[model.site(HAND_SITE).id],
        qadr.astype(np.int64),
        dadr.astype(np.int64),
        np.radians(icub.action_low_deg),
        np.radians(icub.action_high_deg),
        np.radians(icub.start_posture_deg),
        np.array([getattr(icub, f"sphere_{n}") for n in SPHERES], f),
        f(icub.sphere_radius + icub.palm_radius),
        icub.touch == "palm",
        np.array([model.geom(f"{b}_collision").id for b in HAND_MESH_BODIES], np.int64),
        np.array([model.geom(f"sphere_{n}").id for n in SPHERES], np.int64),
        int(icub.substeps),
    )


class ICubScene:
    """The arm plant: reset to a posture, one 10 ms control step, touch outcome (the
    compiled functions above; ``visual=True`` builds the full model for rendering)."""

    def __init__(self, icub, model=None, visual: bool = False):
        mujoco = _mujoco()
        self.mujoco, self.icub, self.api = mujoco, icub, c_api()
        self.visual, self.built = visual, model is None  # built: the model is its config's
        self.model = model if model is not None else build_model(icub, visual=visual)
        self.data = mujoco.MjData(self.model)
        self.plant = scene_plant(self.model, self.data, icub)
        self.qadr, self.dadr = self.plant.qadr, self.plant.dadr
        self.low, self.high = self.plant.low, self.plant.high
        self.site = self.model.site(HAND_SITE).id
        self.centres = self.plant.centres

    def reset(self, posture_deg=None) -> np.ndarray:
        """Zero velocity at ``posture_deg`` (default: the start posture); returns angles [rad]."""
        q = self.plant.start if posture_deg is None else np.radians(np.asarray(posture_deg, float))
        theta = np.zeros(4)
        scene_reset(self.api, self.plant, q, theta)
        return theta

    def desired_angles(self, action) -> np.ndarray:
        """Action in [0, 1]^4 (clipped) mapped linearly onto the action ranges [rad]."""
        out = np.zeros(4)
        desired_angles(self.plant, np.asarray(action, np.float64), out)
        return out

    def step(self, action):
        """One control step; returns (angles [rad], velocities [rad/s], touched sphere or None)."""
        theta = np.zeros(4)
        k = scene_step(self.api, self.plant, np.asarray(action, np.float64), theta)
        return theta, self.data.qvel[self.dadr].copy(), self.touched_name(k)

    @staticmethod
    def touched_name(k: int) -> str | None:
        return None if k == NO_TOUCH else SPHERES[k]

    def hand(self) -> np.ndarray:
        return self.data.site_xpos[self.site].copy()

    def touched(self) -> str | None:
        """The sphere touched now (the nearest if several), or None."""
        return self.touched_name(touched_sphere(self.api, self.plant))

    def render(self, width: int = 640, height: int = 480, camera: str = "front") -> np.ndarray:
        """An rgb_array frame (needs a scene built with ``visual=True`` for the meshes);
        fails with a message naming the fix when no GL backend works."""
        backend = getattr(getattr(self.mujoco, "GLContext", None), "__module__", "")
        if backend == "mujoco.glfw" and not os.environ.get("DISPLAY"):
            # mujoco picks its backend when first imported: imported before terl (or before
            # MUJOCO_GL was set), it took GLFW, which needs a display; terl's MUJOCO_GL=egl
            # came too late to count
            raise RuntimeError(
                "mujoco was imported with its GLFW backend, which needs a display, and "
                "there is none: set MUJOCO_GL=egl before mujoco is first imported (in the "
                f"shell, or at the top of the script), or import terl before mujoco; {GL_HELP}"
            )
        try:
            renderer = self.mujoco.Renderer(self.model, height, width)
        except Exception as err:  # the GL error types differ per backend
            raise RuntimeError(
                f"{GL_HELP} (MUJOCO_GL={os.environ.get('MUJOCO_GL', 'unset')}: {err})"
            ) from None
        try:
            renderer.update_scene(self.data, camera=camera)
            return renderer.render().copy()
        finally:
            renderer.close()
