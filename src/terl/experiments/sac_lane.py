"""Stable-Baselines3 SAC as lanes beside TERL's (D83): the same plant, protocol, trial budget,
per-trial records, resume and progress, for the practitioner's baselines of Continual World.

* ``SAC-FT`` (fine-tuning): one SAC for the whole sequence, the task's one-hot appended to its
  observation; its replay buffer is emptied when the task changes (Continual World's
  fine-tuning baseline), its networks and optimisers are kept.
* ``SAC-ST`` (single task): a fresh SAC for each task, kept for that task's frozen tests (the
  EXP analogue, and the reference of SAC-FT's forward transfer).

Both use SB3's defaults (``SAC("MlpPolicy", env)``: two 256-unit layers, learning rate 3e-4,
batch 256, one gradient step per environment step, 100 random steps first, automatic entropy),
one torch thread, on the plant's own observation (plus the one-hot) and action space (D80's
equilibrium points on Meta-World).  Learning trials run inside ``SAC.learn``; frozen trials
(forgetting tests) act with the deterministic policy (SB3's and Continual World's evaluation).
A lane's SAC seeds come from its agent stream, so a lane depends on its seed alone.
"""

from __future__ import annotations

import os
import random
from collections import deque

import gymnasium as gym
import numpy as np

from .._source import cache_root
from ..config import Config, ConfigError
from ..engine.gym_loop import SEED_BOUND, outcome_code, run_episode
from ..engine.plants import PLANTS
from ..engine.records import trial_records
from ..seeding import (
    agent_generator,
    env_generator,
    generator_states,
    restore_generators,
    schedule_generator,
)

#: the counters of a SAC that its learning calls advance (SB3: ``OffPolicyAlgorithm``)
SAC_COUNTERS = ("num_timesteps", "_n_updates", "_episode_num")


def import_sb3():
    """(stable_baselines3.SAC, torch), with a clear error when the extra is missing.  torch's
    compiler cache goes under terl's (:func:`terl._source.cache_root`) unless
    ``TORCHINDUCTOR_CACHE_DIR`` is set: building a SAC makes that folder, by default in the
    system's temporary directory."""
    os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", str(cache_root() / "torchinductor"))
    try:
        import torch
        from stable_baselines3 import SAC
    except ImportError:
        raise ConfigError(
            "the SAC-FT and SAC-ST models need Stable-Baselines3: pip install 'terl[baselines]'"
        ) from None
    torch.set_num_threads(1)
    return SAC, torch


class TaskSchedule(gym.Env):
    """The plant's environment as SB3 sees it: each reset takes its task from ``queue`` (the
    last one again when it is empty), the observation gets the task's one-hot, and every
    finished trial's (steps, reward, outcome) is appended to ``finished``.

    Once ``stop_after`` trials have finished, the next reset is a placeholder that does not
    touch the environment, and every step after it a no-op: SB3 resets its environment as
    soon as an episode ends, and a learning call must end after its last trial (the callback
    stops ``learn`` on the first placeholder step, before SB3 stores it)."""

    def __init__(self, plant, rng_env):
        self.plant, self.env, self.rng_env = plant, plant.env, rng_env
        self.n_tasks = len(plant.task_names)
        low = np.concatenate([plant.env.observation_space.low, np.zeros(self.n_tasks)]).astype(
            np.float32
        )
        high = np.concatenate([plant.env.observation_space.high, np.ones(self.n_tasks)]).astype(
            np.float32
        )
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.action_space = plant.env.action_space
        self.queue: deque = deque()
        self.finished: list = []
        self.task, self.held, self.placeholder_steps = 0, False, 0
        self.stop_after: int | None = None

    def observe(self, obs) -> np.ndarray:
        onehot = np.zeros(self.n_tasks)
        onehot[self.task] = 1.0
        return np.concatenate([np.asarray(obs, float).ravel(), onehot]).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        if self.held:
            return np.zeros(self.observation_space.shape, np.float32), {}
        if self.queue:
            self.task = self.queue.popleft()
        options = {self.plant.task_option: self.plant.task_names[self.task]}
        obs, info = self.env.reset(seed=int(self.rng_env.integers(SEED_BOUND)), options=options)
        self.t, self.total = 0, 0.0
        return self.observe(obs), info

    def step(self, action):
        if self.held:
            self.placeholder_steps += 1
            return np.zeros(self.observation_space.shape, np.float32), 0.0, False, False, {}
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        self.total += float(reward)
        truncated = bool(truncated) or self.t >= self.plant.timeout
        if terminated or truncated:
            self.finished.append((self.t, self.total, outcome_code(info, terminated, truncated)))
            if self.stop_after is not None and len(self.finished) >= self.stop_after:
                self.held, self.placeholder_steps = True, 0
        return self.observe(obs), float(reward), bool(terminated), truncated, info

    def close(self):
        pass


