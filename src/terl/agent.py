"""The public TERL agent: any multi-task Gymnasium environment, one trial at a time.

::

    env = gym.make("terl/PlanarArmReach-v0")
    agent = TERL(env.observation_space, env.action_space, n_tasks=4, model="TERL", seed=0)
    obs, info = env.reset(options={"task": "C"})
    action = agent.start(obs, task=2)          # a trial of task 2 begins; no learning at t = 0
    while True:
        obs, reward, terminated, truncated, info = env.step(action)
        action = agent.step(obs, reward, terminated, truncated)   # eqs. 12-22, next action
        if terminated or truncated:
            break

The agent runs the same compiled functions as the experiment lanes
(:func:`terl.kernel.equations.agent_start`, :func:`terl.kernel.equations.agent_step`); its
random stream, weights and buffers are those of a lane with the same seed and model
(:mod:`terl.seeding`), so it reproduces a lane's trials bit for bit when the
environment draws the same start postures (``tests/test_api.py``).

Features (eq. 1): by default a Gaussian grid over the observation entries with
finite bounds (a ``Dict`` space: its finite ``Box`` entries, in key order; the
arms: the joint angles), or over given ranges (``feature_range``), or a user
feature map.  Actions: TERL's [0, 1] outputs mapped affinely onto the ``Box``
action space.  ``terminated`` ends a trial with v_T = 0 (eqs. 12-13), ``truncated``
is the timeout T' (v_T = 0 too, unless ``bootstrap_timeout``).
"""

from __future__ import annotations

import dataclasses
import io
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
from gymnasium import spaces

from .adapters import (
    MAX_FEATURES,
    action_bounds,
    feature_range_arrays,
    inputs_from_spec,
    observation_inputs,
    to_action_space,
)
from .config import MODELS, PRESETS, AgentConfig, Config, ConfigError, FeatureConfig
from .kernel.equations import (
    NONFINITE_QUANTITY,
    STATUS_OK,
    AgentState,
    NumericalError,
    Scratch,
    make_scratch,
)
from .kernel.features import FeatureGrid, make_grid
from .kernel.models import adopt_saved, agent_params, initial_state, renamed_saved
from .seeding import agent_generator


def generic_feature_defaults(grid_size: int) -> dict:
    """Eq. 1 for inputs that are not joint angles: each input range mapped onto [0, 1], the
    squared distance, sigma_f = the grid spacing (neighbouring Gaussians overlap)."""
    return {"units": "unit", "distance": "squared", "sigma2": (1.0 / (grid_size - 1)) ** 2}


def _sections(preset: str, fields: dict, features, angular: bool):
    """The agent and feature sections from a preset and keyword fields, validated with the
    config's messages (unknown or bad fields raise :class:`ConfigError`)."""
    if preset not in PRESETS:
        raise ConfigError(
            f"preset = {preset!r} is not allowed: choose one of {', '.join(map(repr, PRESETS))}"
        )
    if isinstance(features, FeatureConfig):
        features = {k: getattr(features, k) for k in FeatureConfig.__dataclass_fields__}
    features = dict(features or {})
    if not angular:  # the paper's grid is in degrees of joint angles; other inputs differ
        grid_size = features.get(
            "grid_size", FeatureConfig.__dataclass_fields__["grid_size"].default
        )
        features = {**generic_feature_defaults(grid_size), **features}
    config = Config.from_dict(
        {"preset": preset, "agent": {**PRESETS[preset], **fields}, "features": features}
    )
    return config.agent, config.features, config.preset


#: step-state buffers renamed since files were first saved: {new name: saved name}
SCRATCH_RENAMED = {"v_global": "v"}


