//! `tandem.v1.Encoder`.

use std::future::Future;
use std::path::Path;
use std::sync::Arc;

use tandem_env::{GridConfig, HumanAction, Observation, human_action_from_index};
use tandem_models::fused::Tape;
use tandem_models::{
    Cvae, ErrorClass, MANIFEST_FILE, MAX_HISTORY, Manifest, ModelError, WindowStep,
};
use tandem_proto::action_index;
use tandem_proto::v1::encoder_server::{Encoder, EncoderServer};
use tandem_proto::v1::{EncodeRequest, EncodeResponse, HistoryStep, InfoRequest, ModelInfo};
use tandem_registry::{Loaded, ModelSlot};
use tandem_serving::{BoxStream, batched, single, standard_routes};
use tandem_wire::grid_to_wire;
use tokio::net::TcpListener;
use tonic::server::NamedService;
use tonic::{Request, Response, Status, Streaming};

/// A cVAE with the grid its windows are computed on.
#[derive(Debug)]
pub struct EncoderModel {
    /// The grid.
    pub grid: GridConfig,
    /// The cVAE.
    pub cvae: Cvae,
}

/// A loaded cVAE version.
pub type LoadedEncoder = Loaded<EncoderModel>;

/// The cVAE being served; swapping does not disturb requests in flight.
pub type EncoderSlot = ModelSlot<EncoderModel>;

impl EncoderModel {
    /// Loads a cVAE checkpoint directory.
    ///
    /// # Errors
    /// [`ModelError`] if it is not a loadable cVAE.
    pub fn load(dir: &Path) -> Result<Self, ModelError> {
        let grid = Manifest::read(&dir.join(MANIFEST_FILE))?.features.grid;
        let (cvae, _) = Cvae::load(dir, &grid)?;
        Ok(Self { grid, cvae })
    }

    /// The encoder input for one request's history (its last `n_h` steps,
    /// padded at the front when fewer, by the window rule of
    /// [`Cvae::write_window`]).
    fn window(&self, history: &[HistoryStep]) -> Result<Vec<f32>, String> {
        if history.is_empty() || history.len() > MAX_HISTORY {
            return Err(format!(
                "history has {} steps, expected 1 to {MAX_HISTORY} (this encoder reads the last {})",
                history.len(),
                self.cvae.spec().history
            ));
        }
        let g = &self.grid;
        let n_h = self.cvae.spec().history;
        let history = &history[history.len().saturating_sub(n_h)..];
        let mut steps = Vec::with_capacity(n_h);
        for h in history {
            let state = h.state.as_ref().ok_or("a history step has no state")?;
            let s3: Vec<i16> = state
                .s3
                .iter()
                .map(|&v| v.clamp(-1, i32::from(i16::MAX)) as i16)
                .collect();
            if state.sector >= u32::from(g.n_c)
                || state.ring >= u32::from(g.n_r)
                || state.payload > u32::from(g.p_max)
                || s3.len() != g.cells()
            {
                return Err("a history state does not fit the model's grid".to_owned());
            }
            let obs = Observation {
                pos: [state.sector as u16, state.ring as u16],
                payload: state.payload as u8,
                s3,
            };
            let mut features = vec![0.0; g.feature_len()];
            obs.write_features(g, &mut features);
            let human: HumanAction =
                human_action_from_index(i64::from(action_index(h.human_action())))
                    .map_err(|e| e.to_string())?;
            let error = match (
                human,
                human_action_from_index(i64::from(action_index(h.surrogate_action()))),
            ) {
                (None, _) => ErrorClass::NoAction,
                (Some(_), Ok(Some(optimum))) => ErrorClass::of(human, optimum),
                (Some(_), _) => {
                    return Err(
                        "a step with a human action needs the surrogate's action".to_owned()
                    );
                }
            };
            steps.push(WindowStep {
                error,
                human,
                features,
            });
        }
        let mut input = vec![0.0; self.cvae.spec().encoder_inputs()];
        self.cvae.write_window(&steps, &mut input);
        Ok(input)
    }

