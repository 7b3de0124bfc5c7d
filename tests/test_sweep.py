"""`terl sweep`: grids, the sweep directory, resume and refusal, executors, the summary."""

import json
import os
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import terl.experiments.runner as runner
from terl.analysis import stats
from terl.analysis.sweep import score_matrices
from terl.config import ConfigError
from terl.experiments.runner import ExecutorError, LaneErrors, check_executor
from terl.experiments.store import lane_path, load_results
from terl.studies.sweep import (
    Sweep,
    SweepChangedError,
    make_sweep,
    run_sweeps,
    split_values,
    variant_dir,
)

from conftest import cli, tables_equal

#: a small real sweep: 2 x 2 variants x 2 seeds x 2 models, short trials
SMALL = dict(
    seeds=(0, 1),
    models=("TERL", "EXP"),
    trials_per_task=6,
    overrides=("experiment.forgetting_trials=2", "arm.timeout=200"),
)
GRID = ("agent.zeta=3,6", "agent.n_experts=5,10")


def small_sweep(grid=GRID, **kwargs):
    return make_sweep("similar", grid=grid, **{**SMALL, **kwargs})


def lanes(out, sweep) -> dict:
    """{(variant, model, seed): that lane's table} of a sweep directory."""
    found = {}
    for v in sweep.variants:
        table = load_results(variant_dir(out, v.name))
        model = table.column("model").to_numpy(zero_copy_only=False)
        seed = table.column("seed").to_numpy()
        for m in np.unique(model):
            for s in np.unique(seed):
                found[(v.name, str(m), int(s))] = table.filter(pa.array((model == m) & (seed == s)))
    return found


def test_a_grid_is_the_product_of_its_options():
    sweep = small_sweep()
    assert [v.name for v in sweep.variants] == [
        "zeta=3_n_experts=5",
        "zeta=3_n_experts=10",
        "zeta=6_n_experts=5",
        "zeta=6_n_experts=10",
    ]
    assert sweep.axes == ("agent.zeta", "agent.n_experts")
    configs = sweep.configs()
    assert configs["zeta=6_n_experts=10"].agent.zeta == 6
    assert configs["zeta=6_n_experts=10"].agent.n_experts == 10
    assert configs["zeta=3_n_experts=5"].arm.timeout == 200  # --set reaches every variant
    assert split_values("[1, 2],[3, 4],'a,b'") == ["[1, 2]", "[3, 4]", "'a,b'"]
    lists = make_sweep("similar", grid=["experiment.trials_per_task=[5, 5],[6, 6]"])
    assert [c.experiment.trials_per_task for c in lists.configs().values()] == [(5, 5), (6, 6)]


