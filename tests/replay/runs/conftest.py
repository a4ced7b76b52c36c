from __future__ import annotations

import pytest

from tests.replay.runs.inputs import agent_inputs


@pytest.fixture(scope="session")
def inputs(tmp_path_factory):
    return agent_inputs(tmp_path_factory)
