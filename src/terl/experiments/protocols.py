"""The paper's tests on the planar arm (Sec. 3.2; docs/spec.md §5), the iCub arm (Sec. 3.5)
and Meta-World's reaching goals (D82)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

from ..config import (
    FOUR_TARGETS,
    MODELS,
    PROTOCOL_AGENT_FIELDS,
    SIX_TARGETS_TRANSFER,
    TARGET_SETS,
    AgentConfig,
    Config,
    ConfigError,
    ExperimentConfig,
    apply_overrides,
    with_preset,
)


@dataclass(frozen=True)
class Protocol:
    """One experiment of the paper: tasks in order and their trial counts."""

    name: str
    tasks: tuple[str, ...]
    trials_per_task: tuple[int, ...]
    figures: str  #: the paper figures it reproduces
    description: str
    targets: dict = field(default_factory=lambda: dict(FOUR_TARGETS))
    n_experts: int = 10
    schedule: str = "sequential"
    forgetting_trials: int = 50
    models: tuple[str, ...] = MODELS
    plant: str = "planar"
    #: the protocol's own parameter values (Table 2's 3D column), applied after the preset
    overrides: tuple[str, ...] = ()


#: D82: eq. 1 over the hand's position mapped onto [0, 1] (the public agent's generic
#: features: squared distance, sigma_f = the grid's spacing), 7 centres per axis
METAWORLD_OVERRIDES = (
    "features.grid_size=7",
    'features.units="unit"',
    'features.distance="squared"',
    f"features.sigma2={(1 / 6) ** 2!r}",
)

PROTOCOLS = {
    "same": Protocol(
        "same",
        ("A", "B"),
        (200, 200),
        "Fig. 3a, 4a, 5a",
        "A then B: the same sensorimotor mapping (same target, new task id)",
    ),
    "similar": Protocol(
        "similar",
        ("C", "D"),
        (400, 400),
        "Fig. 3b, 4b, 5b",
        "C then D: similar mappings (targets 8.1 cm apart)",
    ),
    "different": Protocol(
        "different",
        ("A", "D"),
        (700, 700),
        "Fig. 3c, 4c, 5c",
        "A then D: different mappings (targets 28 cm apart)",
    ),
    "six-tasks": Protocol(
        "six-tasks",
        ("A", "B", "C", "D", "E", "F"),
        (500,) * 6,
        "Fig. 6-9",
        "six targets in two clusters (D74), learned in order, E = 30",
        targets=dict(SIX_TARGETS_TRANSFER),
        n_experts=30,
    ),
    "interleaved": Protocol(
        "interleaved",
        ("A", "B", "C", "D", "E", "F"),
        (1500,),
        "Fig. 10",
        "the six targets (D74), one task drawn uniformly per trial, E = 30",
        targets=dict(SIX_TARGETS_TRANSFER),
        n_experts=30,
        schedule="interleaved",
        forgetting_trials=0,
    ),
    "icub": Protocol(
        "icub",
        ("B", "C"),
        (5000, 5000),
        "Fig. 11-14",
        "iCub right arm: reach B then C around obstacle A, TERL vs EXP",
        models=("TERL", "EXP"),
        plant="icub",
        # Table 2's 3D column; D65 (tolerance), D66 (no actor bias) and
        # D72 (M for this arm's movement time, terl.analysis.movement)
        overrides=(
            "features.grid_size=8",
            "features.tolerance=1e-8",
            "agent.sigma2_actor_gating=0.3",
            "agent.sigma2_critic_gating=0.3",
            "agent.eta_actor=2.0",
            "agent.eta_critic=0.2",
            "agent.exploitation_steps=220",
            *(f"agent.{k}={json.dumps(v)}" for k, v in PROTOCOL_AGENT_FIELDS["icub"].items()),
        ),
    ),
    "metaworld": Protocol(
        "metaworld",
        ("A", "B", "C", "D", "E", "F"),
        (250,) * 6,
        "Fig. 6-9's protocol on Meta-World (D82)",
        "Meta-World reach-v3: six goals in two clusters (D82), learned in order, E = 30",
        n_experts=30,
        plant="metaworld",
        overrides=METAWORLD_OVERRIDES,
    ),
    "metaworld-interleaved": Protocol(
        "metaworld-interleaved",
        ("A", "B", "C", "D", "E", "F"),
        (1500,),
        "Fig. 10's protocol on Meta-World (D82)",
        "the six Meta-World goals (D82), one drawn uniformly per trial, E = 30",
        n_experts=30,
        plant="metaworld",
        schedule="interleaved",
        overrides=METAWORLD_OVERRIDES,
    ),
}


def make_config(
    experiment: str = "similar",
    preset: str = "reproduce",
    seeds=None,
    models=None,
    overrides=(),
    base: Config | None = None,
    targets: str | None = None,
) -> Config:
    """The validated config of ``experiment`` with the given preset, seeds, models and
    ``section.key=value`` overrides (applied last).  ``base`` (e.g. a loaded TOML)
    replaces the protocol defaults; ``preset`` then sets only its defining fields
    (:func:`terl.config.with_preset`), so every other field of ``base`` is kept.
    ``targets`` names a target set of :data:`terl.config.TARGET_SETS` that replaces the
    protocol's targets (before the overrides)."""
    protocol_overrides: tuple[str, ...] = ()
    if base is None:
        if experiment not in PROTOCOLS:
            raise ConfigError(
                f"experiment {experiment!r} is not allowed: choose one of {', '.join(PROTOCOLS)}"
            )
        protocol = PROTOCOLS[experiment]
        base = Config(
            experiment=ExperimentConfig(
                name=protocol.name,
                plant=protocol.plant,
                schedule=protocol.schedule,
                tasks=protocol.tasks,
                trials_per_task=protocol.trials_per_task,
                forgetting_trials=protocol.forgetting_trials,
                models=protocol.models,
            ),
            targets=protocol.targets,
            agent=AgentConfig(n_experts=protocol.n_experts),
        )
        protocol_overrides = protocol.overrides
    config = with_preset(base, preset) if preset is not None else base
    config = apply_overrides(config, protocol_overrides)
    extra = [*target_overrides(targets)]
    if seeds is not None:
        extra.append(f"experiment.seeds={list(seeds)}")
    if models is not None:
        extra.append(f"experiment.models={list(models)!r}".replace("'", '"'))
    return apply_overrides(config, [*extra, *overrides])


