"""Shared fixtures: the shipped configs and a built finger model."""
from __future__ import annotations

import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIGS = os.path.join(ROOT, "configs")


@pytest.fixture(scope="session")
def iso_config():
    import cosim
    return cosim.load_config(os.path.join(CONFIGS, "mbd_isometric.yaml"))


@pytest.fixture(scope="session")
def finger(iso_config):
    from mbd.model import build_finger
    return build_finger(iso_config.anatomy, iso_config.mbd)


@pytest.fixture()
def data(finger):
    from mbd.model import new_data
    return new_data(finger)


#: Largest measured differences, filled by the cross-check tests and printed at the end of
#: the run (so the agreement figures are visible in every CI log).
AGREEMENT: dict[str, float] = {}


def record_agreement(key: str, value: float) -> None:
    AGREEMENT[key] = max(AGREEMENT.get(key, 0.0), float(value))


def pytest_terminal_summary(terminalreporter):
    if AGREEMENT:
        terminalreporter.section("measured agreement (largest differences)")
        for key, value in sorted(AGREEMENT.items()):
            terminalreporter.write_line(f"{key}: {value:.3g}")
