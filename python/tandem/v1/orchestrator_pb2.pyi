import datetime

from google.protobuf import duration_pb2 as _duration_pb2
from google.protobuf import struct_pb2 as _struct_pb2
from google.protobuf import timestamp_pb2 as _timestamp_pb2
from tandem.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Fallback(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    FALLBACK_UNSPECIFIED: _ClassVar[Fallback]
    FALLBACK_HUMAN: _ClassVar[Fallback]
    FALLBACK_HOLD: _ClassVar[Fallback]
    FALLBACK_PLANNER: _ClassVar[Fallback]

class TrialState(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    TRIAL_STATE_UNSPECIFIED: _ClassVar[TrialState]
    TRIAL_STATE_WAITING_FOR_HUMAN: _ClassVar[TrialState]
    TRIAL_STATE_RUNNING: _ClassVar[TrialState]
    TRIAL_STATE_ENDED: _ClassVar[TrialState]

class TrialOutcome(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    TRIAL_OUTCOME_UNSPECIFIED: _ClassVar[TrialOutcome]
    TRIAL_OUTCOME_GOAL: _ClassVar[TrialOutcome]
    TRIAL_OUTCOME_TRAPPED: _ClassVar[TrialOutcome]
    TRIAL_OUTCOME_TRUNCATED: _ClassVar[TrialOutcome]
    TRIAL_OUTCOME_TERMINATED: _ClassVar[TrialOutcome]
    TRIAL_OUTCOME_INTERRUPTED: _ClassVar[TrialOutcome]
FALLBACK_UNSPECIFIED: Fallback
FALLBACK_HUMAN: Fallback
FALLBACK_HOLD: Fallback
FALLBACK_PLANNER: Fallback
TRIAL_STATE_UNSPECIFIED: TrialState
TRIAL_STATE_WAITING_FOR_HUMAN: TrialState
TRIAL_STATE_RUNNING: TrialState
TRIAL_STATE_ENDED: TrialState
TRIAL_OUTCOME_UNSPECIFIED: TrialOutcome
TRIAL_OUTCOME_GOAL: TrialOutcome
TRIAL_OUTCOME_TRAPPED: TrialOutcome
TRIAL_OUTCOME_TRUNCATED: TrialOutcome
TRIAL_OUTCOME_TERMINATED: TrialOutcome
TRIAL_OUTCOME_INTERRUPTED: TrialOutcome

class StartTrialRequest(_message.Message):
    __slots__ = ("spec",)
    SPEC_FIELD_NUMBER: _ClassVar[int]
    spec: TrialSpec
    def __init__(self, spec: _Optional[_Union[TrialSpec, _Mapping]] = ...) -> None: ...

class TrialSpec(_message.Message):
    __slots__ = ("grid", "layout", "seed", "human", "agent", "assist", "human_timeout", "record", "record_suggestion", "labels", "operator_assist", "machine", "time_scale", "fallback")
    class LabelsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: str
        def __init__(self, key: _Optional[str] = ..., value: _Optional[str] = ...) -> None: ...
    GRID_FIELD_NUMBER: _ClassVar[int]
    LAYOUT_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    HUMAN_FIELD_NUMBER: _ClassVar[int]
    AGENT_FIELD_NUMBER: _ClassVar[int]
    ASSIST_FIELD_NUMBER: _ClassVar[int]
    HUMAN_TIMEOUT_FIELD_NUMBER: _ClassVar[int]
    RECORD_FIELD_NUMBER: _ClassVar[int]
    RECORD_SUGGESTION_FIELD_NUMBER: _ClassVar[int]
    LABELS_FIELD_NUMBER: _ClassVar[int]
    OPERATOR_ASSIST_FIELD_NUMBER: _ClassVar[int]
    MACHINE_FIELD_NUMBER: _ClassVar[int]
    TIME_SCALE_FIELD_NUMBER: _ClassVar[int]
    FALLBACK_FIELD_NUMBER: _ClassVar[int]
    grid: _common_pb2.GridConfig
    layout: _common_pb2.Layout
    seed: int
    human: _common_pb2.HumanSpec
    agent: _common_pb2.AgentSpec
    assist: _common_pb2.AssistSettings
    human_timeout: _duration_pb2.Duration
    record: bool
    record_suggestion: bool
    labels: _containers.ScalarMap[str, str]
    operator_assist: bool
    machine: _struct_pb2.Struct
    time_scale: float
    fallback: Fallback
    def __init__(self, grid: _Optional[_Union[_common_pb2.GridConfig, _Mapping]] = ..., layout: _Optional[_Union[_common_pb2.Layout, _Mapping]] = ..., seed: _Optional[int] = ..., human: _Optional[_Union[_common_pb2.HumanSpec, _Mapping]] = ..., agent: _Optional[_Union[_common_pb2.AgentSpec, _Mapping]] = ..., assist: _Optional[_Union[_common_pb2.AssistSettings, _Mapping]] = ..., human_timeout: _Optional[_Union[datetime.timedelta, _duration_pb2.Duration, _Mapping]] = ..., record: _Optional[bool] = ..., record_suggestion: _Optional[bool] = ..., labels: _Optional[_Mapping[str, str]] = ..., operator_assist: _Optional[bool] = ..., machine: _Optional[_Union[_struct_pb2.Struct, _Mapping]] = ..., time_scale: _Optional[float] = ..., fallback: _Optional[_Union[Fallback, str]] = ...) -> None: ...

class Trial(_message.Message):
    __slots__ = ("id", "spec", "state", "outcome", "layout", "steps", "metrics", "created", "ended", "agent_version", "seed", "error", "client")
    ID_FIELD_NUMBER: _ClassVar[int]
    SPEC_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    OUTCOME_FIELD_NUMBER: _ClassVar[int]
    LAYOUT_FIELD_NUMBER: _ClassVar[int]
    STEPS_FIELD_NUMBER: _ClassVar[int]
    METRICS_FIELD_NUMBER: _ClassVar[int]
    CREATED_FIELD_NUMBER: _ClassVar[int]
    ENDED_FIELD_NUMBER: _ClassVar[int]
    AGENT_VERSION_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    CLIENT_FIELD_NUMBER: _ClassVar[int]
    id: str
    spec: TrialSpec
    state: TrialState
    outcome: TrialOutcome
    layout: _common_pb2.Layout
    steps: int
    metrics: _common_pb2.EpisodeMetrics
    created: _timestamp_pb2.Timestamp
    ended: _timestamp_pb2.Timestamp
    agent_version: str
    seed: int
    error: str
    client: str
    def __init__(self, id: _Optional[str] = ..., spec: _Optional[_Union[TrialSpec, _Mapping]] = ..., state: _Optional[_Union[TrialState, str]] = ..., outcome: _Optional[_Union[TrialOutcome, str]] = ..., layout: _Optional[_Union[_common_pb2.Layout, _Mapping]] = ..., steps: _Optional[int] = ..., metrics: _Optional[_Union[_common_pb2.EpisodeMetrics, _Mapping]] = ..., created: _Optional[_Union[datetime.datetime, _timestamp_pb2.Timestamp, _Mapping]] = ..., ended: _Optional[_Union[datetime.datetime, _timestamp_pb2.Timestamp, _Mapping]] = ..., agent_version: _Optional[str] = ..., seed: _Optional[int] = ..., error: _Optional[str] = ..., client: _Optional[str] = ...) -> None: ...

class GetTrialRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class ListTrialsRequest(_message.Message):
    __slots__ = ("state", "page_size", "page_token")
    STATE_FIELD_NUMBER: _ClassVar[int]
    PAGE_SIZE_FIELD_NUMBER: _ClassVar[int]
    PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    state: TrialState
    page_size: int
    page_token: str
    def __init__(self, state: _Optional[_Union[TrialState, str]] = ..., page_size: _Optional[int] = ..., page_token: _Optional[str] = ...) -> None: ...

class ListTrialsResponse(_message.Message):
    __slots__ = ("trials", "next_page_token")
    TRIALS_FIELD_NUMBER: _ClassVar[int]
    NEXT_PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    trials: _containers.RepeatedCompositeFieldContainer[Trial]
    next_page_token: str
    def __init__(self, trials: _Optional[_Iterable[_Union[Trial, _Mapping]]] = ..., next_page_token: _Optional[str] = ...) -> None: ...

class WatchTrialRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class TrialEvent(_message.Message):
    __slots__ = ("step", "ended", "durable")
    STEP_FIELD_NUMBER: _ClassVar[int]
    ENDED_FIELD_NUMBER: _ClassVar[int]
    DURABLE_FIELD_NUMBER: _ClassVar[int]
    step: _common_pb2.Step
    ended: Trial
    durable: DurableSteps
    def __init__(self, step: _Optional[_Union[_common_pb2.Step, _Mapping]] = ..., ended: _Optional[_Union[Trial, _Mapping]] = ..., durable: _Optional[_Union[DurableSteps, _Mapping]] = ...) -> None: ...

class DurableSteps(_message.Message):
    __slots__ = ("steps",)
    STEPS_FIELD_NUMBER: _ClassVar[int]
    steps: int
    def __init__(self, steps: _Optional[int] = ...) -> None: ...

class TerminateTrialRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class JoinTrialRequest(_message.Message):
    __slots__ = ("join", "action", "assist")
    JOIN_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    ASSIST_FIELD_NUMBER: _ClassVar[int]
    join: Join
    action: HumanActionFrame
    assist: _common_pb2.AssistSettings
    def __init__(self, join: _Optional[_Union[Join, _Mapping]] = ..., action: _Optional[_Union[HumanActionFrame, _Mapping]] = ..., assist: _Optional[_Union[_common_pb2.AssistSettings, _Mapping]] = ...) -> None: ...

class Join(_message.Message):
    __slots__ = ("trial_id", "name")
    TRIAL_ID_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    trial_id: str
    name: str
    def __init__(self, trial_id: _Optional[str] = ..., name: _Optional[str] = ...) -> None: ...

class HumanActionFrame(_message.Message):
    __slots__ = ("step", "action")
    STEP_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    step: int
    action: _common_pb2.Action
    def __init__(self, step: _Optional[int] = ..., action: _Optional[_Union[_common_pb2.Action, str]] = ...) -> None: ...

class JoinTrialResponse(_message.Message):
    __slots__ = ("observation", "step", "ended", "error", "assist")
    OBSERVATION_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    ENDED_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    ASSIST_FIELD_NUMBER: _ClassVar[int]
    observation: ObservationFrame
    step: _common_pb2.Step
    ended: Trial
    error: ErrorFrame
    assist: _common_pb2.AssistSettings
    def __init__(self, observation: _Optional[_Union[ObservationFrame, _Mapping]] = ..., step: _Optional[_Union[_common_pb2.Step, _Mapping]] = ..., ended: _Optional[_Union[Trial, _Mapping]] = ..., error: _Optional[_Union[ErrorFrame, _Mapping]] = ..., assist: _Optional[_Union[_common_pb2.AssistSettings, _Mapping]] = ...) -> None: ...

class ErrorFrame(_message.Message):
    __slots__ = ("code", "message")
    CODE_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    code: int
    message: str
    def __init__(self, code: _Optional[int] = ..., message: _Optional[str] = ...) -> None: ...

class ObservationFrame(_message.Message):
    __slots__ = ("step", "state", "trees", "agent_action", "z1", "durable_steps")
    STEP_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    TREES_FIELD_NUMBER: _ClassVar[int]
    AGENT_ACTION_FIELD_NUMBER: _ClassVar[int]
    Z1_FIELD_NUMBER: _ClassVar[int]
    DURABLE_STEPS_FIELD_NUMBER: _ClassVar[int]
    step: int
    state: _common_pb2.Observation
    trees: _containers.RepeatedScalarFieldContainer[int]
    agent_action: _common_pb2.Action
    z1: _containers.RepeatedScalarFieldContainer[float]
    durable_steps: int
    def __init__(self, step: _Optional[int] = ..., state: _Optional[_Union[_common_pb2.Observation, _Mapping]] = ..., trees: _Optional[_Iterable[int]] = ..., agent_action: _Optional[_Union[_common_pb2.Action, str]] = ..., z1: _Optional[_Iterable[float]] = ..., durable_steps: _Optional[int] = ...) -> None: ...
