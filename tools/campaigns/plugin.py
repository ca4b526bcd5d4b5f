"""The pytest plugin (registered as a ``pytest11`` entry point, so any pytest in this
environment has it): the ``upfc_case`` fixture, ``tools.campaigns.testing.run_case`` with
the test's own folder for the run folders of lockstep and real-time cases."""

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest


@pytest.fixture
def upfc_case(tmp_path: Path) -> Callable[..., Any]:
    from tools.campaigns.testing import run_case

    def run(law: str, **kwargs: Any) -> Any:
        kwargs.setdefault("out", tmp_path)
        return run_case(law, **kwargs)

    return run
