import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dynamics.equilibrium import hover_equilibrium
from dynamics.jit import CHECK_ENTRY_TYPES_ENV
from dynamics.model import TiltrotorModel
from dynamics.params import load_vehicle

# every entry_on_first_call site (bound at its first call) checks its arguments on every call, in this process and
# in the ones it starts
os.environ[CHECK_ENTRY_TYPES_ENV] = "1"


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


def pytest_sessionstart(session):
    """Compile the kernels first when this source state has none cached (a kernel file was edited since
    ``make``): else every test process compiles them at its first flight, and the tests that start the real
    processes wait longer than their time-outs. Once, in the controller, before the workers start."""
    if hasattr(session.config, "workerinput"):
        return
    from dynamics.jit import is_compiled

    if is_compiled():
        return
    root = Path(__file__).resolve().parents[1]
    print("compiling the kernels of this source state (scripts/compile_kernels.py) ...", flush=True)
    subprocess.run([sys.executable, str(root / "scripts" / "compile_kernels.py")], cwd=root, check=True, timeout=900)
