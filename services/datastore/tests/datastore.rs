//! The same datastore suite on SQLite and on a real PostgreSQL server.
//!
//! PostgreSQL comes from `TANDEM_TEST_POSTGRES_URL` (default
//! `postgres://postgres@127.0.0.1:5432/postgres`, which `./dev test` makes
//! sure is running); each test creates and drops its own database.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use sqlx::Row;
use tandem_datastore::{
    Backend, Datastore, DatastoreError, StepCount, StepRow, TrialEnd, TrialFilter, TrialRow,
};
use tandem_env::{Action, EpisodeMetrics, Observation, Operation, OptionStep};
use tandem_proto::names::from_name;
use tandem_proto::v1;
use tempfile::TempDir;

fn trial(id: &str, kind: &str, human: &str, started_us: i64) -> TrialRow {
    TrialRow {
        id: id.to_owned(),
        kind: from_name(kind),
        human: human.to_owned(),
        agent_version: if kind == "manual" {
            String::new()
        } else {
            "shared:1".to_owned()
        },
        spec_json: r#"{"seed": 3}"#.to_owned(),
        layout: vec![0, 2, 0, 1],
        started_us,
        ended_us: None,
        outcome: None,
        metrics: None,
        error: None,
    }
}

fn step(trial_id: &str, step: u32) -> StepRow {
    StepRow {
        trial_id: trial_id.to_owned(),
        step,
        state: Observation {
            pos: [1, 0],
            payload: 2,
            s3: vec![-1, 3, -1, 7],
        },
        trees: vec![0, 1, 0, 1],
        // Rows from before `after` was kept have none: both round-trip.
        after: (step % 2 == 0).then(|| Observation {
            pos: [2, 0],
            payload: 3,
            s3: vec![-1, -1, -1, 5],
        }),
        // Likewise rows from before options: both round-trip.
        options: (step % 3 != 1).then_some(OptionStep {
            action: Action::Front,
            from: (1, 0),
            to: (2, 0),
            motion_s: 1.25 + f64::from(step),
            operation: Operation::Cut { trees: 2 },
            operation_s: 4.0,
            reward: -7,
        }),
        human_action: if step % 3 == 0 { -1 } else { (step % 4) as i8 },
        // Steps without an agent (manual trials) have none.
        agent_action: (step % 6 != 5).then_some(2),
        executed_action: 2,
        overridden: step % 5 == 0,
        z1: vec![0.5, -1.25, 0.0, 2.0, 1.0e-3],
        r1: -7,
        r2: -1.0,
        reward: -80.0,
        event: v1::Event::Move,
        terminated: false,
        truncated: step == 99,
        time_us: 1_000_000 + i64::from(step),
        degraded: step % 7 == 3,
    }
}

