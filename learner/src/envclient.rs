//! One tonic Session stream to one env worker: reset and step all of its K envs.

use std::sync::OnceLock;
use std::time::Duration;

use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::metadata::MetadataValue;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};
use tonic::Streaming;
use tonic_health::pb::{health_check_response::ServingStatus, health_client::HealthClient};
use tracing::debug;

use crate::error::{LearnerError, Result};
use crate::proto::{self, env_service_client::EnvServiceClient};

/// Element types of the proto's Tensor.
fn dtype_size(dtype: i32) -> Option<usize> {
    match proto::DType::try_from(dtype).ok()? {
        proto::DType::DtypeUint8 | proto::DType::DtypeBool => Some(1),
        proto::DType::DtypeFloat32 | proto::DType::DtypeInt32 => Some(4),
        proto::DType::DtypeFloat64 | proto::DType::DtypeInt64 => Some(8),
        proto::DType::DtypeUnspecified => None,
    }
}

fn check_tensor(t: &proto::Tensor, dtype: proto::DType, what: &str) -> Result<()> {
    if t.dtype != dtype as i32 {
        return Err(LearnerError::Protocol(format!(
            "{what}: dtype {} where {dtype:?} was expected",
            t.dtype
        )));
    }
    let count: i64 = t.shape.iter().product();
    let size = dtype_size(t.dtype).unwrap_or(0);
    if t.data.len() != count as usize * size {
        return Err(LearnerError::Protocol(format!(
            "{what}: {} bytes for shape {:?}",
            t.data.len(),
            t.shape
        )));
    }
    Ok(())
}

pub fn f32s(t: &proto::Tensor, what: &str) -> Result<Vec<f32>> {
    check_tensor(t, proto::DType::DtypeFloat32, what)?;
    Ok(t.data
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

pub fn f64s(t: &proto::Tensor, what: &str) -> Result<Vec<f64>> {
    check_tensor(t, proto::DType::DtypeFloat64, what)?;
    Ok(t.data
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().expect("chunk of 8")))
        .collect())
}

pub fn bools(t: &proto::Tensor, what: &str) -> Result<Vec<bool>> {
    check_tensor(t, proto::DType::DtypeBool, what)?;
    Ok(t.data.iter().map(|&b| b != 0).collect())
}

pub fn f32_tensor(values: &[f32], shape: &[i64]) -> proto::Tensor {
    proto::Tensor {
        dtype: proto::DType::DtypeFloat32 as i32,
        shape: shape.to_vec(),
        data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
    }
}

/// What a worker hosts, decoded from its Spec.
#[derive(Clone, Debug)]
pub struct WorkerSpec {
    pub env_id: String,
    pub num_envs: usize,
    /// (height, width, channels) of the "image" observation.
    pub image_shape: [usize; 3],
    pub joints: usize,
    pub action_dim: usize,
    pub action_low: Vec<f32>,
    pub action_high: Vec<f32>,
    /// The scenarios a reset may ask for.
    pub scenarios: Vec<String>,
    pub info_keys: Vec<String>,
}

impl WorkerSpec {
    fn from_proto(spec: proto::Spec, address: &str) -> Result<Self> {
        let bad = |message: String| LearnerError::Worker {
            address: address.into(),
            message,
        };
        let entry = |name: &str| {
            spec.observation
                .iter()
                .find(|o| o.name == name)
                .and_then(|o| o.space.clone())
                .ok_or_else(|| bad(format!("observation has no {name:?} entry")))
        };
        let image = entry("image")?;
        let joints = entry("joints")?;
        if image.shape.len() != 3 || image.dtype != proto::DType::DtypeUint8 as i32 {
            return Err(bad(format!(
                "image must be (H, W, C) uint8, got {:?}",
                image.shape
            )));
        }
        let action = spec
            .action
            .ok_or_else(|| bad("spec has no action space".into()))?;
        if action.shape.len() != 1 || action.dtype != proto::DType::DtypeFloat32 as i32 {
            return Err(bad(format!(
                "action must be a float32 vector, got {:?}",
                action.shape
            )));
        }
        let low = f32s(
            action
                .low
                .as_ref()
                .ok_or_else(|| bad("no action low".into()))?,
            "low",
        )?;
        let high = f32s(
            action
                .high
                .as_ref()
                .ok_or_else(|| bad("no action high".into()))?,
            "high",
        )?;
        Ok(Self {
            env_id: spec.env_id,
            num_envs: spec.num_envs as usize,
            image_shape: [
                image.shape[0] as usize,
                image.shape[1] as usize,
                image.shape[2] as usize,
            ],
            joints: joints.shape.iter().product::<i64>() as usize,
            action_dim: action.shape[0] as usize,
            action_low: low,
            action_high: high,
            scenarios: spec.scenarios,
            info_keys: spec.info_keys,
        })
    }
}