class TERL:
    """A TERL (or TERLs, SIM, EXP) agent for ``n_tasks`` tasks of one environment.

    ``model``: TERL, TERLs, SIM or EXP; ``preset``: reproduce or paper; ``features``:
    ``features.*`` fields (dict or :class:`terl.config.FeatureConfig`); every
    ``agent.*`` config field as a keyword (``n_experts=30``, ``epsilon=20.0``, ...).
    ``feature_range`` = (low, high) sets eq. 1's grid box for a Box observation with
    unbounded entries; ``inputs(obs) -> (I,) array`` chooses eq. 1's inputs yourself (e.g.
    joint angles from their sines and cosines; ``feature_range`` is then their box);
    ``feature_map(obs) -> (D,) array`` replaces eq. 1 altogether (then ``n_features`` = D).
    """

    def __init__(
        self,
        observation_space,
        action_space,
        n_tasks: int,
        model: str = "TERL",
        seed: int = 0,
        preset: str = "reproduce",
        features=None,
        feature_range=None,
        inputs: Callable | None = None,
        feature_map: Callable | None = None,
        n_features: int | None = None,
        **agent_fields,
    ):
        if model not in MODELS:
            raise ConfigError(f"model {model!r} is not allowed: choose one of {', '.join(MODELS)}")
        if isinstance(n_tasks, bool) or not (
            isinstance(n_tasks, (int, np.integer)) and n_tasks >= 1
        ):
            raise ConfigError(f"n_tasks = {n_tasks!r} is not allowed: must be a whole number >= 1")
        if inputs is not None and feature_map is not None:
            raise ConfigError(
                "give inputs (eq. 1 on your inputs) or feature_map (your own features), not both"
            )
        self.agent_config, self.feature_config, self.preset = _sections(
            preset, agent_fields, features, inputs is None and _angular(observation_space)
        )
        self.model, self.seed, self.n_tasks = model, int(seed), int(n_tasks)
        self.observation_space, self.action_space = observation_space, action_space
        self.action_low, self.action_high = action_bounds(action_space)
        self.feature_map = feature_map
        if feature_map is None:
            if inputs is None:
                self._input_spec, low, high = observation_inputs(observation_space, feature_range)
            else:
                if feature_range is None:
                    raise ConfigError(
                        "inputs needs feature_range = (low, high), the box of "
                        "eq. 1's grid over your inputs"
                    )
                n = np.asarray(inputs(observation_space.sample()), float).size
                self._input_spec = "inputs"
                low, high = feature_range_arrays(feature_range, n, "input")
            self._inputs = inputs_from_spec(self._input_spec, inputs)
            f = self.feature_config
            self.grid = make_grid(
                low, high, f.grid_size, f.units, f.sigma2, f.distance == "squared", f.tolerance
            )
        else:
            if isinstance(n_features, bool) or not (
                isinstance(n_features, (int, np.integer)) and n_features >= 1
            ):
                raise ConfigError("a feature_map needs n_features = the length of its output")
            self._input_spec, self._inputs = "feature_map", None
            self.grid = make_grid(np.zeros(1), np.ones(1), int(n_features), "unit", 1.0, False, 0.0)
        D = self.grid.n_features
        if D > MAX_FEATURES:
            raise ConfigError(
                f"{D} features (features.grid_size = {self.feature_config.grid_size}"
                f" over {len(self.grid.start)} inputs) are too many (at most "
                f"{MAX_FEATURES}): lower features.grid_size, pass fewer inputs "
                f"or a feature_map"
            )
        self.rng = agent_generator(self.seed, model)
        self.hp = agent_params(
            model,
            self.agent_config,
            self.action_high - self.action_low,
            external_features=feature_map is not None,
        )
        n_actions = len(self.action_low)
        self.state = initial_state(model, self.agent_config, self.n_tasks, n_actions, D, self.rng)
        self.buf = make_scratch(self.state.b_A.shape[0], self.grid, n_actions)
        self.learning = True
        self.task, self.t, self.cur, self.u = None, 0, 0, 0.0
        self._trace = np.zeros((0, 0))
        self._entries = None  # the compiled start/step, resolved at the first trial

    # --- one trial ---------------------------------------------------------------------

    def start(self, obs, task: int) -> np.ndarray:
        """Begin a trial of ``task`` (0-based) at observation ``obs``; returns the first
        action (eq. 7 / docs/spec.md §3.2 with u_0 = v). No learning happens at t = 0."""
        if not (isinstance(task, (int, np.integer)) and 0 <= task < self.n_tasks):
            raise ValueError(f"task {task!r} is not allowed: use 0 .. {self.n_tasks - 1}")
        self.task, self.t, self.cur = int(task), 0, 0
        self._observe(obs, 0)
        start, _ = self._compiled()
        self.u = start(
            self.state, self.hp, self.grid, self.task, bool(self.learning), self.buf, self.rng
        )
        return self._action(0)

    def _compiled(self):
        """The compiled (start, step) for this agent's arrays (:func:`trial_entries`)."""
        if self._entries is None:
            from .engine.steps import trial_entries

            self._entries = trial_entries(
                self.state, self.hp, self.grid, True, self.buf, self.rng, self._trace
            )
        return self._entries

    def step(self, obs, reward: float, terminated: bool, truncated: bool):
        """The transition to ``obs`` with ``reward``: TD error (eqs. 12-13) and, if
        ``learning``, every update (eqs. 14-22, Sec. 2.3.7, D37). Returns the next
        action, or None once ``terminated`` or ``truncated`` ended the trial."""
        if self.task is None:
            raise RuntimeError(
                "step() before start(): begin each trial with agent.start(obs, task)"
            )
        self.t += 1
        self.cur = 1 - self.cur
        ended, timed_out = bool(terminated), bool(truncated)
        if not ended:
            self._observe(obs, self.cur)
        _, step = self._compiled()
        status, self.u = step(
            self.state,
            self.hp,
            self.grid,
            self.task,
            bool(self.learning),
            self.buf,
            self.rng,
            self.t,
            self.cur,
            float(reward),
            ended,
            timed_out,
            float(self.u),
            self._trace,
        )
        if status != STATUS_OK:
            raise NumericalError(
                f"the {NONFINITE_QUANTITY[status]} became NaN or inf at step "
                f"{self.t} of a trial of task {self.task}"
            )
        if ended or timed_out:
            self.task = None
            return None
        return self._action(self.cur)

    def _observe(self, obs, row: int) -> None:
        if self.feature_map is None:
            self.buf.theta[:] = self._inputs(obs)
            return
        f = np.asarray(self.feature_map(obs), float).ravel()
        if f.shape != (self.grid.n_features,):
            raise ValueError(
                f"feature_map returned {f.shape[0]} features; n_features is {self.grid.n_features}"
            )
        nz = np.flatnonzero(f)
        self.buf.theta[0] = 0.0
        self.buf.index[row, : nz.size] = nz
        self.buf.value[row, : nz.size] = f[nz]
        self.buf.nnz[row] = nz.size

    def _action(self, row: int) -> np.ndarray:
        """TERL's executed action (row ``row``) mapped onto the action space."""
        return to_action_space(
            self.buf.a[row], self.action_low, self.action_high, self.action_space.shape
        )

    # --- inspection ----------------------------------------------------------------------

    def priors(self, task: int) -> tuple[np.ndarray, np.ndarray]:
        """(actor, critic) priors g^AG, g^CG of ``task`` (eqs. 3, 9; SIM/EXP: fixed)."""
        from .kernel.equations import task_priors

        if not 0 <= int(task) < self.n_tasks:
            raise ValueError(f"task {task!r} is not allowed: use 0 .. {self.n_tasks - 1}")
        g_A, g_C = np.zeros(self.state.b_A.shape[0]), np.zeros(self.state.b_A.shape[0])
        task_priors(self.state, self.hp, int(task), g_A, g_C)
        return g_A, g_C

    # --- persistence -----------------------------------------------------------------------

    @classmethod
    def from_run(cls, run_dir, model: str = "TERL", seed: int = 0) -> TERL:
        """The final agent of lane (``model``, ``seed``) of a run directory of ``terl run`` /
        ``terl reproduce``, ready for our environments' observations (``obs["angles"]``):
        the run's config, features over its plant's box, the lane's saved weights."""
        from .engine.plants import PLANTS
        from .experiments.store import load_agent_into

        config = Config.from_toml(Path(run_dir) / "config.toml")
        plant = PLANTS[config.experiment.plant](config, config.tasks)
        features = {k: getattr(config.features, k) for k in FeatureConfig.__dataclass_fields__}
        agent_fields = {k: getattr(config.agent, k) for k in AgentConfig.__dataclass_fields__}
        box = spaces.Box(plant.low, plant.high, dtype=np.float64)
        agent = cls(
            spaces.Dict({"angles": box}),
            spaces.Box(0.0, 1.0, (plant.n_joints,), np.float32),
            n_tasks=len(config.tasks),
            model=model,
            seed=seed,
            features=features,
            **agent_fields,
        )
        load_agent_into(agent.state, run_dir, model, seed)
        return agent

    def save(self, path) -> Path:
        """Everything needed to continue bit-identically: config, input and action maps,
        weights, gating, frozen flags and buffers, trial position, RNG state. Returns the
        file written (``path`` with ``.npz`` appended if missing).  A feature map is not
        saved: pass it again to :meth:`load`."""
        path = Path(path)
        path = path if path.suffix == ".npz" else path.with_name(path.name + ".npz")
        meta = {
            "format": 1,
            "model": self.model,
            "seed": self.seed,
            "n_tasks": self.n_tasks,
            "preset": self.preset,
            "learning": self.learning,
            "task": self.task,
            "t": self.t,
            "cur": self.cur,
            "u": self.u,
            "agent": dataclasses.asdict(self.agent_config),
            "features": dataclasses.asdict(self.feature_config),
            "inputs": self._input_spec,
            "action_shape": list(self.action_space.shape),
            "action_dtype": str(self.action_space.dtype),
            "rng": self.rng.bit_generator.state,
        }
        arrays = {f"state.{k}": v for k, v in self.state._asdict().items()}
        arrays.update({f"buf.{k}": v for k, v in self.buf._asdict().items()})
        arrays.update({f"grid.{k}": np.asarray(v) for k, v in self.grid._asdict().items()})
        from .experiments.store import atomic_write

        buffer = io.BytesIO()
        np.savez(
            buffer,
            meta=np.array(json.dumps(meta)),
            action_low=self.action_low,
            action_high=self.action_high,
            **arrays,
        )
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, buffer.getvalue())
        return path

    @classmethod
    def load(
        cls, path, inputs: Callable | None = None, feature_map: Callable | None = None
    ) -> TERL:
        """The agent saved at ``path`` (the ``.npz`` written by :meth:`save`); it continues
        exactly where it was saved.  An agent built with ``inputs`` or a ``feature_map``
        needs it again; ``observation_space`` is not stored (None after loading).  The file
        is read without pickle; one with object arrays is refused
        (:class:`terl.experiments.store.AgentFileError`)."""
        from .experiments.store import read_npz

        arrays = read_npz(path)  # without pickle: object arrays are refused
        meta = json.loads(str(arrays.pop("meta")))
        for name, given in (("feature_map", feature_map), ("inputs", inputs)):
            if meta["inputs"] == name and given is None:
                raise ValueError(
                    f"{path} was saved by an agent with {name}=...: pass it to TERL.load"
                )
        agent = cls.__new__(cls)
        agent.agent_config, agent.feature_config, _ = _sections(
            "reproduce", meta["agent"], meta["features"], True
        )
        agent.preset = meta["preset"]
        agent.model, agent.seed, agent.n_tasks = meta["model"], meta["seed"], meta["n_tasks"]
        agent.action_low, agent.action_high = arrays["action_low"], arrays["action_high"]
        agent.observation_space = None
        dtype = np.dtype(meta["action_dtype"])
        agent.action_space = spaces.Box(
            agent.action_low.reshape(meta["action_shape"]).astype(dtype),
            agent.action_high.reshape(meta["action_shape"]).astype(dtype),
            dtype=dtype,
        )
        agent.feature_map, agent._input_spec = feature_map, meta["inputs"]
        agent._inputs = inputs_from_spec(meta["inputs"], inputs)
        g = {k: arrays[f"grid.{k}"] for k in FeatureGrid._fields}
        agent.grid = FeatureGrid(
            g["start"],
            g["spacing"],
            int(g["n_per_dim"]),
            g["offset"],
            g["scale"],
            float(g["sigma2"]),
            bool(g["squared"]),
            float(g["log_inv_tolerance"]),
        )
        agent.hp = agent_params(
            agent.model,
            agent.agent_config,
            agent.action_high - agent.action_low,
            external_features=meta["inputs"] == "feature_map",
        )
        E, J = arrays["state.b_A"].shape
        D = agent.grid.n_features
        shapes = {"W_A": (D, E, J), "W_C": (D, E)}
        saved = renamed_saved(
            {k.removeprefix("state."): v for k, v in arrays.items() if k.startswith("state.")}
        )
        agent.state = AgentState(
            **{k: adopt_saved(k, saved[k], shapes.get(k, ())) for k in AgentState._fields}
        )
        agent.buf = make_scratch(E, agent.grid, J)
        for k in Scratch._fields:  # the saved step state, in this version's dtypes
            saved_name = f"buf.{k}" if f"buf.{k}" in arrays else f"buf.{SCRATCH_RENAMED.get(k, k)}"
            np.copyto(getattr(agent.buf, k), arrays[saved_name], casting="unsafe")
        agent.rng = np.random.default_rng()
        agent.rng.bit_generator.state = meta["rng"]
        agent.learning, agent.task = meta["learning"], meta["task"]
        agent.t, agent.cur, agent.u = meta["t"], meta["cur"], meta["u"]
        agent._trace = np.zeros((0, 0))
        agent._entries = None
        return agent


def _angular(space) -> bool:
    """Our arms' observations (a Dict with joint ``angles``): eq. 1's grid as in the paper
    (degrees); any other input gets :func:`generic_feature_defaults`."""
    return isinstance(space, spaces.Dict) and "angles" in space.spaces