async fn suite(store: &Datastore) {
    store
        .insert_trial(&trial("a", "manual", "alice", 100))
        .await
        .unwrap();
    store
        .insert_trial(&trial("b", "shared", "medium", 200))
        .await
        .unwrap();
    store
        .insert_trial(&trial("c", "shared", "alice", 300))
        .await
        .unwrap();
    let dup = store
        .insert_trial(&trial("a", "manual", "alice", 100))
        .await
        .unwrap_err();
    assert!(matches!(dup, DatastoreError::Conflict(_)), "{dup}");

    let steps: Vec<StepRow> = (0..100).map(|i| step("b", i)).collect();
    store.append_steps(&steps[..60]).await.unwrap();
    store.append_steps(&steps[60..]).await.unwrap();
    // Everything comes back exactly, in order.
    assert_eq!(store.steps("b", 0).await.unwrap(), steps);
    assert_eq!(store.steps("b", 95).await.unwrap(), steps[95..].to_vec());
    // A batch with a step already recorded is refused whole.
    let retry = vec![step("b", 100), step("b", 50)];
    assert!(matches!(
        store.append_steps(&retry).await.unwrap_err(),
        DatastoreError::Conflict(_)
    ));
    assert_eq!(store.steps("b", 100).await.unwrap(), vec![]);
    // Steps of an unknown trial are refused, never silently attached.
    let orphan = store.append_steps(&[step("nope", 0)]).await.unwrap_err();
    assert!(matches!(orphan, DatastoreError::Conflict(_)), "{orphan}");
    // The integrity counts: trial b's 100 steps, once each, 0 to 99.
    let counts = store.step_counts().await.unwrap();
    assert_eq!(
        counts,
        vec![StepCount {
            trial_id: "b".into(),
            rows: 100,
            distinct: 100,
            last: 99,
        }]
    );

    let metrics = EpisodeMetrics {
        steps: 100,
        ha_interactions: 66,
        aa_followed: 40,
        return_: -8000.0,
        success: false,
        machine_time_s: 312.75,
        score: -800,
    };
    store
        .end_trial("b", 5_000, v1::TrialOutcome::Truncated, &metrics)
        .await
        .unwrap();
    let b = store.trial("b").await.unwrap();
    assert_eq!(
        (b.ended_us, b.outcome, b.metrics),
        (
            Some(5_000),
            Some(v1::TrialOutcome::Truncated),
            Some(metrics)
        )
    );
    assert_eq!(b.layout, vec![0, 2, 0, 1]);
    assert_eq!(
        b.error, None,
        "a trial that ended by the rules has no error"
    );
    assert!(matches!(
        store
            .end_trial("zz", 1, v1::TrialOutcome::Goal, &metrics)
            .await,
        Err(DatastoreError::UnknownTrial(_))
    ));
    assert!(matches!(
        store.trial("zz").await,
        Err(DatastoreError::UnknownTrial(_))
    ));

    let ids = |rows: Vec<TrialRow>| rows.into_iter().map(|t| t.id).collect::<Vec<_>>();
    let all = store.list_trials(&TrialFilter::default()).await.unwrap();
    assert_eq!(ids(all), ["c", "b", "a"], "newest first");
    let alice = TrialFilter {
        human: Some("alice".into()),
        ..TrialFilter::default()
    };
    assert_eq!(ids(store.list_trials(&alice).await.unwrap()), ["c", "a"]);
    let shared_before_300 = TrialFilter {
        kind: Some(v1::TrialKind::Shared),
        started_before_us: Some(300),
        ..TrialFilter::default()
    };
    assert_eq!(
        ids(store.list_trials(&shared_before_300).await.unwrap()),
        ["b"]
    );
    let window = TrialFilter {
        started_after_us: Some(150),
        agent_version: Some("shared:1".into()),
        limit: Some(1),
        ..TrialFilter::default()
    };
    assert_eq!(ids(store.list_trials(&window).await.unwrap()), ["c"]);

    assert_eq!(
        store
            .delete_trials(&["b".into(), "missing".into()])
            .await
            .unwrap(),
        1
    );
    assert_eq!(store.steps("b", 0).await.unwrap(), vec![]);
    assert_eq!(
        ids(store.list_trials(&TrialFilter::default()).await.unwrap()),
        ["c", "a"]
    );

    // Trials left open (their orchestrator crashed) end as interrupted,
    // with their steps' metrics and the reason; once.
    let kept: Vec<StepRow> = (0..3).map(|i| step("c", i)).collect();
    store.append_steps(&kept).await.unwrap();
    let mut interrupted = store.open_trials().await.unwrap();
    interrupted.sort();
    assert_eq!(interrupted, ["a", "c"]);
    store.interrupt(&interrupted, 7_000).await.unwrap();
    let c = store.trial("c").await.unwrap();
    // Never before a step it holds: "c"'s last is stamped 1_000_002.
    assert_eq!(
        (c.ended_us, c.outcome),
        (Some(1_000_002), Some(v1::TrialOutcome::Interrupted))
    );
    assert_eq!(store.trial("a").await.unwrap().ended_us, Some(7_000));
    // Steps 0, 1, 2: humans -1, 1, 2 against the agent's 2; options on
    // steps 0 and 2 (1.25 + 4 and 3.25 + 4 s).
    let m = c.metrics.unwrap();
    assert_eq!(
        (
            m.steps,
            m.ha_interactions,
            m.aa_followed,
            m.return_,
            m.success
        ),
        (3, 2, 1, -240.0, false)
    );
    assert!(
        (m.machine_time_s - 12.5).abs() < 1e-9,
        "{}",
        m.machine_time_s
    );
    assert!(
        c.error.as_deref().is_some_and(|e| e.contains("stopped")),
        "{:?}",
        c.error
    );
    assert_eq!(store.trial("a").await.unwrap().metrics.unwrap().steps, 0);
    assert!(store.open_trials().await.unwrap().is_empty());
    // Marking an ended trial again keeps its end.
    store.interrupt(&["c".to_owned()], 2_000_000).await.unwrap();
    assert_eq!(store.trial("c").await.unwrap().ended_us, Some(1_000_002));
}

