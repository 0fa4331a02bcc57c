"""Shared fixtures: seeded random states and the built-in models."""

import os

import numpy as np
import pytest

from usmc.models import get_model

# Stage lines on stderr (shown when stderr is not a terminal) are off in the tests, so that the
# checks of error output see errors only; tests of the stage lines turn them on themselves.
os.environ["USMC_PROGRESS"] = "0"


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def evaluate(model, name, *args):
    """Evaluate one of the model's named Functions and return a numpy array."""
    return np.array(model.dynamics.functions[name](*args), dtype=float)


@pytest.fixture
def model_factory():
    return get_model