def target_overrides(name: str | None) -> tuple[str, ...]:
    """``--targets NAME``: the ``targets.X=[x, y]`` overrides of a named target set."""
    if name is None:
        return ()
    if name not in TARGET_SETS:
        raise ConfigError(
            f"--targets {name!r} is not allowed: choose one of {', '.join(TARGET_SETS)}"
        )
    return tuple(f"targets.{k}={list(v)}" for k, v in TARGET_SETS[name].items())


def parse_seeds(text: str) -> tuple[int, ...]:
    """``N`` -> 0..N-1, ``A-B`` -> A..B inclusive, ``A,B,...`` -> that list."""
    try:
        if "," in text:
            seeds = tuple(int(s) for s in text.split(",") if s.strip())
        elif "-" in text.strip("-"):
            a, b = text.split("-", 1)
            seeds = tuple(range(int(a), int(b) + 1))
        else:
            n = int(text)
            if n < 1:
                raise ConfigError(f"--seeds {text!r} is not allowed: N must be >= 1")
            seeds = tuple(range(n))
    except ValueError:
        raise ConfigError(f"--seeds {text!r} is not allowed: use N, A-B or A,B,...") from None
    if not seeds or min(seeds) < 0:
        raise ConfigError(f"--seeds {text!r} is not allowed: seeds are whole numbers >= 0")
    return seeds


def parse_choices(text: str | None, option: str, allowed, default=None):
    """A comma-separated ``text`` of names among ``allowed`` (``default`` when empty)."""
    if not text:
        return default
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    for name in names:
        if name not in allowed:
            raise ConfigError(
                f"{option} contains {name!r}, which is not allowed: choose among "
                f"{', '.join(allowed)}"
            )
    return names


def trial_overrides(
    name: str, trials_per_task: int | None, base: Config | None = None
) -> tuple[str, ...]:
    """``--trials-per-task N``: every task of ``name`` (or of the config ``base``, e.g. a
    ``--config`` file) gets N trials (interleaved: N x tasks)."""
    if trials_per_task is None:
        return ()
    if trials_per_task < 1:
        raise ConfigError(f"--trials-per-task {trials_per_task} is not allowed: must be >= 1")
    tasks, schedule = (
        (base.experiment.tasks, base.experiment.schedule)
        if base is not None
        else (PROTOCOLS[name].tasks, PROTOCOLS[name].schedule)
    )
    counts = (
        [trials_per_task * len(tasks)]
        if schedule == "interleaved"
        else [trials_per_task] * len(tasks)
    )
    return (f"experiment.trials_per_task={counts}",)
