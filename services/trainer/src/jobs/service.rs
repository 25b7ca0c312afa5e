//! `tandem.v1.Trainer`.

use std::sync::Arc;

use tandem_proto::v1::trainer_server::{Trainer, TrainerServer};
use tandem_proto::v1::{
    CancelJobRequest, Job, JobProgress, ListJobsRequest, ListJobsResponse, StartJobRequest,
    WatchJobRequest,
};
use tandem_serving::BoxStream;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status};

use super::Jobs;
use super::handle::JobHandle;
use super::request::JobRequest;

/// The gRPC service over [`Jobs`].
#[derive(Debug, Clone)]
pub struct TrainerService {
    jobs: Arc<Jobs>,
}

impl TrainerService {
    /// Serves `jobs`.
    pub fn new(jobs: Arc<Jobs>) -> Self {
        Self { jobs }
    }

    /// The tonic server for this service.
    pub fn into_server(self) -> TrainerServer<Self> {
        TrainerServer::new(self)
    }

    fn find(&self, id: &str) -> Result<Arc<JobHandle>, Status> {
        self.jobs
            .get(id)
            .ok_or_else(|| Status::not_found(format!("no job {id:?}")))
    }
}

#[tonic::async_trait]
impl Trainer for TrainerService {
    async fn start_job(&self, request: Request<StartJobRequest>) -> Result<Response<Job>, Status> {
        let request = JobRequest::from_proto(&request.into_inner())?;
        Ok(Response::new(self.jobs.start(request).job()))
    }

    type WatchJobStream = BoxStream<JobProgress>;

    async fn watch_job(
        &self,
        request: Request<WatchJobRequest>,
    ) -> Result<Response<Self::WatchJobStream>, Status> {
        let handle = self.find(&request.into_inner().id)?;
        let (tx, rx) = mpsc::channel(256);
        let mut changed = handle.subscribe();
        tokio::spawn(async move {
            let mut next = 0;
            loop {
                changed.borrow_and_update();
                let (mut curve, over) = handle.curve_since(next);
                next += curve.len();
                if over {
                    // The last message carries the final state: the last
                    // report itself when it is still to be sent (a job
                    // watched after its end, or after a trainer restart),
                    // else the state alone.
                    let job = handle.job();
                    match curve.last_mut() {
                        Some(last) => last.state = job.state,
                        None => curve.push(JobProgress {
                            job_id: job.id,
                            state: job.state,
                            ..JobProgress::default()
                        }),
                    }
                }
                for p in curve {
                    if tx.send(Ok(p)).await.is_err() {
                        return;
                    }
                }
                if over || changed.changed().await.is_err() {
                    return;
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    async fn list_jobs(
        &self,
        _request: Request<ListJobsRequest>,
    ) -> Result<Response<ListJobsResponse>, Status> {
        Ok(Response::new(ListJobsResponse {
            jobs: self.jobs.list(),
        }))
    }

    async fn cancel_job(
        &self,
        request: Request<CancelJobRequest>,
    ) -> Result<Response<Job>, Status> {
        let handle = self.find(&request.into_inner().id)?;
        self.jobs.cancel(&handle);
        Ok(Response::new(handle.job()))
    }
}
