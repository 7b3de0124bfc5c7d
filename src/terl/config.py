"""Typed, frozen configuration: one object that is also the TOML file and the CLI.

Sections: ``experiment`` (protocol, seeds, models), ``arm`` (eqs. 24-25, docs/spec.md §1),
``targets`` (name -> (x, y) in metres), ``features`` (eq. 1) and ``agent``
(Table 2 and the switches of docs/spec.md §0/§3).  Every field carries its doc, its
default and what values are allowed; bad values raise :class:`ConfigError`
naming the field, the value and what is allowed, before any work starts.

Presets (docs/spec.md §0): ``reproduce`` (the default; the four changes of docs/spec.md §3)
and ``paper`` (every equation as printed).  A preset sets only the fields that
define it (:data:`PRESETS`); every other field keeps its value.  A config whose
defining fields match no preset is labelled ``custom``.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from .kinematics import inverse_kinematics


class ConfigError(ValueError):
    """A configuration value that is not allowed; the message says which and why."""


#: a name that becomes a file or directory name (experiment, task, sweep variant): no
#: '/', no '..', not absolute, no NUL, so it cannot leave the directory it is written in
PATH_PART = re.compile(r"[A-Za-z0-9][A-Za-z0-9._=+,-]*")
PATH_PART_ALLOWED = (
    "letters, digits and . _ = + , - starting with a letter or digit (it names a file or directory)"
)


def is_path_part(name) -> bool:
    return isinstance(name, str) and PATH_PART.fullmatch(name) is not None


def check_path_part(name, what: str) -> None:
    if not is_path_part(name):
        raise ConfigError(f"{what} {name!r} is not allowed: use {PATH_PART_ALLOWED}")


def param(default, doc: str, allowed: str | None = None, check=None, choices=None):
    """A config field with its documentation and validation rule."""
    return field(
        default=default,
        metadata={"doc": doc, "allowed": allowed, "check": check, "choices": choices},
    )


def _positive(x):
    return x > 0


def _non_negative(x):
    return x >= 0


def _unit_interval_open(x):
    return 0 < x < 1


def _range_pair(x):
    return len(x) == 2 and x[0] < x[1]


class _Section:
    """Validation shared by every config section (runs at construction)."""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = _coerce(self._name, f, getattr(self, f.name))
            object.__setattr__(self, f.name, value)
            meta = f.metadata
            choices = meta.get("choices")
            if choices is not None and value not in choices:
                raise ConfigError(
                    f"{self._name}.{f.name} = {value!r} is not allowed: "
                    f"choose one of {', '.join(map(repr, choices))}"
                )
            check = meta.get("check")
            if check is not None and not check(value):
                raise ConfigError(
                    f"{self._name}.{f.name} = {value!r} is not allowed: must be {meta['allowed']}"
                )


def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _coerce(section, f, value):
    """Coerce TOML/CLI values to the field's declared type, or fail clearly."""
    kind = type(f.default)
    where = f"{section}.{f.name} = {value!r}"
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} is not allowed: must be true or false")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} is not allowed: must be a whole number")
        return value
    if kind is float:
        if not _is_number(value):
            raise ConfigError(f"{where} is not allowed: must be a finite number")
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} is not allowed: must be a string")
        return value
    if kind is tuple:
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise ConfigError(f"{where} is not allowed: must be a list")
        items = tuple(value)
        element = type(f.default[0]) if f.default else float  # empty default: numbers
        if element is float:
            if not all(_is_number(i) for i in items):
                raise ConfigError(f"{where} is not allowed: every element must be a number")
            return tuple(float(i) for i in items)
        if not all(isinstance(i, element) and not isinstance(i, bool) for i in items):
            raise ConfigError(f"{where} is not allowed: every element must be a {element.__name__}")
        return items
    return value


