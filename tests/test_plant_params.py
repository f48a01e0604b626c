"""Parameter file checks: every bad value is reported with its file, section and key."""
from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from maxloop.core.errors import UserError
from maxloop.sim.plant.params import DEFAULT_PARAMS_PATH, load_params, params_from_mapping


def _raw() -> dict:
    return tomllib.loads(DEFAULT_PARAMS_PATH.read_text())


def test_default_file_loads_with_published_figures():
    p = load_params()
    assert p.body.mass_kg == 8.0 and p.foot.radius_m == 0.25
    assert p.muscles.moment_arm_m == 0.060 and p.pneumatics.relief_mpa == 0.24


@pytest.mark.parametrize("section,key,value,words", [
    ("body", "mass_kg", -8.0, "must be in (0, 100], got -8"),
    ("thigh", "inertia_kgm2", 0.0, "must be in (0, 10], got 0"),
    ("foot", "radius_m", "0.25", "must be a number"),
    ("muscle_fit", "preload_m", True, "must be a number"),
    ("physics", "step_s", 0.002, "must be in [1e-05, 0.001], got 0.002"),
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


@pytest.mark.parametrize("name, why, words", [
    ("body.com_forwrd_m", "fitted", "not a number of the file"),
    ("body", "fitted", "not a number of the file"),
    ("launch_push.stance", "fitted", "not a number of the file"),
    ("body.com_forward_m", "", "must say what it was fitted to"),
    ("body.com_forward_m", 3.0, "must say what it was fitted to"),
])
def test_a_calibrated_entry_names_a_number_of_the_file_and_what_it_was_fitted_to(name, why, words):
    raw = _raw()
    raw["calibrated"] = {name: why}
    with pytest.raises(UserError, match=words):
        params_from_mapping(raw, "max.toml")


def test_the_calibrated_figures_are_read_with_their_values():
    from maxloop.sim.plant.params import calibrated_figures

    named = calibrated_figures(load_params())
    assert named["body.com_forward_m"][0] == load_params().body.com_forward_m == 0.00296
    assert "gas.dead_volume_cm3" in named and all(why for _, why in named.values())
    assert named["knee.coulomb_friction_nm"][1].startswith("ESTIMATED")     # not a fitted figure