#[tokio::test]
async fn sqlite_datastore() {
    let dir = TempDir::new().unwrap();
    let url = format!("sqlite://{}", dir.path().join("tandem.db").display());
    let store = Datastore::connect(&url).await.unwrap();
    assert_eq!(store.backend(), Backend::Sqlite);
    suite(&store).await;
    sqlx::any::install_default_drivers();
    let raw = sqlx::AnyPool::connect(&url).await.unwrap();
    let mode: (String,) = sqlx::query_as("PRAGMA journal_mode")
        .fetch_one(&raw)
        .await
        .unwrap();
    assert_eq!(mode.0, "wal");
    raw.close().await;
    store
        .append_steps(&[step("a", 0), step("a", 1)])
        .await
        .unwrap();
    store.close().await;
    // Durable: a new process (a new pool) sees everything.
    let again = Datastore::connect(&url).await.unwrap();
    assert_eq!(again.steps("a", 0).await.unwrap().len(), 2);
    assert_eq!(
        again
            .list_trials(&TrialFilter::default())
            .await
            .unwrap()
            .len(),
        2
    );
}

/// A kind, outcome or event column holding a name this build does not know
/// (another version's, or a hand edit) reads as corrupt, naming it, not as
/// an unspecified value; the columns hold the names people read.
#[tokio::test]
async fn unknown_enum_names_in_the_tables_read_as_corrupt() {
    let dir = TempDir::new().unwrap();
    let url = format!("sqlite://{}", dir.path().join("tandem.db").display());
    let store = Datastore::connect(&url).await.unwrap();
    store
        .insert_trial(&trial("t", "shared", "medium", 1))
        .await
        .unwrap();
    store.append_steps(&[step("t", 0)]).await.unwrap();
    store
        .end_trial("t", 2, v1::TrialOutcome::Goal, &EpisodeMetrics::default())
        .await
        .unwrap();
    sqlx::any::install_default_drivers();
    let raw = sqlx::AnyPool::connect(&url).await.unwrap();
    let text: (String, String, String) = sqlx::query_as(
        "SELECT t.kind, t.outcome, s.event FROM trials t JOIN steps s ON s.trial_id = t.id",
    )
    .fetch_one(&raw)
    .await
    .unwrap();
    assert_eq!(text, ("shared".into(), "goal".into(), "move".into()));
    let corrupt = |e: DatastoreError, what: &str| match e {
        DatastoreError::Corrupt(m) => assert!(m.contains(what), "{m}"),
        other => panic!("expected Corrupt, got {other:?}"),
    };
    for (sql, what) in [
        ("UPDATE trials SET kind = 'hybrid'", "hybrid"),
        ("UPDATE trials SET kind = 'shared', outcome = 'won'", "won"),
    ] {
        sqlx::query(sql).execute(&raw).await.unwrap();
        corrupt(store.trial("t").await.unwrap_err(), what);
    }
    sqlx::query("UPDATE steps SET event = 'teleport'")
        .execute(&raw)
        .await
        .unwrap();
    corrupt(store.steps("t", 0).await.unwrap_err(), "teleport");
    raw.close().await;
}

/// What the bulk writes must carry through unchanged: the characters that
/// end a column or a row in PostgreSQL's `COPY` text (tab, newline, carriage
/// return) and its escape (backslash), in a trial id, NULLs beside them,
/// and floats at their edges.
async fn exact(store: &Datastore) {
    let odd = "tab\there\\back\\N\nline\r\\tend";
    store
        .insert_trial(&trial(odd, "shared", "medium", 400))
        .await
        .unwrap();
    let mut edge = step(odd, 1);
    edge.event = v1::Event::OutOfBounds;
    edge.agent_action = None;
    edge.after = None;
    edge.options = None;
    edge.r2 = 0.1 + 0.2;
    edge.reward = -1.0e-300;
    edge.z1 = vec![f32::MIN_POSITIVE, -0.0, 3.4e38, 1.0 / 3.0];
    let steps = vec![step(odd, 0), edge];
    store.append_steps(&steps).await.unwrap();
    assert_eq!(store.steps(odd, 0).await.unwrap(), steps);
}

#[tokio::test]
async fn sqlite_keeps_text_and_floats_exactly() {
    let dir = TempDir::new().unwrap();
    let url = format!("sqlite://{}", dir.path().join("tandem.db").display());
    let store = Datastore::connect(&url).await.unwrap();
    exact(&store).await;
    store.close().await;
}

#[tokio::test]
async fn postgres_keeps_text_and_floats_exactly() {
    let (admin, name, url) = fresh_postgres().await;
    let store = Datastore::connect(&url).await.unwrap();
    exact(&store).await;
    store.close().await;
    drop_database(&admin, &name).await;
}

