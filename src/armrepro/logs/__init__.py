"""MCAP logs of evaluation reaches: numeric JSON channels for pandas, plus a Foxglove 3D scene.

One file holds the reaches of one evaluation. Every channel uses JSON messages with a JSON Schema
(``jsonschema``), defined in :mod:`armrepro.logs.schema`.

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

Integrity: every chunk carries a CRC of its records, the ``DataEnd`` record a CRC of the whole data
section, the footer a CRC of the summary. Every reader checks them all (:mod:`armrepro.logs.scan`).
:func:`iter_topic` is strict: a damaged file raises :class:`CorruptLogError` (a ``ValueError``
whose message starts with the file's path and says what is wrong where). :func:`read_reach_log`
salvages: a bad chunk is skipped and the intact chunks after it are kept, with a
:class:`CorruptLogWarning` naming the lost chunks and why. Whenever it returns less than the whole,
verified file it emits an :class:`IncompleteLogWarning` (the class of both warnings); it raises
only when nothing usable is left.
"""

from armrepro.logs.reader import (
    CorruptLogError,
    CorruptLogWarning,
    IncompleteLogWarning,
    ReachLog,
    TruncatedLogWarning,
    iter_topic,
    read_reach_log,
    recover,
)
from armrepro.logs.schema import (
    FORMAT_METADATA,
    FORMAT_VERSION,
    REACH_COLUMNS,
    REACH_GAP_NS,
    STEP_COLUMNS,
    TOPICS,
    frame_transforms_schema,
    scene_update_schema,
)
from armrepro.logs.writer import ReachLogWriter

__all__ = [
    "CorruptLogError",
    "CorruptLogWarning",
    "FORMAT_METADATA",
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
