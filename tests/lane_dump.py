"""Run a short lane and save every record and final weight (used by test_engine.py).

Run as a script with TERL_REFERENCE=1 it exercises the uncompiled NumPy reference.
"""

import sys

import numpy as np

from terl import make_config
from terl.experiments.lane import Lane

BLOCKS = [(0, True), (0, True), (1, True), (0, False)]  # (task, learning), 2 trials each


def dump(preset: str, model: str) -> dict:
    cfg = make_config("similar", preset=preset, seeds=[3], overrides=["arm.timeout=120"])
    lane = Lane(cfg, model, 3)
    out = {}
    for b, (task, learning) in enumerate(BLOCKS):
        for key, value in lane.trials(np.full(2, task), learning).items():
            out[f"block{b}_{key}"] = value
    for key, value in lane.agent._asdict().items():
        out[f"agent_{key}"] = value
    return out


if __name__ == "__main__":
    preset, model, path = sys.argv[1:4]
    np.savez(path, **dump(preset, model))
