"""Channels, JSON Schemas, column names and constants of the MCAP reach-log format."""

from __future__ import annotations

import json
from typing import Any

from armrepro.arm.params import MUSCLE_NAMES

__all__ = [
    "BOOL_COLUMNS", "FORMAT_METADATA", "ABORT_METADATA", "FORMAT_VERSION", "INT_COLUMNS", "NUMERIC_TOPICS",
    "REACH_COLUMNS", "REACH_GAP_NS", "RECOVERY_METADATA", "RESERVED_METADATA", "STATE_FIELDS", "STEP_COLUMNS",
    "TARGET_FIELDS", "TOPICS", "TOPIC_ACTIVATION", "TOPIC_EXCITATION", "TOPIC_SCENE", "TOPIC_STATE",
    "TOPIC_SUMMARY", "TOPIC_TARGET", "TOPIC_TF", "frame_transforms_schema", "numeric_schemas",
    "scene_update_schema", "schema_bytes",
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
NUMERIC_TOPICS = (TOPIC_STATE, TOPIC_EXCITATION, TOPIC_ACTIVATION, TOPIC_TARGET, TOPIC_SUMMARY)

#: Metadata record written by the writer itself (format version, time base, arm lengths).
FORMAT_METADATA = "armrepro.mcaplog"
#: Metadata record added when the writer was aborted (exception in the ``with`` block).
ABORT_METADATA = "armrepro.mcaplog.aborted"
#: Metadata record added by :func:`recover` to the file it writes.
RECOVERY_METADATA = "armrepro.mcaplog.recovery"
RESERVED_METADATA = (FORMAT_METADATA, ABORT_METADATA, RECOVERY_METADATA)

STATE_FIELDS = ("reach", "step", "t", "q1", "q2", "dq1", "dq2", "hand_x", "hand_y", "in_target")
TARGET_FIELDS = ("q1", "q2", "x", "y", "radius")
STEP_COLUMNS: tuple[str, ...] = (
    STATE_FIELDS
    + tuple(f"exc_{m}" for m in MUSCLE_NAMES)
    + tuple(f"act_{m}" for m in MUSCLE_NAMES)
    + ("target_q1", "target_q2", "target_x", "target_y", "radius")
)
REACH_COLUMNS: tuple[str, ...] = (
    "reach", "success", "time_to_target", "start_q1", "start_q2", "target_q1", "target_q2",
    "target_x", "target_y", "radius", "n_steps",
)
INT_COLUMNS = frozenset({"reach", "step", "n_steps"})
BOOL_COLUMNS = frozenset({"in_target", "success"})


# --- schemas ---------------------------------------------------------------------------------
_NUM = {"type": "number"}
_NUM_OR_NULL = {"type": ["number", "null"]}
_INDEX = {"type": "integer", "minimum": 0}
_BOOL = {"type": "boolean"}


def _object(title: str, description: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "description": description, "type": "object", "properties": properties,
            "required": list(properties)}


def numeric_schemas() -> dict[str, tuple[str, dict[str, Any]]]:
    """(schema name, JSON Schema) of each numeric channel, by topic."""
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
    """JSON Schema of the ``foxglove.SceneUpdate`` messages written on ``/arm/scene``.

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


def schema_bytes(schema: dict[str, Any]) -> bytes:
    """A JSON Schema as the compact bytes stored in the MCAP schema record."""
    return json.dumps(schema, separators=(",", ":"), sort_keys=False).encode()
