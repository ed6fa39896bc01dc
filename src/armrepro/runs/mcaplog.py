"""MCAP logs of evaluation reaches: numeric JSON channels for pandas, plus a Foxglove 3D scene.

One file holds the reaches of one evaluation. Every channel uses JSON messages with a JSON Schema
(``jsonschema``); see ``shared/design/pipeline-conventions.md`` section 3.

Channels (``reach`` and ``step`` are integers, lengths in m, angles in rad, times in s):

* ``/arm/state`` (``armrepro.ArmState``), per step: reach, step, t, q1, q2, dq1, dq2, hand_x, hand_y,
  in_target.
* ``/muscle/excitation`` (``armrepro.MuscleExcitation``) and ``/muscle/activation``
  (``armrepro.MuscleActivation``), per step: reach, step, one number per muscle name.
* ``/reach/target`` (``armrepro.ReachTarget``), at the first step of a reach and at any step where the
  target or radius changes: reach, step (first step it applies to), q1, q2, x, y, radius.
* ``/reach/summary`` (``armrepro.ReachSummary``), per reach: reach, success, time_to_target (null if
  it failed), start_q1, start_q2, target_q1, target_q2, target_x, target_y, radius, n_steps.
* ``/arm/scene`` (``foxglove.SceneUpdate``), per step, frame ``world``: entity ``arm`` (LINE_STRIP
  shoulder -> elbow -> hand drawn from q, plus joint spheres), ``target`` (flat cylinder of the target
  radius, green while the hand is inside) and ``hand_path`` (LINE_STRIP of this reach's hand positions).
* ``/tf`` (``foxglove.FrameTransforms``), per step, optional: world -> upper_arm -> forearm -> hand.

Muscle names follow ``MUSCLE_NAMES``. A non-finite number is written as ``null`` (read back as NaN).

Time base (deterministic, never the wall clock): messages of a step get
``log_time = publish_time = offset(reach) + round(t * 1e9)`` nanoseconds, where ``t`` is the
simulation time within the reach given to :meth:`ReachLogWriter.add_step`. The first reach has
offset 0; every later reach starts ``REACH_GAP_NS`` (0.5 s) after the last message of the reach
before it (a running simulation clock). A reach summary carries the time of its reach's last step.
The same inputs therefore give byte-identical files.

Crash safety: the writer writes ``<path>.part`` and renames it to ``<path>`` only in
:meth:`ReachLogWriter.close`, so a file with the final name is always complete. A truncated file
(or a ``.part`` left by a killed process) is read back from its complete chunks by
:func:`read_reach_log`, with a :class:`TruncatedLogWarning`; :func:`recover` rewrites such a file
into a valid one. Keep chunks small (64 KiB default): a crash loses at most about one chunk.
"""

from __future__ import annotations

import json
import math
import operator
import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import pandas as pd
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from armrepro import __version__
from armrepro.arm.params import MUSCLE_NAMES, ArmParams

__all__ = [
    "FORMAT_VERSION",
    "IncompleteLogWarning",
    "REACH_GAP_NS",
    "ReachLog",
    "ReachLogWriter",
    "STEP_COLUMNS",
    "REACH_COLUMNS",
    "TOPICS",
    "TruncatedLogWarning",
    "iter_topic",
    "read_reach_log",
    "recover",
    "scene_update_schema",
    "frame_transforms_schema",
]

FORMAT_VERSION = "1"
#: Pause between two reaches on the log clock [ns].
REACH_GAP_NS = 500_000_000

TOPIC_STATE = "/arm/state"
TOPIC_EXCITATION = "/muscle/excitation"
TOPIC_ACTIVATION = "/muscle/activation"
TOPIC_TARGET = "/reach/target"
TOPIC_SUMMARY = "/reach/summary"
TOPIC_SCENE = "/arm/scene"
TOPIC_TF = "/tf"
TOPICS: tuple[str, ...] = (
    TOPIC_STATE, TOPIC_EXCITATION, TOPIC_ACTIVATION, TOPIC_TARGET, TOPIC_SUMMARY, TOPIC_SCENE, TOPIC_TF,
)
_NUMERIC_TOPICS = (TOPIC_STATE, TOPIC_EXCITATION, TOPIC_ACTIVATION, TOPIC_TARGET, TOPIC_SUMMARY)

#: Metadata record written by the writer itself (format version, time base, arm lengths).
FORMAT_METADATA = "armrepro.mcaplog"
#: Metadata record added when the writer was aborted (exception in the ``with`` block).
ABORT_METADATA = "armrepro.mcaplog.aborted"
#: Metadata record added by :func:`recover` to the file it writes.
RECOVERY_METADATA = "armrepro.mcaplog.recovery"
_RESERVED_METADATA = (FORMAT_METADATA, ABORT_METADATA, RECOVERY_METADATA)

