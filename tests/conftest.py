"""Shared pytest fixtures."""
from __future__ import annotations

import pytest


@pytest.fixture
def fw():
    """A freshly reset host firmware (build/host/libmaxloop.so, default parameters)."""
    from host.firmware import Firmware

    firmware = Firmware()
    yield firmware
    firmware.close()