@dataclass(frozen=True)
class ArmConfig(_Section):
    """Planar 2-DoF arm (Sec. 3.2, eqs. 24-25, docs/spec.md §1). SI units."""

    _name = "arm"
    M_s: float = param(0.9, "upper-arm mass M_s [kg] (unused by eq. 24)", "> 0", _positive)
    L_s: float = param(0.25, "upper-arm length L_s [m]", "> 0", _positive)
    S_s: float = param(
        0.11, "shoulder to upper-arm centre of mass S_s [m] (unused by eq. 24)", "> 0", _positive
    )
    I_s: float = param(0.065, "upper-arm rotational inertia I_s [kg m^2]", "> 0", _positive)
    B_s: float = param(0.08, "shoulder viscosity B_s [N m s/rad]", ">= 0", _non_negative)
    M_e: float = param(1.1, "forearm mass M_e [kg]", "> 0", _positive)
    L_e: float = param(0.35, "forearm length L_e [m]", "> 0", _positive)
    S_e: float = param(0.15, "elbow to forearm centre of mass S_e [m]", "> 0", _positive)
    I_e: float = param(0.1, "forearm rotational inertia I_e [kg m^2]", "> 0", _positive)
    B_e: float = param(0.08, "elbow viscosity B_e [N m s/rad]", ">= 0", _non_negative)
    K_p: float = param(25.0, "PD proportional gain K_p, eq. 25 [N m/rad]", ">= 0", _non_negative)
    K_d: float = param(4.0, "PD derivative gain K_d, eq. 25 [N m s/rad]", ">= 0", _non_negative)
    dt: float = param(
        0.01,
        "integration and control step [s] (one RK4 step per control step)",
        "> 0 and <= 0.1",
        lambda x: 0 < x <= 0.1,
    )
    shoulder_range_deg: tuple = param(
        (-100.0, 30.0),
        "shoulder joint range [deg] (0 = upper arm forward, anticlockwise positive)",
        "[low, high] with low < high",
        _range_pair,
    )
    elbow_range_deg: tuple = param(
        (0.0, 160.0),
        "elbow joint range [deg] (0 = straight arm)",
        "[low, high] with low < high",
        _range_pair,
    )
    reach_radius: float = param(
        0.03, "hand-target distance that counts as reached [m]", "> 0", _positive
    )
    timeout: int = param(600, "trial timeout T' [steps] (Table 2)", ">= 1", lambda x: x >= 1)


@dataclass(frozen=True)
class FeatureConfig(_Section):
    """State features, eq. 1 (docs/spec.md §2)."""

    _name = "features"
    grid_size: int = param(
        21, "centres per joint (D = grid_size^2; Table 2: 21)", ">= 2", lambda x: x >= 2
    )
    sigma2: float = param(1.0, "width sigma_f^2 of eq. 1, in feature units", "> 0", _positive)
    distance: str = param(
        "euclidean",
        "'euclidean' (eq. 1 as printed, unsquared) or 'squared'",
        choices=("euclidean", "squared"),
    )
    units: str = param(
        "degrees", "joint angle units of the feature space", choices=("degrees", "radians", "unit")
    )
    tolerance: float = param(
        1e-12,
        "features below tolerance x the largest are set to 0 "
        "(error bound D x tolerance; 0 = dense, exact eq. 1)",
        ">= 0 and < 1e-3",
        lambda x: 0 <= x < 1e-3,
    )