/// The K envs after a reset or a step, decoded.
#[derive(Clone, Debug, Default)]
pub struct Batch {
    /// K x H x W x C bytes.
    pub images: Vec<u8>,
    /// K x joints.
    pub joints: Vec<f32>,
    pub rewards: Vec<f32>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// Per Spec.info_keys, K values (NaN where absent).
    pub info: Vec<(String, Vec<f64>)>,
    /// (env index, image bytes, joints) of envs whose episode ended.
    pub finals: Vec<(usize, Vec<u8>, Vec<f32>)>,
    /// (env index, message) of envs that raised.
    pub failures: Vec<(usize, String)>,
}

impl Batch {
    pub fn info(&self, key: &str) -> Option<&[f64]> {
        self.info
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_slice())
    }

    fn from_proto(result: proto::StepResult, spec: &WorkerSpec) -> Result<Self> {
        let mut batch = Batch::default();
        let k = spec.num_envs;
        for entry in &result.observation {
            let t = entry.tensor.as_ref().ok_or_else(|| missing(&entry.name))?;
            match entry.name.as_str() {
                "image" => {
                    check_tensor(t, proto::DType::DtypeUint8, "image")?;
                    batch.images = t.data.clone();
                }
                "joints" => batch.joints = f32s(t, "joints")?,
                _ => {}
            }
        }
        let frame = spec.image_shape.iter().product::<usize>();
        if batch.images.len() != k * frame || batch.joints.len() != k * spec.joints {
            return Err(LearnerError::Protocol(format!(
                "observation sizes {} and {} do not fit {k} envs",
                batch.images.len(),
                batch.joints.len()
            )));
        }
        batch.rewards = f32s(
            result.reward.as_ref().ok_or_else(|| missing("reward"))?,
            "reward",
        )?;
        batch.terminated = bools(
            result
                .terminated
                .as_ref()
                .ok_or_else(|| missing("terminated"))?,
            "terminated",
        )?;
        batch.truncated = bools(
            result
                .truncated
                .as_ref()
                .ok_or_else(|| missing("truncated"))?,
            "truncated",
        )?;
        for entry in &result.info {
            let t = entry.tensor.as_ref().ok_or_else(|| missing(&entry.name))?;
            batch.info.push((entry.name.clone(), f64s(t, &entry.name)?));
        }
        for final_obs in result.final_observations {
            let mut image = vec![];
            let mut joints = vec![];
            for entry in final_obs.observation {
                let t = entry.tensor.ok_or_else(|| missing("final observation"))?;
                match entry.name.as_str() {
                    "image" => image = t.data,
                    "joints" => joints = f32s(&t, "final joints")?,
                    _ => {}
                }
            }
            batch
                .finals
                .push((final_obs.env_index as usize, image, joints));
        }
        batch.failures = result
            .failures
            .into_iter()
            .map(|f| (f.env_index as usize, f.message))
            .collect();
        Ok(batch)
    }
}

fn missing(what: &str) -> LearnerError {
    LearnerError::Protocol(format!("response lacks {what}"))
}

type SessionCall = tokio::task::JoinHandle<
    std::result::Result<tonic::Response<Streaming<proto::SessionResponse>>, tonic::Status>,
>;

/// A connected worker with an open Session.
pub struct EnvClient {
    pub address: String,
    pub spec: WorkerSpec,
    requests: mpsc::Sender<proto::SessionRequest>,
    /// The Session's response stream, once the worker has answered (grpcio sends no headers
    /// before its first response, so the call is awaited only after the first request).
    responses: Option<Streaming<proto::SessionResponse>>,
    call: Option<SessionCall>,
    next_id: u64,
    deadline: Duration,
}

/// How the learner authenticates to env workers across an untrusted network. Read once,
/// here and only here, from the environment (secrets stay out of configs and command lines):
/// - `VACM_ENV_TOKEN`: a shared token, sent as `authorization: Bearer TOKEN` on every call
///   (a worker started with the same variable refuses calls without it: UNAUTHENTICATED);
/// - `VACM_ENV_TLS_CA`: a PEM file of the CA that signed the workers' certificates; when
///   set, every connection is TLS and the worker's certificate is verified against it;
/// - `VACM_ENV_TLS_DOMAIN`: the name the certificates carry, when it is not the host
///   dialled (replicas reached by their IP addresses).
///
/// All three are unset by default: plain HTTP/2 on a private network.
#[derive(Clone, Debug, Default)]
pub struct ClientSecurity {
    pub token: Option<String>,
    pub tls_ca_pem: Option<Vec<u8>>,
    pub tls_domain: Option<String>,
}

