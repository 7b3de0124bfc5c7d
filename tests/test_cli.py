"""Smoke tests of every CLI entry point: the default job in a subprocess as a user runs it,
the others in this process (``conftest.cli``, D90)."""

import subprocess
import sys

import pytest

from terl import load_results

from conftest import cli, tables_equal

SMALL = [
    "--seeds",
    "2",
    "--models",
    "SIM,TERL",
    "--no-progress",
    "--set",
    "experiment.trials_per_task=[8, 8]",
    "--set",
    "experiment.forgetting_trials=3",
]


def terl(*args):
    return subprocess.run([sys.executable, "-m", "terl.cli", *args], capture_output=True, text=True)


@pytest.mark.slow
def test_run_report_and_rerun_from_saved_config(tmp_path):
    # the default job, as a user runs it (its lanes in a pool of workers, as on a machine of
    # two cores); the other protocols run end to end in tests/test_reproduce.py
    out = tmp_path / "run"
    result = terl("run", "similar", *SMALL, "--workers", "2", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "first 50" in result.stdout and "Forgetting" in result.stdout
    for name in (
        "config.toml",
        "run.json",
        "summary.csv",
        "forgetting.csv",
        "curves.png",
        "forgetting.png",
    ):
        assert (out / name).stat().st_size > 0, name
    assert len(list((out / "lanes").glob("*.parquet"))) == 4
    (out / "curves.png").unlink()
    again = cli("report", str(out))
    assert again.returncode == 0 and (out / "curves.png").stat().st_size > 0
    rerun = cli(
        "run",
        "--config",
        str(out / "config.toml"),
        "--out",
        str(tmp_path / "rerun"),
        "--no-progress",
    )
    assert rerun.returncode == 0, rerun.stderr
    assert tables_equal(load_results(out), load_results(tmp_path / "rerun"))


@pytest.mark.slow
def test_paper_preset_runs(tmp_path):
    result = cli("run", "same", "--preset", "paper", *SMALL, "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    assert 'noise = "eq7"' in (tmp_path / "config.toml").read_text()


def test_help_documents_every_config_field():
    from terl.config import field_docs

    text = cli("run", "--help").stdout
    for key, _, _ in field_docs():
        assert key in text, key
    assert "--preset" in text and "reproduce" in text and "paper" in text


@pytest.mark.parametrize(
    "args,message",
    [
        (["run", "bogus"], "'bogus' is not one of 'different', 'icub', 'interleaved'"),
        (["run", "same", "--out", "/dev/null/x"], "cannot write to '/dev/null/x'"),
        (["run", "same", "--models", "SIM,DQN"], "--models contains 'DQN'"),
        (["run", "same", "--preset", "literal"], "Invalid value for '--preset'"),
        (
            ["run", "same", "--set", "agent.zeta=0.5"],
            "agent.zeta = 0.5 is not allowed: must be > 1",
        ),
        (["run", "same", "--seeds", "0"], "--seeds '0' is not allowed"),
        (["run"], "give an EXPERIMENT"),
        (["report", "/nonexistent"], "does not exist"),
    ],
)
def test_bad_input_fails_fast_with_a_clear_message(args, message):
    result = cli(*args)
    assert result.returncode == 2 and message in result.stderr, result.stderr


@pytest.mark.slow
def test_config_command_prints_a_loadable_toml(tmp_path):
    text = cli("config", "different", "--preset", "paper").stdout
    path = tmp_path / "c.toml"
    path.write_text(text)
    from terl import Config

    cfg = Config.from_toml(path)
    assert cfg.preset == "paper" and cfg.experiment.tasks == ("A", "D")


@pytest.mark.slow
def test_config_file_with_preset_keeps_the_files_fields(tmp_path):
    my = tmp_path / "my.toml"
    my.write_text(
        cli(
            "config", "similar", "--set", "agent.eta_actor=0.7", "--set", "agent.epsilon=15.0"
        ).stdout
    )
    out = tmp_path / "run"
    result = cli("run", "--config", str(my), "--preset", "paper", *SMALL, "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "--preset paper sets agent.epsilon = 20.0, replacing the config's 15.0" in " ".join(
        result.stdout.split()
    )
    from terl import Config

    saved = Config.from_toml(out / "config.toml")
    assert saved.agent.eta_actor == 0.7 and saved.agent.epsilon == 20.0
    assert saved.preset == "paper" and saved.agent.noise == "eq7"


@pytest.mark.slow
def test_a_set_that_changes_a_preset_field_is_saved_as_custom(tmp_path):
    result = cli(
        "run", "same", *SMALL, "--set", "agent.eq16_posterior='h_t-1'", "--out", str(tmp_path)
    )
    assert result.returncode == 0, result.stderr
    text = (tmp_path / "config.toml").read_text()
    assert 'preset = "custom"' in text and 'eq16_posterior = "h_t-1"' in text


def test_runs_of_one_protocol_are_reported_together_into_out(tiny_config, tmp_path):
    """`terl report A B --out DIR`: lanes run apart (one model here, another there) give the
    tables of the run that held both; runs of another config, a lane held twice and a
    missing --out are refused with what to do."""
    from dataclasses import replace

    from terl import run_experiment
    from terl.config import apply_overrides

    def only(models):
        return replace(tiny_config, experiment=replace(tiny_config.experiment, models=models))

    run_experiment(tiny_config, tmp_path / "both", workers=1, progress=False)
    run_experiment(only(("SIM",)), tmp_path / "sim", workers=1, progress=False)
    run_experiment(only(("TERL",)), tmp_path / "terl", workers=1, progress=False)
    assert cli("report", tmp_path / "both").returncode == 0
    merged = tmp_path / "merged"
    result = cli("report", tmp_path / "sim", tmp_path / "terl", "--out", merged)
    assert result.returncode == 0, result.stderr
    for name in ("summary.csv", "forgetting.csv"):
        assert (merged / name).read_text() == (tmp_path / "both" / name).read_text(), name
    assert (merged / "curves.png").stat().st_size > 0
    assert not (tmp_path / "sim" / "summary.csv").exists()  # nothing written into the runs

    result = cli("report", tmp_path / "sim", tmp_path / "both", "--out", merged)
    assert result.returncode == 2 and "lane SIM__seed0 is in both" in result.stderr
    other = apply_overrides(only(("TERL",)), ["arm.timeout=150"])
    run_experiment(other, tmp_path / "other", workers=1, progress=False)
    result = cli("report", tmp_path / "sim", tmp_path / "other", "--out", merged)
    assert result.returncode == 2 and "ran another config" in result.stderr, result.stderr
    result = cli("report", tmp_path / "sim", tmp_path / "terl")
    assert result.returncode == 2 and "--out DIR" in result.stderr