/// A fresh database on the test server (`./dev test` makes sure one runs):
/// the server's admin pool, the database's name and its URL.
async fn fresh_postgres() -> (sqlx::AnyPool, String, String) {
    let base = std::env::var("TANDEM_TEST_POSTGRES_URL")
        .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/postgres".to_owned());
    sqlx::any::install_default_drivers();
    let admin = sqlx::AnyPool::connect(&base).await.unwrap_or_else(|e| {
        panic!("PostgreSQL at {base} is needed for this test (./dev test starts one): {e}")
    });
    // Tests of this binary run at once, and the clock can give two of them
    // the same reading: a counter keeps their names apart.
    static CREATED: AtomicU64 = AtomicU64::new(0);
    let name = format!(
        "tandem_test_{}_{}_{}",
        std::process::id(),
        CREATED.fetch_add(1, Ordering::Relaxed),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos()
    );
    sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}")))
        .execute(&admin)
        .await
        .unwrap();
    let url = match base.rsplit_once('/') {
        Some((server, _)) => format!("{server}/{name}"),
        None => unreachable!(),
    };
    (admin, name, url)
}

async fn drop_database(admin: &sqlx::AnyPool, name: &str) {
    sqlx::query(sqlx::AssertSqlSafe(format!("DROP DATABASE {name}")))
        .execute(admin)
        .await
        .unwrap();
}

#[tokio::test]
async fn postgres_datastore() {
    let (admin, name, url) = fresh_postgres().await;
    let store = Datastore::connect(&url).await.unwrap();
    assert_eq!(store.backend(), Backend::Postgres);
    suite(&store).await;
    store.close().await;
    drop_database(&admin, &name).await;
}

/// The datastore speaks TLS to PostgreSQL (rustls): `sslmode=require`
/// encrypts the datastore's connections (the server's own view,
/// `pg_stat_ssl`, says so) and the suite passes over them; `verify-full`
/// refuses a server whose certificate no trusted root signed (the test
/// server's is self-signed), with the reason.
#[tokio::test]
async fn postgres_over_tls_and_an_untrusted_server_is_refused() {
    let (admin, name, url) = fresh_postgres().await;
    let ssl: String = sqlx::query_scalar("SHOW ssl")
        .fetch_one(&admin)
        .await
        .unwrap();
    assert_eq!(
        ssl, "on",
        "the test server must have TLS on (Debian's has, with its snakeoil certificate)"
    );
    let store = Datastore::connect(&format!("{url}?sslmode=require"))
        .await
        .unwrap();
    let encrypted: i64 = sqlx::query_scalar(
        "SELECT count(*) FROM pg_stat_ssl JOIN pg_stat_activity USING (pid) \
         WHERE datname = $1 AND ssl",
    )
    .bind(&name)
    .fetch_one(&admin)
    .await
    .unwrap();
    let plain: i64 = sqlx::query_scalar(
        "SELECT count(*) FROM pg_stat_ssl JOIN pg_stat_activity USING (pid) \
         WHERE datname = $1 AND NOT ssl",
    )
    .bind(&name)
    .fetch_one(&admin)
    .await
    .unwrap();
    assert!(
        encrypted >= 1 && plain == 0,
        "{encrypted} encrypted, {plain} plain"
    );
    suite(&store).await;
    store.close().await;
    let refused = Datastore::connect(&format!("{url}?sslmode=verify-full"))
        .await
        .unwrap_err();
    let said = refused.to_string();
    assert!(said.to_lowercase().contains("certificate"), "{said}");
    drop_database(&admin, &name).await;
}

/// `HOST:PORT` of the PostgreSQL server `url` names.
fn server_of(url: &str) -> String {
    let server = url::Url::parse(url).unwrap();
    format!(
        "{}:{}",
        server.host_str().unwrap(),
        server.port().unwrap_or(5432)
    )
}

/// `url`, reaching its server through the proxy at `proxy`.
fn via(proxy: std::net::SocketAddr, url: &str) -> url::Url {
    let mut through = url::Url::parse(url).unwrap();
    through.set_port(Some(proxy.port())).unwrap();
    through.set_host(Some("127.0.0.1")).unwrap();
    through
}

/// A TCP proxy in front of the database that can be cut: every connection
/// through it closed and new ones refused, as a server restart or a network
/// fault does.
struct Proxy {
    addr: std::net::SocketAddr,
    up: Arc<AtomicBool>,
    links: Arc<std::sync::Mutex<Vec<tokio::task::JoinHandle<()>>>>,
}