@dataclass(frozen=True)
class AgentConfig(_Section):
    """TERL hyperparameters (Table 2) and every docs/spec.md §3 switch. Defaults: ``reproduce``."""

    _name = "agent"
    n_experts: int = param(
        10, "E, experts in the actor and in the critic (TERL/TERLs)", ">= 1", lambda x: x >= 1
    )
    kappa: float = param(0.01, "soft-max temperature kappa, eqs. 3 and 9", "> 0", _positive)
    sigma2_actor_gating: float = param(0.5, "sigma_AG^2, eq. 14", "> 0", _positive)
    sigma2_critic_gating: float = param(0.5, "sigma_CG^2, eq. 19", "> 0", _positive)
    gamma: float = param(0.99, "discount factor gamma, eq. 12", "in (0, 1]", lambda x: 0 < x <= 1)
    eta_actor_gating: float = param(3.0, "eta^AG, eq. 16", ">= 0", _non_negative)
    eta_critic_gating: float = param(1.0, "eta^CG, eq. 21", ">= 0", _non_negative)
    eta_actor: float = param(1.2, "eta^A, eq. 18", ">= 0", _non_negative)
    eta_critic: float = param(0.012, "eta^C, eq. 22", ">= 0", _non_negative)
    epsilon: float = param(
        10.0,
        "noise amplitude epsilon, eq. 23 (paper: 20; docs/spec.md §3.2: 10)",
        ">= 0",
        _non_negative,
    )
    tau: float = param(0.01, "noise filter constant tau, eq. 23", "in (0, 1)", _unit_interval_open)
    exploitation_steps: int = param(
        100, "M, last step of the exploitation phase (Sec. 2.3.8)", ">= 0", _non_negative
    )
    v: float = param(0.95, "u_t during the exploitation phase", "in [0, 1]", lambda x: 0 <= x <= 1)
    beta: float = param(
        0.03, "decay of u_t in the exploration phase", "in [0, 1]", lambda x: 0 <= x <= 1
    )
    zeta: float = param(6.0, "zeta of eq. 17", "> 1", lambda x: x > 1)
    learning_ranks: int = param(
        4,
        "ranks 0 .. learning_ranks-1 learn, eq. 17 "
        "(4 gives the paper's 0.834, 0.139, 0.023, 0.004, 0, ...)",
        ">= 1",
        lambda x: x >= 1,
    )
    freeze_threshold: float = param(
        0.9,
        "prior above which an expert's learning rate is 0 (Sec. 2.3.7)",
        "in (0, 1]",
        lambda x: 0 < x <= 1,
    )
    noise: str = param(
        "centred",
        "executed action: 'centred' a = a^A + (1-u) a^N "
        "(docs/spec.md §3.2) or 'eq7' a = u a^A + (1-u) a^N (as printed)",
        choices=("centred", "eq7"),
    )
    learn_actor_bias: bool = param(
        True,
        "train the actor bias with eq. 18, feature = 1 "
        "(docs/spec.md §3.1; printed eq. 18 has no bias update)",
    )
    learn_critic_bias: bool = param(
        False, "train the critic bias with eq. 22, feature = 1 (off in both presets, as printed)"
    )
    eq16_posterior: str = param(
        "h_t",
        "posterior in eq. 16: 'h_t' (docs/spec.md §3.3) or 'h_t-1' (as printed)",
        choices=("h_t", "h_t-1"),
    )
    freeze_scope: str = param(
        "other_tasks",
        "Sec. 2.3.7 freezing keyed on the prior of "
        "'other_tasks' (already trained; frozen experts leave the eq. 17 "
        "ranking, docs/spec.md §3.4) or of the 'current_task' (literal)",
        choices=("other_tasks", "current_task"),
    )
    bootstrap_timeout: bool = param(
        False, "v_T = v(s_T) at timeout instead of 0 (eqs. 12-13 set 0)"
    )
    noise_reset: bool = param(True, "reset the noise generator a^N to 0 at each trial start")
    recruit_copy: bool = param(
        True,
        "after a failed learning trial of a task that fails most "
        "of its trials (recruit_failure_rate), a task whose prior "
        "concentrates (> freeze_threshold) on an expert frozen for another "
        "task copies it into the free expert least used by other tasks "
        "and learns on the copy (D37; needs freeze_scope "
        "'other_tasks')",
    )
    failure_memory: float = param(
        0.1,
        "lambda of each task's running failure rate phi over its "
        "learning trials, phi <- phi + lambda (failed - phi) "
        "(D39b; 1 = the last trial only)",
        "in (0, 1]",
        lambda x: 0 < x <= 1,
    )
    failure_exploration: bool = param(
        False,
        "each task's exploitation phase shrinks with its "
        "failure rate phi: u_t = v only for t <= M (1 - phi), so "
        "the exploration phase of Sec. 2.3.8 starts early in the "
        "trials of a task that keeps failing, short trials "
        "included (D62)",
    )
    failure_clock: bool = param(
        True,
        "the clock of Sec. 2.3.8's exploitation phase runs on "
        "across a task's learning trials that end by an event without "
        "reward (an obstacle, another target): the next trial starts "
        "as many steps into the schedule as that run of trials lasted, "
        "at most M (D71; no effect where trials end only on "
        "success or timeout, as in 2D)",
    )
    recruit_failure_rate: float = param(
        0.2,
        "recruit_copy acts only while the task's failure "
        "rate phi exceeds this (D39b; 0.2 releases "
        "near-miss lock-ins, D75)",
        "in [0, 1)",
        lambda x: 0 <= x < 1,
    )
    freeze_failure_rate: float = param(
        0.2,
        "freeze_scope 'other_tasks': another task freezes its experts "
        "(prior > freeze_threshold) only while its failure rate phi is at "
        "most this, i.e. once it counts as learned (D85; 1 = any task with "
        "learning trials, D8; no effect with freeze_scope 'current_task', as in "
        "the paper preset)",
        "in [0, 1]",
        lambda x: 0 <= x <= 1,
    )
    freeze_after_trials: int = param(
        50,
        "freeze_scope 'other_tasks': a task that does not yet count as learned "
        "(freeze_failure_rate) freezes its experts for the others anyway once it has had "
        "this many learning trials, so that similar tasks share an expert for a while "
        "and then separate (D96: 50; 0 = never, D85 alone; no effect with freeze_scope "
        "'current_task')",
        ">= 0",
        lambda x: x >= 0,
    )
    gating_distance: str = param(
        "unit",
        "units of eq. 14's distance ||a - a^A_e||: 'unit', "
        "the actor's [0, 1] outputs, or 'plant', the plant's action "
        "units (radians of desired joint angle on both arms; a Gymnasium "
        "env's Box units), in which sigma_AG^2 is then read (D75)",
        choices=("unit", "plant"),
    )
    baseline_rate: str = param(
        "main_expert",
        "g^L of SIM's and EXP's one expert per task: 'one' or "
        "'main_expert', eq. 17's rank-0 share as TERL's main expert "
        "(0.834; D38)",
        choices=("one", "main_expert"),
    )
    actor_weight_init: float = param(
        0.2, "TERL/SIM/EXP actor weights ~ U[-x, x]", ">= 0", _non_negative
    )
    actor_bias_init: float = param(
        0.1, "TERL/SIM/EXP actor biases ~ U[-x, x]", ">= 0", _non_negative
    )
    scattered_bias_init: float = param(
        1.0, "TERLs actor biases ~ U[-x, x] (weights 0)", ">= 0", _non_negative
    )

    def __post_init__(self):
        super().__post_init__()
        if self.recruit_copy and self.freeze_scope != "other_tasks":
            raise ConfigError(
                f"agent.recruit_copy = true is not allowed with agent.freeze_scope "
                f"= {self.freeze_scope!r}: copies recruit experts frozen for other "
                f"tasks (freeze_scope 'other_tasks'); set agent.recruit_copy = false"
            )


