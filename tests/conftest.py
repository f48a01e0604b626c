"""Shared pytest fixtures. The controller-against-plant ones (`walk`, `baseline_walk`,
`maxloop_firmware`) are maxloop's pytest plugin (maxloop/pytest_plugin.py), the same that a
user's project gets: `pytest --maxloop-firmware PATH` runs these tests on another library."""
from __future__ import annotations

import os

import pytest

pytest_plugins = ["pytester"]     # tests/test_api.py runs a user's test file with the plugin


@pytest.fixture
def fw(maxloop_firmware):
    """A freshly reset host firmware (the library under test, default parameters).

    MAXLOOP_FW_SANITIZED=1 gives the ASan/UBSan build instead (tests/test_fw_properties.py
    re-runs its property test that way in a subprocess with the sanitizer runtime preloaded).
    """
    from maxloop.firmware.firmware import Firmware

    if os.environ.get("MAXLOOP_FW_SANITIZED") == "1":
        firmware = Firmware(sanitized=True)
    else:
        firmware = Firmware(library=maxloop_firmware)
    yield firmware
    firmware.close()
