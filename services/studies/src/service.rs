//! `tandem.v1.Studies` over the datastore and an orchestrator's trials.

use std::collections::{HashMap, HashSet};
use std::sync::Arc;

use rand::RngExt;
use tandem_datastore::study::{EpisodeTrial, ParticipantRow, StudyRow, StudyStore};
use tandem_datastore::{Datastore, DatastoreError, now_us};
use tandem_proto::names::from_name;
use tandem_proto::v1::studies_server::{Studies, StudiesServer};
use tandem_proto::v1::{self, advance_request};
use tandem_serving::BoxStream;
use tandem_wire::study::Part;
use tokio::sync::{Mutex, mpsc};
use tokio_stream::StreamExt;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status};

use super::answers;
use super::codes::{code, hash};
use super::export;
use super::ledger::Ledger;
use super::moves::Moves;
use super::preview::{PREFIX, Previews, is_preview};
use super::rules::{self, Played, Progress};
use crate::trials::StudyTrials;

/// Participant codes made at once at most.
const MAX_ADD: u32 = 1000;
/// The longest recruitment id kept (hashed).
const MAX_RECRUITMENT_ID: usize = 256;

/// The gRPC service.
#[derive(Debug, Clone)]
pub struct StudyService {
    store: StudyStore,
    datastore: Datastore,
    trials: Arc<dyn StudyTrials>,
    /// One move of a participant at a time.
    moves: Arc<Moves>,
    /// One enrolment at a time: each participant gets the next index.
    enrolling: Arc<Mutex<()>>,
    /// The previews under way (in memory only).
    previews: Arc<Previews>,
}

/// How a trial stands, from its wire form.
fn played_of(trial: &v1::Trial) -> Played {
    if trial.state != v1::TrialState::Ended as i32 {
        return Played::Running;
    }
    match v1::TrialOutcome::try_from(trial.outcome) {
        Ok(v1::TrialOutcome::Goal | v1::TrialOutcome::Trapped | v1::TrialOutcome::Truncated) => {
            Played::Done
        }
        _ => Played::Cut,
    }
}

impl StudyService {
    /// Serves the studies of `datastore`, starting their trials on `trials`.
    pub fn new(datastore: Datastore, trials: Arc<dyn StudyTrials>) -> Self {
        Self {
            store: StudyStore::new(&datastore),
            datastore,
            trials,
            moves: Arc::default(),
            enrolling: Arc::default(),
            previews: Arc::default(),
        }
    }

    /// The tonic server for this service.
    pub fn into_server(self) -> StudiesServer<Self> {
        StudiesServer::new(self)
    }

    /// This service acting for the caller of `request`: what it asks of
    /// another replica's trials, it asks with the caller's credentials.
    fn acting_for<T>(&self, request: &Request<T>) -> Self {
        let (credentials, _) = tandem_orchestrator::credentials(request);
        Self {
            trials: self.trials.for_caller(credentials),
            ..self.clone()
        }
    }

    async fn study(&self, name: &str) -> Result<StudyRow, Status> {
        self.store
            .study(name)
            .await?
            .ok_or_else(|| Status::not_found(format!("no study {name:?}")))
    }

