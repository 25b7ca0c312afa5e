"""``tandem.v1``, the platform's gRPC API, built at import from the
descriptor set compiled from ``proto/`` into the native module (the same
protos the servers are built from and reflect).

Every message is a class here (``v1.Trial``, ``v1.TrialSpec``, …), every
enum an ``EnumTypeWrapper`` (``v1.Action.Name(1) == "ACTION_LEFT"``), and
every service a stub class (``v1.OrchestratorStub(channel)``) whose methods
are grpcio's callables, as ``grpcio-tools`` would generate them. Nothing
generated is kept in the repository, so nothing can go stale."""

from __future__ import annotations

from typing import Any

import grpc

# The well-known types the protos import, registered in the default pool.
from google.protobuf import descriptor_pb2, descriptor_pool, duration_pb2, message_factory, struct_pb2, timestamp_pb2
from google.protobuf.internal.enum_type_wrapper import EnumTypeWrapper

from tandem import _native

_WELL_KNOWN = {m.DESCRIPTOR.name for m in (duration_pb2, struct_pb2, timestamp_pb2)}
_PACKAGE = "tandem.v1"


def _load() -> descriptor_pool.DescriptorPool:
    pool = descriptor_pool.Default()
    files = descriptor_pb2.FileDescriptorSet.FromString(_native.FILE_DESCRIPTOR_SET)
    for f in files.file:
        if f.name not in _WELL_KNOWN:
            pool.Add(f)
    return pool


def _stub_class(service) -> type:
    """A stub class for a service: one grpcio callable per method, of the
    method's streaming kind."""

    def __init__(self, channel: grpc.Channel) -> None:
        for method in service.methods:
            request = message_factory.GetMessageClass(method.input_type)
            response = message_factory.GetMessageClass(method.output_type)
            kind = {
                (False, False): channel.unary_unary,
                (False, True): channel.unary_stream,
                (True, False): channel.stream_unary,
                (True, True): channel.stream_stream,
            }[(method.client_streaming, method.server_streaming)]
            setattr(
                self,
                method.name,
                kind(
                    f"/{service.full_name}/{method.name}",
                    request_serializer=request.SerializeToString,
                    response_deserializer=response.FromString,
                ),
            )

    return type(f"{service.name}Stub", (), {"__init__": __init__, "__doc__": f"A client of {service.full_name}."})


def _export(pool: descriptor_pool.DescriptorPool) -> dict[str, Any]:
    names: dict[str, Any] = {}
    files = descriptor_pb2.FileDescriptorSet.FromString(_native.FILE_DESCRIPTOR_SET)
    for proto in files.file:
        if proto.package != _PACKAGE:
            continue
        file = pool.FindFileByName(proto.name)
        for name, message in file.message_types_by_name.items():
            names[name] = message_factory.GetMessageClass(message)
        for name, enum in file.enum_types_by_name.items():
            names[name] = EnumTypeWrapper(enum)
            for value in enum.values:
                names[value.name] = value.number
        for name, service in file.services_by_name.items():
            names[f"{name}Stub"] = _stub_class(service)
    return names


globals().update(_export(_load()))