def _four(x):
    return len(x) == 4


def _three(x):
    return len(x) == 3


@dataclass(frozen=True)
class ICubConfig(_Section):
    """The iCub right arm in MuJoCo (Sec. 3.5, docs/spec.md §7). Robot root frame: x backward,
    y right, z up [m]; angles in degrees; joints J0-J3 = shoulder pitch, roll, yaw, elbow."""

    _name = "icub"
    variant: str = param(
        "iCubGenova04", "icub-models robot variant (iCubGazeboV2_5 pads small inertias)"
    )
    action_low_deg: tuple = param(
        (-80.0, 10.0, -10.0, 20.0), "J0-J3 desired angle for action 0", "4 numbers", _four
    )
    action_high_deg: tuple = param(
        (-15.0, 110.0, 75.0, 85.0), "J0-J3 desired angle for action 1", "4 numbers", _four
    )
    start_posture_deg: tuple = param(
        (-90.0, 100.0, 90.0, 6.0), "J0-J3 at every trial start (Sec. 3.5)", "4 numbers", _four
    )
    kp: tuple = param(
        (1.25, 1.25, 0.625, 0.5),
        "PD position gains of J0-J3 [N m/rad] (critically damped; D67)",
        "4 numbers > 0",
        lambda x: _four(x) and min(x) > 0,
    )
    timestep: float = param(0.002, "MuJoCo time step [s]", "in (0, 0.01]", lambda x: 0 < x <= 0.01)
    substeps: int = param(
        5, "MuJoCo steps per control step (5 x 2 ms = the paper's 10 ms)", ">= 1", lambda x: x >= 1
    )
    sphere_A: tuple = param(
        (-0.413, 0.191, 0.185), "obstacle sphere A centre [m] (D63)", "3 numbers", _three
    )
    sphere_B: tuple = param(
        (-0.407, 0.023, 0.148), "target sphere B centre [m] (D63)", "3 numbers", _three
    )
    sphere_C: tuple = param(
        (-0.437, 0.106, 0.229),
        "target sphere C centre [m] (D95: beside B's trained route, as hard as B for EXP)",
        "3 numbers",
        _three,
    )
    sphere_radius: float = param(0.0175, "sphere radius [m] (diameter 3.5 cm)", "> 0", _positive)
    touch: str = param(
        "palm",
        "what touches a sphere: 'palm' (a sphere of palm_radius at the "
        "hand frame) or 'hand_mesh' (the hand and wrist collision hulls, which "
        "cannot tell B from C)",
        choices=("palm", "hand_mesh"),
    )
    palm_radius: float = param(0.02, "radius of the palm touch sphere [m]", "> 0", _positive)
    obstacle_reward: float = param(-0.5, "reward for touching the obstacle A (Sec. 3.5)")
    timeout: int = param(800, "trial timeout T' [steps] (Table 2, 3D)", ">= 1", lambda x: x >= 1)


def _numbers(x):
    return all(math.isfinite(v) for v in x)


@dataclass(frozen=True)
class GymConfig(_Section):
    """Any Gymnasium environment as the plant of the lanes (``experiment.plant = 'gym'``):
    each task name of ``experiment.tasks`` is passed as ``reset(options={task_option:
    name})``; eq. 1's grid spans the observation (a ``Box``, or a ``Dict``'s finite
    ``Box`` entries); TERL's [0, 1] outputs are mapped onto the ``Box`` action space."""

    _name = "gym"
    env_id: str = param(
        "",
        "Gymnasium id of the environment ('module:Name-v0' imports "
        "module first, which registers it); needed with plant 'gym'",
    )
    task_option: str = param("task", "the reset option that names the task")
    timeout: int = param(
        200,
        "trial timeout T' [steps] (the env is made with this max_episode_steps)",
        ">= 1",
        lambda x: x >= 1,
    )
    feature_low: tuple = param(
        (),
        "low end of eq. 1's grid per observation entry (empty: "
        "the observation space's bounds, which must then be finite)",
        "a list of finite numbers",
        _numbers,
    )
    feature_high: tuple = param(
        (),
        "high end of eq. 1's grid per observation entry (empty: the observation space's bounds)",
        "a list of finite numbers",
        _numbers,
    )

    def __post_init__(self):
        super().__post_init__()
        if len(self.feature_low) != len(self.feature_high):
            raise ConfigError(
                f"gym.feature_low and gym.feature_high need the same length; got "
                f"{len(self.feature_low)} and {len(self.feature_high)}"
            )


