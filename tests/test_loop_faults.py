"""Injected faults act where the real ones would, and the summary says what the firmware did
(sim/loop/faults.py, docs/faults.md)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from maxloop.firmware.signals import IN_INNER, IN_OUTER, VALVE_FRONT
from maxloop.core.errors import UserError
from maxloop.host.cli import main
from maxloop.host.telemetry import decode_all
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.loop.faults import FAULT_KINDS, parse_fault, with_value
from maxloop.sim.loop.report import build_summary
from maxloop.sim.plant.params import load_params

PARAMS, LOOP = load_params(), load_loop_config()
AT_S = 3.0


def walk(spec: str, seconds: float = 6.0):
    cosim = Cosim(PARAMS, LOOP, seed=0, faults=(parse_fault(spec),))
    result = cosim.run(max_time_s=seconds)
    return cosim, result, build_summary(result)


def after(truth, name):
    return np.asarray(truth[name])[np.asarray(truth["t_s"]) > AT_S + 0.002]


def before(truth, name):
    return np.asarray(truth[name])[np.asarray(truth["t_s"]) < AT_S]


@pytest.mark.parametrize("bad", ["", "nosuch", "push:j=abc", "push:j=1e9", "switch-stuck-open",
                                 "switch-stuck-open:foot=left", "push:force=3", "push:j",
                                 "gyro-bias:rad_s=nan", "push:at=-1"])
def test_a_bad_fault_is_one_clear_error(bad):
    with pytest.raises(UserError) as err:
        parse_fault(bad)
    assert "inject" in err.value.cause and err.value.fix


def test_every_kind_parses_with_its_defaults():
    for kind, keys in FAULT_KINDS.items():
        named = {"foot": "outer", "valve": "front", "encoder": "hip"}
        args = ",".join(f"{k}={named[k]}" for k, v in keys.items() if v is None)
        spec = parse_fault(f"{kind}:{args}" if args else kind)
        assert spec.kind == kind and spec.at_s == 5.0
    assert with_value(parse_fault("push"), "j", 1.5).args["j"] == 1.5
    with pytest.raises(UserError):
        with_value(parse_fault("push"), "hz", 1.0)


def test_a_switch_stuck_open_stops_the_heel_strikes_and_the_firmware_says_so():
    _, result, summary = walk(f"switch-stuck-open:foot=outer,at={AT_S}", seconds=8.0)
    assert not (after(result.truth, "inputs") & IN_OUTER).any()
    f = summary["faults"][0]
    assert f["detected"] and f["fault_code"] == "NO_HEEL_STRIKE"
    assert f["safe_state_end"] and f["firmware_state_end"] == "FAULT"


def test_chatter_toggles_the_switch_line_at_its_frequency():
    _, result, _ = walk(f"switch-chatter:foot=inner,hz=100,at={AT_S}", seconds=3.5)
    line = (after(result.truth, "inputs") & IN_INNER) != 0
    edges = np.count_nonzero(np.diff(line.astype(int)))
    # 100 Hz square wave: 200 edges a second, over the ~0.5 s after the start
    assert 0.9 * 200 * 0.495 <= edges <= 1.1 * 200 * 0.5


def test_a_valve_stuck_open_reaches_the_plant_whatever_the_firmware_commands():
    _, result, _ = walk(f"valve-stuck-open:valve=front,at={AT_S}", seconds=4.0)
    applied, commanded = after(result.truth, "valves"), after(result.truth, "fw_valves")
    assert (applied & VALVE_FRONT).all()
    assert not (commanded & VALVE_FRONT).all(), "the firmware still switches FRONT off"


def test_a_dead_encoder_freezes_what_the_firmware_counts():
    cosim, result, _ = walk(f"encoder-dead:encoder=hip,at={AT_S}", seconds=5.0)
    frames, _ = decode_all(result.uart)
    late = [fr.encoder_counts[0] for fr in frames if fr.tick_ms > (AT_S + 0.05) * 1e3]
    assert len(set(late)) == 1, "the firmware's hip count stops moving"
    assert np.ptp(after(result.truth, "enc_hip")) > 20, "while the hip itself moves"


def test_a_saturated_gyro_reads_full_scale():
    _, result, _ = walk(f"gyro-saturate:at={AT_S}", seconds=3.5)
    assert (after(result.truth, "gyro_adc") == 1023).all()
    assert (before(result.truth, "gyro_adc") < 1023).all()


def test_a_cut_link_delivers_no_byte_after_the_cut_and_corruption_fails_crcs():
    _, cut, _ = walk(f"uart-cut:at={AT_S}", seconds=5.0)
    frames, _ = decode_all(cut.uart)
    assert frames and max(fr.tick_ms for fr in frames) < (AT_S + 0.02) * 1e3
    _, bad, _ = walk("uart-corrupt:p=0.01,at=0", seconds=3.0)
    _, stats = decode_all(bad.uart)
    assert stats.crc_failures > 10


def test_a_push_changes_the_hip_speed_by_impulse_over_mass():
    _, base, _ = walk("push:j=0.0001,at=100", seconds=AT_S + 0.02)        # never injected
    _, pushed, _ = walk(f"push:j=3,at={AT_S}", seconds=AT_S + 0.02)
    x0, x1 = np.asarray(base.truth["hip_x_m"]), np.asarray(pushed.truth["hip_x_m"])
    dv = (x1[-1] - x1[-6]) / 0.005 - (x0[-1] - x0[-6]) / 0.005
    mass = (PARAMS.body.mass_kg + 2 * PARAMS.thigh.mass_kg + 2 * PARAMS.shank.mass_kg)
    # the body alone takes the impulse; its joints share it with the legs at once: between
    # J / total mass and J / body mass
    assert 3.0 / mass * 0.5 < dv < 3.0 / PARAMS.body.mass_kg


def test_a_brownout_restarts_the_firmware_and_leaves_its_valves_off():
    _, result, summary = walk(f"brownout:at={AT_S}", seconds=6.0)
    state = after(result.truth, "fw_state")
    assert (state == 0).all(), "IDLE from the reset on"
    assert summary["faults"][0]["safe_state_end"]


def test_chain_wear_grows_the_slack_at_every_heel_strike():
    cosim, result, _ = walk(f"chain-wear:rad_per_step=0.01,at={AT_S}", seconds=6.0)
    strikes = sum(1 for h in result.gait.heel_strikes if h.t_s >= AT_S)
    start = Cosim(PARAMS, LOOP).robot.chain.half_slack_rad
    assert cosim.robot.chain.half_slack_rad == pytest.approx(start + 0.005 * strikes)
    assert strikes >= 2


def test_an_empty_canister_leaves_the_muscles_nothing_to_fill_with():
    _, result, _ = walk(f"canister-empty:at={AT_S}", seconds=6.0)
    assert after(result.truth, "p_front_mpa")[-1] < 0.25
    assert before(result.truth, "p_front_mpa").max() > 0.5


def test_the_same_seed_injects_the_same_faults():
    a = walk(f"switch-bounce:foot=inner,ms=30,at={AT_S}", seconds=5.0)[1]
    b = walk(f"switch-bounce:foot=inner,ms=30,at={AT_S}", seconds=5.0)[1]
    assert np.array_equal(np.asarray(a.truth["inputs"]), np.asarray(b.truth["inputs"]))
    assert a.uart == b.uart


def test_sim_reports_the_faults_in_its_summary(tmp_path):
    out = tmp_path / "run"
    assert main(["sim", "--seconds", "6", "--no-plots", "--out", str(out),
                 "--inject", f"switch-stuck-closed:foot=outer,at={AT_S}", "--inject", "gyro-stuck:at=4",
                 "--allow-fall"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    kinds = [f["kind"] for f in summary["faults"]]
    assert kinds == ["switch-stuck-closed", "gyro-stuck"]
    run = json.loads((out / "run.json").read_text())
    assert run["faults"] == summary["faults"]
    assert main(["sim", "--seconds", "2", "--inject", "nosuch", "--out", str(tmp_path / "x")]) == 2


def test_a_fault_is_a_sweep_axis(tmp_path):
    """`--set fault.push.j=...`: one walk per push, the push the only difference; a backward
    push fells the walker that a smaller forward one does not (measured at 5 s: -3, -2, +2 and
    +3 N s fell, -1 and +1 N s did not), and the rows say what the firmware saw."""
    from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
    from maxloop.sim.studies.sweep import Sweep, parse_axis

    doc = read_toml(DEFAULT_PARAMS_PATH)
    sweep = Sweep(doc, str(DEFAULT_PARAMS_PATH), [parse_axis("fault.push.j=-3,1")], seconds=9.0,
                  faults=(parse_fault("push:at=5"),))
    assert [s.faults[0].args["j"] for s in sweep.specs] == [-3.0, 1.0]
    rows = sweep.run(jobs=1).rows
    assert rows[0]["fell"] and not rows[1]["fell"]
    assert all(r["fault_detected"] is not None for r in rows)
    with pytest.raises(UserError):
        Sweep(doc, str(DEFAULT_PARAMS_PATH), [parse_axis("fault.push.hz=1,2")], seconds=2.0)
    with pytest.raises(UserError):          # a kind that needs a name cannot join by default
        Sweep(doc, str(DEFAULT_PARAMS_PATH), [parse_axis("fault.switch-chatter.hz=50,100")], seconds=2.0)


def test_stability_walks_take_the_injected_faults():
    from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
    from maxloop.sim.studies.stability import walk_launches

    doc = read_toml(DEFAULT_PARAMS_PATH)
    point = {"launch_push.stance_leg_rate_rad_s": PARAMS.launch_push.stance_leg_rate_rad_s}
    healthy, broken = (walk_launches(doc, str(DEFAULT_PARAMS_PATH), [point], 8.0, jobs=1, faults=f)[0]
                       for f in ((), (parse_fault("valve-stuck-shut:valve=latch_inner,at=3"),)))
    assert not healthy.fell and broken.fell


def test_the_study_commands_take_inject(tmp_path):
    assert main(["sweep", "--set", "fault.gyro-bias.rad_s=0,1", "--seconds", "3", "--no-plots", "--jobs", "1",
                 "--out", str(tmp_path / "s")]) == 0
    rows = json.loads((tmp_path / "s" / "sweep.json").read_text())["rows"]
    assert [r["fault.gyro-bias.rad_s"] for r in rows] == [0.0, 1.0]
    for cmd in (["stability"], ["basin"], ["survival"]):
        assert main([*cmd, "--inject", "nosuch", "--out", str(tmp_path / cmd[0])]) == 2