impl Proxy {
    async fn to(target: String) -> Self {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let up = Arc::new(AtomicBool::new(true));
        let links = Arc::new(std::sync::Mutex::new(Vec::new()));
        let (open, held) = (Arc::clone(&up), Arc::clone(&links));
        tokio::spawn(async move {
            while let Ok((mut client, _)) = listener.accept().await {
                if !open.load(Ordering::SeqCst) {
                    continue; // dropped: the connection is refused
                }
                let target = target.clone();
                held.lock().unwrap().push(tokio::spawn(async move {
                    if let Ok(mut server) = tokio::net::TcpStream::connect(&target).await {
                        let _ = tokio::io::copy_bidirectional(&mut client, &mut server).await;
                    }
                }));
            }
        });
        Self { addr, up, links }
    }

    fn cut(&self) {
        self.up.store(false, Ordering::SeqCst);
        for link in self.links.lock().unwrap().drain(..) {
            link.abort();
        }
    }

    fn restore(&self) {
        self.up.store(true, Ordering::SeqCst);
    }
}

/// PostgreSQL gone for 20 s (issue 13: such an outage lost whole trials):
/// the writer keeps the records and writes them once it is back; nothing is
/// lost, nothing written twice.
#[tokio::test]
async fn records_queued_during_a_database_outage_are_written_when_it_returns() {
    use tandem_datastore::{Record, Recorder};
    let (admin, name, url) = fresh_postgres().await;
    let proxy = Proxy::to(server_of(&url)).await;
    let through = via(proxy.addr, &url);
    let store = Datastore::connect(through.as_str()).await.unwrap();
    let (recorder, writer) = Recorder::start(store.clone());
    for id in ["x", "y"] {
        recorder
            .insert_trial(trial(id, "shared", "medium", 1))
            .await
            .unwrap();
    }
    let durable = recorder.track("x");
    recorder.send(Record::Step(Box::new(step("x", 0)))).await;
    assert!(recorder.flush().await);
    assert_eq!(*durable.borrow(), 1, "x's first step is committed");
    proxy.cut();
    for id in ["x", "y"] {
        let from = u32::from(id == "x");
        for i in from..100 {
            recorder.send(Record::Step(Box::new(step(id, i)))).await;
        }
        recorder
            .send(Record::End(TrialEnd {
                id: id.to_owned(),
                ended_us: 9,
                outcome: v1::TrialOutcome::Truncated,
                metrics: EpisodeMetrics::default(),
                error: String::new(),
            }))
            .await;
    }
    // The outage: 20 s, as issue 13 measured it (longer than the writer's
    // first attempts and their backoff together).
    tokio::time::sleep(std::time::Duration::from_secs(20)).await;
    // Queued is not committed: none of the steps sent since counts.
    assert_eq!(*durable.borrow(), 1);
    proxy.restore();
    recorder.close(writer).await;
    assert_eq!(*durable.borrow(), 100, "all of x's steps, once written");
    store.close().await;
    let direct = Datastore::connect(&url).await.unwrap();
    for id in ["x", "y"] {
        let steps = direct.steps(id, 0).await.unwrap();
        assert_eq!(
            steps.iter().map(|s| s.step).collect::<Vec<_>>(),
            (0..100).collect::<Vec<_>>(),
            "trial {id}: every step, once, in order"
        );
        assert_eq!(
            direct.trial(id).await.unwrap().outcome,
            Some(v1::TrialOutcome::Truncated)
        );
    }
    direct.close().await;
    drop_database(&admin, &name).await;
}

#[tokio::test]
async fn unsupported_urls_are_refused() {
    let err = Datastore::connect("mysql://localhost/x").await.unwrap_err();
    assert!(matches!(err, DatastoreError::UnsupportedUrl(_)), "{err}");
}

