"""Compiled code can never be stale: an edit of any module compiled code can reach changes
the results (D84).

Numba keys a cached function on its own file, and a cached function holds the machine code
of the functions of other files it inlines or calls: the planar trial loop
(engine/planar.py) calls the agent's step (kernel/equations.py, D86).  Before the cache was
keyed on the whole package's source, editing the agent silently reran the old machine code.
This test edits a copy of the package as a user would, on the smallest such pair (so that
it compiles in seconds, not minutes): the planar arm's ``hand_position``
(envs/planar_arm.py) inlines ``forward_kinematics`` (kinematics.py); the trial loop's
cached copy of the agent's step is the same staleness.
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
#: in a fresh process: the compiled hand position of a posture, and its cache stats
SCRIPT = """
import json, terl
from terl.envs.planar_arm import arm_params, hand_position
hand = hand_position(arm_params(terl.make_config("same")), 0.3, 1.2)
stats = hand_position.stats
print(json.dumps({"file": terl.__file__, "hand": list(hand),
                  "hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values())}))
"""


def run_copy(root: Path) -> dict:
    env = {
        **os.environ,
        "PYTHONPATH": str(root / "src"),
        "NUMBA_CACHE_DIR": str(root / "cache"),
        "TERL_CACHE": str(root / "terl-cache"),
    }
    env.pop("TERL_REFERENCE", None)
    result = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        env=env,
        capture_output=True,
        text=True,
        cwd=root,
        check=True,
    )
    out = json.loads(result.stdout.strip().splitlines()[-1])
    assert Path(out["file"]).is_relative_to(root)  # the copy ran, not the installed package
    return out


@pytest.mark.slow
@pytest.mark.skipif(REFERENCE, reason="the reference mode compiles nothing")
def test_editing_the_agent_changes_the_next_runs_results(tmp_path):
    shutil.copytree(
        PACKAGE, tmp_path / "src" / "terl", ignore=shutil.ignore_patterns("__pycache__")
    )
    first = run_copy(tmp_path)
    again = run_copy(tmp_path)
    assert again["hand"] == first["hand"]
    assert again["hits"] >= 1 and again["misses"] == 0  # unchanged source: no recompilation
    inlined = tmp_path / "src" / "terl" / "kinematics.py"
    text = inlined.read_text()
    line = "x = L_s * math.cos(theta_s) + L_e * math.cos(theta_s + theta_e)"
    assert text.count(line) == 1
    inlined.write_text(text.replace(line, line.replace("x = ", "x = 0.5 * ")))
    edited = run_copy(tmp_path)  # envs/planar_arm.py unchanged; nothing deleted by hand
    assert edited["misses"] >= 1 and edited["hand"][0] != first["hand"][0]
    assert edited["hand"][1] == first["hand"][1]


def load_source_module(root: Path):
    """``terl/_source.py`` of the copy at ``root``, loaded alone (it imports nothing of terl),
    so that its hashes are of that copy."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("copied_source", root / "_source.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_only_an_edit_compiled_code_can_reach_renames_the_numba_cache(tmp_path):
    # D84: run.json's source hash covers every file; the cache only the compiled modules
    root = tmp_path / "terl"
    shutil.copytree(PACKAGE, root, ignore=shutil.ignore_patterns("__pycache__"))

    def hashes():
        module = load_source_module(root)
        return module.source_hash(), module.compiled_source_hash()

    first = hashes()
    with (root / "analysis" / "report.py").open("a") as f:
        f.write("\n# an edit of the analysis\n")
    edited_analysis = hashes()
    assert edited_analysis[0] != first[0] and edited_analysis[1] == first[1]
    with (root / "kernel" / "equations.py").open("a") as f:
        f.write("\n# an edit of the agent\n")
    edited_kernel = hashes()
    assert edited_kernel[0] != edited_analysis[0] and edited_kernel[1] != first[1]


@pytest.mark.skipif(REFERENCE, reason="reference mode compiles nothing")
def test_the_cache_counts_as_warm_only_with_this_checkouts_entries(tmp_path, monkeypatch):
    """Two checkouts of one source share a cache folder, and Numba files each one's entries
    under a hash of its own folder: another checkout's entries would not be loaded here, so
    they must not skip the warm-up or the pool's compile-first step."""
    import hashlib

    import terl.kernel.equations as equations
    from terl._jit import cached
    from terl._source import numba_cache_dir

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    index = "equations.agent_step-200.py311.nbi"
    other = str(tmp_path / "elsewhere" / "src" / "terl" / "kernel")
    foreign = numba_cache_dir() / f"kernel_{hashlib.sha1(other.encode()).hexdigest()}"
    foreign.mkdir(parents=True)
    (foreign / index).touch()
    assert not cached("equations.agent_step-")
    folder = os.path.dirname(os.path.abspath(equations.__file__))  # as Numba's locator
    own = numba_cache_dir() / f"kernel_{hashlib.sha1(folder.encode()).hexdigest()}"
    own.mkdir()
    (own / index).touch()
    assert cached("equations.agent_step-") and not cached("equations.agent_start-")
