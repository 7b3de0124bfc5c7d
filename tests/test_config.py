"""Configuration: presets, TOML round trip, and bad input rejected with clear messages."""

import pytest

from terl import Config, ConfigError, make_config
from terl.config import PRESETS, apply_overrides, preset_conflicts
from terl.experiments.protocols import parse_seeds


def test_presets_differ_exactly_in_the_documented_switches():
    reproduce, paper = make_config("same"), make_config("same", preset="paper")
    diff = {k for k, v in reproduce.agent.__dict__.items() if getattr(paper.agent, k) != v}
    assert (
        diff
        == set(PRESETS["paper"])
        == {
            "noise",
            "epsilon",
            "learn_actor_bias",
            "eq16_posterior",
            "freeze_scope",
            "recruit_copy",
            "baseline_rate",
            "failure_clock",
        }
    )
    assert reproduce.agent.learn_critic_bias is False and paper.agent.learn_critic_bias is False


def test_recruit_copy_needs_other_task_freezing():  # D37
    with pytest.raises(
        ConfigError,
        match="agent.recruit_copy = true is not allowed with agent.freeze_scope = 'current_task'",
    ):
        make_config("same", overrides=["agent.freeze_scope='current_task'"])
    assert (
        make_config(
            "same", overrides=["agent.freeze_scope='current_task'", "agent.recruit_copy=false"]
        ).preset
        == "custom"
    )


def test_toml_round_trip_is_exact(tmp_path):
    cfg = make_config(
        "different",
        preset="paper",
        seeds=[4, 7],
        overrides=["agent.eta_actor=1.5", "targets.E=[0.4, 0.1]"],
    )
    path = tmp_path / "c.toml"
    path.write_text(cfg.to_toml())
    assert Config.from_toml(path) == cfg


def test_protocols():
    assert make_config("same").experiment.trials_per_task == (200, 200)
    assert make_config("similar").experiment.tasks == ("C", "D")
    assert make_config("different").experiment.tasks == ("A", "D")
    assert make_config("similar").experiment.seeds == tuple(range(10))


@pytest.mark.parametrize("text,expected", [("3", (0, 1, 2)), ("2-4", (2, 3, 4)), ("5,1", (5, 1))])
def test_seed_syntax(text, expected):
    assert parse_seeds(text) == expected


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (
            {"experiment": "bogus"},
            "experiment 'bogus' is not allowed: choose one of same, similar, different, six-tasks",
        ),
        (
            {"preset": "literal"},
            "preset = 'literal' is not allowed: choose one of 'reproduce', 'paper'",
        ),
        (
            {"preset": "custom"},
            "preset = 'custom' is not allowed: choose one of 'reproduce', 'paper'",
        ),
        (
            {"models": ["SIM", "DQN"]},
            "experiment.models = ('SIM', 'DQN') is not allowed: must be "
            "distinct names among SIM, EXP, TERL, TERLs",
        ),
        (
            {"overrides": ["agent.foo=1"]},
            "unknown config key 'agent.foo'; allowed keys of [agent]:",
        ),
        (
            {"overrides": ["experiment.trials_per_task=[-5, 10]"]},
            "experiment.trials_per_task = (-5, 10) is not allowed: must be a list of whole numbers >= 1",
        ),
        ({"overrides": ["agent.n_experts=0"]}, "agent.n_experts = 0 is not allowed: must be >= 1"),
        ({"overrides": ["agent.zeta=1.0"]}, "agent.zeta = 1.0 is not allowed: must be > 1"),
        (
            {"overrides": ["agent.noise=gaussian"]},
            "agent.noise = 'gaussian' is not allowed: choose one of 'centred', 'eq7'",
        ),
        (
            {"overrides": ["agent.eta_actor=fast"]},
            "agent.eta_actor = 'fast' is not allowed: must be a finite number",
        ),
        (
            {"overrides": ["targets.C=[0.9, 0.0]"]},
            "targets.C = [0.9, 0.0] is not allowed: it is outside the arm's reach",
        ),
        (
            {"overrides": ["experiment.tasks=['C', 'Q']"]},
            "experiment.tasks contains 'Q', which is not a target",
        ),
        ({"overrides": ["experiment.trials_per_task=[5]"]}, "needs one entry per task (2)"),
        ({"overrides": ["arm.timeout=0"]}, "arm.timeout = 0 is not allowed: must be >= 1"),
        ({"overrides": ["features.tolerance=-1e-9"]}, "features.tolerance = -1e-09 is not allowed"),
        ({"overrides": ["nosection.x=1"]}, "unknown config section 'nosection'"),
        ({"overrides": ["eta_actor=1"]}, "use section.key=value"),
    ],
)
def test_bad_input_names_field_value_and_what_is_allowed(kwargs, message):
    with pytest.raises(ConfigError) as err:
        make_config(**{"experiment": "similar", **kwargs})
    assert message in str(err.value)


@pytest.mark.parametrize("text", ["0", "x", "-3", "1,-2"])
def test_bad_seeds(text):
    with pytest.raises(ConfigError, match="--seeds"):
        parse_seeds(text)


def test_unknown_keys_in_a_toml_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[agent]\nkapa = 0.1\n")
    with pytest.raises(ConfigError, match="unknown config key 'agent.kapa'"):
        Config.from_toml(path)
    with pytest.raises(ConfigError, match="does not exist"):
        Config.from_toml(tmp_path / "missing.toml")


def test_override_keeps_other_fields():
    cfg = apply_overrides(make_config("same"), ["agent.eta_actor=0.7"])
    assert cfg.agent.eta_actor == 0.7 and cfg.agent.kappa == 0.01 and cfg.preset == "reproduce"


def test_overriding_a_preset_defining_field_makes_the_config_custom():
    cfg = apply_overrides(make_config("same"), ["agent.epsilon=20"])
    assert cfg.agent.epsilon == 20.0 and cfg.preset == "custom"
    # setting every defining field of a preset by hand is that preset
    paper = apply_overrides(
        make_config("same"),
        [
            f"agent.{k}={v!r}".replace("'", '"').replace("False", "false")
            for k, v in PRESETS["paper"].items()
        ],
    )
    assert paper.preset == "paper" and paper == make_config("same", preset="paper")


def test_a_preset_keeps_every_other_field_of_a_loaded_config(tmp_path):
    path = tmp_path / "my.toml"
    path.write_text(
        apply_overrides(
            make_config("different"),
            [
                "agent.eta_actor=0.7",
                "agent.n_experts=7",
                "arm.timeout=300",
                "features.grid_size=11",
            ],
        ).to_toml()
    )
    base = Config.from_toml(path)
    cfg = make_config("different", preset="paper", base=base)
    assert (cfg.agent.eta_actor, cfg.agent.n_experts, cfg.arm.timeout, cfg.features.grid_size) == (
        0.7,
        7,
        300,
        11,
    )
    assert {k: getattr(cfg.agent, k) for k in PRESETS["paper"]} == PRESETS["paper"]
    assert cfg.preset == "paper"
    assert preset_conflicts(base, "paper") == []  # base had reproduce's values: nothing lost
    custom = apply_overrides(base, ["agent.epsilon=15.0"])
    assert preset_conflicts(custom, "paper") == [
        "--preset paper sets agent.epsilon = 20.0, replacing the config's 15.0"
    ]


def test_the_icub_protocol_values_survive_a_preset_change():
    icub = make_config("icub")
    paper = make_config("icub", preset="paper", base=apply_overrides(icub, ["agent.eta_actor=3.0"]))
    assert paper.agent.eta_actor == 3.0 and paper.agent.eta_critic == icub.agent.eta_critic == 0.2
