"""The examples in the docstrings run as written (``doctest``), so they stay true."""

import doctest
import importlib

import pytest

MODULES_WITH_EXAMPLES = ("autopilot.flight_phases", "autopilot.control.reference", "autopilot.control.lmi",
                         "mavlink_contract.geodesy", "sim.metrics")


@pytest.mark.parametrize("name", MODULES_WITH_EXAMPLES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no examples left: drop it from the list"
    assert result.failed == 0
