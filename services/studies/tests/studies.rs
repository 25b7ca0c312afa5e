//! `tandem.v1.Studies` over a real datastore (SQLite, and PostgreSQL from
//! `TANDEM_TEST_POSTGRES_URL` as the datastore tests): definitions checked
//! and stored, counterbalanced codes, a participant taken from consent
//! through blocks and questionnaires to the finish with the moves out of
//! turn refused, and a stopped episode played again on a fresh trial.

use std::collections::{HashMap, HashSet};
use std::sync::Arc;
use std::time::Duration;

use tandem_datastore::{Datastore, DatastoreError, Recorder};
use tandem_orchestrator::{OrchestratorService, Peers, Trials};
use tandem_proto::v1::orchestrator_server::Orchestrator;
use tandem_proto::v1::studies_server::Studies;
use tandem_proto::v1::{self, advance_request::Move};
use tandem_registry::ModelSlot;
use tandem_serving::auth::Bearer;
use tandem_studies::{Local, Remote, StudyService, StudyTrials};
use tandem_wire::study::StudyJson;
use tokio_stream::StreamExt;
use tonic::{Code, Request};

fn definition(value: serde_json::Value) -> v1::StudyDefinition {
    let json: StudyJson = serde_json::from_value(value).unwrap();
    v1::StudyDefinition::from(&json)
}

/// Two watch blocks of the exact planner: their trials play themselves.
fn watching() -> v1::StudyDefinition {
    definition(serde_json::json!({
        "name": "watching",
        "counterbalance": true,
        "blocks": [
            {"name": "a", "mode": "watch", "agent": "planner", "episodes": 2, "seeds": [1, 2]},
            {"name": "b", "mode": "watch", "agent": "planner", "seeds": [3]}
        ],
        "questionnaire": [{"id": "trust", "text": "Trust?", "min": 1, "max": 5}]
    }))
}

struct Fixture {
    studies: StudyService,
    orchestrator: OrchestratorService,
}

/// How the studies reach their trials.
#[derive(Debug, Clone, Copy)]
enum Via {
    /// The orchestrator's trials in this process.
    Local,
    /// The orchestrator's gRPC service, served on a loopback port.
    Grpc,
}

async fn fixture(store: Datastore, via: Via) -> Fixture {
    let (recorder, _writer) = Recorder::start(store.clone());
    let peers = Peers {
        agent: None,
        encoder: None,
        surrogate: Arc::new(ModelSlot::default()),
    };
    let trials = Arc::new(Trials::new(peers, Some(store.clone()), Some(recorder)));
    let orchestrator = OrchestratorService::new(Arc::clone(&trials));
    let source: Arc<dyn StudyTrials> = match via {
        Via::Local => Arc::new(Local::new(trials)),
        Via::Grpc => {
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
            let url = format!("http://{}", listener.local_addr().unwrap());
            let routes = tonic::service::Routes::new(orchestrator.clone().into_server());
            tokio::spawn(tandem_serving::serve(
                listener,
                routes,
                std::future::pending(),
            ));
            let channel = tandem_serving::auth::connect(url, Bearer::new(None).unwrap())
                .await
                .unwrap();
            Arc::new(Remote(v1::orchestrator_client::OrchestratorClient::new(
                channel,
            )))
        }
    };
    Fixture {
        studies: StudyService::new(store, source),
        orchestrator,
    }
}

impl Fixture {
    async fn advance(&self, code: &str, the_move: Move) -> Result<v1::Advanced, tonic::Status> {
        let request = v1::AdvanceRequest {
            code: code.to_owned(),
            r#move: Some(the_move),
        };
        self.studies
            .advance(Request::new(request))
            .await
            .map(tonic::Response::into_inner)
    }

    /// Answers the questionnaire, which must be due: where that leaves the
    /// participant.
    async fn answer(&self, code: &str, values: &[(&str, u32)]) -> v1::Participant {
        let advanced = self.advance(code, answers(values)).await.unwrap();
        advanced.participant.unwrap()
    }

