"""The robot as a Foxglove 3D scene: one `foxglove.SceneUpdate` per instant, and a
`foxglove.FrameTransforms` that puts a `hip` frame on the hip axle (docs/live.md).

The same messages go live over `maxloop sim --foxglove` (host/foxglove_live.py) and into an
MCAP export (host/export_mcap.py). The robot walks in the x-z plane of the `world` frame
(x forward, z up, y out of the walking plane); the 3D panel follows `hip`. One entity,
`robot`, drawn as:

- the upper body: a black line from the hip, its length the body's;
- each leg (outer green, inner red): thigh and shank as one line, the arc foot as a line strip;
- each knee: a sphere, lit (the leg's colour) while its latch holds, grey while released;
- the floor under the robot: a grey line strip from the run's floor profile;
- the valves: four small cubes above the body, yellow while energised (FRONT, BACK,
  LATCH_OUTER, LATCH_INNER from left to right) with their names as text.

Needs foxglove-sdk (the `foxglove` extra: `pip install 'maxloop[foxglove]'`, make test installs it).
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

from maxloop.core.errors import UserError

WORLD, HIP = "world", "hip"
VALVES = ("FRONT", "BACK", "LATCH_OUTER", "LATCH_INNER")       # bits 0..3 of the valve byte
LEG_RGB = {"outer": (0.17, 0.63, 0.17), "inner": (0.84, 0.15, 0.16)}   # matplotlib C2, C3 (walk.gif)
# what a scene reads from a truth row (TRUTH_COLUMNS names of sim/loop/trace.py)
ROW_KEYS = ("t_s", "hip_x_m", "hip_y_m", "body_angle_rad", "outer_leg_angle_rad", "inner_leg_angle_rad",
            "outer_knee_rad", "inner_knee_rad", "outer_latched", "inner_latched", "valves")


def sdk():
    """The foxglove module, or one clear error naming the extra to install."""
    try:
        import foxglove
        from foxglove import messages  # noqa: F401
    except ImportError:
        raise UserError("the Foxglove scene needs the foxglove-sdk package",
                        "install it: .venv/bin/pip install 'maxloop[foxglove]' (make venv does)") from None
    return foxglove


def _timestamp(m, t_ns: int):
    return m.Timestamp(sec=t_ns // 1_000_000_000, nsec=t_ns % 1_000_000_000)


def _pt(m, x: float, z: float, y: float = 0.0):
    return m.Point3(x=float(x), y=float(y), z=float(z))


def _rgba(m, rgb: tuple[float, float, float], a: float = 1.0):
    return m.Color(r=rgb[0], g=rgb[1], b=rgb[2], a=a)


def scene_update(row: Mapping[str, float], params, t_ns: int,
                 floor_xy: Sequence[tuple[float, float]] = ()):
    """The SceneUpdate of one truth row (ROW_KEYS) at log time t_ns."""
    sdk()
    from foxglove import messages as m
    from maxloop.sim.loop.plots import leg_points

    tr = {k: (float(row[k]),) for k in ROW_KEYS}
    hx, hy, psi = tr["hip_x_m"][0], tr["hip_y_m"][0], tr["body_angle_rad"][0]
    lb = params.body.length_m
    pose = m.Pose(position=m.Vector3(x=0.0, y=0.0, z=0.0),
                  orientation=m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
    top = (hx + lb * math.sin(psi), hy + lb * math.cos(psi))
    lines = [m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, pose=pose, thickness=0.03,
                             scale_invariant=False, points=[_pt(m, hx, hy), _pt(m, *top)],
                             color=_rgba(m, (0.05, 0.05, 0.05)))]
    spheres, cubes, texts = [], [], []
    for leg in ("outer", "inner"):
        (kx, ky), (ex, ey), ax, ay = leg_points(tr, 0, leg, params)
        y = 0.04 if leg == "outer" else -0.04            # the two legs side by side, as on Max
        lines.append(m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, pose=pose, thickness=0.02,
                                     scale_invariant=False,
                                     points=[_pt(m, hx, hy, y), _pt(m, kx, ky, y), _pt(m, ex, ey, y)],
                                     color=_rgba(m, LEG_RGB[leg])))
        lines.append(m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, pose=pose, thickness=0.015,
                                     scale_invariant=False,
                                     points=[_pt(m, x, z, y) for x, z in zip(ax, ay)],
                                     color=_rgba(m, LEG_RGB[leg])))
        latched = bool(tr[f"{leg}_latched"][0])
        spheres.append(m.SpherePrimitive(
            pose=m.Pose(position=m.Vector3(x=kx, y=y, z=ky),
                        orientation=m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
            size=m.Vector3(x=0.05, y=0.05, z=0.05),
            color=_rgba(m, LEG_RGB[leg] if latched else (0.7, 0.7, 0.7))))
    if floor_xy:
        lines.append(m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, pose=pose, thickness=0.01,
                                     scale_invariant=False,
                                     points=[_pt(m, x, z) for x, z in floor_xy if abs(x - hx) < 2.0],
                                     color=_rgba(m, (0.45, 0.45, 0.45))))
    valves = int(tr["valves"][0])
    for k, name in enumerate(VALVES):
        on = bool(valves >> k & 1)
        ax_, az_ = hx - 0.3 + 0.2 * k, hy + lb + 0.15
        rest = m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        cubes.append(m.CubePrimitive(pose=m.Pose(position=m.Vector3(x=ax_, y=0.0, z=az_), orientation=rest),
                                     size=m.Vector3(x=0.06, y=0.06, z=0.06),
                                     color=_rgba(m, (1.0, 0.84, 0.31) if on else (0.85, 0.85, 0.85))))
        texts.append(m.TextPrimitive(pose=m.Pose(position=m.Vector3(x=ax_, y=0.0, z=az_ + 0.06),
                                                 orientation=rest),
                                     billboard=True, font_size=12.0, scale_invariant=True,
                                     color=_rgba(m, (0.1, 0.1, 0.1) if on else (0.5, 0.5, 0.5)), text=name))
    entity = m.SceneEntity(timestamp=_timestamp(m, t_ns), frame_id=WORLD, id="robot",
                           lines=lines, spheres=spheres, cubes=cubes, texts=texts)
    return m.SceneUpdate(entities=[entity])


def hip_transform(row: Mapping[str, float], t_ns: int):
    """FrameTransforms: `hip` on the hip axle in `world` (the 3D panel's frame to follow)."""
    sdk()
    from foxglove import messages as m
    return m.FrameTransforms(transforms=[m.FrameTransform(
        timestamp=_timestamp(m, t_ns), parent_frame_id=WORLD, child_frame_id=HIP,
        translation=m.Vector3(x=float(row["hip_x_m"]), y=0.0, z=float(row["hip_y_m"])),
        rotation=m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))])


def schema_of(message_class):
    """(name, encoding, data) of a foxglove message class's schema (protobuf)."""
    s = message_class.get_schema()
    return s.name, s.encoding, bytes(s.data)