#[tokio::test]
async fn the_writer_batches_everything_and_a_refused_record_costs_only_its_trial() {
    use tandem_datastore::{Record, Recorder};
    let dir = TempDir::new().unwrap();
    let url = format!("sqlite://{}", dir.path().join("w.db").display());
    let store = Datastore::connect(&url).await.unwrap();
    let (recorder, writer) = Recorder::start(store.clone());
    // Trial rows go through the writer and are committed when this returns.
    recorder
        .insert_trial(trial("a", "shared", "medium", 1))
        .await
        .unwrap();
    recorder
        .insert_trial(trial("b", "shared", "medium", 2))
        .await
        .unwrap();
    assert_eq!(store.trial("a").await.unwrap().id, "a");
    let again = recorder
        .insert_trial(trial("a", "shared", "medium", 3))
        .await
        .unwrap_err();
    assert!(matches!(again, DatastoreError::Conflict(_)), "{again}");
    // Steps of a, of a trial that is not recorded, and of b, then both
    // ends: whatever batches they fall into, a and b keep everything.
    for i in 0..150 {
        recorder.send(Record::Step(Box::new(step("a", i)))).await;
        recorder
            .send(Record::Step(Box::new(step("ghost", i))))
            .await;
        recorder.send(Record::Step(Box::new(step("b", i)))).await;
    }
    let metrics = EpisodeMetrics {
        steps: 150,
        ..EpisodeMetrics::default()
    };
    for id in ["a", "b"] {
        recorder
            .send(Record::End(TrialEnd {
                id: id.to_owned(),
                ended_us: 9,
                outcome: v1::TrialOutcome::Truncated,
                metrics,
                error: String::new(),
            }))
            .await;
    }
    recorder.close(writer).await;
    for id in ["a", "b"] {
        let steps = store.steps(id, 0).await.unwrap();
        assert_eq!(steps, (0..150).map(|i| step(id, i)).collect::<Vec<_>>());
        let t = store.trial(id).await.unwrap();
        assert_eq!(
            (t.ended_us, t.outcome),
            (Some(9), Some(v1::TrialOutcome::Truncated))
        );
    }
    assert!(store.steps("ghost", 0).await.unwrap().is_empty());
}

/// Leases on the datastore at `url` (issue 33): one sole holder, named when
/// a second is refused; no replica beside it; one holder a replica name; a
/// released lease taken again; and a replica that stalls past its lease is
/// taken over by a live one, which ends its open trial as interrupted, after
/// which the database refuses the stale holder's writes and renewal (its
/// fence), and it knows its lease lost.
async fn leases(url: &str) {
    use std::time::Duration;
    use tandem_datastore::Claim;
    let (a, b) = (
        Datastore::connect(url).await.unwrap(),
        Datastore::connect(url).await.unwrap(),
    );
    let claim = |name: Option<&str>, lease: Duration| Claim {
        name: name.map(str::to_owned),
        address: name.map_or(String::new(), |n| format!("http://{n}:1")),
        lease,
    };
    let long = Duration::from_secs(60);
    let (sole, _) = a.claim(&claim(None, long)).await.unwrap();
    for other in [claim(None, long), claim(Some("r1"), long)] {
        let refused = b.claim(&other).await.unwrap_err();
        assert!(matches!(refused, DatastoreError::Held(_)), "{refused}");
        let said = refused.to_string();
        assert!(
            said.contains("sole orchestrator")
                && said.contains(&format!("pid {}", std::process::id())),
            "{said}"
        );
    }
    sole.release().await.unwrap();

    let short = Duration::from_millis(400);
    let (r1, interrupted) = a.claim(&claim(Some("r1"), short)).await.unwrap();
    assert!(interrupted.is_empty());
    let same = b.claim(&claim(Some("r1"), long)).await.unwrap_err();
    assert!(same.to_string().contains("replica \"r1\""), "{same}");
    let (r2, _) = b.claim(&claim(Some("r2"), long)).await.unwrap();
    assert!(r2.epoch() > r1.epoch(), "epochs grow");
    assert!(matches!(
        a.claim(&claim(None, long)).await.unwrap_err(),
        DatastoreError::Held(_)
    ));
    // Its step is stamped a minute ahead of the sweeper's clock (as one
    // committed while the sweeper's transaction waited on the fence is
    // stamped after the sweeper read its clock).
    let ahead = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_micros() as i64
        + 60_000_000;
    r1.store()
        .write(
            &[trial("r1.t", "shared", "medium", 1)],
            &[StepRow {
                time_us: ahead,
                ..step("r1.t", 0)
            }],
            &[],
        )
        .await
        .unwrap();
    r2.store()
        .write(
            &[trial("r2.t", "shared", "medium", 2)],
            &[step("r2.t", 0)],
            &[],
        )
        .await
        .unwrap();
    assert!(r2.keep().await.unwrap().is_empty(), "r1's lease holds");

    // r1 stalls past its lease: r2's next renewal takes its trial over.
    tokio::time::sleep(short * 2).await;
    assert_eq!(r2.keep().await.unwrap(), ["r1.t"]);
    let t = b.trial("r1.t").await.unwrap();
    assert_eq!(t.outcome, Some(v1::TrialOutcome::Interrupted));
    assert_eq!(t.ended_us, Some(ahead), "not before the step it holds");
    assert_eq!(b.open_trials().await.unwrap(), ["r2.t"]);

    // Back, r1 is refused by the database, writes and renewal alike.
    assert!(!r1.lost().is_cancelled());
    let fenced = r1
        .store()
        .write(&[], &[step("r1.t", 1)], &[])
        .await
        .unwrap_err();
    assert!(matches!(fenced, DatastoreError::Fenced(_)), "{fenced}");
    assert!(r1.lost().is_cancelled(), "r1 knows its lease lost");
    assert!(matches!(r1.keep().await, Err(DatastoreError::Fenced(_))));
    assert_eq!(
        b.steps("r1.t", 0).await.unwrap().len(),
        1,
        "nothing after the end"
    );
    assert_eq!(b.trial("r1.t").await.unwrap().ended_us, t.ended_us);
    // r2 writes on, and ends its trial.
    let end = TrialEnd {
        id: "r2.t".into(),
        ended_us: 9_000,
        outcome: v1::TrialOutcome::Terminated,
        metrics: EpisodeMetrics::default(),
        error: String::new(),
    };
    r2.store()
        .write(&[], &[step("r2.t", 1)], &[end])
        .await
        .unwrap();

    // Who wrote what, read back with plain SQL: r1.t was created and
    // stepped under r1's epoch and ended once, under r2's (the takeover);
    // r2.t is all r2's, ended once.
    let raw = sqlx::AnyPool::connect(url).await.unwrap();
    for (id, creator, ender) in [
        ("r1.t", r1.epoch(), r2.epoch()),
        ("r2.t", r2.epoch(), r2.epoch()),
    ] {
        let row = sqlx::query(
            "SELECT epoch, end_epoch, CAST(ends AS BIGINT) AS ends FROM trials WHERE id = $1",
        )
        .bind(id)
        .fetch_one(&raw)
        .await
        .unwrap();
        let got: (i64, Option<i64>, i64) = (
            row.try_get("epoch").unwrap(),
            row.try_get("end_epoch").unwrap(),
            row.try_get("ends").unwrap(),
        );
        assert_eq!(got, (creator, Some(ender), 1), "{id}");
        let epochs: Vec<i64> = sqlx::query_scalar("SELECT epoch FROM steps WHERE trial_id = $1")
            .bind(id)
            .fetch_all(&raw)
            .await
            .unwrap();
        assert!(
            !epochs.is_empty() && epochs.iter().all(|e| *e == creator),
            "{id}: {epochs:?}"
        );
    }
    raw.close().await;
    r2.release().await.unwrap();
    a.close().await;
    b.close().await;
}