@pytest.mark.parametrize(
    "grid,message",
    [
        (["agent.zetta=3,6"], "unknown config key 'agent.zetta'"),
        (["agent.kappa=0,1"], "variant 'kappa=0': agent.kappa = 0.0 is not allowed"),
        (["zeta=3"], "use section.key=v1,v2"),
        (["agent.zeta=3,,6"], "none empty"),
        (["agent.zeta=3,3"], "a value appears twice"),
        (["agent.zeta=3", "agent.zeta=6"], "more than once"),
        (["agent.noise=loud"], "variant 'noise=loud'"),
    ],
)
def test_bad_grids_are_refused_before_any_work(grid, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        make_sweep("similar", grid=grid)


def test_a_grid_file_gives_named_variants(tmp_path):
    path = tmp_path / "grid.toml"
    path.write_text(
        'baseline = "slow"\n[variants.fast]\nagent.eta_actor = 1.0\n'
        '[variants.slow]\ndescription = "half the rate"\nagent.eta_actor = 0.25\n'
        '[variants.literal]\npreset = "paper"\n'
    )
    sweep = make_sweep("similar", grid_file=path, **SMALL)
    assert [v.name for v in sweep.variants] == ["fast", "slow", "literal"]
    assert sweep.baseline_name == "slow" and sweep.variants[1].description == "half the rate"
    configs = sweep.configs()
    assert configs["fast"].agent.eta_actor == 1.0 and configs["literal"].preset == "paper"
    path.write_text("[variants.x]\nagent = 3\n")
    with pytest.raises(ConfigError, match="variants.x.agent is not allowed"):
        make_sweep("similar", grid_file=path)
    path.write_text("[variant.x]\n")
    with pytest.raises(ConfigError, match="unknown key"):
        make_sweep("similar", grid_file=path)
    with pytest.raises(ConfigError, match="either --grid"):
        make_sweep("similar", grid=GRID, grid_file=path)


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one Ray at a time on this machine
def test_sweep_local_and_ray_give_identical_lanes(tmp_path, monkeypatch):
    import ray  # the ray extra: only this test needs it (the test extra installs it)

    sweep = small_sweep(grid=("agent.zeta=3,6",))  # lanes only: the summary is tested below
    run_sweeps([(sweep, tmp_path / "local")], progress=False, summary=False)
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        run_sweeps([(sweep, tmp_path / "ray")], progress=False, executor="ray", summary=False)
    finally:
        ray.shutdown()
    local, remote = lanes(tmp_path / "local", sweep), lanes(tmp_path / "ray", sweep)
    assert len(local) == 8 and all(t.num_rows > 0 for t in local.values())
    for key in local:
        assert tables_equal(local[key], remote[key]), key
    table = pq.read_table(tmp_path / "local" / "sweep.parquet")
    assert {"variant", "agent.zeta"} <= set(table.column_names)
    assert table.num_rows == sum(t.num_rows for t in local.values())
    zeta = dict(zip(table.column("variant").to_pylist(), table.column("agent.zeta").to_pylist()))
    assert zeta["zeta=6"] == 6 and zeta["zeta=3"] == 3
    # a sweep finished by Ray resumes under the local executor with nothing left to run
    monkeypatch.setattr(runner, "_run_and_store", lambda *a, **k: pytest.fail("a lane ran"))
    run_sweeps([(sweep, tmp_path / "ray")], workers=1, progress=False, summary=False)
    # different variants really ran different configs
    assert not tables_equal(local[("zeta=3", "TERL", 0)], local[("zeta=6", "TERL", 0)])


@pytest.mark.slow
def test_an_interrupted_sweep_resumes_to_the_same_lanes(tmp_path, monkeypatch):
    sweep = small_sweep(grid=("agent.zeta=3,6",))  # lanes only: the summary is tested below
    run_sweeps([(sweep, tmp_path / "whole")], workers=1, progress=False, summary=False)
    real, calls = runner._run_and_store, []

    def lane_key(config, model, seed, *rest):
        return config.agent.zeta, model, seed

    def interrupted_after_three(*args, **kwargs):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.append(lane_key(*args))
        return real(*args, **kwargs)

    monkeypatch.setattr(runner, "_run_and_store", interrupted_after_three)
    with pytest.raises(KeyboardInterrupt):
        run_sweeps([(sweep, tmp_path / "cut")], workers=1, progress=False, summary=False)
    done = sorted((tmp_path / "cut").rglob("lanes/*.parquet"))
    assert len(done) == 3  # what finished before the interruption is on disk
    monkeypatch.setattr(runner, "_run_and_store", real)
    ran = []
    monkeypatch.setattr(
        runner, "_run_and_store", lambda *a, **k: ran.append(lane_key(*a)) or real(*a, **k)
    )
    run_sweeps([(sweep, tmp_path / "cut")], workers=1, progress=False, summary=False)
    assert len(ran) == 8 - 3 and not set(ran) & set(calls)  # only the lanes not finished
    whole, cut = lanes(tmp_path / "whole", sweep), lanes(tmp_path / "cut", sweep)
    assert all(tables_equal(whole[k], cut[k]) for k in whole)
    ran.clear()
    run_sweeps([(sweep, tmp_path / "cut")], workers=1, progress=False, summary=False)
    assert ran == []  # a finished sweep runs nothing again


def test_a_changed_sweep_is_refused_unless_it_only_adds_variants(tmp_path):
    out = tmp_path / "s"
    small = small_sweep(grid=("agent.zeta=3,6",), seeds=(0,), models=("EXP",))
    run_sweeps([(small, out)], workers=1, progress=False, summary=False)
    changed = small_sweep(grid=("agent.zeta=3,12",), seeds=(0,), models=("EXP",))
    with pytest.raises(SweepChangedError, match="variant 'zeta=6' is missing"):
        run_sweeps([(changed, out)], workers=1, progress=False)
    other_seeds = small_sweep(grid=("agent.zeta=3,6",), seeds=(0, 1), models=("EXP",))
    with pytest.raises(SweepChangedError, match=r"seeds: \[0\] -> \[0, 1\]"):
        run_sweeps([(other_seeds, out)], workers=1, progress=False)
    larger = small_sweep(grid=("agent.zeta=3,6,12",), seeds=(0,), models=("EXP",))
    run_sweeps([(larger, out)], workers=1, progress=False, summary=False)
    assert [v.name for v in Sweep.from_toml(out / "sweep.toml").variants] == [
        "zeta=3",
        "zeta=6",
        "zeta=12",
    ]
    assert lane_path(variant_dir(out, "zeta=12"), "EXP", 0).exists()


@pytest.mark.slow
def test_a_failing_lane_is_reported_with_its_variant_and_seed(tmp_path):
    sweep = small_sweep(grid=("agent.eta_critic=0.5,1e308",), seeds=(0, 1), models=("SIM",))
    with pytest.raises(LaneErrors) as err:
        run_sweeps([(sweep, tmp_path)], workers=2, progress=False, summary=False)
    assert len(err.value.errors) == 2
    assert all("variant eta_critic=1e+308: SIM seed" in e for e in err.value.errors)
    assert lane_path(variant_dir(tmp_path, "eta_critic=0.5"), "SIM", 1).exists()
    assert (tmp_path / "sweep.parquet").exists()  # the finished lanes are still gathered


@pytest.mark.slow
def test_the_summary_is_the_statistics_of_the_lanes(tmp_path):
    sweep = small_sweep(grid=("agent.zeta=3,6",), seeds=(0, 1, 2))
    run_sweeps([(sweep, tmp_path)], progress=False)
    rows = json.loads((tmp_path / "summary.json").read_text())
    assert {r["measure"] for r in rows} == {"second_first50", "forgetting", "overall"}
    # by hand from the lane files: the second task's first-50 mean per seed
    table = load_results(variant_dir(tmp_path, "zeta=6"))
    c = {
        k: table.column(k).to_numpy(zero_copy_only=False)
        for k in ("model", "seed", "phase", "block", "steps")
    }
    per_seed = [
        c["steps"][
            (c["model"] == "TERL") & (c["seed"] == s) & (c["phase"] == "learn") & (c["block"] == 1)
        ][:50].mean()
        for s in (0, 1, 2)
    ]
    row = next(
        r
        for r in rows
        if r["variant"] == "zeta=6" and r["model"] == "TERL" and r["measure"] == "second_first50"
    )
    assert row["iqm"] == pytest.approx(stats.iqm(np.array(per_seed)[:, None]))
    assert (row["iqm"], row["low"], row["high"]) == pytest.approx(
        stats.iqm_interval(score_matrices(table)["TERL"]["second_first50"])
    )
    base = score_matrices(load_results(variant_dir(tmp_path, "zeta=3")))["TERL"]["second_first50"]
    assert row["poi"] == pytest.approx(
        stats.probability_of_improvement(np.array(per_seed)[:, None], base)[0]
    )
    assert next(r for r in rows if r["variant"] == "zeta=3")["poi"] is None  # the baseline
    text = (tmp_path / "summary.md").read_text()
    assert "| zeta=6 | TERL | 3 x 1 |" in text and "P(better than zeta=3)" in text
    assert (tmp_path / "summary.png").stat().st_size > 0
    assert (tmp_path / "profile.png").stat().st_size > 0
    assert not (tmp_path / "heatmap.png").exists()  # one axis: no heat map


@pytest.mark.slow
def test_cli_sweep_and_report(tmp_path):
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    out = tmp_path / "sweep"
    args = [
        "sweep",
        "similar",
        "--grid",
        "agent.zeta=3,6",
        "--grid",
        "agent.kappa=0.5,1",
        "--seeds",
        "2",
        "--models",
        "EXP",
        "--trials-per-task",
        "4",
        "--set",
        "arm.timeout=120",
        "--out",
        str(out),
        "--no-progress",
    ]
    result = cli(*args, cwd=elsewhere)
    assert result.returncode == 0, result.stderr
    assert list(elsewhere.iterdir()) == []  # nothing written outside --out
    assert "zeta=6_kappa=1" in result.stdout and (out / "heatmap.png").exists()
    (out / "summary.md").unlink()
    result = cli("report", str(out))
    assert result.returncode == 0, result.stderr
    assert (out / "summary.md").exists()
    markdown = tmp_path / "continual.md"  # Continual World's tables are Meta-World's only
    result = cli("report", str(out), "--results-md", str(markdown))
    assert result.returncode == 2 and "is a sweep of 'similar'" in result.stderr, result.stderr
    assert not markdown.exists()


@pytest.mark.parametrize(
    "args,message",
    [
        (["sweep", "similar", "--grid", "agent.zetta=3"], "unknown config key 'agent.zetta'"),
        (["sweep", "similar"], "either --grid"),
        (
            ["sweep", "similar", "--grid", "agent.zeta=3", "--address", "h:1"],
            "only used by the 'ray' executor",
        ),
    ],
)
def test_cli_sweep_bad_input(args, message):
    result = cli(*args)
    assert result.returncode == 2 and message in result.stderr, result.stderr


@pytest.mark.slow
def test_cli_sweep_exits_non_zero_when_a_lane_fails(tmp_path):
    result = cli(
        "sweep",
        "similar",
        "--grid",
        "agent.eta_critic=0.5,1e308",
        "--seeds",
        "1",
        "--models",
        "SIM",
        "--trials-per-task",
        "4",
        "--set",
        "arm.timeout=120",
        "--out",
        str(tmp_path),
        "--no-progress",
    )
    assert result.returncode == 1
    assert "variant eta_critic=1e+308: SIM seed 0" in result.stdout


def test_the_ray_executor_without_ray_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the extra were not installed
    with pytest.raises(ExecutorError, match=r"pip install 'terl\[ray\]'"):
        check_executor("ray")
    with pytest.raises(ExecutorError, match="choose one of local, ray"):
        check_executor("dask")