impl ClientSecurity {
    pub fn from_env() -> Result<Self> {
        let var = |name: &str| std::env::var(name).ok().filter(|v| !v.is_empty());
        let tls_ca_pem = match var("VACM_ENV_TLS_CA") {
            Some(path) => Some(std::fs::read(&path).map_err(|e| {
                LearnerError::Config(format!("VACM_ENV_TLS_CA={path}: cannot read it: {e}"))
            })?),
            None => None,
        };
        Ok(Self {
            token: var("VACM_ENV_TOKEN"),
            tls_ca_pem,
            tls_domain: var("VACM_ENV_TLS_DOMAIN"),
        })
    }

    /// The process's settings, read on first use.
    pub fn get() -> Result<&'static Self> {
        static SECURITY: OnceLock<std::result::Result<ClientSecurity, String>> = OnceLock::new();
        SECURITY
            .get_or_init(|| Self::from_env().map_err(|e| e.to_string()))
            .as_ref()
            .map_err(|e| LearnerError::Config(e.clone()))
    }

    /// `request` with the token's metadata, if there is a token.
    fn authorize<T>(&self, mut request: tonic::Request<T>) -> Result<tonic::Request<T>> {
        if let Some(token) = &self.token {
            let value: MetadataValue<_> = format!("Bearer {token}").parse().map_err(|_| {
                LearnerError::Config("VACM_ENV_TOKEN holds characters metadata cannot carry".into())
            })?;
            request.metadata_mut().insert("authorization", value);
        }
        Ok(request)
    }
}

async fn channel_to(address: &str, deadline: Duration) -> Result<Channel> {
    let security = ClientSecurity::get()?;
    let scheme = if security.tls_ca_pem.is_some() {
        "https"
    } else {
        "http"
    };
    let uri = if address.contains("://") {
        address.to_string()
    } else {
        format!("{scheme}://{address}")
    };
    let worker_err = |message: String| LearnerError::Worker {
        address: address.into(),
        message,
    };
    let mut endpoint = Endpoint::from_shared(uri)
        .map_err(|e| worker_err(e.to_string()))?
        .connect_timeout(deadline)
        .tcp_nodelay(true)
        .http2_keep_alive_interval(Duration::from_secs(10))
        .keep_alive_timeout(Duration::from_secs(5));
    if let Some(pem) = &security.tls_ca_pem {
        let mut tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(pem));
        if let Some(domain) = &security.tls_domain {
            tls = tls.domain_name(domain.clone());
        }
        endpoint = endpoint
            .tls_config(tls)
            .map_err(|e| worker_err(format!("TLS: {e}")))?;
    }
    tokio::time::timeout(deadline, endpoint.connect())
        .await
        .map_err(|_| LearnerError::Deadline(address.into()))?
        .map_err(|e| worker_err(format!("cannot connect: {}", with_sources(&e))))
}

/// `call`'s answer within `deadline`: none in time is `Deadline`, a gRPC status `Rpc`.
async fn answer<T>(
    address: &str,
    deadline: Duration,
    call: impl std::future::Future<Output = std::result::Result<T, tonic::Status>>,
) -> Result<T> {
    tokio::time::timeout(deadline, call)
        .await
        .map_err(|_| LearnerError::Deadline(address.into()))?
        .map_err(|status| LearnerError::Rpc {
            address: address.into(),
            status: Box::new(status),
        })
}

/// An error with its causes ("transport error" alone does not say a TLS handshake failed).
fn with_sources(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(cause) = source {
        text.push_str(": ");
        text.push_str(&cause.to_string());
        source = cause.source();
    }
    text
}

async fn env_client_to(address: &str, deadline: Duration) -> Result<EnvServiceClient<Channel>> {
    Ok(EnvServiceClient::new(channel_to(address, deadline).await?)
        .max_decoding_message_size(256 << 20)
        .max_encoding_message_size(64 << 20))
}

