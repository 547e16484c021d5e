"""Message <-> core conversion shared by the TLI nodes (the only place that touches both)."""

from __future__ import annotations

import importlib
from typing import Any

from builtin_interfaces.msg import Time
import numpy as np
from tli_msgs.msg import Feature, Observation

from tli_common.features import FeatureSet, validate_features


def message_class(msgtype: str) -> Any:
    """'pkg/msg/Name' -> the generated class (as rosidl_runtime_py's get_message, which the
    wheel environment lacks); ValueError for a name that is not an installed message type."""
    parts = msgtype.split('/')
    if len(parts) != 3 or parts[1] != 'msg' or not all(parts):
        raise ValueError(f'{msgtype!r} is not a message type name (pkg/msg/Name)')
    try:
        msg_class = getattr(importlib.import_module(f'{parts[0]}.msg'), parts[2])
    except (ImportError, AttributeError) as err:
        raise ValueError(f'message type {msgtype!r} is not installed: {err}') from err
    if not hasattr(msg_class, '_TYPE_SUPPORT'):
        raise ValueError(f'{msgtype!r} is not a ROS message class')
    return msg_class


def stamp_to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def observation_from_msg(msg: Observation, label: str = '',
                         allow_nonfinite: bool = False) -> FeatureSet:
    """Convert and validate an Observation; raises ValueError describing a malformed one."""
    pairs = []
    for f in msg.features:
        values = list(f.values)
        if f.components and len(f.components) != len(values):
            raise ValueError(f'episode {msg.episode_id!r}: feature {f.name!r} has '
                             f'{len(values)} values but {len(f.components)} component labels')
        pairs.append((f.name, values))
    feats = validate_features(msg.episode_id, pairs, allow_nonfinite=allow_nonfinite)
    return FeatureSet(episode_id=msg.episode_id, stamp_ns=stamp_to_ns(msg.header.stamp),
                      features=feats, label=label)


def observation_to_msg(fs: FeatureSet, frame_id: str = '',
                       components: dict[str, list[str]] | None = None,
                       units: dict[str, str] | None = None) -> Observation:
    msg = Observation()
    msg.header.stamp = ns_to_stamp(fs.stamp_ns)
    msg.header.frame_id = frame_id
    msg.episode_id = fs.episode_id
    for name in sorted(fs.features):
        msg.features.append(Feature(
            name=name,
            values=[float(v) for v in np.asarray(fs.features[name], dtype=float).ravel()],
            components=list((components or {}).get(name, [])),
            unit=(units or {}).get(name, '')))
    return msg


# -- action routines -------------------------------------------------------------------------

_KIND_TO_MSG = {'act': 0, 'sense': 1, 'decide': 2}
_KIND_FROM_MSG = {v: k for k, v in _KIND_TO_MSG.items()}


def _kind_from_msg(kind: int, what: str) -> str:
    if kind not in _KIND_FROM_MSG:
        raise ValueError(f'{what}: step kind {kind} is not one of {sorted(_KIND_FROM_MSG)}')
    return _KIND_FROM_MSG[kind]


def routine_to_msg(routine):
    from tli_msgs.msg import ActionRoutine, RoutineStep

    return ActionRoutine(
        name=routine.name, goal=routine.goal, reactive=routine.reactive, origin=routine.origin,
        steps=[RoutineStep(action=s.action, kind=_KIND_TO_MSG[s.kind], loop=int(s.loop),
                           loop_max=int(s.loop_max)) for s in routine.steps])


def routine_from_msg(msg):
    """ActionRoutine -> Routine; ValueError (RoutineError) for a malformed one."""
    from tli_common.routines import Routine, Step

    steps = tuple(Step(s.action, _kind_from_msg(s.kind, f'routine {msg.name!r}'), int(s.loop),
                       int(s.loop_max)) for s in msg.steps)
    return Routine(msg.name, steps, msg.origin or 'initial', msg.goal)


def execution_to_msg(execution, stamp_ns: int = 0, revision: int = 0, message: str = ''):
    from tli_msgs.msg import ExecutedStep, RoutineExecution

    msg = RoutineExecution(
        execution_id=execution.execution_id, routine=execution.routine,
        origin=execution.origin, revision=int(revision), purpose=execution.purpose,
        goal=execution.goal, target=execution.target,
        done_labels=list(execution.done_labels), goal_reached=bool(execution.goal_reached),
        in_time=bool(execution.in_time), success=bool(execution.success),
        duration=float(execution.duration), time_limit=float(execution.time_limit),
        message=message,
        steps=[ExecutedStep(action=s.action, kind=_KIND_TO_MSG[s.kind], loop=int(s.loop),
                            iteration=int(s.iteration), success=bool(s.success),
                            outcome=s.outcome, attempts=int(s.attempts),
                            stamp=ns_to_stamp(int(round(s.stamp * 1e9))))
               for s in execution.steps])
    msg.header.stamp = ns_to_stamp(stamp_ns)
    return msg


def execution_from_msg(msg):
    """RoutineExecution -> Execution; ValueError for a malformed one."""
    from tli_common.routines import Execution, ExecutedStep

    what = f'execution {msg.execution_id!r}'
    if not msg.execution_id:
        raise ValueError('an execution needs an execution_id')
    steps = tuple(ExecutedStep(s.action, _kind_from_msg(s.kind, what), s.outcome, bool(s.success),
                               int(s.loop), int(s.iteration), int(s.attempts),
                               stamp_to_ns(s.stamp) / 1e9) for s in msg.steps)
    if not np.isfinite(msg.duration) or not np.isfinite(msg.time_limit):
        raise ValueError(f'{what}: duration and time_limit must be finite')
    return Execution(msg.execution_id, msg.routine, steps, bool(msg.goal_reached),
                     bool(msg.in_time), float(msg.duration), float(msg.time_limit),
                     msg.purpose or 'task', msg.origin or 'initial', msg.goal, msg.target,
                     tuple(msg.done_labels))
