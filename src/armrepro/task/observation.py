"""The observation layout of the reach task: the one definition of every observed element, its unit and its place.

``ArmReachEnv`` observes a ``Dict`` of three float32 boxes; SB3's ``CombinedExtractor``, the batched
backend and the exported ONNX actor flatten it with the keys sorted (:data:`OBS_KEYS`). Each key
repeats a contiguous part of the arm state ``[q1, q2, dq1, dq2, a1..a6]`` or of the target's joint
angles (:attr:`ObsEntry.source`, :attr:`ObsEntry.start`). The env's observation space and observation
(``armrepro.task.env``), the batched envs' flat observation (``armrepro.batched.envs``), the networks'
input and output widths (``armrepro.batched.nets``) and the exported actor's element table
(``armrepro.controllers.export``) derive from :data:`OBS_LAYOUT`. Light: numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armrepro.arm.params import N_MUSCLES


@dataclass(frozen=True)
class ObsElement:
    """One observed number: its name, unit, meaning, and the joint whose limits bound it (angles)."""

    name: str  # e.g. "q1"
    unit: str  # "rad" or "rad/s"
    meaning: str
    joint: int  # 0 = shoulder, 1 = elbow
    bounded: bool  # True: a joint angle in [q_min, q_max] of its joint; False: unbounded (a velocity)


@dataclass(frozen=True)
class ObsEntry:
    """One key of the Dict observation: its elements, copied from ``source[start:start + len(elements)]``."""

    elements: tuple[ObsElement, ...]
    source: str  # "state": the arm state [q1, q2, dq1, dq2, a1..a6]; "target": the target's joint angles
    start: int

    @property
    def size(self) -> int:
        """Number of elements."""
        return len(self.elements)

    @property
    def source_slice(self) -> slice:
        """The part of ``source`` this entry copies."""
        return slice(self.start, self.start + self.size)


_Q1 = ObsElement("q1", "rad", "current shoulder angle", 0, True)
_Q2 = ObsElement("q2", "rad", "current elbow angle", 1, True)

#: Every key of the observation, sorted (the order SB3's ``CombinedExtractor`` concatenates them in).
OBS_LAYOUT: dict[str, ObsEntry] = {
    "achieved_goal": ObsEntry((_Q1, _Q2), "state", 0),
    "desired_goal": ObsEntry((ObsElement("q1", "rad", "target shoulder angle", 0, True),
                              ObsElement("q2", "rad", "target elbow angle", 1, True)), "target", 0),
    "observation": ObsEntry((_Q1, _Q2, ObsElement("dq1", "rad/s", "shoulder angular velocity", 0, False),
                             ObsElement("dq2", "rad/s", "elbow angular velocity", 1, False)), "state", 0),
}
#: The keys in flattening order.
OBS_KEYS: tuple[str, ...] = tuple(OBS_LAYOUT)
#: Where each key's elements lie in the flat observation.
OBS_SLICES: dict[str, slice] = {}
_offset = 0
for _key in OBS_KEYS:
    OBS_SLICES[_key] = slice(_offset, _offset + OBS_LAYOUT[_key].size)
    _offset += OBS_LAYOUT[_key].size
#: Width of the flat observation (the networks' input).
OBS_DIM: int = _offset
#: Width of the action: one excitation per muscle (the actor's output).
ACT_DIM: int = N_MUSCLES
del _key, _offset


def box_bounds(key: str, q_min: tuple[float, ...], q_max: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """float32 (low, high) of key ``key``'s box: joint limits [rad] for angles, +-inf for velocities."""
    els = OBS_LAYOUT[key].elements
    low = np.array([q_min[e.joint] if e.bounded else -np.inf for e in els], dtype=np.float32)
    high = np.array([q_max[e.joint] if e.bounded else np.inf for e in els], dtype=np.float32)
    return low, high


__all__ = ["ACT_DIM", "OBS_DIM", "OBS_KEYS", "OBS_LAYOUT", "OBS_SLICES", "ObsElement", "ObsEntry", "box_bounds"]
