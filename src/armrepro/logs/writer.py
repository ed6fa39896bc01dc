"""The reach-log writer: evaluation reaches to a crash-safe MCAP file."""

from __future__ import annotations

import json
import math
import operator
import os
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from armrepro.arm.params import MUSCLE_NAMES, ArmParams
from armrepro.logs.scene import frame_transforms, path_point, scene_update
from armrepro.logs.schema import (
    ABORT_METADATA,
    FORMAT_METADATA,
    FORMAT_VERSION,
    REACH_GAP_NS,
    RESERVED_METADATA,
    TOPIC_ACTIVATION,
    TOPIC_EXCITATION,
    TOPIC_SCENE,
    TOPIC_STATE,
    TOPIC_SUMMARY,
    TOPIC_TARGET,
    TOPIC_TF,
    frame_transforms_schema,
    numeric_schemas,
    scene_update_schema,
    schema_bytes,
)
from armrepro.version import __version__

__all__ = ["ReachLogWriter"]

_ARM = ArmParams()
_JSON = json.JSONEncoder(separators=(",", ":"), allow_nan=False, check_circular=False)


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
        if name in RESERVED_METADATA:
            raise ValueError(f"metadata record name {name!r} is reserved by armrepro.logs")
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
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD,
                              enable_data_crcs=True)  # DataEnd CRC: every data byte is checked
        self._writer.start(profile="", library=f"armrepro {__version__} (mcap python writer)")
        self._channel: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        for topic, (name, schema) in numeric_schemas().items():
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
        sid = self._writer.register_schema(name, SchemaEncoding.JSONSchema, schema_bytes(schema))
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
        self._path_points.append(path_point(hv))
        self._emit(TOPIC_SCENE, ns, scene_update(ns, self._l1, self._l2, qv, self._path_points, txy, radius,
                                                 in_target))
        if self._transforms:
            self._emit(TOPIC_TF, ns, frame_transforms(ns, self._l1, self._l2, qv))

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
