"""The compiled engine: agreement with the NumPy reference, determinism."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from terl import run_experiment
from terl._jit import REFERENCE

from conftest import tables_equal
from lane_dump import dump

HERE = Path(__file__).parent


@pytest.mark.slow
@pytest.mark.skipif(REFERENCE, reason="this process already runs the reference")
@pytest.mark.parametrize(
    "preset,model",
    [
        ("reproduce", "TERL"),
        ("paper", "TERL"),
        ("reproduce", "TERLs"),
        ("reproduce", "EXP"),
        ("reproduce", "SIM"),
    ],
)
def test_compiled_matches_numpy_reference(preset, model, tmp_path):
    path = tmp_path / "reference.npz"
    env = {**os.environ, "TERL_REFERENCE": "1"}
    subprocess.run(
        [sys.executable, str(HERE / "lane_dump.py"), preset, model, str(path)],
        env=env,
        check=True,
        cwd=HERE,
    )
    reference = np.load(path)
    compiled = dump(preset, model)
    assert set(compiled) == set(reference.files)
    total_steps = sum(compiled[k].sum() for k in compiled if k.endswith("_steps"))
    assert total_steps >= 200  # a few hundred steps at least
    for key, value in compiled.items():
        np.testing.assert_allclose(value, reference[key], rtol=0, atol=1e-10, err_msg=key)


def test_same_seed_same_results_bit_for_bit(tiny_config):
    a = run_experiment(tiny_config, workers=1, progress=False)
    b = run_experiment(tiny_config, workers=1, progress=False)
    assert tables_equal(a, b)


@pytest.mark.slow
def test_lane_results_do_not_depend_on_other_lanes(tiny_config):
    from terl.config import apply_overrides

    together = run_experiment(tiny_config, workers=2, progress=False)
    alone = run_experiment(
        apply_overrides(tiny_config, ["experiment.models=['TERL']", "experiment.seeds=[1]"]),
        workers=1,
        progress=False,
    )
    mask = (np.asarray(together.column("model")) == "TERL") & (
        np.asarray(together.column("seed")) == 1
    )
    assert tables_equal(together.filter(mask), alone)
    assert len(alone) > 0
