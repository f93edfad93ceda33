import numpy as np
import pytest

from dynamics.equilibrium import hover_equilibrium
from dynamics.model import TiltrotorModel
from dynamics.params import load_vehicle


@pytest.fixture(scope="session")
def params():
    return load_vehicle()


@pytest.fixture(scope="session")
def model(params):
    return TiltrotorModel(params)


@pytest.fixture(scope="session")
def hover(model):
    return hover_equilibrium(model)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
