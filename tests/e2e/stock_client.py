"""A gRPC client that is not Tandem's: Python's grpcio, knowing nothing of
Tandem but the server's address. It discovers every service through server
reflection, checks gRPC health, and calls each service with messages built
from the reflected descriptors. Prints one JSON summary on stdout."""

import json
import sys

import grpc
from google.protobuf import descriptor_pool, json_format, message_factory
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import (
    ProtoReflectionDescriptorDatabase,
)


def main(addr):
    channel = grpc.insecure_channel(addr)
    database = ProtoReflectionDescriptorDatabase(channel)
    services = sorted(database.get_services())
    pool = descriptor_pool.DescriptorPool(database)

    def method(service, name):
        m = pool.FindServiceByName(service).FindMethodByName(name)
        request = message_factory.GetMessageClass(m.input_type)
        response = message_factory.GetMessageClass(m.output_type)
        path = f"/{service}/{name}"
        if m.server_streaming:
            call = channel.unary_stream(
                path, request_serializer=request.SerializeToString,
                response_deserializer=response.FromString)
        else:
            call = channel.unary_unary(
                path, request_serializer=request.SerializeToString,
                response_deserializer=response.FromString)
        return lambda body: call(json_format.ParseDict(body, request()), timeout=30)

    health = health_pb2_grpc.HealthStub(channel)
    serving = {
        s: health_pb2.HealthCheckResponse.ServingStatus.Name(
            health.Check(health_pb2.HealthCheckRequest(service=s)).status)
        for s in services if s.startswith("tandem.v1.")
    }
    models = method("tandem.v1.ModelRegistry", "List")({}).versions
    agent = method("tandem.v1.Agent", "Info")({}).version
    encoder = method("tandem.v1.Encoder", "Info")({}).version
    jobs = len(method("tandem.v1.Trainer", "ListJobs")({}).jobs)
    trial = method("tandem.v1.Orchestrator", "StartTrial")({
        "spec": {
            "seed": "3",
            "human": {"preset": "HUMAN_PRESET_EXPERT"},
            "agent": {"modelVersion": "latest"},
            "record": True,
        }
    })
    steps = 0
    durable = 0
    outcome = None
    for event in method("tandem.v1.Orchestrator", "WatchTrial")({"id": trial.id}):
        if event.HasField("step"):
            steps += 1
        elif event.HasField("durable"):
            durable = event.durable.steps
        elif event.HasField("ended"):
            outcome = json_format.MessageToDict(event.ended)["outcome"]
    # A follower gets every step, up to the trial's recorded end.
    recorded = sum(1 for _ in method("tandem.v1.Datastore", "RetrieveSamples")(
        {"trialIds": [trial.id], "follow": True}))
    try:
        method("tandem.v1.Orchestrator", "GetTrial")({"id": "no-such-trial"})
        unknown = "OK"
    except grpc.RpcError as e:
        unknown = e.code().name
    print(json.dumps({
        "services": services,
        "serving": serving,
        "models": sorted(f"{m.name}:{m.version}" for m in models),
        "agent": agent,
        "encoder": encoder,
        "jobs": jobs,
        "steps": steps,
        "durable": durable,
        "recorded": recorded,
        "outcome": outcome,
        "unknown_trial": unknown,
    }))


if __name__ == "__main__":
    main(sys.argv[1])