    /// Where participant `code`'s moves are kept.
    fn ledger(&self, code: &str) -> Ledger<'_> {
        Ledger::of(code, &self.store, &self.previews)
    }

    async fn participant_row(&self, code: &str) -> Result<(ParticipantRow, StudyRow), Status> {
        let p = self
            .ledger(code)
            .participant(code)
            .await?
            .ok_or_else(|| Status::not_found("no participant with that code"))?;
        let study = self.study(&p.study).await?;
        Ok((p, study))
    }

    /// How trial `t` stands: from this orchestrator's memory, else as the
    /// datastore recorded its end; a trial read before its end was recorded
    /// (or one another orchestrator runs) is read again, and one whose
    /// record is not written yet runs.
    async fn played(&self, t: &EpisodeTrial) -> Result<Played, Status> {
        if let Some(trial) = self.trials.get(&t.trial_id).await? {
            return Ok(played_of(&trial));
        }
        // A preview's trial is in no record: gone from memory, it is
        // played again.
        if is_preview(&t.code) {
            return Ok(Played::Cut);
        }
        let outcome = match &t.ended {
            Some(outcome) => from_name::<v1::TrialOutcome>(outcome),
            None => match self.datastore.trial(&t.trial_id).await {
                Ok(row) if row.ended_us.is_some() => row.outcome.unwrap_or_default(),
                Ok(_) | Err(DatastoreError::UnknownTrial(_)) => return Ok(Played::Running),
                Err(e) => return Err(e.into()),
            },
        };
        Ok(played_of(&v1::Trial {
            state: v1::TrialState::Ended as i32,
            outcome: outcome as i32,
            ..v1::Trial::default()
        }))
    }

    /// Where `p` is, worked out from the datastore; a finish it reaches is
    /// recorded (once) and set in `p`.
    async fn progress(
        &self,
        p: &mut ParticipantRow,
        study: &StudyRow,
    ) -> Result<(Progress, Vec<EpisodeTrial>), Status> {
        let ledger = self.ledger(&p.code);
        let trials = ledger.trials(&p.code).await?;
        let answers = ledger.answers(&p.code).await?;
        let answered = answers.iter().map(|a| a.block).collect();
        self.progress_of(p, study, trials, &answered).await
    }

    /// [`Self::progress`] from `p`'s trials and the blocks it answered,
    /// already read.
    async fn progress_of(
        &self,
        p: &mut ParticipantRow,
        study: &StudyRow,
        trials: Vec<EpisodeTrial>,
        answered: &HashSet<Part>,
    ) -> Result<(Progress, Vec<EpisodeTrial>), Status> {
        let mut played = Vec::with_capacity(trials.len());
        for t in &trials {
            played.push((
                t.trial_id.clone(),
                t.block,
                t.episode,
                self.played(t).await?,
            ));
        }
        let mut progress = rules::progress(
            &study.definition,
            &p.order,
            p.consented_us.is_some(),
            &played,
            answered,
        );
        // A withdrawal ends the study wherever the participant was; their
        // trial is not theirs to rejoin.
        if p.withdrawn_us.is_some() && progress.stage != v1::ParticipantStage::Finished {
            progress = Progress {
                stage: v1::ParticipantStage::Withdrawn,
                trial_id: None,
                ..progress
            };
        }
        if progress.stage == v1::ParticipantStage::Finished && p.finished_us.is_none() {
            let now = now_us();
            if self.ledger(&p.code).finish(&p.code, now).await? {
                p.finished_us = Some(now);
            } else if let Some(stored) = self.ledger(&p.code).participant(&p.code).await? {
                // Another orchestrator of the datastore recorded it first.
                *p = stored;
            }
        }
        Ok((progress, trials))
    }

    async fn participant(&self, code: &str) -> Result<v1::Participant, Status> {
        let (mut p, study) = self.participant_row(code).await?;
        let (progress, trials) = self.progress(&mut p, &study).await?;
        Ok(progress.participant(&p, &trials))
    }

    async fn start(&self, code: &str) -> Result<v1::Advanced, Status> {
        let (mut p, study) = self.participant_row(code).await?;
        let (progress, trials) = self.progress(&mut p, &study).await?;
        let (Some(block), true) = (
            progress.block,
            matches!(
                progress.stage,
                v1::ParticipantStage::Practice | v1::ParticipantStage::Block
            ),
        ) else {
            return Err(due(&progress, "an episode"));
        };
        if let Some(id) = &progress.trial_id {
            let trial = self.trials.get(id).await?.unwrap_or_else(|| v1::Trial {
                id: id.clone(),
                ..v1::Trial::default()
            });
            return Ok(v1::Advanced {
                participant: Some(progress.participant(&p, &trials)),
                trial: Some(trial),
            });
        }
        let def = &study.definition;
        let spec_block = match block {
            Part::Practice => def.practice.as_ref(),
            Part::Block(b) => def.blocks.get(b as usize),
            Part::Final => None,
        }
        .ok_or_else(|| Status::internal("the participant's block is not in the study"))?;
        let mut spec = rules::spec_of(spec_block, code, &def.name, block, progress.episode);
        // A preview's trials are not recorded.
        spec.record &= !is_preview(code);
        let trial = self.trials.start(spec).await?;
        let started = EpisodeTrial {
            trial_id: trial.id.clone(),
            code: code.to_owned(),
            block,
            episode: progress.episode,
            ended: None,
        };
        if let Err(e) = self.ledger(code).started(&started, now_us()).await {
            if let Err(status) = self.trials.terminate(&trial.id).await {
                tracing::warn!(trial = %trial.id, %status, "an episode's trial whose start was not recorded kept running");
            }
            return Err(e.into());
        }
        tracing::info!(study = %def.name, block = block.number(), episode = progress.episode, trial = %trial.id, "a participant's episode started");
        let mut trials = trials;
        trials.push(started);
        let progress = Progress {
            trial_id: Some(trial.id.clone()),
            ..progress
        };
        Ok(v1::Advanced {
            participant: Some(progress.participant(&p, &trials)),
            trial: Some(trial),
        })
    }

    async fn consent(&self, code: &str, consent: &v1::Consent) -> Result<(), Status> {
        let (p, study) = self.participant_row(code).await?;
        if p.consented_us.is_some() {
            return Err(Status::failed_precondition(
                "the participant has consented already",
            ));
        }
        let id = consent.recruitment_id.trim();
        if id.len() > MAX_RECRUITMENT_ID {
            return Err(Status::invalid_argument(format!(
                "recruitment_id: at most {MAX_RECRUITMENT_ID} bytes"
            )));
        }
        let hashed = (!id.is_empty()).then(|| hash(&study.salt, id));
        self.ledger(code)
            .consent(code, hashed.as_deref(), now_us())
            .await?;
        Ok(())
    }

    async fn answer(&self, code: &str, answers: &v1::Answers) -> Result<(), Status> {
        let (mut p, study) = self.participant_row(code).await?;
        let (progress, _) = self.progress(&mut p, &study).await?;
        let (v1::ParticipantStage::Questionnaire, Some(block)) = (progress.stage, progress.block)
        else {
            return Err(due(&progress, "answers"));
        };
        let items = tandem_wire::study::questionnaire_of(&study.definition, block);
        let given = answers::checked(items, answers)?;
        self.ledger(code)
            .answer(code, block, &given, now_us())
            .await?;
        Ok(())
    }

    /// Withdraws a participant who consented and has not finished: their
    /// running trial ends (terminated) and the withdrawal is recorded.
    async fn withdraw(&self, code: &str) -> Result<(), Status> {
        let (mut p, study) = self.participant_row(code).await?;
        let (progress, _) = self.progress(&mut p, &study).await?;
        if matches!(
            progress.stage,
            v1::ParticipantStage::Consent
                | v1::ParticipantStage::Finished
                | v1::ParticipantStage::Withdrawn
        ) {
            return Err(due(&progress, "a withdrawal"));
        }
        if self.ledger(code).withdraw(code, now_us()).await?
            && let Some(trial) = &progress.trial_id
        {
            self.trials.terminate(trial).await?;
        }
        tracing::info!(study = %study.definition.name, "a participant withdrew");
        Ok(())
    }

    /// Notes a participant's page leaving or rejoining one of their trials.
    ///
    /// # Errors
    /// NOT_FOUND for a participant without that trial.
    async fn presence(&self, code: &str, presence: &v1::Presence) -> Result<(), Status> {
        let ledger = self.ledger(code);
        let trials = ledger.trials(code).await?;
        let trial = trials
            .iter()
            .find(|t| t.trial_id == presence.trial_id)
            .ok_or_else(|| Status::not_found("the participant has no trial with that id"))?;
        ledger.presence(trial, presence.connected, now_us()).await?;
        Ok(())
    }
}