#: the Meta-World trial timeout's upper bound: Continual World's episode (Meta-World's is 500)
METAWORLD_MAX_TIMEOUT = 200
#: D80: how TERL's action drives Meta-World's hand
METAWORLD_ACTION_MAPS = ("equilibrium_point", "move")
#: D81: the paper's reward alone, or with potential-based shaping
METAWORLD_REWARDS = ("success", "shaped")
#: D82: the six goals (indices into MT1("reach-v3", seed=0).train_tasks) of tools/metaworld_goals.py
METAWORLD_GOALS = (12, 42, 3, 47, 30, 46)


def _goal_indices(x):
    return len(x) >= 1 and all(0 <= i < 50 for i in x) and len(set(x)) == len(x)


@dataclass(frozen=True)
class MetaWorldConfig(_Section):
    """Meta-World's reaching task with one goal per task (``experiment.plant = 'metaworld'``,
    :mod:`terl.envs.metaworld_reach`): the i-th task of ``experiment.tasks`` (in order of first
    appearance) is goal ``goals[i]`` of ``metaworld.MT1(task, seed=seed).train_tasks``; eq. 1's
    grid spans ``feature_low`` ... ``feature_high`` of the hand's position."""

    _name = "metaworld"
    task: str = param("reach-v3", "the Meta-World MT1 task whose goal variants are the tasks")
    seed: int = param(
        0, "seed of metaworld.MT1(task, seed=...), which draws its 50 goals", ">= 0", _non_negative
    )
    goals: tuple = param(
        METAWORLD_GOALS,
        "goal index of each task (indices into MT1's train_tasks, D82's rule)",
        "distinct whole numbers in 0 ... 49",
        _goal_indices,
    )
    timeout: int = param(
        METAWORLD_MAX_TIMEOUT,
        "trial timeout T' [steps]",
        f"1 ... {METAWORLD_MAX_TIMEOUT} (Continual World's episode)",
        lambda x: 1 <= x <= METAWORLD_MAX_TIMEOUT,
    )
    reward: str = param(
        "shaped",
        "'success': 1 and the trial's end at Meta-World's success (the paper's reward); "
        "'shaped': plus potential-based shaping gamma Phi(s') - Phi(s), "
        "Phi = -shaping_scale |tcp - goal|, gamma = agent.gamma (D81)",
        choices=METAWORLD_REWARDS,
    )
    shaping_scale: float = param(
        10.0, "k of the shaping potential Phi = -k |tcp - goal| [1/m] (D81)", "> 0", _positive
    )
    action_map: str = param(
        "equilibrium_point",
        "'equilibrium_point': TERL's action is the desired hand (mocap) position, reached at "
        "<= 1 cm per step (D80); 'move': Meta-World's own per-step move",
        choices=METAWORLD_ACTION_MAPS,
    )
    feature_low: tuple = param(
        (-0.25, 0.45, 0.0),
        "low end of eq. 1's grid over the hand's x, y, z [m] (the start and every goal inside)",
        "3 numbers",
        _three,
    )
    feature_high: tuple = param(
        (0.25, 1.0, 0.4),
        "high end of eq. 1's grid over the hand's x, y, z [m]",
        "3 numbers",
        _three,
    )

    def __post_init__(self):
        super().__post_init__()
        if not all(lo < hi for lo, hi in zip(self.feature_low, self.feature_high)):
            raise ConfigError(
                f"metaworld.feature_low = {list(self.feature_low)} must lie below "
                f"metaworld.feature_high = {list(self.feature_high)} in every entry"
            )


#: Preset name -> the agent fields that define it (docs/spec.md §0, §3): a preset sets these and
#: nothing else.  ``reproduce`` is also the agent defaults.
_PAPER = {
    "noise": "eq7",
    "epsilon": 20.0,
    "learn_actor_bias": False,
    "eq16_posterior": "h_t-1",
    "freeze_scope": "current_task",
    "recruit_copy": False,
    "baseline_rate": "one",
    "failure_clock": False,
}
PRESETS: dict[str, dict[str, Any]] = {
    "reproduce": {key: AgentConfig.__dataclass_fields__[key].default for key in _PAPER},
    "paper": _PAPER,
}
#: The label of a config whose preset-defining fields match no preset.
CUSTOM = "custom"


#: Agent fields an experiment's protocol sets for every preset, like Table 2's 3D column
#: (D66); a config of that experiment with them keeps its preset's label.
PROTOCOL_AGENT_FIELDS: dict[str, dict[str, Any]] = {"icub": {"learn_actor_bias": False}}


