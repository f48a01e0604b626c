"""The plant's truth as the telemetry leaves: the subset a live view shows beside the robot's
own estimate (docs/live.md).

Read from the co-simulation at each drain of the firmware's UART (every 10 ms of simulated
time; the native loop hands its state back to the Python objects first), so it comes with
every telemetry frame (50 Hz) over `--udp` and at 100 Hz over `--foxglove`. Keys, all flat
and prefixed `true_` so they never collide with a telemetry field (host/frame_json.py):

    true_t_s              simulated time of the reading, s
    true_interleg_rad     inner minus outer thigh angle (what the hip encoder measures)
    true_inner_knee_rad, true_outer_knee_rad   knee flexion, 0 straight
    true_body_pitch_rad   upper-body pitch, 0 upright, forward positive
    true_body_rate_rad_s  its rate (what the gyro senses)
    true_outer_leg_rad, true_inner_leg_rad     thigh angles, 0 hanging, forward positive
    true_hip_x_m, true_hip_y_m                 hip axle in the world
    true_outer_foot_x_m ... true_inner_foot_y_m  lowest point of each foot arc
    true_outer_latched, true_inner_latched     1 while that knee's latch holds
    true_p_front_mpa, true_p_back_mpa          muscle pressures
    true_valves           valve byte applied to the plant
"""
from __future__ import annotations

from typing import Any

from maxloop.sim.plant.robot import BODY_A, BODY_X, BODY_Y, INNER_THIGH_A, OUTER_THIGH_A


def live_truth(cosim) -> dict[str, Any]:
    """The truth subset of the plant as it is now."""
    robot = cosim.robot
    st = robot.state
    interleg, inner_knee, outer_knee = robot.joint_angles_rad()
    (ox, oy), (ix, iy) = robot.foot_points()
    pn = robot.pneumatics
    return {"true_t_s": float(robot.t_s), "true_interleg_rad": float(interleg),
            "true_inner_knee_rad": float(inner_knee), "true_outer_knee_rad": float(outer_knee),
            "true_body_pitch_rad": float(-st[BODY_A]), "true_body_rate_rad_s": float(robot.body_rate_rad_s()),
            "true_outer_leg_rad": float(-st[OUTER_THIGH_A]), "true_inner_leg_rad": float(-st[INNER_THIGH_A]),
            "true_hip_x_m": float(st[BODY_X]), "true_hip_y_m": float(st[BODY_Y]),
            "true_outer_foot_x_m": ox, "true_outer_foot_y_m": oy,
            "true_inner_foot_x_m": ix, "true_inner_foot_y_m": iy,
            "true_outer_latched": int(robot.outer_latched), "true_inner_latched": int(robot.inner_latched),
            "true_p_front_mpa": float(pn.p_front_mpa), "true_p_back_mpa": float(pn.p_back_mpa),
            "true_valves": int(cosim.valves.applied)}