#[tokio::test]
async fn sqlite_leases_fence_a_stale_holder() {
    let dir = TempDir::new().unwrap();
    leases(&format!("sqlite://{}", dir.path().join("l.db").display())).await;
}

#[tokio::test]
async fn postgres_leases_fence_a_stale_holder() {
    let (admin, name, url) = fresh_postgres().await;
    leases(&url).await;
    drop_database(&admin, &name).await;
}

/// A batch written again under its id (a retry) is found written, on
/// either backend: nothing twice, no conflict.
async fn batch_ids(store: &Datastore) {
    use tandem_datastore::Written;
    let (trials, steps) = (
        [trial("w", "shared", "medium", 1)],
        (0..70).map(|i| step("w", i)).collect::<Vec<_>>(),
    );
    for expected in [Written::Now, Written::Before] {
        assert_eq!(
            store
                .write_batch("batch-1", &trials, &steps, &[])
                .await
                .unwrap(),
            expected
        );
    }
    assert_eq!(store.steps("w", 0).await.unwrap(), steps);
    // Another batch with the same rows is another write: a conflict.
    assert!(matches!(
        store.write_batch("batch-2", &trials, &[], &[]).await,
        Err(DatastoreError::Conflict(_))
    ));
}

#[tokio::test]
async fn sqlite_batch_ids_make_a_retry_idempotent() {
    let dir = TempDir::new().unwrap();
    let store = Datastore::connect(&format!("sqlite://{}", dir.path().join("b.db").display()))
        .await
        .unwrap();
    batch_ids(&store).await;
    store.close().await;
}

#[tokio::test]
async fn postgres_batch_ids_make_a_retry_idempotent() {
    let (admin, name, url) = fresh_postgres().await;
    let store = Datastore::connect(&url).await.unwrap();
    batch_ids(&store).await;
    store.close().await;
    drop_database(&admin, &name).await;
}

