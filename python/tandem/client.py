"""A typed client for a running Tandem platform (``tandem up``, or the
services on Kubernetes) over gRPC, on the stubs of ``proto/``
(:mod:`tandem.v1`, built from the compiled protos).

>>> client = tandem.Client("127.0.0.1:50051")
>>> trial = client.trials.start(human="medium", agent="latest", seed=3)
>>> for step in client.trials.watch(trial.id): ...
>>> df = client.datastore.samples([trial.id])   # a pandas DataFrame

Every call raises :class:`TandemError` (with the gRPC status code's name)
when the platform refuses it."""

from __future__ import annotations

import queue
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import grpc
from google.protobuf import json_format, struct_pb2

from tandem import v1

#: Action indices (0 left, 1 right, 2 front, 3 back) as the wire's enum, and back.
ACTIONS = ("left", "right", "front", "back")
_PRESETS = {"expert", "least-noisy", "medium", "random"}


class TandemError(Exception):
    """A call the platform refused: ``code`` is the gRPC status's name
    (``"INVALID_ARGUMENT"``, ``"NOT_FOUND"``, ``"UNAUTHENTICATED"``, …)."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message


def _call(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    try:
        return fn(*args, **kwargs)
    except grpc.RpcError as e:
        raise TandemError(e.code().name, e.details() or "") from None


def _stream(responses: Iterator[Any]) -> Iterator[Any]:
    try:
        yield from responses
    except grpc.RpcError as e:
        raise TandemError(e.code().name, e.details() or "") from None


def action_to_wire(index: int | None) -> int:
    """An action index (or ``None`` for no action) as ``tandem.v1.Action``."""
    if index is None:
        return v1.ACTION_UNSPECIFIED
    if not 0 <= int(index) <= 3:
        raise ValueError(f"action {index}: take 0 left, 1 right, 2 front or 3 back")
    return int(index) + 1


def action_from_wire(value: int) -> int | None:
    """``tandem.v1.Action`` as an action index, ``None`` for no action."""
    return None if value == v1.ACTION_UNSPECIFIED else value - 1


_CODE_NAMES = {code.value[0]: code.name for code in grpc.StatusCode}


def _enum_name(enum: Any, value: int, prefix: str) -> str:
    return enum.Name(value).removeprefix(prefix).lower()


class Client:
    """One connection to the platform; its parts are :attr:`trials`,
    :attr:`datastore`, :attr:`jobs` and :attr:`models`.

    ``token`` is sent as ``authorization: Bearer TOKEN`` (a platform with
    tokens refuses calls without one); ``tls=True`` (optionally with the CA's
    PEM in ``ca``) connects over TLS. ``timeout`` bounds every unary call."""

    def __init__(
        self,
        addr: str = "127.0.0.1:50051",
        token: str | None = None,
        tls: bool = False,
        ca: bytes | str | Path | None = None,
        timeout: float = 30.0,
    ) -> None:
        if tls or ca is not None:
            if isinstance(ca, (str, Path)):
                ca = Path(ca).read_bytes()
            self._channel = grpc.secure_channel(addr, grpc.ssl_channel_credentials(root_certificates=ca))
        else:
            self._channel = grpc.insecure_channel(addr)
        metadata = (("authorization", f"Bearer {token}"),) if token else ()
        self.trials = Trials(v1.OrchestratorStub(self._channel), metadata, timeout)
        self.datastore = Datastore(v1.DatastoreStub(self._channel), metadata, timeout)
        self.jobs = Jobs(v1.TrainerStub(self._channel), metadata, timeout)
        self.models = Models(v1.ModelRegistryStub(self._channel), metadata, timeout)

    def close(self) -> None:
        """Closes the connection."""
        self._channel.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class _Part:
    def __init__(self, stub: Any, metadata: tuple, timeout: float) -> None:
        self._stub = stub
        self._metadata = metadata
        self._timeout = timeout

    def _unary(self, method: str, request: Any) -> Any:
        return _call(getattr(self._stub, method), request, metadata=self._metadata, timeout=self._timeout)

    def _server_stream(self, method: str, request: Any) -> Iterator[Any]:
        return _stream(getattr(self._stub, method)(request, metadata=self._metadata))


class Trials(_Part):
    """Trials on the orchestrator: start, get, list, watch, join, stop."""

    def start(
        self,
        human: str | None = "medium",
        client: str | None = None,
        agent: str | None = "latest",
        seed: int | None = None,
        layout: list[list[int]] | None = None,
        grid: dict[str, Any] | None = None,
        c1: float = 10.0,
        c2: float = 10.0,
        override_p: float | None = None,
        r1_scale: str = "literal",
        record: bool = True,
        human_timeout_s: float | None = None,
        labels: dict[str, str] | None = None,
    ) -> v1.Trial:
        """Starts a trial. The human is a simulated ``human`` preset (expert,
        least-noisy, medium, random) or, with ``client="NAME"``, a client actor
        that joins (:meth:`join`, :meth:`play`). The agent is a model version
        (``"latest"``, ``"shared:2"``), ``"planner"``, or ``None`` for a manual
        trial. ``layout`` is ``trees[sector][ring]``; ``grid`` the n_c, n_r,
        p_max, wrap, max_steps of DESIGN §2."""
        spec = v1.TrialSpec(record=record)
        if client is not None:
            spec.human.client.name = client
        elif human is not None:
            if human not in _PRESETS:
                raise ValueError(f"human {human!r}: take one of {sorted(_PRESETS)}, or client=NAME")
            spec.human.preset = v1.HumanPreset.Value("HUMAN_PRESET_" + human.upper().replace("-", "_"))
        if agent == "planner":
            spec.agent.planner = True
        elif agent is not None:
            spec.agent.model_version = agent
        if seed is not None:
            spec.seed = seed
        if grid:
            spec.grid.CopyFrom(v1.GridConfig(**grid))
        if layout is not None:
            spec.layout.trees.extend(int(t) for sector in layout for t in sector)
        spec.assist.CopyFrom(
            v1.AssistSettings(
                c1=c1,
                c2=c2,
                override_enabled=override_p is not None,
                override_probability=override_p or 0.0,
                r1_scale=v1.R1Scale.Value("R1_SCALE_" + r1_scale.upper()),
            )
        )
        if human_timeout_s is not None:
            spec.human_timeout.FromNanoseconds(int(human_timeout_s * 1e9))
        if labels:
            spec.labels.update(labels)
        return self._unary("StartTrial", v1.StartTrialRequest(spec=spec))

    def get(self, trial_id: str) -> v1.Trial:
        """A trial by id (live, or from the datastore once it ended)."""
        return self._unary("GetTrial", v1.GetTrialRequest(id=trial_id))

    def list(self, state: str | None = None) -> list[v1.Trial]:
        """Every trial (``state``: waiting_for_human, running or ended), all pages."""
        request = v1.ListTrialsRequest(page_size=500)
        if state is not None:
            request.state = v1.TrialState.Value("TRIAL_STATE_" + state.upper())
        trials: list[v1.Trial] = []
        while True:
            page = self._unary("ListTrials", request)
            trials.extend(page.trials)
            if not page.next_page_token:
                return trials
            request.page_token = page.next_page_token

    def watch(self, trial_id: str) -> Iterator[v1.Step | v1.Trial]:
        """A trial's steps as they happen (those already taken first), then
        the ended trial."""
        for event in self._server_stream("WatchTrial", v1.WatchTrialRequest(id=trial_id)):
            kind = event.WhichOneof("kind")
            if kind == "step":
                yield event.step
            elif kind == "ended":
                yield event.ended

    def stop(self, trial_id: str) -> v1.Trial:
        """Ends a running trial (outcome ``terminated``)."""
        return self._unary("TerminateTrial", v1.TerminateTrialRequest(id=trial_id))

    def join(self, trial_id: str, name: str) -> Session:
        """Joins a trial as its client actor (the trial's ``client`` name)."""
        return Session(self._stub, self._metadata, trial_id, name)

    def play(self, trial_id: str, name: str, policy: Callable[[v1.ObservationFrame], int | None]) -> v1.Trial:
        """Joins and plays a trial to its end: ``policy`` gets each
        observation frame and returns an action index (or ``None`` for none).
        Returns the ended trial."""
        with self.join(trial_id, name) as session:
            for frame in session:
                session.act(frame.step, policy(frame))
            return session.ended


class Session:
    """A client actor's seat in a trial: iterate it for observation frames,
    answer each with :meth:`act`; :attr:`steps` collects the steps and
    :attr:`ended` the trial once it is over."""

    def __init__(self, stub: Any, metadata: tuple, trial_id: str, name: str) -> None:
        self._requests: queue.Queue = queue.Queue()
        self._requests.put(v1.JoinTrialRequest(join=v1.Join(trial_id=trial_id, name=name)))
        self._responses = stub.JoinTrial(iter(self._requests.get, None), metadata=metadata)
        self.steps: list[v1.Step] = []
        self.ended: v1.Trial | None = None

    def __iter__(self) -> Iterator[v1.ObservationFrame]:
        for response in _stream(self._responses):
            kind = response.WhichOneof("kind")
            if kind == "observation":
                yield response.observation
            elif kind == "step":
                self.steps.append(response.step)
            elif kind == "ended":
                self.ended = response.ended
                return
            elif kind == "error":
                raise TandemError(_CODE_NAMES.get(response.error.code, str(response.error.code)), response.error.message)

    def act(self, step: int, action: int | None) -> None:
        """Proposes (or, in a manual trial, takes) an action at ``step``."""
        frame = v1.HumanActionFrame(step=step, action=action_to_wire(action))
        self._requests.put(v1.JoinTrialRequest(action=frame))

    def close(self) -> None:
        """Leaves the trial."""
        self._requests.put(None)
        self._responses.cancel()

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()



def step_row(step: v1.Step) -> dict[str, Any]:
    """One recorded step as a flat row: the state before it, the three
    actions as indices (``None`` for none), rewards, event, flags, its time,
    the trees after it and ``z1_0…``."""
    row: dict[str, Any] = {
        "trial_id": step.trial_id,
        "step": step.step,
        "sector": step.state.sector,
        "ring": step.state.ring,
        "payload": step.state.payload,
        "human_action": action_from_wire(step.human_action),
        "agent_action": action_from_wire(step.agent_action),
        "executed_action": action_from_wire(step.executed_action),
        "overridden": step.overridden,
        "r1": step.r1,
        "r2": step.r2,
        "reward": step.reward,
        "event": _enum_name(v1.Event, step.event, "EVENT_"),
        "terminated": step.terminated,
        "truncated": step.truncated,
        "degraded": step.degraded,
        "time": step.time.ToDatetime() if step.HasField("time") else None,
        "trees": list(step.trees),
    }
    for i, z in enumerate(step.z1):
        row[f"z1_{i}"] = z
    return row


class Datastore(_Part):
    """The recorded trials and their steps."""

    def trials(self, kind: str | None = None, human: str | None = None, agent_version: str | None = None):
        """Recorded trials (``kind``: manual, shared, autonomous) as a pandas
        DataFrame, one row per trial with its metrics."""
        import pandas as pd

        request = v1.ListRecordedTrialsRequest(page_size=500, human=human or "", agent_version=agent_version or "")
        if kind is not None:
            request.kind = v1.TrialKind.Value("TRIAL_KIND_" + kind.upper())
        rows = []
        while True:
            page = self._unary("ListTrials", request)
            for t in page.trials:
                rows.append(
                    {
                        "id": t.id,
                        "kind": _enum_name(v1.TrialKind, t.kind, "TRIAL_KIND_"),
                        "human": t.human,
                        "agent_version": t.agent_version,
                        "steps": t.steps,
                        "ended": t.ended,
                        "return": getattr(t.metrics, "return"),
                        "score": t.metrics.score,
                        "success": t.metrics.success,
                        "ha_interactions": t.metrics.ha_interactions,
                        "aa_followed": t.metrics.aa_followed,
                        "started": t.started.ToDatetime() if t.HasField("started") else None,
                        "labels": dict(t.labels),
                        # The conditions it ran under, and its study's
                        # block (the research page's CSV has the same).
                        "seed": t.conditions.seed,
                        "c1": t.conditions.c1,
                        "c2": t.conditions.c2,
                        "override_probability": t.conditions.override_probability,
                        "human_timeout_ms": t.conditions.human_timeout_ms,
                        "tick_ms": t.conditions.tick_ms,
                        "time_scale": t.conditions.time_scale,
                        "study": t.labels.get("study", ""),
                        "block": t.labels.get("block", ""),
                        "participant": t.labels.get("participant", ""),
                    }
                )
            if not page.next_page_token:
                break
            request.page_token = page.next_page_token
        return pd.DataFrame(rows)

    def steps(self, trial_ids: list[str], follow: bool = False) -> Iterator[v1.Step]:
        """The recorded steps of these trials, in order (``follow``: keep
        streaming a running trial's steps until it ends)."""
        return self._server_stream("RetrieveSamples", v1.RetrieveSamplesRequest(trial_ids=list(trial_ids), follow=follow))

    def samples(self, trial_ids: list[str]):
        """The recorded steps of these trials as a pandas DataFrame (one row
        per step, :func:`step_row`'s columns)."""
        import pandas as pd

        rows = [step_row(s) for s in self.steps(trial_ids)]
        return pd.DataFrame(rows) if rows else pd.DataFrame(columns=list(step_row(v1.Step()).keys()))

    def delete(self, trial_ids: list[str]) -> int:
        """Deletes recorded trials; returns how many were deleted."""
        return self._unary("DeleteTrials", v1.DeleteTrialsRequest(trial_ids=list(trial_ids))).deleted


class Jobs(_Part):
    """Training jobs on the trainer (the paper's four stages)."""

    def start(
        self,
        stage: str,
        config: dict[str, Any] | None = None,
        trial_ids: list[str] | None = None,
        publish_as: str = "",
        inputs: dict[str, str] | None = None,
    ) -> v1.Job:
        """Starts a job: ``stage`` pretrain, cvae, shared or eval, with the
        stage's JSON ``config``, recorded ``trial_ids`` (cvae), the model name
        to ``publish_as`` and input model versions."""
        request = v1.StartJobRequest(
            stage=v1.Stage.Value("STAGE_" + stage.upper()),
            trial_ids=trial_ids or [],
            publish_as=publish_as,
            inputs=inputs or {},
        )
        request.config.CopyFrom(json_format.ParseDict(config or {}, struct_pb2.Struct()))
        return self._unary("StartJob", request)

    def list(self) -> list[v1.Job]:
        """Every job."""
        return list(self._unary("ListJobs", v1.ListJobsRequest()).jobs)

    def watch(self, job_id: str) -> Iterator[v1.JobProgress]:
        """A job's progress until it ends."""
        return self._server_stream("WatchJob", v1.WatchJobRequest(id=job_id))

    def cancel(self, job_id: str) -> v1.Job:
        """Cancels a queued or running job."""
        return self._unary("CancelJob", v1.CancelJobRequest(id=job_id))


class Models(_Part):
    """Model versions in the registry."""

    def list(self, name: str = "") -> list[v1.ModelVersion]:
        """Versions (of one model, or all)."""
        return list(self._unary("List", v1.ListModelsRequest(name=name)).versions)

    def download(self, name: str, version: int, dest: str | Path) -> Path:
        """Writes a version's ``manifest.json`` and ``model.safetensors``
        into ``dest`` (created), ready for :func:`tandem.load_policy`."""
        dest = Path(dest)
        dest.mkdir(parents=True, exist_ok=True)
        manifest, weights = None, bytearray()
        for chunk in self._server_stream("Get", v1.GetModelRequest(name=name, version=version)):
            if chunk.WhichOneof("kind") == "header":
                manifest = chunk.header.manifest_json
            else:
                weights.extend(chunk.data)
        if manifest is None:
            raise TandemError("DATA_LOSS", f"{name}:{version} came without its manifest")
        (dest / "manifest.json").write_text(manifest)
        (dest / "model.safetensors").write_bytes(bytes(weights))
        return dest

    def promote(self, name: str, version: int, force: bool = False) -> v1.ModelVersion:
        """Makes a version live if it passes the gate a job's candidate
        passes (scored beside the live version, it must beat it); a refusal
        raises FAILED_PRECONDITION with the verdict. ``force`` skips the
        gate, and the version's history records who did."""
        return self._unary(
            "Promote", v1.PromoteRequest(name=name, version=version, force=force)
        )

    def rollback(self, name: str) -> v1.ModelVersion:
        """Makes the previously live version live again."""
        return self._unary("Rollback", v1.RollbackRequest(name=name))