def preset_label(agent: AgentConfig, declared: str, experiment: str = "") -> str:
    """``declared`` if ``agent`` has its defining values (with ``experiment``'s protocol
    fields, :data:`PROTOCOL_AGENT_FIELDS`), else the preset it matches, else ``custom``."""
    protocol = PROTOCOL_AGENT_FIELDS.get(experiment, {})

    def matches(name):
        return all(getattr(agent, k) == v for k, v in {**PRESETS[name], **protocol}.items())

    if declared in PRESETS and matches(declared):
        return declared
    return next((name for name in PRESETS if matches(name)), CUSTOM)


MODELS = ("SIM", "EXP", "TERL", "TERLs")
#: D83: Stable-Baselines3 SAC baselines (``terl[baselines]``), lanes of the gym and metaworld
#: plants: one SAC fine-tuned across tasks, one SAC per task
BASELINES = ("SAC-FT", "SAC-ST")
#: every model a lane can run
LANE_MODELS = MODELS + BASELINES
#: the plants a baseline runs on
BASELINE_PLANTS = ("gym", "metaworld")


def _known_models(models):
    return (
        len(models) >= 1
        and all(m in LANE_MODELS for m in models)
        and len(set(models)) == len(models)
    )


def _seed_list(seeds):
    return len(seeds) >= 1 and all(s >= 0 for s in seeds) and len(set(seeds)) == len(seeds)


@dataclass(frozen=True)
class ExperimentConfig(_Section):
    """Which tasks, in which order, for how many trials, models and seeds (docs/spec.md §5)."""

    _name = "experiment"
    name: str = param(
        "similar",
        "experiment name (a protocol: same, similar, different, six-tasks, interleaved)",
        PATH_PART_ALLOWED,
        is_path_part,
    )
    plant: str = param(
        "planar",
        "the arm: 'planar' (Sec. 3.2), 'icub' (Sec. 3.5; tasks B "
        "and C, the [icub] section) or 'gym' (any Gymnasium environment, the "
        "[gym] section) or 'metaworld' (Meta-World's reaching goals as tasks, the "
        "[metaworld] section)",
        choices=("planar", "icub", "gym", "metaworld"),
    )
    schedule: str = param(
        "sequential",
        "'sequential': the tasks in blocks, in order; "
        "'interleaved': one block whose trials each draw a task uniformly",
        choices=("sequential", "interleaved"),
    )
    tasks: tuple = param(
        ("C", "D"),
        "task (target) names, in order",
        f"a non-empty list of target names, each of {PATH_PART_ALLOWED}",
        lambda x: len(x) >= 1 and all(map(is_path_part, x)),
    )
    trials_per_task: tuple = param(
        (400, 400),
        "learning trials of each task (interleaved: one entry, the total number of trials)",
        "a list of whole numbers >= 1",
        lambda x: len(x) >= 1 and all(n >= 1 for n in x),
    )
    forgetting_trials: int = param(
        50,
        "frozen trials of every learned task after each task (Fig. 4; 0 = no forgetting test)",
        ">= 0",
        _non_negative,
    )
    models: tuple = param(
        MODELS,
        "models to run (SAC-FT, SAC-ST: the gym and metaworld plants, terl[baselines])",
        f"distinct names among {', '.join(LANE_MODELS)}",
        _known_models,
    )
    seeds: tuple = param(
        tuple(range(10)),
        "seeds, one lane per seed and model",
        "distinct whole numbers >= 0",
        _seed_list,
    )


#: docs/spec.md §1: the four-target tests (A = B: same mapping; C-D 8.1 cm; A-D 28 cm).
FOUR_TARGETS = {"A": (0.35, 0.01), "B": (0.35, 0.01), "C": (0.39, 0.31), "D": (0.46, 0.27)}
#: docs/spec.md §1: the six-target test (Fig. 6) as read from the text alone, clusters {A, C, E}
#: and {B, D, F}.
SIX_TARGETS_SPEC = {
    "A": (0.35, 0.01),
    "B": (0.46, 0.27),
    "C": (0.41, 0.045),
    "D": (0.39, 0.30),
    "E": (0.35, 0.08),
    "F": (0.40, 0.23),
}
#: D74: the six targets derived from the paper's transfer structure
#: (:func:`terl.analysis.transfer_geometry.derive_six_targets`, tools/six_task_targets.py)
SIX_TARGETS_TRANSFER = {
    "A": (0.35, 0.01),
    "B": (0.46, 0.27),
    "C": (0.362, -0.079),
    "D": (0.372, 0.359),
    "E": (0.286, 0.07),
    "F": (0.52, 0.211),
}
#: named target sets (``--targets NAME``)
TARGET_SETS = {
    "four": FOUR_TARGETS,
    "six-spec": SIX_TARGETS_SPEC,
    "six-transfer": SIX_TARGETS_TRANSFER,
}

