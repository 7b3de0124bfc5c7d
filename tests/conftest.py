import numpy as np
import pytest

from terl import make_config


@pytest.fixture
def tiny_config():
    """Two tasks, a few short trials: seconds per lane."""
    return make_config("similar", seeds=[0, 1], models=["SIM", "TERL"],
                       overrides=["experiment.trials_per_task=[6, 6]",
                                  "experiment.forgetting_trials=2", "arm.timeout=200"])


def tables_equal(a, b) -> bool:
    return a.schema == b.schema and a.equals(b)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
