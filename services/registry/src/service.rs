//! `tandem.v1.ModelRegistry` over a [`Registry`].

use std::collections::HashMap;
use std::sync::Arc;

use tandem_models::{MANIFEST_FILE, WEIGHTS_FILE};
use tandem_proto::v1::model_chunk::Kind;
use tandem_proto::v1::model_registry_server::{ModelRegistry, ModelRegistryServer};
use tandem_proto::v1::{
    GetModelRequest, ListModelsRequest, ListModelsResponse, ModelChunk, ModelHeader, ModelVersion,
    PromoteRequest, RollbackRequest, WatchVersionsRequest,
};
use tandem_serving::auth::acting_person;
use tandem_serving::{BoxStream, standard_routes};
use tokio::net::TcpListener;
use tokio::sync::Semaphore;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::BroadcastStream;
use tokio_stream::wrappers::errors::BroadcastStreamRecvError;
use tonic::server::NamedService;
use tonic::{Request, Response, Status, Streaming};

use super::store::{Approval, Gate, Promotion, Publication, Registry, check_header};

/// Bytes per chunk sent by `Get`.
pub const CHUNK_BYTES: usize = 64 << 10;

/// Uploads received at once, at most (each spooled to disk, up to
/// [`crate::MAX_MODEL_BYTES`]).
pub const MAX_UPLOADS: usize = 2;

/// The gRPC service.
#[derive(Debug, Clone)]
pub struct RegistryService {
    registry: Arc<Registry>,
    gate: Option<Arc<dyn Gate>>,
    uploads: Arc<Semaphore>,
}

impl RegistryService {
    /// Serves `registry`; promotions pass `gate` (without one, only a
    /// forced promotion moves an alias).
    pub fn new(registry: Arc<Registry>, gate: Option<Arc<dyn Gate>>) -> Self {
        Self {
            registry,
            gate,
            uploads: Arc::new(Semaphore::new(MAX_UPLOADS)),
        }
    }

    /// The service for a server's routes.
    pub fn into_server(self) -> ModelRegistryServer<Self> {
        ModelRegistryServer::new(self)
    }

    /// Makes `name:version` live if the gate lets it (or `force`), as
    /// `by`.
    async fn promote_as(
        &self,
        name: String,
        version: u32,
        force: bool,
        by: String,
    ) -> Result<ModelVersion, Status> {
        let registry = Arc::clone(&self.registry);
        let gate = self.gate.clone();
        let moved = tokio::task::spawn_blocking(move || {
            let approval = if force {
                Approval::Forced
            } else {
                let gate = gate.ok_or_else(|| {
                    Status::failed_precondition(
                        "this registry has no gate to score a version with; force the promotion to make it live anyway",
                    )
                })?;
                let candidacy = registry.candidacy(&name, version)?;
                if candidacy.version.live {
                    return Ok(candidacy.version);
                }
                Approval::Gate(gate.evaluate(&candidacy))
            };
            Ok(registry.promote(&name, version, &by, approval)?)
        })
        .await
        .map_err(|e| Status::internal(format!("promoting failed: {e}")))?;
        if let Ok(v) = &moved {
            tracing::info!(name = %v.name, version = v.version, force, "promoted");
        }
        moved
    }
}

/// Serves `service` alone on `listener` (with health and reflection) until
/// `shutdown` completes.
///
/// # Errors
/// The transport's error if serving fails.
pub async fn serve(
    listener: TcpListener,
    service: RegistryService,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), tonic::transport::Error> {
    let name = <ModelRegistryServer<RegistryService> as NamedService>::NAME;
    let mut routes = standard_routes(&[name]).await;
    routes.add_service(service.into_server());
    tandem_serving::serve(listener, routes.routes(), shutdown).await
}