/// FAILED_PRECONDITION: `what` is not the move due at `progress`.
fn due(progress: &Progress, what: &str) -> Status {
    Status::failed_precondition(format!(
        "{what} is not what the participant does now (stage {})",
        tandem_wire::study::stage_name(progress.stage as i32)
    ))
}

#[tonic::async_trait]
impl Studies for StudyService {
    async fn create_study(
        &self,
        request: Request<v1::CreateStudyRequest>,
    ) -> Result<Response<v1::Study>, Status> {
        let definition = request
            .into_inner()
            .definition
            .ok_or_else(|| Status::invalid_argument("CreateStudyRequest.definition is missing"))?;
        rules::validate(&definition)?;
        let row = StudyRow {
            definition,
            salt: format!("{:032x}", rand::rng().random::<u128>()),
            created_us: now_us(),
        };
        self.store.create(&row).await.map_err(|e| match e {
            DatastoreError::Conflict(_) => {
                Status::already_exists(format!("a study named {:?} exists", row.definition.name))
            }
            e => e.into(),
        })?;
        tracing::info!(study = %row.definition.name, "study created");
        Ok(Response::new(row.to_proto(0, 0)))
    }

    async fn get_study(
        &self,
        request: Request<v1::GetStudyRequest>,
    ) -> Result<Response<v1::Study>, Status> {
        let name = request.into_inner().name;
        let found = self.store.studies(Some(&name)).await?;
        let (row, n, f) = found
            .first()
            .ok_or_else(|| Status::not_found(format!("no study {name:?}")))?;
        Ok(Response::new(row.to_proto(*n, *f)))
    }