SECTIONS = {
    "experiment": ExperimentConfig,
    "arm": ArmConfig,
    "features": FeatureConfig,
    "agent": AgentConfig,
    "icub": ICubConfig,
    "gym": GymConfig,
    "metaworld": MetaWorldConfig,
}


@dataclass(frozen=True)
class Config:
    """A complete, validated run configuration."""

    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)
    arm: ArmConfig = field(default_factory=ArmConfig)
    features: FeatureConfig = field(default_factory=FeatureConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    icub: ICubConfig = field(default_factory=ICubConfig)
    gym: GymConfig = field(default_factory=GymConfig)
    metaworld: MetaWorldConfig = field(default_factory=MetaWorldConfig)
    targets: dict = field(default_factory=lambda: dict(FOUR_TARGETS))
    preset: str = "reproduce"

    def __post_init__(self):
        if self.preset not in (*PRESETS, CUSTOM):
            raise ConfigError(
                f"preset = {self.preset!r} is not allowed: choose one of "
                f"{', '.join(map(repr, PRESETS))} (or {CUSTOM!r})"
            )
        # the label always tells the truth about the defining fields (e.g. after a --set)
        object.__setattr__(
            self, "preset", preset_label(self.agent, self.preset, self.experiment.name)
        )
        targets = {}
        for name, xy in self.targets.items():
            check_path_part(name, "target name")
            if isinstance(xy, (str, bytes)) or len(xy) != 2 or not all(map(_is_number, xy)):
                raise ConfigError(
                    f"targets.{name} = {xy!r} is not allowed: must be [x, y] in metres"
                )
            targets[name] = (float(xy[0]), float(xy[1]))
            self._check_reachable(name, targets[name])
        object.__setattr__(self, "targets", targets)
        exp = self.experiment
        names = ("B", "C") if exp.plant == "icub" else tuple(targets)
        if exp.plant == "gym" and not self.gym.env_id:
            raise ConfigError(
                "experiment.plant = 'gym' needs gym.env_id, the Gymnasium id of the environment"
            )
        baselines = [m for m in exp.models if m in BASELINES]
        if baselines and exp.plant not in BASELINE_PLANTS:
            raise ConfigError(
                f"experiment.models contains {', '.join(baselines)}, which run on the "
                f"{' and '.join(BASELINE_PLANTS)} plants only, not on experiment.plant = "
                f"{exp.plant!r}"
            )
        if exp.plant == "metaworld" and len(self.tasks) != len(self.metaworld.goals):
            raise ConfigError(
                f"metaworld.goals = {list(self.metaworld.goals)} is not allowed: needs one goal "
                f"per task of experiment.tasks ({len(self.tasks)}: {', '.join(self.tasks)})"
            )
        # a gym or Meta-World env names its own tasks
        for task in exp.tasks if exp.plant in ("planar", "icub") else ():
            if task not in names:
                raise ConfigError(
                    f"experiment.tasks contains {task!r}, which is not a target: "
                    f"defined targets are {', '.join(names)}"
                )
        if exp.schedule == "sequential" and len(exp.trials_per_task) != len(exp.tasks):
            raise ConfigError(
                f"experiment.trials_per_task = {list(exp.trials_per_task)} is not "
                f"allowed: needs one entry per task ({len(exp.tasks)})"
            )
        if exp.schedule == "interleaved" and len(exp.trials_per_task) != 1:
            raise ConfigError(
                f"experiment.trials_per_task = {list(exp.trials_per_task)} is not "
                f"allowed with schedule 'interleaved': needs one entry, the total "
                f"number of trials"
            )

    def _check_reachable(self, name, xy):
        arm = self.arm
        ik = inverse_kinematics(arm.L_s, arm.L_e, *xy)
        lo_s, hi_s = arm.shoulder_range_deg
        lo_e, hi_e = arm.elbow_range_deg
        ok = (
            ik is not None
            and lo_s <= math.degrees(ik[0]) <= hi_s
            and lo_e <= math.degrees(ik[1]) <= hi_e
        )
        if not ok:
            raise ConfigError(
                f"targets.{name} = {list(xy)} is not allowed: it is outside the "
                f"arm's reach (links {arm.L_s} + {arm.L_e} m, shoulder "
                f"{list(arm.shoulder_range_deg)} deg, elbow "
                f"{list(arm.elbow_range_deg)} deg)"
            )

    @property
    def timeout(self) -> int:
        """The trial timeout T' of the experiment's plant [steps]."""
        plant = self.experiment.plant
        timeouts = {"icub": self.icub.timeout, "gym": self.gym.timeout}
        timeouts["metaworld"] = self.metaworld.timeout
        return timeouts.get(plant, self.arm.timeout)

    @property
    def tasks(self) -> tuple[str, ...]:
        """Distinct task names in order of first appearance (task index = position)."""
        return tuple(dict.fromkeys(self.experiment.tasks))

    def to_dict(self) -> dict:
        out = {"preset": self.preset}
        for name in SECTIONS:
            out[name] = {
                f.name: _plain(getattr(getattr(self, name), f.name))
                for f in dataclasses.fields(getattr(self, name))
            }
        out["targets"] = {k: list(v) for k, v in self.targets.items()}
        return out

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    @classmethod
    def from_dict(cls, data: dict) -> Config:
        data = dict(data)
        unknown = set(data) - set(SECTIONS) - {"targets", "preset"}
        if unknown:
            raise ConfigError(
                f"unknown config section(s) {sorted(unknown)}; allowed: "
                f"{', '.join([*SECTIONS, 'targets', 'preset'])}"
            )
        kwargs = {"preset": data.get("preset", "reproduce")}
        for name, section in SECTIONS.items():
            values = data.get(name, {})
            names = {f.name for f in dataclasses.fields(section)}
            for key in values:
                if key not in names:
                    raise ConfigError(
                        f"unknown config key '{name}.{key}'; allowed keys of "
                        f"[{name}]: {', '.join(sorted(names))}"
                    )
            kwargs[name] = section(**values)
        if "targets" in data:
            kwargs["targets"] = data["targets"]
        return cls(**kwargs)

    @classmethod
    def from_toml(cls, path: str | Path) -> Config:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise ConfigError(f"config file {str(path)!r} does not exist") from None
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"config file {str(path)!r} is not valid TOML: {err}") from None
        return cls.from_dict(data)


