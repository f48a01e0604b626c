"""The plant's truth as the telemetry leaves: the subset a live view shows beside the robot's
own estimate (docs/live.md).

Read from the co-simulation at each drain of the firmware's UART that carries bytes (every 10
or 20 ms of simulated time; the native loop hands its state back to the Python objects
first), so it comes with every telemetry frame (50 Hz). The columns are those of the truth trace (truth/)
(sim/loop/trace.py TRUTH_COLUMNS, the same names, units and signs): `t_s`, `interleg_rad`,
`inner_knee_rad`, `outer_knee_rad`, `body_angle_rad`, `body_rate_rad_s`,
`outer_leg_angle_rad`, `inner_leg_angle_rad`, `hip_x_m`, `hip_y_m`, `outer_foot_x_m`,
`outer_foot_y_m`, `inner_foot_x_m`, `inner_foot_y_m`, `outer_latched`, `inner_latched`,
`p_front_mpa`, `p_back_mpa`, `valves`. Foxglove's `/truth` carries them so named (as an MCAP
export's does); a `--udp` datagram, one flat object with the telemetry frame's keys, carries
them prefixed `true_` (`true_interleg_rad` beside the hip encoder's `hip_rad`).
"""
from __future__ import annotations

from typing import Any

from maxloop.sim.plant.robot import BODY_A, BODY_X, BODY_Y, INNER_THIGH_A, OUTER_THIGH_A

PREFIX = "true_"


def truth_now(cosim) -> dict[str, Any]:
    """The truth subset of the plant as it is now, by the truth trace's column names."""
    robot = cosim.robot
    st = robot.state
    interleg, inner_knee, outer_knee = robot.joint_angles_rad()
    (ox, oy), (ix, iy) = robot.foot_points()
    pn = robot.pneumatics
    return {"t_s": float(robot.t_s), "interleg_rad": float(interleg),
            "inner_knee_rad": float(inner_knee), "outer_knee_rad": float(outer_knee),
            "body_angle_rad": float(-st[BODY_A]), "body_rate_rad_s": float(robot.body_rate_rad_s()),
            "outer_leg_angle_rad": float(-st[OUTER_THIGH_A]), "inner_leg_angle_rad": float(-st[INNER_THIGH_A]),
            "hip_x_m": float(st[BODY_X]), "hip_y_m": float(st[BODY_Y]),
            "outer_foot_x_m": ox, "outer_foot_y_m": oy, "inner_foot_x_m": ix, "inner_foot_y_m": iy,
            "outer_latched": int(robot.outer_latched), "inner_latched": int(robot.inner_latched),
            "p_front_mpa": float(pn.p_front_mpa), "p_back_mpa": float(pn.p_back_mpa),
            "valves": int(cosim.valves.applied)}


def live_truth(cosim) -> dict[str, Any]:
    """truth_now with every key prefixed `true_` (for the flat JSON of a UDP datagram)."""
    return {PREFIX + k: v for k, v in truth_now(cosim).items()}