    /// `count` new participants of `study`.
    async fn enrol(&self, study: &str, count: u32) -> Vec<v1::Participant> {
        let add = v1::AddParticipantsRequest {
            study: study.to_owned(),
            count,
        };
        self.studies
            .add_participants(Request::new(add))
            .await
            .unwrap()
            .into_inner()
            .participants
    }

    /// Study `name`, which must exist.
    async fn study(&self, name: &str) -> v1::Study {
        let request = v1::GetStudyRequest {
            name: name.to_owned(),
        };
        self.studies
            .get_study(Request::new(request))
            .await
            .unwrap()
            .into_inner()
    }

    /// Every study.
    async fn studies(&self) -> Vec<v1::Study> {
        self.studies
            .list_studies(Request::new(v1::ListStudiesRequest {}))
            .await
            .unwrap()
            .into_inner()
            .studies
    }

    async fn participant(&self, code: &str) -> v1::Participant {
        let request = v1::GetParticipantRequest {
            code: code.to_owned(),
        };
        self.studies
            .get_participant(Request::new(request))
            .await
            .unwrap()
            .into_inner()
    }

    /// Waits for trial `id` to end (its watch stream's last event).
    async fn ended(&self, id: &str) -> v1::Trial {
        let request = Request::new(v1::WatchTrialRequest { id: id.to_owned() });
        let mut events = self
            .orchestrator
            .watch_trial(request)
            .await
            .unwrap()
            .into_inner();
        while let Some(event) = events.next().await {
            if let Some(v1::trial_event::Kind::Ended(t)) = event.unwrap().kind {
                return t;
            }
        }
        panic!("{id} never ended");
    }

    /// Starts the episode due and waits for its trial to end; the trial.
    async fn watch_episode(&self, code: &str) -> v1::Trial {
        let started = self
            .advance(code, Move::Start(v1::StartEpisode {}))
            .await
            .unwrap();
        self.ended(&started.trial.unwrap().id).await
    }
}

fn answers(values: &[(&str, u32)]) -> Move {
    Move::Answers(v1::Answers {
        values: values
            .iter()
            .map(|(k, v)| ((*k).to_owned(), *v))
            .collect::<HashMap<_, _>>(),
        ..v1::Answers::default()
    })
}

/// A balanced study's participants get the rows of a Williams design for
/// three blocks (the rows 012, 120, 201, then each reversed), and the
/// definition keeps `balanced`; without `counterbalance` it is refused.
async fn balanced_orders(f: &Fixture) {
    let def = |counterbalance: bool| {
        definition(serde_json::json!({
            "name": "balanced",
            "counterbalance": counterbalance,
            "balanced": true,
            "blocks": [
                {"name": "a", "mode": "watch", "agent": "planner"},
                {"name": "b", "mode": "watch", "agent": "planner"},
                {"name": "c", "mode": "watch", "agent": "planner"}
            ]
        }))
    };
    let create = |d| {
        f.studies.create_study(Request::new(v1::CreateStudyRequest {
            definition: Some(d),
        }))
    };
    let refused = create(def(false)).await.unwrap_err();
    assert_eq!(refused.code(), Code::InvalidArgument);
    assert!(refused.message().starts_with("balanced"), "{refused:?}");
    create(def(true)).await.unwrap();
    let made = f.enrol("balanced", 7).await;
    let orders: Vec<Vec<u32>> = made.iter().map(|p| p.order.clone()).collect();
    assert_eq!(
        orders,
        vec![
            vec![0, 1, 2],
            vec![1, 2, 0],
            vec![2, 0, 1],
            vec![2, 1, 0],
            vec![0, 2, 1],
            vec![1, 0, 2],
            vec![0, 1, 2],
        ]
    );
    let stored = f.study("balanced").await;
    assert!(stored.definition.is_some_and(|d| d.balanced));
}

