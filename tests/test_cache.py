"""Compiled code can never be stale: an edit anywhere in the package changes the results.

Numba keys a cached function on its own file, and the planar trial loop
(engine/planar.py) inlines the agent (agents/terl.py): before the cache was keyed
on the whole package's source, editing the agent silently reran the old machine
code.  This test edits a copy of the package as a user would and runs it twice.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from terl._jit import REFERENCE

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "terl"
#: a short lane in a fresh process: its reaching times, and the trial loop's cache stats
SCRIPT = """
import json, terl
from terl.engine.planar import run_trials
from terl.experiments.lane import run_lane
config = terl.make_config("same", seeds=[1], models=["TERL"],
                          overrides=["experiment.trials_per_task=[20, 20]",
                                     "experiment.forgetting_trials=0"])
steps = run_lane(config, "TERL", 1).column("steps").to_pylist()
stats = run_trials.stats
print(json.dumps({"file": terl.__file__, "steps": steps,
                  "hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values())}))
"""


def run_copy(root: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(root / "src"), "NUMBA_CACHE_DIR": str(root / "cache"),
           "TERL_CACHE": str(root / "terl-cache")}
    env.pop("TERL_REFERENCE", None)
    result = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                            text=True, cwd=root, check=True)
    out = json.loads(result.stdout.strip().splitlines()[-1])
    assert Path(out["file"]).is_relative_to(root)  # the copy ran, not the installed package
    return out


@pytest.mark.skipif(REFERENCE, reason="the reference mode compiles nothing")
def test_editing_the_agent_changes_the_next_runs_results(tmp_path):
    shutil.copytree(PACKAGE, tmp_path / "src" / "terl",
                    ignore=shutil.ignore_patterns("__pycache__"))
    first = run_copy(tmp_path)
    again = run_copy(tmp_path)
    assert again["steps"] == first["steps"]
    assert again["hits"] >= 1 and again["misses"] == 0  # unchanged source: no recompilation
    agent = tmp_path / "src" / "terl" / "agents" / "terl.py"
    text = agent.read_text()
    step = "c = rate * g_L[e] * (a[j] - a_E[e, j])"
    assert text.count(step) == 1
    agent.write_text(text.replace(step, "c = 0.5 * rate * g_L[e] * (a[j] - a_E[e, j])"))
    edited = run_copy(tmp_path)  # halved actor step (eq. 18); nothing deleted by hand
    assert edited["misses"] >= 1 and edited["steps"] != first["steps"]
