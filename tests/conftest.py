"""Shared pytest fixtures."""
from __future__ import annotations

import os

import pytest


@pytest.fixture
def fw():
    """A freshly reset host firmware (build/host/libmaxloop.so, default parameters).

    MAXLOOP_FW_SANITIZED=1 gives the ASan/UBSan build instead (tests/test_fw_properties.py
    re-runs its property test that way in a subprocess with the sanitizer runtime preloaded).
    """
    from maxloop.firmware.firmware import Firmware

    firmware = Firmware(sanitized=os.environ.get("MAXLOOP_FW_SANITIZED") == "1")
    yield firmware
    firmware.close()
