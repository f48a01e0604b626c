"""Parameter file checks: every bad value is reported with its file, section and key."""
from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from core.errors import UserError
from sim.plant.params import DEFAULT_PARAMS_PATH, load_params, params_from_mapping


def _raw() -> dict:
    return tomllib.loads(DEFAULT_PARAMS_PATH.read_text())


def test_default_file_loads_with_published_figures():
    p = load_params()
    assert p.body.mass_kg == 8.0 and p.foot.radius_m == 0.25
    assert p.muscles.moment_arm_m == 0.060 and p.pneumatics.relief_mpa == 0.24


@pytest.mark.parametrize("section,key,value,words", [
    ("body", "mass_kg", -8.0, "must be > 0"),
    ("thigh", "inertia_kgm2", 0.0, "must be > 0"),
    ("foot", "radius_m", "0.25", "must be a number"),
    ("muscle_fit", "preload_m", True, "must be a number"),
    ("physics", "step_s", 0.002, "must be <="),
    ("muscles", "count", 4.5, "must be an integer"),
    ("launch_push", "stance", "left", "stance"),
])
def test_bad_value_names_the_key(section, key, value, words):
    raw = _raw()
    raw[section][key] = value
    with pytest.raises(UserError) as err:
        params_from_mapping(raw, "max.toml")
    msg = str(err.value)
    assert f"[{section}]" in msg and key in msg and words in msg


def test_missing_key_and_section_are_named():
    raw = _raw()
    del raw["shank"]["com_below_knee_m"]
    with pytest.raises(UserError, match=r"\[shank\] com_below_knee_m is missing"):
        params_from_mapping(raw, "max.toml")
    raw = _raw()
    del raw["chain"]
    with pytest.raises(UserError, match=r"section \[chain\] is missing"):
        params_from_mapping(raw, "max.toml")


def test_unreadable_and_malformed_files(tmp_path: Path):
    with pytest.raises(UserError, match="cannot read"):
        load_params(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[body\nmass_kg = 1\n")
    with pytest.raises(UserError, match="not valid TOML"):
        load_params(bad)