/// A block with its own questionnaire takes those answers, not the
/// study's.
async fn own_questionnaire(f: &Fixture) {
    let def = definition(serde_json::json!({
        "name": "asks",
        "blocks": [{"name": "see", "mode": "watch", "agent": "planner", "seeds": [5],
                    "questionnaire": [{"id": "agent", "text": "Did it help?", "max": 5}]}],
        "questionnaire": [{"id": "trust", "text": "Trust?", "max": 5}],
        "final_questionnaire": [{"id": "prefer", "text": "Again?", "max": 2}]
    }));
    f.studies
        .create_study(Request::new(v1::CreateStudyRequest {
            definition: Some(def),
        }))
        .await
        .unwrap();
    let code = f.enrol("asks", 1).await[0].code.clone();
    f.advance(&code, Move::Consent(v1::Consent::default()))
        .await
        .unwrap();
    f.watch_episode(&code).await;
    let p = f.participant(&code).await;
    assert_eq!(
        (p.stage(), p.block),
        (v1::ParticipantStage::Questionnaire, Some(0))
    );
    let refused = f
        .advance(&code, answers(&[("trust", 3)]))
        .await
        .unwrap_err();
    assert_eq!(refused.code(), Code::InvalidArgument);
    assert!(refused.message().contains("agent"), "{refused:?}");
    // Then the final questionnaire: no block, its own items only.
    let last = f.answer(&code, &[("agent", 4)]).await;
    assert_eq!(
        (last.stage(), last.block),
        (v1::ParticipantStage::Questionnaire, None)
    );
    let refused = f
        .advance(&code, answers(&[("agent", 4)]))
        .await
        .unwrap_err();
    assert_eq!(refused.code(), Code::InvalidArgument, "{refused:?}");
    let done = f.answer(&code, &[("prefer", 2)]).await;
    assert_eq!(done.stage(), v1::ParticipantStage::Finished);
    // The export names the final questionnaire's block.
    let rows = exported(f, "asks", "answers.csv").await;
    let picked: Vec<(&str, &str, &str, &str)> = rows
        .iter()
        .map(|r| (r[1].as_str(), r[2].as_str(), r[3].as_str(), r[4].as_str()))
        .collect();
    assert_eq!(
        picked,
        [("0", "see", "agent", "4"), ("-2", "final", "prefer", "2")],
        "{rows:?}"
    );
}

/// The file `file` of study `study`'s CSV export, as rows of fields.
async fn exported(f: &Fixture, study: &str, file: &str) -> Vec<Vec<String>> {
    let export = v1::ExportStudyRequest {
        study: study.into(),
        format: v1::ExportFormat::Csv as i32,
    };
    let mut chunks = f
        .studies
        .export_study(Request::new(export))
        .await
        .unwrap()
        .into_inner();
    let mut csv = Vec::new();
    while let Some(chunk) = chunks.next().await {
        let chunk = chunk.unwrap();
        if chunk.file == file {
            csv.extend(chunk.data);
        }
    }
    let mut reader = csv::Reader::from_reader(csv.as_slice());
    reader
        .records()
        .map(|r| r.unwrap().iter().map(str::to_owned).collect())
        .collect()
}