class SACState:
    """The lane's final parameters for its agent file: every policy tensor, by model."""

    def __init__(self, models: dict):
        self.models = models

    def _asdict(self) -> dict:
        out = {}
        for key, model in self.models.items():
            for name, tensor in model.policy.state_dict().items():
                out[f"{key}.{name}"] = tensor.detach().cpu().numpy()
        return out


class SACLane:
    """A lane of ``SAC-FT`` or ``SAC-ST`` with :class:`terl.experiments.lane.Lane`'s
    ``trials`` interface (same records; no experts, so the per-expert columns are empty)."""

    n_experts = 0

    def __init__(self, config: Config, model: str, seed: int):
        if config.experiment.plant not in ("gym", "metaworld"):
            raise ConfigError(
                f"model {model} runs on the gym and metaworld plants, not on "
                f"experiment.plant = {config.experiment.plant!r}"
            )
        self.SAC, self.torch = import_sb3()
        self.config, self.model, self.seed = config, model, seed
        self.task_names = config.tasks
        self.plant = PLANTS[config.experiment.plant](config, self.task_names)
        self.rng_env, self.rng_agent = env_generator(seed), agent_generator(seed, model)
        self.rng_schedule = schedule_generator(seed)
        self.env = TaskSchedule(self.plant, self.rng_env)
        self.sequential = config.experiment.schedule == "sequential"
        self.models: dict = {}
        self.last_task: int | None = None
        self.agent = SACState(self.models)

    def checkpoint(self) -> tuple[dict, dict]:
        """The lane's state for a :class:`terl.experiments.store.LaneCheckpoint`, as
        (arrays, JSON-able): each SAC's networks, optimiser moments, entropy coefficient,
        counters and the filled rows of its replay buffer (SB3 samples no other); the
        lane's generators and the action space's (SB3's random first steps); the global
        generators SB3 draws from (torch: the policy's noise; numpy's global state: replay
        sampling; ``random``)."""
        arrays, models = {}, {}
        for key, sac in self.models.items():
            buffer = sac.replay_buffer
            rows = buffer.buffer_size if buffer.full else buffer.pos
            tensors = {f"policy.{k}": v for k, v in sac.policy.state_dict().items()}
            tensors["log_ent_coef"] = sac.log_ent_coef
            moments = {}
            for name, optimizer in _optimizers(sac).items():
                state = optimizer.state_dict()["state"]
                moments[name] = {str(i): sorted(fields) for i, fields in state.items()}
                for i, fields in state.items():
                    tensors.update({f"{name}.{i}.{f}": v for f, v in fields.items()})
            arrays.update({f"{key}.{k}": v.detach().cpu().numpy() for k, v in tensors.items()})
            arrays.update({f"{key}.buffer.{k}": v[:rows] for k, v in _buffer_arrays(sac).items()})
            models[key] = {
                "counters": {name: getattr(sac, name) for name in SAC_COUNTERS},
                "buffer": {"pos": buffer.pos, "full": buffer.full},
                "moments": moments,
            }
        name, keys, *numpy_rest = np.random.get_state()
        arrays["numpy.keys"], arrays["torch"] = keys, self.torch.get_rng_state().numpy()
        return arrays, {
            "models": models,
            "last_task": self.last_task,
            "generators": generator_states(self._generators()),
            "numpy": [name, *numpy_rest],
            "random": random.getstate(),
        }

    def restore(self, arrays: dict, meta: dict) -> None:
        """Set the lane to a state :meth:`checkpoint` gave: each SAC built afresh (on this
        lane's environment and action space), then given its saved values."""
        torch = self.torch

        def tensor(name):
            return torch.tensor(arrays[name])

        for key, saved in meta["models"].items():
            sac = self.models[key] = self._new_sac()
            sac.policy.load_state_dict(
                {k: tensor(f"{key}.policy.{k}") for k in sac.policy.state_dict()}
            )
            with torch.no_grad():
                sac.log_ent_coef.copy_(tensor(f"{key}.log_ent_coef"))
            for name, optimizer in _optimizers(sac).items():
                state = {
                    int(i): {f: tensor(f"{key}.{name}.{i}.{f}") for f in fields}
                    for i, fields in saved["moments"][name].items()
                }
                groups = optimizer.state_dict()["param_groups"]
                optimizer.load_state_dict({"state": state, "param_groups": groups})
            for name, full in _buffer_arrays(sac).items():
                rows = arrays[f"{key}.buffer.{name}"]
                full[: len(rows)] = rows
            sac.replay_buffer.pos, sac.replay_buffer.full = (
                saved["buffer"]["pos"],
                saved["buffer"]["full"],
            )
            for name, value in saved["counters"].items():
                setattr(sac, name, value)
        self.last_task = meta["last_task"]
        restore_generators(self._generators(), meta["generators"])
        torch.set_rng_state(tensor("torch"))
        name, *numpy_rest = meta["numpy"]
        np.random.set_state((name, arrays["numpy.keys"], *numpy_rest))
        version, internal, gauss = meta["random"]
        random.setstate((version, tuple(internal), gauss))

    def _generators(self) -> tuple:
        return self.rng_env, self.rng_agent, self.rng_schedule, self.env.action_space.np_random

    def _new_sac(self):
        from stable_baselines3.common.logger import Logger
        from stable_baselines3.common.vec_env import DummyVecEnv

        seed = int(self.rng_agent.integers(SEED_BOUND))
        sac = self.SAC("MlpPolicy", DummyVecEnv([lambda: self.env]), seed=seed, device="cpu")
        # a logger that writes nowhere: SB3's own makes an empty SB3-<time> folder in the
        # system's temporary directory on every learn call, outside the run directory
        sac.set_logger(Logger(folder=None, output_formats=[]))
        return sac

    def _sac_for(self, task: int, learning: bool):
        key = "all" if self.model == "SAC-FT" else f"task{task}"
        if key not in self.models:
            if not learning:  # a task tested before it was learned: an untrained policy
                return self._new_sac()
            self.models[key] = self._new_sac()
        sac = self.models[key]
        new_block = self.last_task not in (None, task)
        if learning and self.model == "SAC-FT" and self.sequential and new_block:
            sac.replay_buffer.reset()  # Continual World's fine-tuning: a new buffer per task
        return sac

    def _learn(self, sac, tasks) -> None:
        """``len(tasks)`` learning trials of ``sac``, inside ``SAC.learn``."""
        from stable_baselines3.common.callbacks import BaseCallback

        env = self.env

        class StopAtPlaceholder(BaseCallback):
            def _on_step(self) -> bool:
                return env.placeholder_steps == 0

        env.queue.extend(int(k) for k in tasks)
        env.stop_after, env.placeholder_steps = len(env.finished) + len(tasks), 0
        sac._last_obs = None  # so learn resets: the first trial's task and start
        try:
            sac.learn(
                total_timesteps=len(tasks) * self.plant.timeout + 2,
                callback=StopAtPlaceholder(),
                reset_num_timesteps=False,
            )
        finally:
            ran = len(env.finished) - env.stop_after + len(tasks)
            env.held, env.stop_after = False, None
            env.queue.clear()
        if ran != len(tasks):
            raise RuntimeError(f"SAC's learning call ran {ran} trials, not {len(tasks)}")

    def _frozen_trial(self, sac, task: int):
        """One trial with the deterministic policy and no learning: (steps, reward, outcome)."""
        env = self.env
        env.queue.append(task)

        def act(obs):
            return sac.predict(obs, deterministic=True)[0]

        def step(obs, reward, terminated, truncated):
            return None if terminated or truncated else act(obs)

        before = len(env.finished)
        run_episode(env, {}, act, step)
        return env.finished[before]

    def trials(
        self, tasks, learning, trace=None, generators=None, hand=None, block="", first_trial=0
    ) -> dict:
        if trace is not None or hand is not None:
            raise ValueError("SAC lanes record no step traces or hand trajectories")
        tasks = np.asarray(tasks, np.int64)
        out = trial_records(len(tasks), 0)
        saved_rng = self.env.rng_env
        if generators is not None:  # a forgetting test's own start stream
            self.env.rng_env = generators[0]
        try:
            results = []
            if learning:
                # consecutive trials of one SAC learn in one call (SAC-ST: one per task)
                start = 0
                while start < len(tasks):
                    end = start + 1
                    while end < len(tasks) and (
                        self.model == "SAC-FT" or tasks[end] == tasks[start]
                    ):
                        end += 1
                    sac = self._sac_for(int(tasks[start]), True)
                    before = len(self.env.finished)
                    self._learn(sac, tasks[start:end])
                    results += self.env.finished[before:]
                    self.last_task = int(tasks[end - 1])
                    start = end
            else:
                for k in tasks:
                    results.append(self._frozen_trial(self._sac_for(int(k), False), int(k)))
        finally:
            self.env.rng_env = saved_rng
        for i, (steps, total, outcome) in enumerate(results):
            out.steps[i], out.reward[i], out.outcome[i] = steps, total, outcome
        return out._asdict()


def _buffer_arrays(sac) -> dict:
    """The arrays of ``sac``'s replay buffer that hold one row per transition."""
    buffer = sac.replay_buffer
    return {
        name: value
        for name, value in vars(buffer).items()
        if isinstance(value, np.ndarray) and value.shape[:1] == (buffer.buffer_size,)
    }


def _optimizers(sac) -> dict:
    """SAC's optimisers by name (the entropy coefficient's only when it is learned)."""
    optimizers = {"actor": sac.actor.optimizer, "critic": sac.critic.optimizer}
    if sac.ent_coef_optimizer is not None:
        optimizers["ent_coef"] = sac.ent_coef_optimizer
    return optimizers