_STATE_FIELDS = ("reach", "step", "t", "q1", "q2", "dq1", "dq2", "hand_x", "hand_y", "in_target")
_TARGET_FIELDS = ("q1", "q2", "x", "y", "radius")
STEP_COLUMNS: tuple[str, ...] = (
    _STATE_FIELDS
    + tuple(f"exc_{m}" for m in MUSCLE_NAMES)
    + tuple(f"act_{m}" for m in MUSCLE_NAMES)
    + ("target_q1", "target_q2", "target_x", "target_y", "radius")
)
REACH_COLUMNS: tuple[str, ...] = (
    "reach", "success", "time_to_target", "start_q1", "start_q2", "target_q1", "target_q2",
    "target_x", "target_y", "radius", "n_steps",
)
_INT_COLUMNS = frozenset({"reach", "step", "n_steps"})
_BOOL_COLUMNS = frozenset({"in_target", "success"})

_ARM = ArmParams()
_MAGIC = b"\x89MCAP0\r\n"
_JSON = json.JSONEncoder(separators=(",", ":"), allow_nan=False, check_circular=False)


class IncompleteLogWarning(UserWarning):
    """A reach log is readable but incomplete (reaches without summary, or an aborted writer)."""


class TruncatedLogWarning(IncompleteLogWarning):
    """A reach log had no valid footer/summary and was read from its complete chunks only."""


# --- schemas ---------------------------------------------------------------------------------
_NUM = {"type": "number"}
_NUM_OR_NULL = {"type": ["number", "null"]}
_INDEX = {"type": "integer", "minimum": 0}
_BOOL = {"type": "boolean"}


def _object(title: str, description: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "description": description, "type": "object", "properties": properties,
            "required": list(properties)}


def _numeric_schemas() -> dict[str, tuple[str, dict[str, Any]]]:
    muscles = {m: dict(_NUM_OR_NULL, description=f"{m}, 0..1") for m in MUSCLE_NAMES}
    ids = {"reach": _INDEX, "step": _INDEX}
    return {
        TOPIC_STATE: ("armrepro.ArmState", _object(
            "armrepro.ArmState", "Arm state after one control step (rad, rad/s, m, s)",
            {**ids, "t": _NUM, "q1": _NUM_OR_NULL, "q2": _NUM_OR_NULL, "dq1": _NUM_OR_NULL,
             "dq2": _NUM_OR_NULL, "hand_x": _NUM_OR_NULL, "hand_y": _NUM_OR_NULL, "in_target": _BOOL})),
        TOPIC_EXCITATION: ("armrepro.MuscleExcitation", _object(
            "armrepro.MuscleExcitation", "Muscle excitations (the action) of one step", {**ids, **muscles})),
        TOPIC_ACTIVATION: ("armrepro.MuscleActivation", _object(
            "armrepro.MuscleActivation", "Muscle activations after one step", {**ids, **muscles})),
        TOPIC_TARGET: ("armrepro.ReachTarget", _object(
            "armrepro.ReachTarget", "Target of a reach, valid from `step` on (rad, m)",
            {**ids, "q1": _NUM_OR_NULL, "q2": _NUM_OR_NULL, "x": _NUM_OR_NULL, "y": _NUM_OR_NULL,
             "radius": _NUM_OR_NULL})),
        TOPIC_SUMMARY: ("armrepro.ReachSummary", _object(
            "armrepro.ReachSummary", "Outcome of one reach; time_to_target is null when it failed (s)",
            {"reach": _INDEX, "success": _BOOL, "time_to_target": _NUM_OR_NULL,
             "start_q1": _NUM_OR_NULL, "start_q2": _NUM_OR_NULL, "target_q1": _NUM_OR_NULL,
             "target_q2": _NUM_OR_NULL, "target_x": _NUM_OR_NULL, "target_y": _NUM_OR_NULL,
             "radius": _NUM_OR_NULL, "n_steps": _INDEX})),
    }


