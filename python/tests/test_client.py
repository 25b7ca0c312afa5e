"""tandem.Client against a real `tandem up`: a trial started, played as its
client actor, and read back as a DataFrame."""

import grpc
import pytest

import tandem
from tandem import TandemError
from tandem.client import action_from_wire


def test_a_client_actor_plays_a_trial_and_reads_its_steps_back(platform):
    with tandem.Client(platform) as client:
        trial = client.trials.start(client="py-researcher", agent="latest", seed=3, c2=0.0)
        assert trial.id and trial.spec.human.client.name == "py-researcher"
        proposals = []

        def propose(frame):
            # On even steps agree with the agent's own choice, on odd ones
            # propose nothing: the record must show exactly that.
            a = action_from_wire(frame.agent_action) if frame.step % 2 == 0 else None
            proposals.append(a)
            return a

        ended = client.trials.play(trial.id, "py-researcher", propose)
        assert ended is not None and ended.id == trial.id
        assert ended.steps == len(proposals) > 0
        df = client.datastore.samples([trial.id])
        assert len(df) == ended.steps
        assert list(df["step"]) == list(range(ended.steps))
        recorded_human = [None if a != a else int(a) for a in df["human_action"]]
        assert recorded_human == proposals
        assert set(df["event"]) <= {"move", "cut", "store", "goal", "out_of_bounds", "collision", "trapped"}
        assert abs(df["reward"].sum() - getattr(ended.metrics, "return")) < 1e-6
        assert df["r1"].sum() == ended.metrics.score
        assert {f"z1_{i}" for i in range(5)} <= set(df.columns)
        recorded = client.datastore.trials(kind="shared")
        assert trial.id in set(recorded["id"])
        row = recorded.set_index("id").loc[trial.id]
        assert row["score"] == ended.metrics.score
        # The conditions it ran under, as it was started.
        assert (row["seed"], row["c1"], row["c2"], row["tick_ms"]) == (3, 10.0, 0.0, 0)
        assert trial.id in {t.id for t in client.trials.list(state="ended")}


def test_simulated_trials_are_watched_to_their_end_and_bad_requests_raise(platform):
    with tandem.Client(platform) as client:
        trial = client.trials.start(human="expert", agent="planner", seed=5)
        events = list(client.trials.watch(trial.id))
        steps, end = events[:-1], events[-1]
        assert end.id == trial.id and len(steps) == end.steps > 0
        assert [s.step for s in steps] == list(range(end.steps))
        assert client.trials.get(trial.id).steps == end.steps
        with pytest.raises(TandemError) as refused:
            client.trials.start(human="expert", agent="latest", grid={"n_c": 1})
        assert refused.value.code == "INVALID_ARGUMENT"
        with pytest.raises(TandemError) as missing:
            client.trials.get("no-such-trial")
        assert missing.value.code in {"NOT_FOUND", "INVALID_ARGUMENT"}
        names = {(m.name, m.version) for m in client.models.list()}
        assert {("pretrain", 1), ("cvae", 1), ("shared", 1)} <= names


def test_a_downloaded_model_loads_as_the_shipped_one(platform, tmp_path):
    with tandem.Client(platform) as client:
        path = client.models.download("shared", 1, tmp_path / "shared")
        import numpy as np

        got, shipped = tandem.load_policy(str(path)), tandem.load_policy("shared")
        for name, tensor in shipped.tensors.items():
            np.testing.assert_array_equal(got.tensors[name], tensor)


def test_v1_holds_every_message_enum_and_service_of_the_compiled_protos():
    from google.protobuf import descriptor_pb2

    from tandem import _native, v1

    files = descriptor_pb2.FileDescriptorSet.FromString(_native.FILE_DESCRIPTOR_SET)
    ours = [f for f in files.file if f.package == "tandem.v1"]
    assert {f.name for f in ours} >= {f"tandem/v1/{n}.proto" for n in ("orchestrator", "datastore", "trainer", "registry")}
    channel = grpc.insecure_channel("127.0.0.1:9")
    for f in ours:
        for m in f.message_type:
            assert getattr(v1, m.name).DESCRIPTOR.full_name == f"tandem.v1.{m.name}"
        for e in f.enum_type:
            assert [getattr(v1, v.name) for v in e.value] == [v.number for v in e.value]
        for s in f.service:
            stub = getattr(v1, f"{s.name}Stub")(channel)
            assert all(callable(getattr(stub, m.name)) for m in s.method)
    trial = v1.Trial(id="x", state=v1.TRIAL_STATE_ENDED)
    assert v1.Trial.FromString(trial.SerializeToString()) == trial
    assert v1.TrialState.Name(trial.state) == "TRIAL_STATE_ENDED"
