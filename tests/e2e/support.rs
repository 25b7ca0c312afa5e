//! Starting real Tandem processes on port 0 and talking to them over gRPC.

use std::future::Future;
use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::RecvTimeoutError;
use std::time::Duration;

use command_fds::{CommandFdExt, FdMapping};
use tandem_proto::v1::datastore_client::DatastoreClient;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::studies_client::StudiesClient;
use tandem_proto::v1::trainer_client::TrainerClient;
use tandem_proto::v1::{
    self, JoinTrialRequest, RetrieveSamplesRequest, StartTrialRequest, WatchTrialRequest,
};
use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::{Channel, Endpoint};

/// How long one end-to-end test may take on two busy cores (the slowest,
/// a cVAE job over recorded trials, takes about 80 s there).
pub const LIMIT: Duration = Duration::from_secs(300);

/// How long a wait for something that takes milliseconds may last: on two
/// busy cores (a CI run's other tests, a browser) it can take seconds.
pub const PATIENCE: Duration = Duration::from_secs(30);

/// Asks `check` every 50 ms until it answers `Some`, for [`PATIENCE`] at
/// most; then fails the test saying it never saw `what`.
pub async fn eventually<T, F, Fut>(what: impl std::fmt::Display, mut check: F) -> T
where
    F: FnMut() -> Fut,
    Fut: Future<Output = Option<T>>,
{
    let deadline = tokio::time::Instant::now() + PATIENCE;
    loop {
        if let Some(found) = check().await {
            return found;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "never within {PATIENCE:?}: {what}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Runs one end-to-end test's `body` on a runtime of its own, on its own
/// thread, and fails the test if it has not finished within [`LIMIT`]: a
/// hang (a blocked read, a stream that never ends) fails here instead of
/// stalling CI. A panic in the body is the test's failure, as usual.
pub fn e2e(body: impl Future<Output = ()> + Send + 'static) {
    let (done, finished) = std::sync::mpsc::channel();
    let thread = std::thread::spawn(move || {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .expect("a runtime for the test");
        runtime.block_on(body);
        let _ = done.send(());
    });
    match finished.recv_timeout(LIMIT) {
        Ok(()) => thread.join().expect("the test thread ends"),
        Err(RecvTimeoutError::Disconnected) => match thread.join() {
            Err(panic) => std::panic::resume_unwind(panic),
            Ok(()) => unreachable!("the body finished without saying so"),
        },
        Err(RecvTimeoutError::Timeout) => panic!("the test did not finish within {LIMIT:?}"),
    }
}

/// Every service of `tandem up` in this test's own process
/// ([`tandem::App`] on free loopback ports): real gRPC and HTTP servers,
/// their addresses known from the start. Process tests ([`Process`]) remain
/// where a process is the point: signals, separate services, the CLI.
pub struct InProcess {
    app: tandem::App,
    /// The gRPC address.
    pub addr: String,
    web: String,
}

impl InProcess {
    /// `tandem up`'s services with their data in `data`.
    pub async fn up(data: &Path) -> Self {
        Self::start(&tandem::AppConfig::local(data)).await
    }

    /// The services of `config`.
    pub async fn start(config: &tandem::AppConfig) -> Self {
        let app = tandem::App::start(config)
            .await
            .expect("the platform starts");
        let addr = app.grpc.to_string();
        let web = app.web.expect("the web UI listens").to_string();
        Self { app, addr, web }
    }

    /// The web UI's address.
    pub fn web(&self) -> &str {
        &self.web
    }

    /// A channel to the gRPC services.
    pub async fn channel(&self) -> Channel {
        Endpoint::from_shared(format!("http://{}", self.addr))
            .unwrap()
            .connect()
            .await
            .expect("the platform accepts connections")
    }

    /// Stops it as SIGTERM stops `tandem up`: trials end, steps are flushed.
    pub async fn stop(self) {
        self.app.stop().await.expect("a clean stop");
    }
}

/// What a test gets of the platform [`with_platform`] started.
#[derive(Clone)]
pub struct Platform {
    /// A channel to every gRPC service.
    pub channel: Channel,
    /// The gRPC address (`HOST:PORT`).
    pub addr: String,
    /// The web UI's address (`HOST:PORT`).
    pub web: String,
}

/// Runs `test` against every service of `tandem up`, started in this
/// process with its data in a fresh directory, under the [`e2e`] watchdog;
/// then stops the services as SIGTERM would (trials end, steps flushed).
pub fn with_platform<F, Fut>(test: F)
where
    F: FnOnce(Platform) -> Fut + Send + 'static,
    Fut: Future<Output = ()> + Send,
{
    e2e(async move {
        let data = tempfile::TempDir::new().expect("a data directory");
        let up = InProcess::up(data.path()).await;
        let platform = Platform {
            channel: up.channel().await,
            addr: up.addr.clone(),
            web: up.web().to_owned(),
        };
        test(platform).await;
        up.stop().await;
    });
}

/// Runs the client command `tandem ARGS… --server ADDR` to its end (off the
/// runtime's threads) and returns what it printed and its exit status.
pub async fn cli(addr: &str, args: &[&str]) -> std::process::Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_tandem"));
    command.args(args).args(["--server", addr]);
    tokio::task::spawn_blocking(move || command.output().expect("tandem runs"))
        .await
        .expect("the command's thread ends")
}

/// Runs `command` to its end off the runtime's threads and returns what it
/// printed; fails the test, with the command's stderr and stdout, unless it
/// exits 0.
pub async fn succeeds(mut command: Command) -> std::process::Output {
    let what = format!("{command:?}");
    let output = tokio::task::spawn_blocking(move || command.output())
        .await
        .expect("the command's thread ends")
        .unwrap_or_else(|e| panic!("{what} cannot start: {e}"));
    assert!(
        output.status.success(),
        "{what} failed: {}\n{}",
        String::from_utf8_lossy(&output.stderr),
        String::from_utf8_lossy(&output.stdout)
    );
    output
}

/// A listening socket on a free loopback port and its address, to hand to
/// a process ([`Process::handed`]): the address is known before the process
/// starts, and no other process can take the port in between.
pub fn socket() -> (TcpListener, String) {
    let socket = TcpListener::bind("127.0.0.1:0").expect("a free loopback port");
    let addr = socket.local_addr().expect("a bound socket").to_string();
    (socket, addr)
}

/// A running `tandem` process; SIGTERM on drop (SIGKILL if it lingers).
pub struct Process {
    child: Child,
    /// The gRPC address it printed.
    pub addr: String,
    /// The whole line it printed first.
    pub line: String,
}

impl Process {
    /// Runs `tandem ARGS…` and waits for the line announcing its address
    /// (`… on HOST:PORT …`).
    pub fn start(args: &[&str]) -> Self {
        Self::start_with(args, &[])
    }

    /// [`Process::start`] with these environment variables set.
    pub fn start_with(args: &[&str], env: &[(&str, &str)]) -> Self {
        Self::spawn(args, env, None)
    }

    /// [`Process::start`], handing it `socket` to listen on as systemd's
    /// socket activation does (descriptor 3, `LISTEN_FDS=1`).
    pub fn handed(socket: TcpListener, args: &[&str]) -> Self {
        Self::spawn(args, &[], Some(socket))
    }

    fn spawn(args: &[&str], env: &[(&str, &str)], socket: Option<TcpListener>) -> Self {
        let mut command = Command::new(env!("CARGO_BIN_EXE_tandem"));
        command
            .args(args)
            .envs(env.iter().copied())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        if let Some(socket) = socket {
            command
                .fd_mappings(vec![FdMapping {
                    parent_fd: socket.into(),
                    child_fd: 3,
                }])
                .expect("one descriptor to hand");
            command.env("LISTEN_FDS", "1").env_remove("LISTEN_PID");
        }
        // The command holds this process's copy of the socket until dropped.
        let mut child = command.spawn().expect("tandem starts");
        drop(command);
        let stdout = child.stdout.take().expect("piped stdout");
        let mut lines = BufReader::new(stdout).lines();
        let line = lines
            .next()
            .expect("tandem prints its address")
            .expect("readable stdout");
        let addr = line
            .split_whitespace()
            .skip_while(|w| *w != "on")
            .nth(1)
            .unwrap_or_else(|| panic!("no address in {line:?}"))
            .to_owned();
        // Keep draining stdout so the process never blocks on a full pipe.
        std::thread::spawn(move || for _ in lines {});
        Self { child, addr, line }
    }

    /// The `/metrics` address its line names (`--metrics`).
    pub fn metrics(&self) -> String {
        let (_, rest) = self
            .line
            .split_once("(metrics on http://")
            .unwrap_or_else(|| panic!("no metrics address in {:?}", self.line));
        rest.split('/').next().unwrap().to_owned()
    }

    /// `tandem up` on port 0 with its data in `data`, and `extra` options.
    pub fn up(data: &Path, extra: &[&str]) -> Self {
        let data = data.to_str().unwrap();
        let base = [
            "up",
            "--grpc=127.0.0.1:0",
            "--http=127.0.0.1:0",
            "--data",
            data,
        ];
        Self::start(&[&base[..], extra].concat())
    }

    /// A channel to it.
    pub async fn channel(&self) -> Channel {
        let endpoint = Endpoint::from_shared(format!("http://{}", self.addr)).unwrap();
        eventually(format!("a connection to {}", self.addr), || async {
            endpoint.connect().await.ok()
        })
        .await
    }

    /// Sends `signal` (`STOP`, `CONT`, …).
    pub fn signal(&self, signal: &str) {
        let status = Command::new("kill")
            .args([&format!("-{signal}"), &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success(), "kill -{signal}");
    }

    /// Its process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits (up to [`PATIENCE`]) for it to exit by itself; its status.
    pub async fn exited(mut self) -> std::process::ExitStatus {
        eventually("the process exits by itself", || {
            std::future::ready(self.child.try_wait().unwrap())
        })
        .await
    }

    /// SIGKILL, as a crash or the kernel's OOM killer would, and its reaping.
    pub fn kill(mut self) {
        self.child.kill().expect("tandem is killed");
        self.child.wait().expect("tandem is reaped");
    }

    /// Sends SIGTERM and waits for a clean exit.
    pub fn stop(mut self) -> std::process::ExitStatus {
        let status = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
        for _ in 0..200 {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!("tandem did not stop within 10 s of SIGTERM");
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Opens a JoinTrial stream over `channel` (a plain channel, or one that
/// sends a token), sending `first`.
pub async fn open_join<T>(
    channel: T,
    first: JoinTrialRequest,
) -> Result<
    (
        mpsc::Sender<JoinTrialRequest>,
        tonic::Streaming<v1::JoinTrialResponse>,
    ),
    tonic::Status,
>
where
    T: tonic::client::GrpcService<tonic::body::Body>,
    T::Error: Into<tonic::codegen::StdError>,
    T::ResponseBody: tonic::codegen::Body<Data = tonic::codegen::Bytes> + Send + 'static,
    <T::ResponseBody as tonic::codegen::Body>::Error: Into<tonic::codegen::StdError> + Send,
{
    let (tx, rx) = mpsc::channel(16);
    tx.send(first).await.unwrap();
    let frames = OrchestratorClient::new(channel)
        .join_trial(ReceiverStream::new(rx))
        .await?
        .into_inner();
    Ok((tx, frames))
}

/// A preset human.
pub fn preset(p: v1::HumanPreset) -> Option<v1::HumanSpec> {
    Some(v1::HumanSpec {
        kind: Some(v1::human_spec::Kind::Preset(p as i32)),
    })
}

/// An agent of a model version.
pub fn model(version: &str) -> Option<v1::AgentSpec> {
    Some(v1::AgentSpec {
        kind: Some(v1::agent_spec::Kind::ModelVersion(version.to_owned())),
        ..Default::default()
    })
}

/// Starts a trial and collects its `WatchTrial` stream to the end.
pub async fn run_watched(
    channel: &Channel,
    spec: v1::TrialSpec,
) -> (v1::Trial, Vec<v1::Step>, v1::Trial) {
    let mut client = OrchestratorClient::new(channel.clone());
    // Services started alone load their models over gRPC a moment after
    // they start; until then a trial that needs one is UNAVAILABLE.
    let mut attempts = 0;
    let started = loop {
        match client
            .start_trial(StartTrialRequest {
                spec: Some(spec.clone()),
            })
            .await
        {
            Ok(t) => break t.into_inner(),
            Err(s) if s.code() == tonic::Code::Unavailable && attempts < 100 => {
                attempts += 1;
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            Err(s) => panic!("StartTrial: {s}"),
        }
    };
    let (steps, ended) = watch(channel, &started.id).await;
    (started, steps, ended)
}

/// A trial's `WatchTrial` stream: its steps and the final trial.
pub async fn watch(channel: &Channel, id: &str) -> (Vec<v1::Step>, v1::Trial) {
    let mut client = OrchestratorClient::new(channel.clone());
    let mut events = client
        .watch_trial(WatchTrialRequest { id: id.to_owned() })
        .await
        .unwrap()
        .into_inner();
    let mut steps = Vec::new();
    while let Some(event) = events.next().await {
        match event.unwrap().kind.unwrap() {
            v1::trial_event::Kind::Step(s) => steps.push(s),
            v1::trial_event::Kind::Ended(t) => return (steps, t),
            v1::trial_event::Kind::Durable(_) => {}
        }
    }
    panic!("the watch ended without the trial's end");
}

/// The orchestrator's answer to `GetTrial` for `id`, which must exist.
pub async fn get_trial(channel: &Channel, id: impl Into<String>) -> v1::Trial {
    OrchestratorClient::new(channel.clone())
        .get_trial(v1::GetTrialRequest { id: id.into() })
        .await
        .expect("the trial is known")
        .into_inner()
}

/// A new participant of `study` over `channel`: their code.
pub async fn enrol(channel: &Channel, study: &str) -> String {
    StudiesClient::new(channel.clone())
        .add_participants(v1::AddParticipantsRequest {
            study: study.to_owned(),
            count: 1,
        })
        .await
        .expect("the study enrols a participant")
        .into_inner()
        .participants
        .remove(0)
        .code
}

/// Terminates trial `id`, which must exist, over `channel` (a plain
/// channel, or one that sends a token); the trial as it ended.
pub async fn terminate<T>(channel: &T, id: impl Into<String>) -> v1::Trial
where
    T: tonic::client::GrpcService<tonic::body::Body> + Clone,
    T::Error: Into<tonic::codegen::StdError>,
    T::ResponseBody: tonic::codegen::Body<Data = tonic::codegen::Bytes> + Send + 'static,
    <T::ResponseBody as tonic::codegen::Body>::Error: Into<tonic::codegen::StdError> + Send,
{
    OrchestratorClient::new(channel.clone())
        .terminate_trial(v1::TerminateTrialRequest { id: id.into() })
        .await
        .expect("the trial is terminated")
        .into_inner()
}

/// Every trial the datastore has recorded, newest first.
pub async fn recorded_trials(channel: &Channel) -> Vec<v1::RecordedTrial> {
    DatastoreClient::new(channel.clone())
        .list_trials(v1::ListRecordedTrialsRequest::default())
        .await
        .expect("the datastore lists its trials")
        .into_inner()
        .trials
}

/// The recorded steps of a trial, following it until it has ended.
pub async fn recorded(channel: &Channel, id: &str) -> Vec<v1::Step> {
    samples(channel, id, true).await
}

/// The datastore's steps of trial `id`: those recorded so far, or (with
/// `follow`) every one until the trial ends.
pub async fn samples(channel: &Channel, id: &str, follow: bool) -> Vec<v1::Step> {
    let mut client = DatastoreClient::new(channel.clone());
    let stream = client
        .retrieve_samples(RetrieveSamplesRequest {
            trial_ids: vec![id.to_owned()],
            follow,
        })
        .await
        .unwrap()
        .into_inner();
    all(stream).await
}

/// Every message of a server stream, in order (any error fails the test).
pub async fn all<T>(mut stream: tonic::Streaming<T>) -> Vec<T> {
    let mut items = Vec::new();
    while let Some(item) = stream.next().await {
        items.push(item.unwrap());
    }
    items
}

/// Starts a training job and follows its progress to the end: the job as
/// the trainer lists it once done, and every progress message (the last
/// carries the final state).
pub async fn run_job(
    channel: &Channel,
    request: v1::StartJobRequest,
) -> (v1::Job, Vec<v1::JobProgress>) {
    let mut trainer = TrainerClient::new(channel.clone());
    let id = trainer.start_job(request).await.unwrap().into_inner().id;
    let progress = trainer
        .watch_job(v1::WatchJobRequest { id: id.clone() })
        .await
        .unwrap()
        .into_inner();
    let progress = all(progress).await;
    let jobs = trainer.list_jobs(v1::ListJobsRequest {}).await.unwrap();
    let done = jobs.into_inner().jobs.into_iter().find(|j| j.id == id);
    (done.expect("the job is listed"), progress)
}

/// A trial of the simulated `human` with the agent's latest model.
pub fn shared_spec(human: v1::HumanPreset) -> v1::TrialSpec {
    v1::TrialSpec {
        human: preset(human),
        agent: model("latest"),
        ..v1::TrialSpec::default()
    }
}

/// Runs a recorded shared trial (the least-noisy human with the latest
/// model) and asserts the datastore holds exactly the steps streamed.
pub async fn run_recorded_shared_trial(channel: &Channel) -> v1::Trial {
    let spec = v1::TrialSpec {
        record: true,
        ..shared_spec(v1::HumanPreset::LeastNoisy)
    };
    let (trial, steps, _) = run_watched(channel, spec).await;
    assert_same_steps(&steps, &recorded(channel, &trial.id).await);
    trial
}

/// Asserts the recorded steps are the streamed ones (timestamps are
/// microseconds in the datastore, so they are compared at that precision).
pub fn assert_same_steps(streamed: &[v1::Step], stored: &[v1::Step]) {
    assert_eq!(
        streamed.len(),
        stored.len(),
        "as many steps recorded as streamed"
    );
    for (a, b) in streamed.iter().zip(stored) {
        assert_eq!(a, b, "step {} differs", a.step);
    }
}

/// The metrics a trial's steps add up to.
pub fn metrics_of(steps: &[v1::Step]) -> v1::EpisodeMetrics {
    let mut m = v1::EpisodeMetrics::default();
    for s in steps {
        m.steps += 1;
        if s.human_action != 0 {
            m.ha_interactions += 1;
            if s.agent_action == s.human_action {
                m.aa_followed += 1;
            }
        }
        m.r#return += s.reward;
        m.score += i64::from(s.r1);
        m.success |= s.event == v1::Event::Goal as i32;
        if let Some(o) = &s.options {
            m.machine_time_s += o.motion_s + o.operation_s;
        }
    }
    m
}

/// Starts a recorded manual trial whose human is a client actor (as a
/// researcher would, for an operator to claim); its id.
pub async fn start_client_trial(channel: &Channel) -> String {
    OrchestratorClient::new(channel.clone())
        .start_trial(StartTrialRequest {
            spec: Some(v1::TrialSpec {
                human: Some(v1::HumanSpec {
                    kind: Some(v1::human_spec::Kind::Client(v1::ClientHuman {
                        name: String::new(),
                    })),
                }),
                record: true,
                ..v1::TrialSpec::default()
            }),
        })
        .await
        .unwrap()
        .into_inner()
        .id
}

/// A fresh PostgreSQL database on the test server (`./dev test` makes sure
/// one runs; `TANDEM_TEST_POSTGRES_URL` points elsewhere).
pub struct FreshDatabase {
    /// Its URL.
    pub url: String,
    database: tandem::platform::ScratchDatabase,
}

impl FreshDatabase {
    /// Creates `PREFIX_PID` (dropping a leftover of that name first).
    pub async fn create(prefix: &str) -> Self {
        let base = std::env::var("TANDEM_TEST_POSTGRES_URL")
            .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/postgres".to_owned());
        let database = tandem::platform::ScratchDatabase::create(&base, prefix)
            .await
            .unwrap_or_else(|e| {
                panic!(
                    "PostgreSQL at {base} is needed for this test (./dev test starts one): {e:#}"
                )
            });
        let url = database.url().to_string();
        Self { url, database }
    }

    /// Drops it, whoever is still connected.
    pub async fn remove(self) {
        self.database.drop_it().await.unwrap();
    }
}