def _geometry_defs() -> dict[str, Any]:
    def ref(name: str) -> dict[str, str]:
        return {"$ref": f"#/$defs/{name}"}

    xyz = {"x": _NUM, "y": _NUM, "z": _NUM}
    time = {"type": "object", "title": "time",
            "properties": {"sec": {"type": "integer", "minimum": 0},
                           "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
            "required": ["sec", "nsec"]}
    duration = {"type": "object", "title": "duration",
                "properties": {"sec": {"type": "integer"},
                               "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
                "required": ["sec", "nsec"]}
    return {
        "time": time,
        "duration": duration,
        "Vector3": _object("foxglove.Vector3", "Vector in 3D space", xyz),
        "Point3": _object("foxglove.Point3", "Position in 3D space", xyz),
        "Quaternion": _object("foxglove.Quaternion", "Orientation in 3D space", {**xyz, "w": _NUM}),
        "Color": _object("foxglove.Color", "RGBA colour, components 0..1",
                         {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM}),
        "Pose": _object("foxglove.Pose", "Position and orientation",
                        {"position": ref("Vector3"), "orientation": ref("Quaternion")}),
        "KeyValuePair": _object("foxglove.KeyValuePair", "Key and value",
                                {"key": {"type": "string"}, "value": {"type": "string"}}),
        "SpherePrimitive": _object("foxglove.SpherePrimitive", "Sphere or ellipsoid",
                                   {"pose": ref("Pose"), "size": ref("Vector3"), "color": ref("Color")}),
        "CylinderPrimitive": _object(
            "foxglove.CylinderPrimitive", "Cylinder; flat faces perpendicular to z",
            {"pose": ref("Pose"), "size": ref("Vector3"), "bottom_scale": _NUM, "top_scale": _NUM,
             "color": ref("Color")}),
        "LinePrimitive": _object(
            "foxglove.LinePrimitive", "Points connected by lines",
            {"type": {"title": "foxglove.LineType", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST",
                      "type": "integer", "enum": [0, 1, 2]},
             "pose": ref("Pose"), "thickness": _NUM, "scale_invariant": _BOOL,
             "points": {"type": "array", "items": ref("Point3")}, "color": ref("Color"),
             "colors": {"type": "array", "items": ref("Color")},
             "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}}}),
    }


def scene_update_schema() -> dict[str, Any]:
    """JSON Schema of the ``foxglove.SceneUpdate`` messages this module writes.

    Written for this project, following the field names, types, enum integers and required fields of
    Foxglove's published ``SceneUpdate`` JSON schema. It fully types the primitives used here (lines,
    spheres, cylinders); the other primitive lists (always empty here) are typed as arrays of objects.
    Foxglove recognises the message type by the schema name.
    """
    defs = _geometry_defs()
    obj_array = {"type": "array", "items": {"type": "object"}}
    entity_props = {
        "timestamp": {"$ref": "#/$defs/time"}, "frame_id": {"type": "string"}, "id": {"type": "string"},
        "lifetime": {"$ref": "#/$defs/duration"}, "frame_locked": _BOOL,
        "metadata": {"type": "array", "items": {"$ref": "#/$defs/KeyValuePair"}},
        "arrows": obj_array, "cubes": obj_array,
        "spheres": {"type": "array", "items": {"$ref": "#/$defs/SpherePrimitive"}},
        "cylinders": {"type": "array", "items": {"$ref": "#/$defs/CylinderPrimitive"}},
        "lines": {"type": "array", "items": {"$ref": "#/$defs/LinePrimitive"}},
        "triangles": obj_array, "texts": obj_array, "models": obj_array,
    }
    defs["SceneEntity"] = _object("foxglove.SceneEntity", "A visual element of a 3D scene", entity_props)
    defs["SceneEntityDeletion"] = _object(
        "foxglove.SceneEntityDeletion", "Removes entities (type 0 MATCHING_ID, 1 ALL)",
        {"timestamp": {"$ref": "#/$defs/time"}, "type": {"type": "integer", "enum": [0, 1]},
         "id": {"type": "string"}})
    schema = _object(
        "foxglove.SceneUpdate", "An update to the entities displayed in a 3D scene",
        {"deletions": {"type": "array", "items": {"$ref": "#/$defs/SceneEntityDeletion"}},
         "entities": {"type": "array", "items": {"$ref": "#/$defs/SceneEntity"}}})
    schema["$defs"] = defs
    return schema


def frame_transforms_schema() -> dict[str, Any]:
    """JSON Schema of the ``foxglove.FrameTransforms`` messages written on ``/tf``."""
    defs = _geometry_defs()
    defs["FrameTransform"] = _object(
        "foxglove.FrameTransform", "Pose of a child frame in its parent frame",
        {"timestamp": {"$ref": "#/$defs/time"}, "parent_frame_id": {"type": "string"},
         "child_frame_id": {"type": "string"}, "translation": {"$ref": "#/$defs/Vector3"},
         "rotation": {"$ref": "#/$defs/Quaternion"}})
    schema = _object("foxglove.FrameTransforms", "A list of transforms",
                     {"transforms": {"type": "array", "items": {"$ref": "#/$defs/FrameTransform"}}})
    schema["$defs"] = defs
    return schema


def _schema_bytes(schema: dict[str, Any]) -> bytes:
    return json.dumps(schema, separators=(",", ":"), sort_keys=False).encode()


# --- scene text (hand-built JSON: fast, deterministic; geometry rounded to 1 um) --------------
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


# --- writer ----------------------------------------------------------------------------------
def _finite_or_none(values: list[float]) -> list[float | None]:
    return [v if math.isfinite(v) else None for v in values]


def _vector(value: Any, n: int, name: str) -> list[float]:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.size != n:
        raise ValueError(f"{name} needs {n} values, got shape {np.shape(value)}")
    return arr.tolist()


def _check_metadata(metadata: dict[str, dict[str, str]]) -> None:
    for name, record in metadata.items():
        if not isinstance(name, str):
            raise TypeError(f"metadata record names must be str, got {name!r}")
        if name in _RESERVED_METADATA:
            raise ValueError(f"metadata record name {name!r} is reserved by armrepro.runs.mcaplog")
        if not isinstance(record, dict):
            raise TypeError(f"metadata[{name!r}] must be a dict of str -> str, got {type(record).__name__}")
        for key, value in record.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise TypeError(
                    f"metadata[{name!r}] must map str -> str; entry {key!r}: {value!r} "
                    f"({type(value).__name__}) is not (convert values with str() first)")


class ReachLogWriter:
    """Writes evaluation reaches to ``<path>.part``; :meth:`close` renames it to ``<path>``.

    Reaches are logged one after the other: ``add_step`` for each step of a reach (strictly
    increasing ``step``), then ``end_reach``. ``upper_arm_length`` and ``forearm_length`` (elbow to
    the hand point, i.e. ``ArmParams.endpoint_from_elbow``) only serve to draw the arm from ``q``;
    the hand path is drawn from the ``hand`` positions given. ``transforms=False`` omits ``/tf``.
    """

    def __init__(
        self,
        path: str | Path,
        metadata: dict[str, dict[str, str]] | None = None,
        upper_arm_length: float = _ARM.upper_arm_length,
        forearm_length: float = _ARM.endpoint_from_elbow,
        chunk_size: int = 64 * 1024,
        *,
        transforms: bool = True,
    ) -> None:
        self.path = Path(path)
        self.part_path = self.path.with_name(self.path.name + ".part")
        for name, value in (("upper_arm_length", upper_arm_length), ("forearm_length", forearm_length)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive finite length in metres, got {value!r}")
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be positive, got {chunk_size}")
        metadata = dict(metadata or {})
        _check_metadata(metadata)
        self._l1 = float(upper_arm_length)
        self._l2 = float(forearm_length)
        self._transforms = bool(transforms)

        self._file = open(self.part_path, "wb")
        self._closed = False
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"armrepro {__version__} (mcap python writer)")
        self._channel: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        for topic, (name, schema) in _numeric_schemas().items():
            self._register(topic, name, schema)
        self._register(TOPIC_SCENE, "foxglove.SceneUpdate", scene_update_schema())
        if self._transforms:
            self._register(TOPIC_TF, "foxglove.FrameTransforms", frame_transforms_schema())
        self._writer.add_metadata(FORMAT_METADATA, {
            "format_version": FORMAT_VERSION,
            "time_base": "log_time = reach offset + round(t * 1e9) ns; reach offsets form a running "
                         "simulation clock: first reach at 0, each next reach reach_gap_ns after the "
                         "last message of the previous one",
            "reach_gap_ns": str(REACH_GAP_NS),
            "upper_arm_length": repr(self._l1),
            "forearm_length": repr(self._l2),
            "muscles": ",".join(MUSCLE_NAMES),
        })
        for name, record in metadata.items():
            self._writer.add_metadata(name, dict(record))

        self._seen: set[int] = set()
        self._reach: int | None = None
        self._reach_open = False
        self._base_ns = 0
        self._last_ns = 0  # latest log time written so far
        self._any_message = False
        self._last_step = -1
        self._target_key: tuple[float, ...] | None = None
        self._path_points: list[str] = []

    # -- internals --
    def _register(self, topic: str, name: str, schema: dict[str, Any]) -> None:
        sid = self._writer.register_schema(name, SchemaEncoding.JSONSchema, _schema_bytes(schema))
        self._channel[topic] = self._writer.register_channel(topic, MessageEncoding.JSON, sid)
        self._sequence[topic] = 0

    def _emit(self, topic: str, ns: int, data: str) -> None:
        seq = self._sequence[topic]
        self._sequence[topic] = seq + 1
        self._writer.add_message(self._channel[topic], ns, data.encode(), ns, seq)
        if ns > self._last_ns:
            self._last_ns = ns
        self._any_message = True

    def _check_writable(self) -> None:
        if self._closed:
            raise RuntimeError(f"{self.path}: the log is already closed")

    def _begin_reach(self, reach: int) -> None:
        if self._reach_open:
            raise ValueError(
                f"reach {self._reach} is still open: call end_reach({self._reach}, ...) before logging "
                f"reach {reach}")
        if reach in self._seen:
            raise ValueError(f"reach {reach} was already logged; every reach needs its own id")
        self._seen.add(reach)
        self._reach = reach
        self._reach_open = True
        self._base_ns = self._last_ns + REACH_GAP_NS if self._any_message else 0
        self._last_step = -1
        self._target_key = None
        self._path_points = []

    # -- public API --
    def add_step(self, reach: int, step: int, t: float, q: Any, dq: Any, excitation: Any, activation: Any,
                 hand: Any, target_q: Any, target_xy: Any, radius: float, in_target: bool) -> None:
        """Log one control step of ``reach``: state, excitations, activations, target and scene."""
        self._check_writable()
        reach, step = operator.index(reach), operator.index(step)
        if reach < 0 or step < 0:
            raise ValueError(f"reach and step must be non-negative, got reach={reach}, step={step}")
        t = float(t)
        if not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f"t must be a finite time >= 0 s within the reach, got {t!r}")
        qv, dqv = _vector(q, 2, "q"), _vector(dq, 2, "dq")
        hv = _vector(hand, 2, "hand")
        tq, txy = _vector(target_q, 2, "target_q"), _vector(target_xy, 2, "target_xy")
        exc, act = _vector(excitation, 6, "excitation"), _vector(activation, 6, "activation")
        radius = float(radius)
        in_target = bool(in_target)
        if not (self._reach_open and reach == self._reach):
            self._begin_reach(reach)
        elif step <= self._last_step:
            raise ValueError(f"reach {reach}: step {step} does not follow step {self._last_step}")
        self._last_step = step
        ns = self._base_ns + round(t * 1e9)
        enc = _JSON.encode

        key = (tq[0], tq[1], txy[0], txy[1], radius)
        if key != self._target_key:
            self._target_key = key
            tv = _finite_or_none(list(key))
            self._emit(TOPIC_TARGET, ns, enc(
                {"reach": reach, "step": step, "q1": tv[0], "q2": tv[1], "x": tv[2], "y": tv[3],
                 "radius": tv[4]}))
        sv = _finite_or_none(qv + dqv + hv)
        self._emit(TOPIC_STATE, ns, enc(
            {"reach": reach, "step": step, "t": t, "q1": sv[0], "q2": sv[1], "dq1": sv[2], "dq2": sv[3],
             "hand_x": sv[4], "hand_y": sv[5], "in_target": in_target}))
        ids = {"reach": reach, "step": step}
        self._emit(TOPIC_EXCITATION, ns, enc({**ids, **dict(zip(MUSCLE_NAMES, _finite_or_none(exc)))}))
        self._emit(TOPIC_ACTIVATION, ns, enc({**ids, **dict(zip(MUSCLE_NAMES, _finite_or_none(act)))}))
        self._emit(TOPIC_SCENE, ns, self._scene(ns, qv, hv, txy, radius, in_target))
        if self._transforms:
            self._emit(TOPIC_TF, ns, self._tf(ns, qv))

    def _scene(self, ns: int, q: list[float], hand: list[float], txy: list[float], radius: float,
               in_target: bool) -> str:
        l1, l2 = self._l1, self._l2
        q1, q12 = q[0], q[0] + q[1]
        ex, ey = l1 * math.cos(q1), l1 * math.sin(q1)
        hx, hy = ex + l2 * math.cos(q12), ey + l2 * math.sin(q12)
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
        self._path_points.append(_point(hand[0], hand[1], 0.001))
        trail = _line(",".join(self._path_points), _PATH_THICKNESS, _PATH_COLOR)
        path = _entity(ts, "hand_path", lines=trail)
        return '{"deletions":[],"entities":[%s,%s,%s]}' % (arm, target, path)

    def _tf(self, ns: int, q: list[float]) -> str:
        ts = _time_json(ns)
        zero = '{"x":0.0,"y":0.0,"z":0.0}'
        frames = (
            ("world", "upper_arm", zero, _z_rotation(q[0])),
            ("upper_arm", "forearm", '{"x":%r,"y":0.0,"z":0.0}' % self._l1, _z_rotation(q[1])),
            ("forearm", "hand", '{"x":%r,"y":0.0,"z":0.0}' % self._l2, '{"x":0.0,"y":0.0,"z":0.0,"w":1.0}'),
        )
        return '{"transforms":[%s]}' % ",".join(
            '{"timestamp":%s,"parent_frame_id":"%s","child_frame_id":"%s","translation":%s,"rotation":%s}'
            % (ts, parent, child, trans, rot) for parent, child, trans, rot in frames)

    def end_reach(self, reach: int, success: bool, time_to_target: float | None, start_q: Any, target_q: Any,
                  target_xy: Any, radius: float, n_steps: int) -> None:
        """Close ``reach`` with its ``/reach/summary``; ``time_to_target`` must be None/NaN if it failed."""
        self._check_writable()
        reach, n_steps = operator.index(reach), operator.index(n_steps)
        if n_steps < 0:
            raise ValueError(f"n_steps must be >= 0, got {n_steps}")
        success = bool(success)
        ttt = None if time_to_target is None else float(time_to_target)
        if ttt is not None and not math.isfinite(ttt):
            ttt = None
        if not success and ttt is not None:
            raise ValueError(f"reach {reach} failed but has time_to_target={time_to_target!r}; pass None")
        sq, tq = _vector(start_q, 2, "start_q"), _vector(target_q, 2, "target_q")
        txy = _vector(target_xy, 2, "target_xy")
        if self._reach_open and reach == self._reach:
            ns = self._last_ns
        else:
            self._begin_reach(reach)  # a reach without any step; raises if another reach is open
            ns = self._base_ns
        self._reach_open = False
        v = _finite_or_none(sq + tq + txy + [float(radius)])
        self._emit(TOPIC_SUMMARY, ns, _JSON.encode(
            {"reach": reach, "success": success, "time_to_target": ttt, "start_q1": v[0], "start_q2": v[1],
             "target_q1": v[2], "target_q2": v[3], "target_x": v[4], "target_y": v[5], "radius": v[6],
             "n_steps": n_steps}))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Add one more metadata record (str -> str) to the log."""
        self._check_writable()
        _check_metadata({name: data})
        self._writer.add_metadata(name, dict(data))

    def _finish_part(self) -> None:
        try:
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()
            self._closed = True

    def close(self) -> Path:
        """Finish the file and atomically rename ``<path>.part`` to ``<path>``; returns ``<path>``."""
        if self._closed:
            if self.path.exists() and not self.part_path.exists():
                return self.path
            raise RuntimeError(f"{self.path}: the writer was aborted; its data is in {self.part_path}")
        self._finish_part()
        os.replace(self.part_path, self.path)
        return self.path

    def abort(self, reason: str = "") -> Path:
        """Finish what was written as a valid ``<path>.part`` (no rename) and return that path."""
        if not self._closed:
            try:
                self._writer.add_metadata(ABORT_METADATA, {"reason": reason})
            finally:
                self._finish_part()
        return self.part_path

    def __enter__(self) -> ReachLogWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
            return
        try:
            self.abort(f"{exc_type.__name__}: {exc}")
        except Exception:  # keep the original exception; the .part file stays as it is
            pass


# --- reader ----------------------------------------------------------------------------------
class _JsonDecoderFactory(DecoderFactory):
    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Any:
        return json.loads if message_encoding == MessageEncoding.JSON else None


@dataclass
class ReachLog:
    """An evaluation log read back: one row per step and per reach, metadata and loss report.

    ``steps`` also holds steps of reaches that have no summary (listed in ``incomplete_reaches``).
    ``bytes_lost`` counts the unreadable bytes after the last complete record of a truncated file;
    ``messages_lost_estimate`` estimates the messages in those bytes (None when it cannot be
    estimated). Both are lower bounds: what was cut off, or still buffered in a killed writer's
    memory, cannot be counted; ``incomplete_reaches`` names the reaches whose summary is missing.
    """

    steps: pd.DataFrame
    reaches: pd.DataFrame
    metadata: dict[str, dict[str, str]]
    recovered: bool = False
    bytes_lost: int = 0
    messages_lost_estimate: int | None = 0
    incomplete_reaches: list[int] = field(default_factory=list)
    path: Path | None = None


@dataclass
class _Salvage:
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    records: list[Message | Metadata] = field(default_factory=list)
    n_messages: int = 0
    n_chunks: int = 0
    first_chunk_start: int = -1
    good_end: int = 0  # file offset after the last complete record
    file_size: int = 0
    data_complete: bool = False  # a DataEnd record was reached: no message was lost
    footer: bool = False
    error: str = ""

    @property
    def bytes_lost(self) -> int:
        return 0 if self.footer else self.file_size - self.good_end

    @property
    def messages_lost_estimate(self) -> int | None:
        if self.data_complete or self.bytes_lost == 0:
            return 0
        if self.n_messages == 0 or self.first_chunk_start < 0 or self.good_end <= self.first_chunk_start:
            return None
        return round(self.bytes_lost * self.n_messages / (self.good_end - self.first_chunk_start))


def _salvage(path: Path) -> _Salvage:
    """Read every complete record of a possibly truncated MCAP file, in file order."""
    out = _Salvage(file_size=path.stat().st_size)
    with open(path, "rb") as f:
        head = f.read(len(_MAGIC))
        if head != _MAGIC[: len(head)]:
            raise ValueError(f"{path}: not an MCAP file (it starts with {head!r})")
        f.seek(0)
        reader = StreamReader(f, skip_magic=False, emit_chunks=True, record_size_limit=out.file_size)
        records = reader.records
        while True:
            try:
                record = next(records)
                if isinstance(record, Chunk):
                    inner = breakup_chunk(record, validate_crc=True)
                else:
                    inner = [record]
            except StopIteration:
                break
            except Exception as exc:  # EndOfFile, short or corrupt record, CRC mismatch, bad zstd frame
                out.error = f"{type(exc).__name__}: {exc}".strip().rstrip(":")
                break
            end = f.tell()
            if isinstance(record, Chunk):
                n = 0
                for r in inner:
                    if isinstance(r, Schema):
                        out.schemas.setdefault(r.id, r)
                    elif isinstance(r, Channel):
                        out.channels.setdefault(r.id, r)
                    elif isinstance(r, Message):
                        out.records.append(r)
                        n += 1
                if out.first_chunk_start < 0:
                    out.first_chunk_start = out.good_end
                out.n_chunks += 1
                out.n_messages += n
            elif isinstance(record, Schema):
                out.schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                out.channels.setdefault(record.id, record)
            elif isinstance(record, Message):  # unchunked files
                out.records.append(record)
                out.n_messages += 1
            elif isinstance(record, Metadata):
                out.records.append(record)
            elif isinstance(record, DataEnd):
                out.data_complete = True
            elif isinstance(record, Footer):
                out.footer = True
            out.good_end = end
    return out


def _typed_frame(rows: list[dict[str, Any]], columns: tuple[str, ...]) -> pd.DataFrame:
    data: dict[str, Any] = {}
    for c in columns:
        values = [row.get(c) for row in rows]
        if c in _INT_COLUMNS:
            data[c] = np.array(values, dtype=np.int64)
        elif c in _BOOL_COLUMNS:
            data[c] = np.array(values, dtype=bool)
        else:
            data[c] = np.array([np.nan if v is None else v for v in values], dtype=np.float64)
    return pd.DataFrame(data, columns=list(columns))


def _frames(by_topic: dict[str, list[dict[str, Any]]]) -> tuple[pd.DataFrame, pd.DataFrame]:
    state = _typed_frame(by_topic[TOPIC_STATE], _STATE_FIELDS)
    muscles = tuple(MUSCLE_NAMES)
    exc = _typed_frame(by_topic[TOPIC_EXCITATION], ("reach", "step") + muscles)
    exc.columns = ["reach", "step"] + [f"exc_{m}" for m in muscles]
    act = _typed_frame(by_topic[TOPIC_ACTIVATION], ("reach", "step") + muscles)
    act.columns = ["reach", "step"] + [f"act_{m}" for m in muscles]
    target = _typed_frame(by_topic[TOPIC_TARGET], ("reach", "step") + _TARGET_FIELDS)
    target.columns = ["reach", "step", "target_q1", "target_q2", "target_x", "target_y", "radius"]
    keys = ["reach", "step"]
    # Inner joins drop a step whose messages were split by a truncation; file order is kept.
    steps = state.merge(exc, on=keys, how="inner").merge(act, on=keys, how="inner")
    steps = steps.merge(target, on=keys, how="left")
    target_cols = ["target_q1", "target_q2", "target_x", "target_y", "radius"]
    steps[target_cols] = steps.groupby("reach", sort=False)[target_cols].ffill()
    steps = steps[list(STEP_COLUMNS)].reset_index(drop=True)
    reaches = _typed_frame(by_topic[TOPIC_SUMMARY], REACH_COLUMNS)
    return steps, reaches


def _read_indexed(path: Path) -> tuple[dict[str, list[dict[str, Any]]], dict[str, dict[str, str]]]:
    by_topic: dict[str, list[dict[str, Any]]] = {t: [] for t in _NUMERIC_TOPICS}
    with open(path, "rb") as f:
        f.seek(-len(_MAGIC), os.SEEK_END)
        if f.read(len(_MAGIC)) != _MAGIC:
            raise ValueError("the file does not end with the MCAP magic (no footer)")
        f.seek(0)
        reader = make_reader(f, validate_crcs=True, decoder_factories=[_JsonDecoderFactory()])
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            raise ValueError("the file has no summary section")
        for _schema, channel, _message, decoded in reader.iter_decoded_messages(
                topics=list(_NUMERIC_TOPICS), log_time_order=False):
            by_topic[channel.topic].append(decoded)
        counts = summary.statistics.channel_message_counts
        for cid, channel in summary.channels.items():
            if channel.topic in by_topic and counts.get(cid, 0) != len(by_topic[channel.topic]):
                raise ValueError(f"{channel.topic}: read {len(by_topic[channel.topic])} messages, "
                                 f"the summary lists {counts.get(cid, 0)}")
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return by_topic, metadata


def _from_salvage(s: _Salvage) -> tuple[dict[str, list[dict[str, Any]]], dict[str, dict[str, str]]]:
    by_topic: dict[str, list[dict[str, Any]]] = {t: [] for t in _NUMERIC_TOPICS}
    metadata: dict[str, dict[str, str]] = {}
    topic_of = {cid: ch.topic for cid, ch in s.channels.items()}
    for r in s.records:
        if isinstance(r, Metadata):
            metadata[r.name] = dict(r.metadata)
        else:
            rows = by_topic.get(topic_of.get(r.channel_id, ""))
            if rows is not None:
                rows.append(json.loads(r.data))
    return by_topic, metadata


def _ordered_missing(steps: pd.DataFrame, reaches: pd.DataFrame) -> list[int]:
    done = set(reaches["reach"].tolist())
    return [int(r) for r in pd.unique(steps["reach"]) if int(r) not in done]


def _short_list(values: list[int], limit: int = 10) -> str:
    shown = ", ".join(str(v) for v in values[:limit])
    return f"[{shown}{', ...' if len(values) > limit else ''}] ({len(values)})"


def read_reach_log(path: str | Path) -> ReachLog:
    """Read a reach log into pandas; a truncated file is read from its complete chunks, with a warning."""
    path = Path(path)
    if not path.exists():
        part = path.with_name(path.name + ".part")
        hint = f"; an unfinished {part.name} exists (read it, or salvage it with recover())" \
            if part.exists() else ""
        raise FileNotFoundError(f"{path}: no such reach log{hint}")
    salvage: _Salvage | None = None
    index_error = ""
    try:
        by_topic, metadata = _read_indexed(path)
    except Exception as exc:  # no footer/summary (truncated, killed writer), or a corrupt index
        index_error = f"{type(exc).__name__}: {exc}"
        salvage = _salvage(path)
        by_topic, metadata = _from_salvage(salvage)
    steps, reaches = _frames(by_topic)
    missing = _ordered_missing(steps, reaches)
    log = ReachLog(steps=steps, reaches=reaches, metadata=metadata, incomplete_reaches=missing, path=path)

    if salvage is not None:
        log.recovered = True
        log.bytes_lost = salvage.bytes_lost
        log.messages_lost_estimate = salvage.messages_lost_estimate
        per_step = (salvage.n_messages / len(steps)) if len(steps) else None
        est = log.messages_lost_estimate
        lost = (f"~{est} messages" if est is not None else "an unknown number of messages") + (
            f", ~{round(est / per_step)} steps" if est is not None and per_step else "")
        last = (f"; last complete step: reach {steps['reach'].iat[-1]} step {steps['step'].iat[-1]}"
                if len(steps) else "")
        why = ("no valid MCAP footer/summary (file truncated, or its writer was killed before close())"
               if not salvage.footer else f"its index could not be used ({index_error})")
        warnings.warn(
            f"{path}: {why}; kept {salvage.n_chunks} complete chunks = {salvage.n_messages} messages, "
            f"{len(steps)} steps, {len(reaches)} reach summaries; {log.bytes_lost} of {salvage.file_size} "
            f"bytes after the last complete record are unreadable ({lost} lost in them; data cut off "
            f"or never written by a killed writer cannot be counted){last}; reaches with steps "
            f"but no /reach/summary: {_short_list(missing)}. Salvage with "
            f"armrepro.runs.mcaplog.recover(src, dst).",
            TruncatedLogWarning, stacklevel=2)
    elif missing or ABORT_METADATA in metadata:
        notes = []
        if ABORT_METADATA in metadata:
            notes.append(f"the writer was aborted ({metadata[ABORT_METADATA].get('reason', '')})")
        if RECOVERY_METADATA in metadata:
            rec = metadata[RECOVERY_METADATA]
            notes.append(f"salvaged by recover() from {rec.get('source', '?')} "
                         f"({rec.get('bytes_lost', '?')} bytes unreadable there)")
        prefix = "".join(f"{n}; " for n in notes)
        warnings.warn(f"{path}: {prefix}reaches with steps but no /reach/summary: {_short_list(missing)}",
                      IncompleteLogWarning, stacklevel=2)
    return log


def recover(src: str | Path, dst: str | Path) -> int:
    """Copy every complete chunk (and metadata) of a possibly truncated MCAP file into a valid file."""
    src, dst = Path(src), Path(dst)
    s = _salvage(src)
    tmp = dst.with_name(dst.name + ".recover.part")
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    with open(tmp, "wb") as f:
        w = Writer(f, chunk_size=64 * 1024, compression=CompressionType.ZSTD)
        w.start(profile="", library=f"armrepro {__version__} recover")
        for sid in sorted(s.schemas):
            sch = s.schemas[sid]
            schema_map[sid] = w.register_schema(sch.name, sch.encoding, sch.data)
        for cid in sorted(s.channels):
            ch = s.channels[cid]
            channel_map[cid] = w.register_channel(ch.topic, ch.message_encoding,
                                                  schema_map.get(ch.schema_id, 0), dict(ch.metadata))
        kept = 0
        for r in s.records:
            if isinstance(r, Metadata):
                w.add_metadata(r.name, dict(r.metadata))
            elif r.channel_id in channel_map:
                w.add_message(channel_map[r.channel_id], r.log_time, r.data, r.publish_time, r.sequence)
                kept += 1
        w.add_metadata(RECOVERY_METADATA, {
            "source": src.name, "messages_kept": str(kept), "chunks_kept": str(s.n_chunks),
            "bytes_lost": str(s.bytes_lost),
            "messages_lost_estimate": "unknown" if s.messages_lost_estimate is None
            else str(s.messages_lost_estimate),
        })
        w.finish()
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, dst)
    return kept


def iter_topic(path: str | Path, topic: str) -> Iterator[tuple[int, dict[str, Any]]]:
    """Yield (log_time, decoded JSON message) of one topic of a complete log, in file order."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[_JsonDecoderFactory()])
        for _s, _c, message, decoded in reader.iter_decoded_messages(topics=[topic], log_time_order=False):
            yield message.log_time, decoded