#[tonic::async_trait]
impl ModelRegistry for RegistryService {
    async fn publish(
        &self,
        request: Request<Streaming<ModelChunk>>,
    ) -> Result<Response<ModelVersion>, Status> {
        let _upload = Arc::clone(&self.uploads).try_acquire_owned().map_err(|_| {
            Status::resource_exhausted(format!(
                "{MAX_UPLOADS} uploads are in progress; try again when one is done"
            ))
        })?;
        let by = acting_person(&request);
        let mut stream = request.into_inner();
        let header = match stream.next().await {
            Some(Ok(ModelChunk {
                kind: Some(Kind::Header(h)),
            })) => h,
            Some(Err(status)) => return Err(status),
            _ => {
                return Err(Status::invalid_argument(
                    "the first chunk must be the header",
                ));
            }
        };
        // Refused on the header, before any weights are read.
        check_header(&header.name, &header.manifest_json)?;
        // Spooled to disk as they come, their safetensors header checked as
        // soon as it is in: junk is refused on its first chunk.
        let mut upload = self.registry.upload()?;
        while let Some(chunk) = stream.next().await {
            match chunk?.kind {
                Some(Kind::Data(bytes)) => upload.push(&bytes).await?,
                _ => {
                    return Err(Status::invalid_argument(
                        "only the first chunk may be a header",
                    ));
                }
            }
        }
        let weights = upload.finish().await?;
        let registry = Arc::clone(&self.registry);
        // A promotion that is not forced is stored as a candidate first,
        // then passes the gate as a Promote does.
        let how = Publication {
            promotion: if header.promote && header.force {
                Promotion::Forced
            } else {
                Promotion::Candidate
            },
            evaluation: None,
            by: by.clone(),
        };
        let (name, manifest) = (header.name.clone(), header.manifest_json);
        let version = tokio::task::spawn_blocking(move || {
            registry.publish_spooled(&name, &manifest, weights, how)
        })
        .await
        .map_err(|e| Status::internal(format!("publishing failed: {e}")))??;
        tracing::info!(name = %version.name, version = version.version, "published");
        if !header.promote || version.live {
            return Ok(Response::new(version));
        }
        // Refused or not, it is stored: the answer is the version, and a
        // refusal is in its history (a client retrying an error would
        // publish it twice).
        if let Err(status) = self
            .promote_as(header.name.clone(), version.version, false, by)
            .await
        {
            tracing::info!(name = %header.name, version = version.version, %status, "published, not promoted");
        }
        let (now, _) = self.registry.get(&header.name, version.version)?;
        Ok(Response::new(now))
    }

    type GetStream = BoxStream<ModelChunk>;

    async fn get(
        &self,
        request: Request<GetModelRequest>,
    ) -> Result<Response<Self::GetStream>, Status> {
        let req = request.into_inner();
        let (version, dir) = self.registry.get(&req.name, req.version)?;
        let manifest = tokio::fs::read_to_string(dir.join(MANIFEST_FILE))
            .await
            .map_err(|e| Status::internal(format!("reading the manifest: {e}")))?;
        let weights = tokio::fs::read(dir.join(WEIGHTS_FILE))
            .await
            .map_err(|e| Status::internal(format!("reading the weights: {e}")))?;
        let header = ModelChunk {
            kind: Some(Kind::Header(ModelHeader {
                name: version.name,
                manifest_json: manifest,
                version: version.version,
                promote: false,
                force: false,
            })),
        };
        let data: Vec<_> = weights
            .chunks(CHUNK_BYTES)
            .map(|c| {
                Ok(ModelChunk {
                    kind: Some(Kind::Data(c.to_vec())),
                })
            })
            .collect();
        let stream = tokio_stream::iter(std::iter::once(Ok(header)).chain(data));
        Ok(Response::new(Box::pin(stream)))
    }

    async fn list(
        &self,
        request: Request<ListModelsRequest>,
    ) -> Result<Response<ListModelsResponse>, Status> {
        let versions = self.registry.list(&request.into_inner().name);
        Ok(Response::new(ListModelsResponse { versions }))
    }

    type WatchVersionsStream = BoxStream<ModelVersion>;

    async fn watch_versions(
        &self,
        request: Request<WatchVersionsRequest>,
    ) -> Result<Response<Self::WatchVersionsStream>, Status> {
        let name = request.into_inner().name;
        // Subscribe before reading the aliases, so no move falls between.
        let events = self.registry.subscribe();
        let current = self.registry.live(&name);
        let mut last_sent: HashMap<String, u32> = current
            .iter()
            .map(|v| (v.name.clone(), v.version))
            .collect();
        let live = BroadcastStream::new(events).filter_map(move |event| match event {
            Ok(v) if name.is_empty() || v.name == name => {
                // A move heard before the first read is already in `current`.
                let moved = last_sent.insert(v.name.clone(), v.version) != Some(v.version);
                moved.then_some(Ok(v))
            }
            Ok(_) => None,
            Err(BroadcastStreamRecvError::Lagged(n)) => Some(Err(Status::data_loss(format!(
                "this watcher fell {n} versions behind; watch again"
            )))),
        });
        let stream: Self::WatchVersionsStream =
            Box::pin(tokio_stream::iter(current.into_iter().map(Ok)).chain(live));
        Ok(Response::new(stream))
    }

    async fn promote(
        &self,
        request: Request<PromoteRequest>,
    ) -> Result<Response<ModelVersion>, Status> {
        let by = acting_person(&request);
        let req = request.into_inner();
        let live = self
            .promote_as(req.name, req.version, req.force, by)
            .await?;
        Ok(Response::new(live))
    }

    async fn rollback(
        &self,
        request: Request<RollbackRequest>,
    ) -> Result<Response<ModelVersion>, Status> {
        let by = acting_person(&request);
        let name = request.into_inner().name;
        let registry = Arc::clone(&self.registry);
        let live = tokio::task::spawn_blocking(move || registry.rollback(&name, &by))
            .await
            .map_err(|e| Status::internal(format!("rolling back failed: {e}")))??;
        Ok(Response::new(live))
    }
}