def _plain(value):
    return list(value) if isinstance(value, tuple) else value


def parse_assignment(text: str) -> tuple[str, str, Any]:
    """``section.key=value`` -> (section, key, value); value parsed as TOML, else a string."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise ConfigError(
            f"--set {text!r} is not allowed: use section.key=value, e.g. agent.eta_actor=1.0"
        )
    key, raw = text.split("=", 1)
    section, name = key.strip().split(".", 1)
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return section, name, value


def apply_overrides(config: Config, assignments) -> Config:
    """Return ``config`` with each ``section.key=value`` assignment applied and validated."""
    data = config.to_dict()
    for text in assignments:
        section, name, value = parse_assignment(text)
        if section == "targets":
            data["targets"][name] = value
            continue
        if section not in SECTIONS:
            raise ConfigError(
                f"unknown config section {section!r} in --set {text!r}; allowed: "
                f"{', '.join([*SECTIONS, 'targets'])}"
            )
        data[section][name] = value
    return Config.from_dict(data)


def _check_preset(preset: str) -> None:
    if preset not in PRESETS:
        raise ConfigError(
            f"preset = {preset!r} is not allowed: choose one of {', '.join(map(repr, PRESETS))}"
        )


def with_preset(config: Config, preset: str) -> Config:
    """``config`` with the defining fields of ``preset`` set; every other field is kept."""
    _check_preset(preset)
    data = config.to_dict()
    data["agent"].update(PRESETS[preset])
    data["preset"] = preset
    return Config.from_dict(data)


def preset_conflicts(config: Config, preset: str) -> list[str]:
    """One line per field of ``config`` that was set by hand (it differs from the value of
    ``config``'s own preset; of ``reproduce``, the defaults, for a custom config) and that
    ``preset`` overrides with another value."""
    _check_preset(preset)
    own = PRESETS.get(config.preset, PRESETS["reproduce"])
    lines = []
    for key, value in PRESETS[preset].items():
        current = getattr(config.agent, key)
        if current != value and current != own[key]:
            lines.append(
                f"--preset {preset} sets agent.{key} = {value!r}, replacing the "
                f"config's {current!r}"
            )
    return lines


def field_docs() -> list[tuple[str, str, str]]:
    """(key, default, doc) for every config field, for ``--help`` and the docs."""
    rows = []
    for name, section in SECTIONS.items():
        for f in dataclasses.fields(section):
            doc = f.metadata["doc"]
            if f.metadata.get("allowed"):
                doc += f"; allowed: {f.metadata['allowed']}"
            if f.metadata.get("choices"):
                doc += f"; one of {', '.join(f.metadata['choices'])}"
            rows.append((f"{name}.{f.name}", repr(_plain(f.default)), doc))
    rows.append(
        (
            "targets.NAME",
            "A..D of docs/spec.md §1",
            "target centre [x, y] in metres (shoulder frame)",
        )
    )
    rows.append(
        (
            "preset",
            "'reproduce'",
            f"label of the preset-defining agent fields: one of "
            f"{', '.join(PRESETS)}, or {CUSTOM} when they match no preset (set "
            f"automatically)",
        )
    )
    return rows
