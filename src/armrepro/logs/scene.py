"""The Foxglove 3D scene of a reach log: ``/arm/scene`` and ``/tf`` messages (lengths in m, angles in rad)."""

from __future__ import annotations

import math

from armrepro.arm.kinematics import arm_points

__all__ = ["frame_transforms", "path_point", "scene_update"]


# Hand-built JSON: fast, deterministic; geometry rounded to 1 um.
def _fx(v: float) -> str:
    return "%.6f" % v if math.isfinite(v) else "0.0"


def _time_json(ns: int) -> str:
    sec, nsec = divmod(ns, 1_000_000_000)
    return '{"sec":%d,"nsec":%d}' % (sec, nsec)


def _color(r: float, g: float, b: float, a: float) -> str:
    return '{"r":%s,"g":%s,"b":%s,"a":%s}' % (r, g, b, a)


def _point(x: float, y: float, z: float = 0.0) -> str:
    return '{"x":%s,"y":%s,"z":%s}' % (_fx(x), _fx(y), _fx(z))


def _pose(x: float, y: float, z: float = 0.0) -> str:
    return '{"position":%s,"orientation":{"x":0.0,"y":0.0,"z":0.0,"w":1.0}}' % _point(x, y, z)


_IDENTITY_POSE = _pose(0.0, 0.0)
_ARM_COLOR = _color(0.2, 0.6, 1.0, 1.0)
_JOINT_COLOR = _color(0.95, 0.95, 0.95, 1.0)
_PATH_COLOR = _color(1.0, 0.85, 0.1, 1.0)
_TARGET_OUT_COLOR = _color(1.0, 0.45, 0.1, 0.5)
_TARGET_IN_COLOR = _color(0.1, 0.8, 0.25, 0.5)
_ARM_THICKNESS = 0.02
_PATH_THICKNESS = 0.005
_JOINT_DIAMETER = 0.04
_TARGET_HEIGHT = 0.002


def _line(points: str, thickness: float, color: str) -> str:
    return ('{"type":0,"pose":%s,"thickness":%s,"scale_invariant":false,"points":[%s],"color":%s,'
            '"colors":[],"indices":[]}' % (_IDENTITY_POSE, thickness, points, color))


def _entity(ts: str, ident: str, spheres: str = "", cylinders: str = "", lines: str = "") -> str:
    return ('{"timestamp":%s,"frame_id":"world","id":"%s","lifetime":{"sec":0,"nsec":0},'
            '"frame_locked":false,"metadata":[],"arrows":[],"cubes":[],"spheres":[%s],"cylinders":[%s],'
            '"lines":[%s],"triangles":[],"texts":[],"models":[]}' % (ts, ident, spheres, cylinders, lines))


def _z_rotation(angle: float) -> str:
    if not math.isfinite(angle):
        angle = 0.0
    return '{"x":0.0,"y":0.0,"z":%r,"w":%r}' % (math.sin(angle / 2.0), math.cos(angle / 2.0))


def path_point(hand: list[float]) -> str:
    """One point [m] of the ``hand_path`` line, from the hand position (x, y) [m]."""
    return _point(hand[0], hand[1], 0.001)


def scene_update(ns: int, l1: float, l2: float, q: list[float], path_points: list[str], txy: list[float],
                 radius: float, in_target: bool) -> str:
    """``foxglove.SceneUpdate`` JSON at log time ``ns`` [ns]: arm from q [rad] with segments l1, l2 [m],
    target at txy [m] of ``radius`` [m], and the hand path so far (points from :func:`path_point`)."""
    ex, ey, hx, hy = arm_points(l1, l2, q[0], q[1])
    ts = _time_json(ns)
    d = _JOINT_DIAMETER
    joints = ",".join('{"pose":%s,"size":{"x":%s,"y":%s,"z":%s},"color":%s}' % (_pose(x, y), d, d, d,
                                                                                _JOINT_COLOR)
                      for x, y in ((0.0, 0.0), (ex, ey), (hx, hy)))
    arm = _entity(ts, "arm", spheres=joints,
                  lines=_line(",".join((_point(0.0, 0.0), _point(ex, ey), _point(hx, hy))),
                              _ARM_THICKNESS, _ARM_COLOR))
    diameter = 2.0 * radius if math.isfinite(radius) and radius > 0.0 else 0.0
    cylinder = ('{"pose":%s,"size":{"x":%s,"y":%s,"z":%s},"bottom_scale":1.0,"top_scale":1.0,"color":%s}'
                % (_pose(txy[0], txy[1], -_TARGET_HEIGHT), _fx(diameter), _fx(diameter), _TARGET_HEIGHT,
                   _TARGET_IN_COLOR if in_target else _TARGET_OUT_COLOR))
    target = _entity(ts, "target", cylinders=cylinder)
    trail = _line(",".join(path_points), _PATH_THICKNESS, _PATH_COLOR)
    path = _entity(ts, "hand_path", lines=trail)
    return '{"deletions":[],"entities":[%s,%s,%s]}' % (arm, target, path)


def frame_transforms(ns: int, l1: float, l2: float, q: list[float]) -> str:
    """``foxglove.FrameTransforms`` JSON at log time ``ns`` [ns]: world -> upper_arm -> forearm -> hand."""
    ts = _time_json(ns)
    zero = '{"x":0.0,"y":0.0,"z":0.0}'
    frames = (
        ("world", "upper_arm", zero, _z_rotation(q[0])),
        ("upper_arm", "forearm", '{"x":%r,"y":0.0,"z":0.0}' % l1, _z_rotation(q[1])),
        ("forearm", "hand", '{"x":%r,"y":0.0,"z":0.0}' % l2, '{"x":0.0,"y":0.0,"z":0.0,"w":1.0}'),
    )
    return '{"transforms":[%s]}' % ",".join(
        '{"timestamp":%s,"parent_frame_id":"%s","child_frame_id":"%s","translation":%s,"rotation":%s}'
        % (ts, parent, child, trans, rot) for parent, child, trans, rot in frames)