    /// Answers a batch with one forward pass, as `version`.
    fn answer(
        &self,
        version: &str,
        requests: &[EncodeRequest],
        tape: &mut Tape,
    ) -> Vec<EncodeResponse> {
        let windows: Vec<Result<Vec<f32>, String>> =
            requests.iter().map(|r| self.window(&r.history)).collect();
        let good: Vec<f32> = windows
            .iter()
            .filter_map(|w| w.as_ref().ok())
            .flatten()
            .copied()
            .collect();
        let n = windows.iter().filter(|w| w.is_ok()).count();
        let z_dim = self.cvae.spec().z_dim;
        let mut z = vec![0.0; n * z_dim];
        if n > 0 {
            metrics::histogram!("tandem_encoder_batch_size").record(n as f64);
            metrics::counter!("tandem_encoder_encodings_total").increment(n as u64);
            self.cvae.encode_with(&good, n, &mut z, tape);
        }
        let mut rows = z.chunks_exact(z_dim);
        requests
            .iter()
            .zip(windows)
            .map(|(r, w)| match w {
                Ok(_) => EncodeResponse {
                    id: r.id,
                    z1: rows.next().map(<[f32]>::to_vec).unwrap_or_default(),
                    model_version: version.to_owned(),
                    error: String::new(),
                    code: 0,
                },
                Err(error) => EncodeResponse {
                    id: r.id,
                    error,
                    code: tonic::Code::InvalidArgument as i32,
                    ..EncodeResponse::default()
                },
            })
            .collect()
    }
}

/// The model now, or UNAVAILABLE before the first version arrives.
fn current(slot: &EncoderSlot) -> Result<Arc<LoadedEncoder>, Status> {
    slot.get()
        .map_err(|_| Status::unavailable("no cVAE is loaded yet"))
}

/// The gRPC service.
#[derive(Debug, Clone)]
pub struct EncoderService {
    slot: Arc<EncoderSlot>,
}

impl EncoderService {
    /// Serves whatever `slot` holds.
    pub fn new(slot: Arc<EncoderSlot>) -> Self {
        Self { slot }
    }

    /// The tonic server for this service.
    pub fn into_server(self) -> EncoderServer<Self> {
        EncoderServer::new(self)
    }
}

#[tonic::async_trait]
impl Encoder for EncoderService {
    async fn encode(
        &self,
        request: Request<EncodeRequest>,
    ) -> Result<Response<EncodeResponse>, Status> {
        let encoder = current(&self.slot)?;
        let answers = encoder.model.answer(
            &encoder.version,
            &[request.into_inner()],
            &mut Tape::default(),
        );
        single(answers, |r| (&r.error, r.code))
    }

    type EncodeStreamStream = BoxStream<EncodeResponse>;

    async fn encode_stream(
        &self,
        request: Request<Streaming<EncodeRequest>>,
    ) -> Result<Response<Self::EncodeStreamStream>, Status> {
        let slot = Arc::clone(&self.slot);
        let mut tape = Tape::default();
        let stream = batched(request.into_inner(), move |batch| match current(&slot) {
            Ok(encoder) => encoder.model.answer(&encoder.version, batch, &mut tape),
            Err(status) => batch
                .iter()
                .map(|r| EncodeResponse {
                    id: r.id,
                    error: status.message().to_owned(),
                    code: status.code() as i32,
                    ..EncodeResponse::default()
                })
                .collect(),
        });
        Ok(Response::new(stream))
    }

    async fn info(&self, _request: Request<InfoRequest>) -> Result<Response<ModelInfo>, Status> {
        let e = current(&self.slot)?;
        Ok(Response::new(ModelInfo {
            version: e.version.clone(),
            kind: "cvae".to_owned(),
            input_len: e.model.cvae.spec().encoder_inputs() as u32,
            grid: Some(grid_to_wire(&e.model.grid)),
            history_len: e.model.cvae.spec().history as u32,
        }))
    }
}

/// Serves the encoder, with gRPC health and reflection, until `shutdown`.
///
/// # Errors
/// The transport's error if serving fails.
pub async fn serve(
    listener: TcpListener,
    slot: Arc<EncoderSlot>,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), tonic::transport::Error> {
    let mut routes =
        standard_routes(&[<EncoderServer<EncoderService> as NamedService>::NAME]).await;
    routes.add_service(EncoderService::new(slot).into_server());
    tandem_serving::serve(listener, routes.routes(), shutdown).await
}
