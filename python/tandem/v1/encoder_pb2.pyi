from tandem.v1 import agent_pb2 as _agent_pb2
from tandem.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class HistoryStep(_message.Message):
    __slots__ = ("state", "human_action", "surrogate_action")
    STATE_FIELD_NUMBER: _ClassVar[int]
    HUMAN_ACTION_FIELD_NUMBER: _ClassVar[int]
    SURROGATE_ACTION_FIELD_NUMBER: _ClassVar[int]
    state: _common_pb2.Observation
    human_action: _common_pb2.Action
    surrogate_action: _common_pb2.Action
    def __init__(self, state: _Optional[_Union[_common_pb2.Observation, _Mapping]] = ..., human_action: _Optional[_Union[_common_pb2.Action, str]] = ..., surrogate_action: _Optional[_Union[_common_pb2.Action, str]] = ...) -> None: ...

class EncodeRequest(_message.Message):
    __slots__ = ("id", "history")
    ID_FIELD_NUMBER: _ClassVar[int]
    HISTORY_FIELD_NUMBER: _ClassVar[int]
    id: int
    history: _containers.RepeatedCompositeFieldContainer[HistoryStep]
    def __init__(self, id: _Optional[int] = ..., history: _Optional[_Iterable[_Union[HistoryStep, _Mapping]]] = ...) -> None: ...

class EncodeResponse(_message.Message):
    __slots__ = ("id", "z1", "model_version", "error", "code")
    ID_FIELD_NUMBER: _ClassVar[int]
    Z1_FIELD_NUMBER: _ClassVar[int]
    MODEL_VERSION_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    CODE_FIELD_NUMBER: _ClassVar[int]
    id: int
    z1: _containers.RepeatedScalarFieldContainer[float]
    model_version: str
    error: str
    code: int
    def __init__(self, id: _Optional[int] = ..., z1: _Optional[_Iterable[float]] = ..., model_version: _Optional[str] = ..., error: _Optional[str] = ..., code: _Optional[int] = ...) -> None: ...