/// A participant's page that leaves their running trial and comes back
/// is noted as `disconnected` and `resumed` (a first join is the trial's
/// start, and a repeated note is not written twice); the stage does not
/// move, and a trial not theirs is refused. A withdrawal ends their trial
/// and every move after it.
async fn presence_notes(f: &Fixture) {
    let def = definition(serde_json::json!({
        "name": "presence",
        "blocks": [{"name": "together", "mode": "shared", "agent": "planner", "seeds": [5]}]
    }));
    f.studies
        .create_study(Request::new(v1::CreateStudyRequest {
            definition: Some(def),
        }))
        .await
        .unwrap();
    let code = f.enrol("presence", 1).await[0].code.clone();
    f.advance(&code, Move::Consent(v1::Consent::default()))
        .await
        .unwrap();
    let started = f
        .advance(&code, Move::Start(v1::StartEpisode {}))
        .await
        .unwrap();
    let trial = started.trial.unwrap().id;
    let note = |connected: bool, trial_id: &str| {
        f.advance(
            &code,
            Move::Presence(v1::Presence {
                trial_id: trial_id.to_owned(),
                connected,
            }),
        )
    };
    for connected in [true, false, false, true, true] {
        let p = note(connected, &trial).await.unwrap().participant.unwrap();
        assert_eq!(p.stage(), v1::ParticipantStage::Block, "a note is no move");
    }
    let refused = note(false, "not-theirs").await.unwrap_err();
    assert_eq!(refused.code(), Code::NotFound, "{refused:?}");
    let events: Vec<String> = exported(f, "presence", "events.csv")
        .await
        .into_iter()
        .filter(|r| r[6] == trial)
        .map(|r| r[2].clone())
        .collect();
    assert_eq!(events, ["trial_started", "disconnected", "resumed"]);

    // Then they withdraw: their running trial ends, and no move is taken
    // after it, a second withdrawal included.
    let p = f
        .advance(&code, Move::Withdraw(v1::Withdraw {}))
        .await
        .unwrap()
        .participant
        .unwrap();
    assert_eq!(p.stage(), v1::ParticipantStage::Withdrawn);
    assert!(p.withdrawn.is_some() && p.trial_id.is_empty(), "{p:?}");
    let ended = f.ended(&trial).await;
    assert_eq!(ended.outcome(), v1::TrialOutcome::Terminated);
    for again in [
        Move::Start(v1::StartEpisode {}),
        Move::Withdraw(v1::Withdraw {}),
    ] {
        let refused = f.advance(&code, again).await.unwrap_err();
        assert_eq!(refused.code(), Code::FailedPrecondition, "{refused:?}");
    }
    assert_eq!(
        f.participant(&code).await.stage(),
        v1::ParticipantStage::Withdrawn,
        "as read again"
    );
    let people = exported(f, "presence", "participants.csv").await;
    assert!(!people[0][6].is_empty(), "withdrawn_us: {people:?}");
    let events = exported(f, "presence", "events.csv").await;
    assert_eq!(events.last().map(|e| e[2].as_str()), Some("withdrew"));
}

/// A preview plays the whole `watching` study as a participant would (the
/// same rules: consent, both blocks' episodes, the questionnaires, the
/// finish) and leaves no record: no participant listed or exported, no
/// trial recorded. `enrolled` participants are in the study beside it.
async fn preview_leaves_no_record(f: &Fixture, datastore: &Datastore, enrolled: usize) {
    let preview = f
        .studies
        .preview(Request::new(v1::PreviewRequest {
            study: "watching".into(),
        }))
        .await
        .unwrap()
        .into_inner();
    let code = preview.code.clone();
    assert!(code.starts_with("preview-"), "{code}");
    assert_eq!(preview.stage(), v1::ParticipantStage::Consent);
    f.advance(&code, Move::Consent(v1::Consent::default()))
        .await
        .unwrap();
    let mut played = Vec::new();
    for _ in 0..2 {
        played.push(f.watch_episode(&code).await.id);
    }
    f.answer(&code, &[("trust", 2)]).await;
    played.push(f.watch_episode(&code).await.id);
    let done = f.answer(&code, &[("trust", 4)]).await;
    assert_eq!(done.stage(), v1::ParticipantStage::Finished);
    assert_eq!(done.trial_ids, played);
    let listed = f
        .studies
        .list_participants(Request::new(v1::ListParticipantsRequest {
            study: "watching".into(),
        }))
        .await
        .unwrap()
        .into_inner()
        .participants;
    assert_eq!(listed.len(), enrolled);
    assert!(listed.iter().all(|p| p.code != code));
    let people = exported(f, "watching", "participants.csv").await;
    assert!(people.iter().all(|r| r[0] != code), "{people:?}");
    for id in &played {
        assert!(
            matches!(
                datastore.trial(id).await,
                Err(DatastoreError::UnknownTrial(_))
            ),
            "a preview's trial {id} was recorded"
        );
    }
    let unknown = f
        .studies
        .preview(Request::new(v1::PreviewRequest {
            study: "nope".into(),
        }))
        .await
        .unwrap_err();
    assert_eq!(unknown.code(), Code::NotFound);
}