/// A TCP proxy in front of PostgreSQL that, when armed, passes the next
/// `COMMIT` on to the server and then drops the connection instead of
/// passing the server's answer back: the commit happened, and the client
/// cannot know (issue 33, finding 3).
struct LosesCommitAnswers {
    addr: std::net::SocketAddr,
    armed: Arc<AtomicBool>,
    lost: Arc<AtomicU64>,
}

impl LosesCommitAnswers {
    async fn to(target: String) -> Self {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let armed = Arc::new(AtomicBool::new(false));
        let lost = Arc::new(AtomicU64::new(0));
        let (arm, count) = (Arc::clone(&armed), Arc::clone(&lost));
        tokio::spawn(async move {
            while let Ok((client, _)) = listener.accept().await {
                let Ok(server) = tokio::net::TcpStream::connect(&target).await else {
                    continue;
                };
                let (arm, count) = (Arc::clone(&arm), Arc::clone(&count));
                tokio::spawn(async move {
                    let (mut client_in, mut client_out) = client.into_split();
                    let (mut server_in, mut server_out) = server.into_split();
                    let losing = Arc::new(AtomicBool::new(false));
                    let lose = Arc::clone(&losing);
                    let up = async move {
                        let mut buf = vec![0u8; 1 << 16];
                        loop {
                            let n = client_in.read(&mut buf).await.unwrap_or(0);
                            if n == 0 {
                                return;
                            }
                            // A simple-protocol `COMMIT` (sqlx ends every
                            // transaction so).
                            if buf[..n].windows(7).any(|w| w == b"COMMIT\0")
                                && arm.swap(false, Ordering::SeqCst)
                            {
                                lose.store(true, Ordering::SeqCst);
                            }
                            if server_out.write_all(&buf[..n]).await.is_err() {
                                return;
                            }
                        }
                    };
                    let down = async move {
                        let mut buf = vec![0u8; 1 << 16];
                        loop {
                            let n = server_in.read(&mut buf).await.unwrap_or(0);
                            if n == 0 {
                                return;
                            }
                            if losing.load(Ordering::SeqCst) {
                                count.fetch_add(1, Ordering::SeqCst);
                                return; // the answer dropped, the link cut
                            }
                            if client_out.write_all(&buf[..n]).await.is_err() {
                                return;
                            }
                        }
                    };
                    tokio::select! {
                        () = up => {}
                        () = down => {}
                    }
                });
            }
        });
        Self { addr, armed, lost }
    }

    fn lose_next_commit_answer(&self) {
        self.armed.store(true, Ordering::SeqCst);
    }

    fn lost(&self) -> u64 {
        self.lost.load(Ordering::SeqCst)
    }
}

/// Finding 3 of issue 33: a StartTrial whose trial row was committed but
/// whose answer was lost was answered ALREADY_EXISTS (the retry hit the
/// stored row), and a batch of steps so committed was logged as not
/// written. Now the retry finds its batch id: the trial is recorded, its
/// steps are durable, once each.
#[tokio::test]
async fn a_batch_whose_commit_answer_is_lost_is_done_once_not_a_conflict() {
    use tandem_datastore::{Record, Recorder};
    let (admin, name, url) = fresh_postgres().await;
    let proxy = LosesCommitAnswers::to(server_of(&url)).await;
    let mut through = via(proxy.addr, &url);
    // In the clear, so the proxy can see the COMMIT go by.
    through.set_query(Some("sslmode=disable"));
    let store = Datastore::connect(through.as_str()).await.unwrap();
    let (recorder, writer) = Recorder::start(store.clone());

    proxy.lose_next_commit_answer();
    recorder
        .insert_trial(trial("x", "shared", "medium", 1))
        .await
        .expect("the trial is recorded: the retry finds it committed");
    assert_eq!(proxy.lost(), 1, "the trial's commit answer was lost");

    let durable = recorder.track("x");
    proxy.lose_next_commit_answer();
    for i in 0..50 {
        recorder.send(Record::Step(Box::new(step("x", i)))).await;
    }
    assert!(recorder.flush().await, "every step is written");
    assert_eq!(proxy.lost(), 2, "the steps' commit answer was lost");
    assert_eq!(*durable.borrow(), 50, "and every step counts as durable");
    recorder.close(writer).await;
    store.close().await;

    let direct = Datastore::connect(&url).await.unwrap();
    assert_eq!(
        direct.steps("x", 0).await.unwrap(),
        (0..50).map(|i| step("x", i)).collect::<Vec<_>>()
    );
    direct.close().await;
    drop_database(&admin, &name).await;
}