    async fn list_studies(
        &self,
        _request: Request<v1::ListStudiesRequest>,
    ) -> Result<Response<v1::ListStudiesResponse>, Status> {
        let studies = self.store.studies(None).await?;
        Ok(Response::new(v1::ListStudiesResponse {
            studies: studies.iter().map(|(s, n, f)| s.to_proto(*n, *f)).collect(),
        }))
    }

    async fn add_participants(
        &self,
        request: Request<v1::AddParticipantsRequest>,
    ) -> Result<Response<v1::AddParticipantsResponse>, Status> {
        let request = request.into_inner();
        if request.count == 0 || request.count > MAX_ADD {
            return Err(Status::invalid_argument(format!("count: 1 to {MAX_ADD}")));
        }
        let study = self.study(&request.study).await?;
        let codes: Vec<String> = (0..request.count).map(|_| code()).collect();
        let _one = self.enrolling.lock().await;
        let rows = self
            .store
            .enrol(
                &request.study,
                &codes,
                |i| rules::order_for(&study.definition, i),
                now_us(),
            )
            .await?;
        let progress = rules::progress(&study.definition, &[], false, &[], &HashSet::new());
        Ok(Response::new(v1::AddParticipantsResponse {
            participants: rows.iter().map(|p| progress.participant(p, &[])).collect(),
        }))
    }

    async fn preview(
        &self,
        request: Request<v1::PreviewRequest>,
    ) -> Result<Response<v1::Participant>, Status> {
        let study = self.study(&request.into_inner().study).await?;
        let row = ParticipantRow {
            code: format!("{PREFIX}{}", code()),
            study: study.definition.name.clone(),
            index: 0,
            order: rules::order_for(&study.definition, 0),
            recruitment_hash: None,
            created_us: now_us(),
            consented_us: None,
            finished_us: None,
            withdrawn_us: None,
        };
        self.previews.create(row.clone());
        tracing::info!(study = %row.study, "a preview of a study started");
        let progress = rules::progress(&study.definition, &row.order, false, &[], &HashSet::new());
        Ok(Response::new(progress.participant(&row, &[])))
    }