async fn suite(store: Datastore, via: Via) {
    let datastore = store.clone();
    let f = fixture(store, via).await;
    let create = |d: v1::StudyDefinition| {
        let request = Request::new(v1::CreateStudyRequest {
            definition: Some(d),
        });
        f.studies.create_study(request)
    };
    let mut bad = watching();
    bad.blocks[1].episodes = 0;
    let e = create(bad).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("blocks[1]"), "{}", e.message());
    create(watching()).await.unwrap();
    assert_eq!(
        create(watching()).await.unwrap_err().code(),
        Code::AlreadyExists
    );

    let made = f.enrol("watching", 3).await;
    let orders: Vec<Vec<u32>> = made.iter().map(|p| p.order.clone()).collect();
    assert_eq!(
        orders,
        vec![vec![0, 1], vec![1, 0], vec![0, 1]],
        "rotated per participant"
    );
    let codes: HashSet<&str> = made.iter().map(|p| p.code.as_str()).collect();
    assert_eq!(codes.len(), 3);
    balanced_orders(&f).await;
    own_questionnaire(&f).await;
    presence_notes(&f).await;
    preview_leaves_no_record(&f, &datastore, codes.len()).await;
    // An unknown code, and a name only a prefix of a study's (GetStudy
    // finds the study named, and only it).
    let unknown = v1::GetParticipantRequest {
        code: "nobody".into(),
    };
    let missing = v1::GetStudyRequest {
        name: "watch".into(),
    };
    for refused in [
        f.studies.get_participant(Request::new(unknown)).await.err(),
        f.studies.get_study(Request::new(missing)).await.err(),
    ] {
        assert_eq!(refused.map(|s| s.code()), Some(Code::NotFound));
    }

    let code = made[0].code.as_str();
    let early = f
        .advance(code, Move::Start(v1::StartEpisode {}))
        .await
        .unwrap_err();
    assert_eq!(
        early.code(),
        Code::FailedPrecondition,
        "{}",
        early.message()
    );
    let consent = Move::Consent(v1::Consent {
        recruitment_id: "PROLIFIC-1".into(),
    });
    let p = f
        .advance(code, consent.clone())
        .await
        .unwrap()
        .participant
        .unwrap();
    assert!(p.recruited && p.consented.is_some());
    assert_eq!(
        (p.stage(), p.block, p.episode),
        (v1::ParticipantStage::Block, Some(0), 0)
    );
    assert_eq!(
        f.advance(code, consent).await.unwrap_err().code(),
        Code::FailedPrecondition
    );
    assert_eq!(
        f.advance(code, answers(&[("trust", 3)]))
            .await
            .unwrap_err()
            .code(),
        Code::FailedPrecondition,
        "no answers before the block is played"
    );

    while f.participant(code).await.stage() == v1::ParticipantStage::Block {
        f.watch_episode(code).await;
    }
    let p = f.participant(code).await;
    assert_eq!(
        (p.stage(), p.block),
        (v1::ParticipantStage::Questionnaire, Some(0))
    );
    assert_eq!(
        p.trial_ids.len(),
        2,
        "block a's two episodes: {:?}",
        p.trial_ids
    );
    for (values, why) in [
        (vec![], "no answer"),
        (vec![("trust", 9)], "outside the scale"),
        (vec![("trust", 3), ("fun", 2)], "not an item"),
    ] {
        let e = f.advance(code, answers(&values)).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{why}: {}", e.message());
    }
    let p = f.answer(code, &[("trust", 4)]).await;
    assert_eq!((p.stage(), p.block), (v1::ParticipantStage::Block, Some(1)));
    f.watch_episode(code).await;
    // The last answers finish the study: the answer to them says so, and
    // the finish is recorded once (a later read gives the same time).
    let done = f.answer(code, &[("trust", 2)]).await;
    assert_eq!(done.stage(), v1::ParticipantStage::Finished);
    assert!(done.finished.is_some());
    let p = f.participant(code).await;
    assert_eq!(p.stage(), v1::ParticipantStage::Finished);
    assert_eq!(p.finished, done.finished);
    let study = f.study("watching").await;
    assert_eq!((study.participants, study.finished), (3, 1));
    let listed = f.studies().await;
    let watched = listed
        .iter()
        .find(|s| s.definition.as_ref().is_some_and(|d| d.name == "watching"))
        .expect("the study is listed");
    assert_eq!((watched.participants, watched.finished), (3, 1));

    // ListParticipants reads the whole study at once: each participant as
    // GetParticipant reads them alone, at three different places (the
    // second plays block b first, by the rotation).
    let second = made[1].code.as_str();
    f.advance(second, Move::Consent(v1::Consent::default()))
        .await
        .unwrap();
    f.watch_episode(second).await;
    let list = v1::ListParticipantsRequest {
        study: "watching".into(),
    };
    let list = f
        .studies
        .list_participants(Request::new(list))
        .await
        .unwrap()
        .into_inner()
        .participants;
    let mut alone = Vec::new();
    for p in &made {
        alone.push(f.participant(&p.code).await);
    }
    assert_eq!(list, alone);
    let places: Vec<_> = list
        .iter()
        .map(|p| (p.stage(), p.block, p.trial_ids.len()))
        .collect();
    assert_eq!(
        places,
        vec![
            (v1::ParticipantStage::Finished, None, 3),
            (v1::ParticipantStage::Questionnaire, Some(1), 1),
            (v1::ParticipantStage::Consent, None, 0),
        ]
    );

    // A stopped episode (a page closed for good) is played on a new trial.
    let waits = definition(serde_json::json!({
        "name": "waits",
        "blocks": [{"name": "with", "mode": "shared", "agent": "planner", "seeds": [4]}]
    }));
    create(waits).await.unwrap();
    let code = f.enrol("waits", 1).await[0].code.clone();
    f.advance(&code, Move::Consent(v1::Consent::default()))
        .await
        .unwrap();
    let first = f
        .advance(&code, Move::Start(v1::StartEpisode {}))
        .await
        .unwrap()
        .trial
        .unwrap();
    assert_eq!(first.state(), v1::TrialState::WaitingForHuman);
    assert_eq!(
        f.participant(&code).await.trial_id,
        first.id,
        "its running trial"
    );
    let same = f
        .advance(&code, Move::Start(v1::StartEpisode {}))
        .await
        .unwrap()
        .trial
        .unwrap();
    assert_eq!(
        same.id, first.id,
        "starting again while it runs: the same trial"
    );
    let stop = v1::TerminateTrialRequest {
        id: first.id.clone(),
    };
    f.orchestrator
        .terminate_trial(Request::new(stop))
        .await
        .unwrap();
    f.ended(&first.id).await;
    let p = f.participant(&code).await;
    assert_eq!(
        (p.stage(), p.episode, p.trial_id.as_str()),
        (v1::ParticipantStage::Block, 0, "")
    );
    let second = f
        .advance(&code, Move::Start(v1::StartEpisode {}))
        .await
        .unwrap()
        .trial
        .unwrap();
    assert_ne!(second.id, first.id);
    assert_eq!(second.spec.unwrap().labels["participant"], code);

    // Deleting: refused while a trial of the study runs; then the study and
    // its participants go, with their trials or without.
    let delete = |study: &str, trials: bool| {
        f.studies.delete_study(Request::new(v1::DeleteStudyRequest {
            study: study.to_owned(),
            trials,
        }))
    };
    let running = delete("waits", true).await.unwrap_err();
    assert_eq!(running.code(), Code::FailedPrecondition, "{running:?}");
    assert!(running.message().contains(&second.id), "{running:?}");
    let stop = v1::TerminateTrialRequest {
        id: second.id.clone(),
    };
    f.orchestrator
        .terminate_trial(Request::new(stop))
        .await
        .unwrap();
    f.ended(&second.id).await;
    for id in [&first.id, &second.id] {
        datastore.trial(id).await.expect("recorded");
    }
    let gone = delete("waits", true).await.unwrap().into_inner();
    assert_eq!((gone.participants, gone.trials), (1, 2));
    for id in [&first.id, &second.id] {
        assert!(matches!(
            datastore.trial(id).await,
            Err(DatastoreError::UnknownTrial(_))
        ));
        assert!(datastore.steps(id, 0).await.unwrap().is_empty());
    }
    let code_request = v1::GetParticipantRequest { code: code.clone() };
    let unknown = f.studies.get_participant(Request::new(code_request)).await;
    assert_eq!(unknown.unwrap_err().code(), Code::NotFound);
    assert_eq!(
        delete("waits", true).await.unwrap_err().code(),
        Code::NotFound
    );
    // Without its trials: the study goes, what its participants played stays.
    let played = f.participant(&made[0].code).await.trial_ids;
    assert!(!played.is_empty());
    let gone = delete("watching", false).await.unwrap().into_inner();
    assert_eq!((gone.participants, gone.trials), (3, 0));
    for id in &played {
        datastore.trial(id).await.expect("kept");
        assert!(!datastore.steps(id, 0).await.unwrap().is_empty());
    }
    let left = f.studies().await;
    let mut names: Vec<&str> = left
        .iter()
        .filter_map(|s| s.definition.as_ref().map(|d| d.name.as_str()))
        .collect();
    names.sort_unstable();
    assert_eq!(
        names,
        ["asks", "balanced", "presence"],
        "the other studies are untouched"
    );
    create(watching()).await.expect("the name is free again");
}

