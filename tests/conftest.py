"""Shared pytest set-up: hypothesis runs derandomised on CI so a run is reproducible; every
loopback flight (tests/integration/, and any test marked ``slow``) is one xdist group, so with
``-n 2 --dist loadgroup`` (pyproject.toml) the flights run one at a time on one worker while
the other worker runs everything else — never two flights against each other on 2 cores."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


def pytest_collection_modifyitems(config, items) -> None:
    for item in items:
        if item.get_closest_marker("slow") is not None or "integration" in item.path.parts:
            item.add_marker(pytest.mark.xdist_group("flights"))
