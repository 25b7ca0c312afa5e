import datetime

from google.protobuf import timestamp_pb2 as _timestamp_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Action(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    ACTION_UNSPECIFIED: _ClassVar[Action]
    ACTION_LEFT: _ClassVar[Action]
    ACTION_RIGHT: _ClassVar[Action]
    ACTION_FRONT: _ClassVar[Action]
    ACTION_BACK: _ClassVar[Action]

class R1Scale(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    R1_SCALE_UNSPECIFIED: _ClassVar[R1Scale]
    R1_SCALE_LITERAL: _ClassVar[R1Scale]
    R1_SCALE_NORMALISED: _ClassVar[R1Scale]

class HumanPreset(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    HUMAN_PRESET_UNSPECIFIED: _ClassVar[HumanPreset]
    HUMAN_PRESET_EXPERT: _ClassVar[HumanPreset]
    HUMAN_PRESET_LEAST_NOISY: _ClassVar[HumanPreset]
    HUMAN_PRESET_MEDIUM: _ClassVar[HumanPreset]
    HUMAN_PRESET_RANDOM: _ClassVar[HumanPreset]

class Event(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    EVENT_UNSPECIFIED: _ClassVar[Event]
    EVENT_MOVE: _ClassVar[Event]
    EVENT_CUT: _ClassVar[Event]
    EVENT_STORE: _ClassVar[Event]
    EVENT_GOAL: _ClassVar[Event]
    EVENT_OUT_OF_BOUNDS: _ClassVar[Event]
    EVENT_COLLISION: _ClassVar[Event]
    EVENT_TRAPPED: _ClassVar[Event]
    EVENT_IDLE: _ClassVar[Event]

class Operation(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    OPERATION_UNSPECIFIED: _ClassVar[Operation]
    OPERATION_NONE: _ClassVar[Operation]
    OPERATION_CUT: _ClassVar[Operation]
    OPERATION_DEPOSIT: _ClassVar[Operation]
ACTION_UNSPECIFIED: Action
ACTION_LEFT: Action
ACTION_RIGHT: Action
ACTION_FRONT: Action
ACTION_BACK: Action
R1_SCALE_UNSPECIFIED: R1Scale
R1_SCALE_LITERAL: R1Scale
R1_SCALE_NORMALISED: R1Scale
HUMAN_PRESET_UNSPECIFIED: HumanPreset
HUMAN_PRESET_EXPERT: HumanPreset
HUMAN_PRESET_LEAST_NOISY: HumanPreset
HUMAN_PRESET_MEDIUM: HumanPreset
HUMAN_PRESET_RANDOM: HumanPreset
EVENT_UNSPECIFIED: Event
EVENT_MOVE: Event
EVENT_CUT: Event
EVENT_STORE: Event
EVENT_GOAL: Event
EVENT_OUT_OF_BOUNDS: Event
EVENT_COLLISION: Event
EVENT_TRAPPED: Event
EVENT_IDLE: Event
OPERATION_UNSPECIFIED: Operation
OPERATION_NONE: Operation
OPERATION_CUT: Operation
OPERATION_DEPOSIT: Operation

class GridConfig(_message.Message):
    __slots__ = ("n_c", "n_r", "p_max", "wrap", "max_steps")
    N_C_FIELD_NUMBER: _ClassVar[int]
    N_R_FIELD_NUMBER: _ClassVar[int]
    P_MAX_FIELD_NUMBER: _ClassVar[int]
    WRAP_FIELD_NUMBER: _ClassVar[int]
    MAX_STEPS_FIELD_NUMBER: _ClassVar[int]
    n_c: int
    n_r: int
    p_max: int
    wrap: bool
    max_steps: int
    def __init__(self, n_c: _Optional[int] = ..., n_r: _Optional[int] = ..., p_max: _Optional[int] = ..., wrap: _Optional[bool] = ..., max_steps: _Optional[int] = ...) -> None: ...

class Layout(_message.Message):
    __slots__ = ("trees",)
    TREES_FIELD_NUMBER: _ClassVar[int]
    trees: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, trees: _Optional[_Iterable[int]] = ...) -> None: ...

class AssistSettings(_message.Message):
    __slots__ = ("c1", "c2", "override_enabled", "override_probability", "r1_scale")
    C1_FIELD_NUMBER: _ClassVar[int]
    C2_FIELD_NUMBER: _ClassVar[int]
    OVERRIDE_ENABLED_FIELD_NUMBER: _ClassVar[int]
    OVERRIDE_PROBABILITY_FIELD_NUMBER: _ClassVar[int]
    R1_SCALE_FIELD_NUMBER: _ClassVar[int]
    c1: float
    c2: float
    override_enabled: bool
    override_probability: float
    r1_scale: R1Scale
    def __init__(self, c1: _Optional[float] = ..., c2: _Optional[float] = ..., override_enabled: _Optional[bool] = ..., override_probability: _Optional[float] = ..., r1_scale: _Optional[_Union[R1Scale, str]] = ...) -> None: ...

class HumanSpec(_message.Message):
    __slots__ = ("client", "preset", "replay")
    CLIENT_FIELD_NUMBER: _ClassVar[int]
    PRESET_FIELD_NUMBER: _ClassVar[int]
    REPLAY_FIELD_NUMBER: _ClassVar[int]
    client: ClientHuman
    preset: HumanPreset
    replay: ReplayHuman
    def __init__(self, client: _Optional[_Union[ClientHuman, _Mapping]] = ..., preset: _Optional[_Union[HumanPreset, str]] = ..., replay: _Optional[_Union[ReplayHuman, _Mapping]] = ...) -> None: ...

class ClientHuman(_message.Message):
    __slots__ = ("name",)
    NAME_FIELD_NUMBER: _ClassVar[int]
    name: str
    def __init__(self, name: _Optional[str] = ...) -> None: ...

class ReplayHuman(_message.Message):
    __slots__ = ("trial_ids",)
    TRIAL_IDS_FIELD_NUMBER: _ClassVar[int]
    trial_ids: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, trial_ids: _Optional[_Iterable[str]] = ...) -> None: ...

class AgentSpec(_message.Message):
    __slots__ = ("model_version", "planner")
    MODEL_VERSION_FIELD_NUMBER: _ClassVar[int]
    PLANNER_FIELD_NUMBER: _ClassVar[int]
    model_version: str
    planner: bool
    def __init__(self, model_version: _Optional[str] = ..., planner: _Optional[bool] = ...) -> None: ...

class Observation(_message.Message):
    __slots__ = ("sector", "ring", "payload", "s3")
    SECTOR_FIELD_NUMBER: _ClassVar[int]
    RING_FIELD_NUMBER: _ClassVar[int]
    PAYLOAD_FIELD_NUMBER: _ClassVar[int]
    S3_FIELD_NUMBER: _ClassVar[int]
    sector: int
    ring: int
    payload: int
    s3: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, sector: _Optional[int] = ..., ring: _Optional[int] = ..., payload: _Optional[int] = ..., s3: _Optional[_Iterable[int]] = ...) -> None: ...

class Step(_message.Message):
    __slots__ = ("trial_id", "step", "state", "trees", "human_action", "agent_action", "executed_action", "overridden", "z1", "r1", "r2", "reward", "event", "terminated", "truncated", "time", "after", "options", "degraded")
    TRIAL_ID_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    TREES_FIELD_NUMBER: _ClassVar[int]
    HUMAN_ACTION_FIELD_NUMBER: _ClassVar[int]
    AGENT_ACTION_FIELD_NUMBER: _ClassVar[int]
    EXECUTED_ACTION_FIELD_NUMBER: _ClassVar[int]
    OVERRIDDEN_FIELD_NUMBER: _ClassVar[int]
    Z1_FIELD_NUMBER: _ClassVar[int]
    R1_FIELD_NUMBER: _ClassVar[int]
    R2_FIELD_NUMBER: _ClassVar[int]
    REWARD_FIELD_NUMBER: _ClassVar[int]
    EVENT_FIELD_NUMBER: _ClassVar[int]
    TERMINATED_FIELD_NUMBER: _ClassVar[int]
    TRUNCATED_FIELD_NUMBER: _ClassVar[int]
    TIME_FIELD_NUMBER: _ClassVar[int]
    AFTER_FIELD_NUMBER: _ClassVar[int]
    OPTIONS_FIELD_NUMBER: _ClassVar[int]
    DEGRADED_FIELD_NUMBER: _ClassVar[int]
    trial_id: str
    step: int
    state: Observation
    trees: _containers.RepeatedScalarFieldContainer[int]
    human_action: Action
    agent_action: Action
    executed_action: Action
    overridden: bool
    z1: _containers.RepeatedScalarFieldContainer[float]
    r1: int
    r2: float
    reward: float
    event: Event
    terminated: bool
    truncated: bool
    time: _timestamp_pb2.Timestamp
    after: Observation
    options: StepOptions
    degraded: bool
    def __init__(self, trial_id: _Optional[str] = ..., step: _Optional[int] = ..., state: _Optional[_Union[Observation, _Mapping]] = ..., trees: _Optional[_Iterable[int]] = ..., human_action: _Optional[_Union[Action, str]] = ..., agent_action: _Optional[_Union[Action, str]] = ..., executed_action: _Optional[_Union[Action, str]] = ..., overridden: _Optional[bool] = ..., z1: _Optional[_Iterable[float]] = ..., r1: _Optional[int] = ..., r2: _Optional[float] = ..., reward: _Optional[float] = ..., event: _Optional[_Union[Event, str]] = ..., terminated: _Optional[bool] = ..., truncated: _Optional[bool] = ..., time: _Optional[_Union[datetime.datetime, _timestamp_pb2.Timestamp, _Mapping]] = ..., after: _Optional[_Union[Observation, _Mapping]] = ..., options: _Optional[_Union[StepOptions, _Mapping]] = ..., degraded: _Optional[bool] = ...) -> None: ...

class StepOptions(_message.Message):
    __slots__ = ("motion_s", "operation", "operation_trees", "operation_s")
    MOTION_S_FIELD_NUMBER: _ClassVar[int]
    OPERATION_FIELD_NUMBER: _ClassVar[int]
    OPERATION_TREES_FIELD_NUMBER: _ClassVar[int]
    OPERATION_S_FIELD_NUMBER: _ClassVar[int]
    motion_s: float
    operation: Operation
    operation_trees: int
    operation_s: float
    def __init__(self, motion_s: _Optional[float] = ..., operation: _Optional[_Union[Operation, str]] = ..., operation_trees: _Optional[int] = ..., operation_s: _Optional[float] = ...) -> None: ...

class EpisodeMetrics(_message.Message):
    __slots__ = ("steps", "ha_interactions", "aa_followed", "success", "machine_time_s")
    STEPS_FIELD_NUMBER: _ClassVar[int]
    HA_INTERACTIONS_FIELD_NUMBER: _ClassVar[int]
    AA_FOLLOWED_FIELD_NUMBER: _ClassVar[int]
    RETURN_FIELD_NUMBER: _ClassVar[int]
    SUCCESS_FIELD_NUMBER: _ClassVar[int]
    MACHINE_TIME_S_FIELD_NUMBER: _ClassVar[int]
    steps: int
    ha_interactions: int
    aa_followed: int
    success: bool
    machine_time_s: float
    def __init__(self, steps: _Optional[int] = ..., ha_interactions: _Optional[int] = ..., aa_followed: _Optional[int] = ..., success: _Optional[bool] = ..., machine_time_s: _Optional[float] = ..., **kwargs) -> None: ...