/// The suite on a fresh SQLite file, its trials reached `via`.
async fn on_sqlite(via: Via) {
    let dir = tempfile::TempDir::new().unwrap();
    let url = format!("sqlite://{}", dir.path().join("tandem.db").display());
    tokio::time::timeout(
        Duration::from_secs(120),
        suite(Datastore::connect(&url).await.unwrap(), via),
    )
    .await
    .expect("the suite ends");
}

#[tokio::test]
async fn studies_on_sqlite() {
    on_sqlite(Via::Local).await;
}

/// The same suite with the studies playing their trials through the
/// Orchestrator's gRPC service, as a studies service apart from the
/// orchestrator does.
#[tokio::test]
async fn studies_through_the_orchestrators_grpc_service() {
    on_sqlite(Via::Grpc).await;
}

#[tokio::test]
async fn studies_on_postgres() {
    let base = std::env::var("TANDEM_TEST_POSTGRES_URL")
        .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/postgres".to_owned());
    sqlx::any::install_default_drivers();
    let admin = sqlx::AnyPool::connect(&base).await.unwrap_or_else(|e| {
        panic!("PostgreSQL at {base} is needed for this test (./dev test starts one): {e}")
    });
    let name = format!(
        "tandem_studies_{}_{}",
        std::process::id(),
        tandem_datastore::now_us()
    );
    sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}")))
        .execute(&admin)
        .await
        .unwrap();
    let url = format!("{}/{name}", base.rsplit_once('/').unwrap().0);
    let store = Datastore::connect(&url).await.unwrap();
    tokio::time::timeout(Duration::from_secs(120), suite(store.clone(), Via::Local))
        .await
        .expect("the suite ends");
    store.close().await;
    sqlx::query(sqlx::AssertSqlSafe(format!(
        "DROP DATABASE {name} WITH (FORCE)"
    )))
    .execute(&admin)
    .await
    .unwrap();
}