/// The gRPC health service's word on a worker's EnvService: Ok when SERVING.
pub async fn health_of(address: &str, deadline: Duration) -> Result<()> {
    let mut client = HealthClient::new(channel_to(address, deadline).await?);
    let request = ClientSecurity::get()?.authorize(tonic::Request::new(
        tonic_health::pb::HealthCheckRequest {
            service: "vacm.env.v1.EnvService".into(),
        },
    ))?;
    let status = answer(address, deadline, client.check(request))
        .await?
        .into_inner()
        .status;
    if status == ServingStatus::Serving as i32 {
        Ok(())
    } else {
        Err(LearnerError::Worker {
            address: address.into(),
            message: format!(
                "health: {}",
                ServingStatus::try_from(status).map_or("unknown", |s| s.as_str_name())
            ),
        })
    }
}

async fn spec_from(
    client: &mut EnvServiceClient<Channel>,
    address: &str,
    deadline: Duration,
) -> Result<WorkerSpec> {
    let request =
        ClientSecurity::get()?.authorize(tonic::Request::new(proto::GetSpecRequest {}))?;
    let spec = answer(address, deadline, client.get_spec(request))
        .await?
        .into_inner();
    WorkerSpec::from_proto(spec, address)
}

/// A worker's Spec, without opening a Session.
pub async fn spec_of(address: &str, deadline: Duration) -> Result<WorkerSpec> {
    let mut client = env_client_to(address, deadline).await?;
    spec_from(&mut client, address, deadline).await
}

impl EnvClient {
    /// Connects, reads the Spec and opens a Session; every call waits at most `deadline`.
    pub async fn connect(address: &str, deadline: Duration) -> Result<Self> {
        let mut client = env_client_to(address, deadline).await?;
        let spec = spec_from(&mut client, address, deadline).await?;
        let (requests, receiver) = mpsc::channel(4);
        let request =
            ClientSecurity::get()?.authorize(tonic::Request::new(ReceiverStream::new(receiver)))?;
        let call = tokio::spawn(async move { client.session(request).await });
        debug!(address, env = %spec.env_id, k = spec.num_envs, "session opening");
        Ok(Self {
            address: address.into(),
            spec,
            requests,
            responses: None,
            call: Some(call),
            next_id: 0,
            deadline,
        })
    }

    async fn responses(&mut self) -> Result<&mut Streaming<proto::SessionResponse>> {
        if self.responses.is_none() {
            let call = self
                .call
                .take()
                .ok_or_else(|| LearnerError::Protocol("session call lost".into()))?;
            let response = tokio::time::timeout(self.deadline, call)
                .await
                .map_err(|_| LearnerError::Deadline(self.address.clone()))?
                .map_err(|e| LearnerError::Protocol(format!("session task: {e}")))?
                .map_err(|status| LearnerError::Rpc {
                    address: self.address.clone(),
                    status: Box::new(status),
                })?;
            self.responses = Some(response.into_inner());
        }
        Ok(self.responses.as_mut().expect("set above"))
    }

    async fn call(&mut self, request: proto::session_request::Request) -> Result<Batch> {
        let id = self.next_id;
        self.next_id += 1;
        let message = proto::SessionRequest {
            id,
            request: Some(request),
        };
        let address = self.address.clone();
        let closed = || LearnerError::Worker {
            address: address.clone(),
            message: "session closed".into(),
        };
        self.requests.send(message).await.map_err(|_| closed())?;
        let deadline = self.deadline;
        let responses = self.responses().await?;
        let response = answer(&address, deadline, responses.message())
            .await?
            .ok_or_else(closed)?;
        if response.id != id {
            return Err(LearnerError::Protocol(format!(
                "response {} to request {id}",
                response.id
            )));
        }
        Batch::from_proto(
            response.result.ok_or_else(|| missing("result"))?,
            &self.spec,
        )
    }

    /// Resets every env; `seeds` has K entries or is empty, `scenario` may be empty.
    pub async fn reset(&mut self, seeds: &[i64], scenario: &str) -> Result<Batch> {
        let envs = seeds
            .iter()
            .map(|&seed| proto::EnvReset {
                seed: Some(seed),
                scenario: scenario.into(),
                options_json: String::new(),
            })
            .collect();
        self.call(proto::session_request::Request::Reset(
            proto::ResetRequest { envs },
        ))
        .await
    }

    /// Steps every env with `actions` (K x action_dim, row-major).
    pub async fn step(&mut self, actions: &[f32]) -> Result<Batch> {
        let shape = [self.spec.num_envs as i64, self.spec.action_dim as i64];
        let actions = f32_tensor(actions, &shape);
        self.call(proto::session_request::Request::Step(proto::StepRequest {
            actions: Some(actions),
        }))
        .await
    }
}