    async fn list_participants(
        &self,
        request: Request<v1::ListParticipantsRequest>,
    ) -> Result<Response<v1::ListParticipantsResponse>, Status> {
        let this = self.acting_for(&request);
        let name = request.into_inner().study;
        let study = self.study(&name).await?;
        // Four reads for the whole study, however many participants (and
        // one for each trial running elsewhere).
        let mut trials: HashMap<String, Vec<EpisodeTrial>> = HashMap::new();
        for t in self.store.episode_trials(None, Some(&name)).await? {
            trials.entry(t.code.clone()).or_default().push(t);
        }
        let mut answered: HashMap<String, HashSet<Part>> = HashMap::new();
        for a in self.store.answers(None, Some(&name)).await? {
            answered.entry(a.code).or_default().insert(a.block);
        }
        let mut participants = Vec::new();
        for mut p in self.store.participants(&name).await? {
            let theirs = trials.remove(&p.code).unwrap_or_default();
            let blocks = answered.remove(&p.code).unwrap_or_default();
            let (progress, theirs) = this.progress_of(&mut p, &study, theirs, &blocks).await?;
            participants.push(progress.participant(&p, &theirs));
        }
        Ok(Response::new(v1::ListParticipantsResponse { participants }))
    }

    async fn get_participant(
        &self,
        request: Request<v1::GetParticipantRequest>,
    ) -> Result<Response<v1::Participant>, Status> {
        let this = self.acting_for(&request);
        let code = request.into_inner().code;
        Ok(Response::new(this.participant(&code).await?))
    }

    async fn advance(
        &self,
        request: Request<v1::AdvanceRequest>,
    ) -> Result<Response<v1::Advanced>, Status> {
        let this = self.acting_for(&request);
        let request = request.into_inner();
        let code = request.code;
        let _one = this.moves.one_at_a_time(&code).await;
        match request.r#move {
            None => return Err(Status::invalid_argument("AdvanceRequest.move is missing")),
            Some(advance_request::Move::Start(_)) => {
                return Ok(Response::new(this.start(&code).await?));
            }
            Some(advance_request::Move::Consent(c)) => this.consent(&code, &c).await?,
            Some(advance_request::Move::Answers(a)) => this.answer(&code, &a).await?,
            Some(advance_request::Move::Withdraw(_)) => this.withdraw(&code).await?,
            Some(advance_request::Move::Presence(p)) => this.presence(&code, &p).await?,
        }
        // Every move but a start answers with where the participant is now.
        Ok(Response::new(v1::Advanced {
            participant: Some(this.participant(&code).await?),
            trial: None,
        }))
    }

    async fn delete_study(
        &self,
        request: Request<v1::DeleteStudyRequest>,
    ) -> Result<Response<v1::DeleteStudyResponse>, Status> {
        let this = self.acting_for(&request);
        let request = request.into_inner();
        let name = &request.study;
        this.study(name).await?;
        // No one enrols or moves in the study while it goes.
        let _enrolling = self.enrolling.lock().await;
        let mut _moves = Vec::new();
        for p in self.store.participants(name).await? {
            _moves.push(self.moves.one_at_a_time(&p.code).await);
        }
        for t in this.store.episode_trials(None, Some(name)).await? {
            if this.played(&t).await? == Played::Running {
                return Err(Status::failed_precondition(format!(
                    "trial {} of participant {} has not ended: stop it first",
                    t.trial_id, t.code
                )));
            }
        }
        let (participants, trials) = self
            .store
            .delete_study(name, request.trials)
            .await?
            .ok_or_else(|| Status::not_found(format!("no study {name:?}")))?;
        let count = |n: u64| u32::try_from(n).unwrap_or(u32::MAX);
        Ok(Response::new(v1::DeleteStudyResponse {
            participants: count(participants),
            trials: count(trials),
        }))
    }

    type ExportStudyStream = BoxStream<v1::ExportChunk>;

    async fn export_study(
        &self,
        request: Request<v1::ExportStudyRequest>,
    ) -> Result<Response<Self::ExportStudyStream>, Status> {
        let request = request.into_inner();
        let study = self.study(&request.study).await?;
        let format = v1::ExportFormat::try_from(request.format).unwrap_or_default();
        let (tx, rx) = mpsc::channel(16);
        let (store, datastore) = (self.store.clone(), self.datastore.clone());
        tokio::spawn(async move {
            if let Err(e) = export::run(&store, &datastore, &study, format, &tx).await {
                let _ = tx.send(Err(e)).await;
            }
        });
        let chunks = ReceiverStream::new(rx).map(|chunk| chunk.map_err(Status::from));
        Ok(Response::new(Box::pin(chunks)))
    }
}
