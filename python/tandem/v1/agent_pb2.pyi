from tandem.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class PrepareRequest(_message.Message):
    __slots__ = ("model_version",)
    MODEL_VERSION_FIELD_NUMBER: _ClassVar[int]
    model_version: str
    def __init__(self, model_version: _Optional[str] = ...) -> None: ...

class DecideRequest(_message.Message):
    __slots__ = ("id", "features", "model_version")
    ID_FIELD_NUMBER: _ClassVar[int]
    FEATURES_FIELD_NUMBER: _ClassVar[int]
    MODEL_VERSION_FIELD_NUMBER: _ClassVar[int]
    id: int
    features: _containers.RepeatedScalarFieldContainer[float]
    model_version: str
    def __init__(self, id: _Optional[int] = ..., features: _Optional[_Iterable[float]] = ..., model_version: _Optional[str] = ...) -> None: ...

class DecideResponse(_message.Message):
    __slots__ = ("id", "action", "log_probs", "model_version", "error", "code")
    ID_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    LOG_PROBS_FIELD_NUMBER: _ClassVar[int]
    MODEL_VERSION_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    CODE_FIELD_NUMBER: _ClassVar[int]
    id: int
    action: _common_pb2.Action
    log_probs: _containers.RepeatedScalarFieldContainer[float]
    model_version: str
    error: str
    code: int
    def __init__(self, id: _Optional[int] = ..., action: _Optional[_Union[_common_pb2.Action, str]] = ..., log_probs: _Optional[_Iterable[float]] = ..., model_version: _Optional[str] = ..., error: _Optional[str] = ..., code: _Optional[int] = ...) -> None: ...

class InfoRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class ModelInfo(_message.Message):
    __slots__ = ("version", "kind", "input_len", "grid")
    VERSION_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    INPUT_LEN_FIELD_NUMBER: _ClassVar[int]
    GRID_FIELD_NUMBER: _ClassVar[int]
    version: str
    kind: str
    input_len: int
    grid: _common_pb2.GridConfig
    def __init__(self, version: _Optional[str] = ..., kind: _Optional[str] = ..., input_len: _Optional[int] = ..., grid: _Optional[_Union[_common_pb2.GridConfig, _Mapping]] = ...) -> None: ...
