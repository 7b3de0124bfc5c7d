"""The `paper` preset is frozen: a short lane of every model gives the results recorded
from the code before the multi-task mechanisms (D37-D39b; commit 3ee5bbe).

``tests/data/paper_preset_golden.json`` holds, per model, the reaching time of each trial
of SCHEDULE and every 97th entry of each final weight array.  Regenerate it only for a
deliberate change of the paper's equations: ``python tests/test_golden.py OUT.json``.
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from terl import make_config
from terl.experiments.lane import Lane

from conftest import paper_layout

GOLDEN = Path(__file__).parent / "data" / "paper_preset_golden.json"
SCHEDULE = [(0, True)] * 3 + [(1, True)] * 3 + [(0, False)]
WEIGHTS = ("W_A", "b_A", "W_C", "W_AG", "W_CG")


def record(model: str) -> dict:
    config = make_config(
        "similar", preset="paper", seeds=[4], models=[model], overrides=["arm.timeout=150"]
    )
    lane = Lane(config, model, 4)
    steps = [
        int(lane.trials(np.array([task]), learning)["steps"][0]) for task, learning in SCHEDULE
    ]
    return {
        "steps": steps,
        **{k: np.asarray(paper_layout(lane.agent, k)).ravel()[::97].tolist() for k in WEIGHTS},
    }


@pytest.mark.parametrize("model", ["SIM", "EXP", "TERL", "TERLs"])
def test_the_paper_preset_is_unchanged(model):
    expected = json.loads(GOLDEN.read_text())[model]
    got = record(model)
    assert got["steps"] == expected["steps"]
    for key in WEIGHTS:  # 1e-9: room for a CPU whose compiled code fuses multiply-adds
        np.testing.assert_allclose(got[key], expected[key], rtol=1e-9, atol=1e-12, err_msg=key)


if __name__ == "__main__":
    Path(sys.argv[1]).write_text(
        json.dumps({m: record(m) for m in ("SIM", "EXP", "TERL", "TERLs")})
    )
