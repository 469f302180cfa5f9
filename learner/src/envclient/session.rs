//! One tonic Session stream to one env worker: reset and step all of its K envs; and the
//! one-off calls (health, spec) made before a Session opens.

use std::time::Duration;

use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};
use tonic::Streaming;
use tonic_health::pb::{health_check_response::ServingStatus, health_client::HealthClient};
use tracing::debug;

use crate::envclient::batch::{missing, Batch};
use crate::envclient::codec::f32_tensor;
use crate::envclient::security::{BearerToken, ClientSecurity};
use crate::envclient::spec::WorkerSpec;
use crate::error::{LearnerError, Result};
use crate::proto::{self, env_service_client::EnvServiceClient};

/// A channel whose every request carries the token (if any).
type Authorized = InterceptedService<Channel, BearerToken>;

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

async fn env_client_to(address: &str, deadline: Duration) -> Result<EnvServiceClient<Authorized>> {
    let channel = channel_to(address, deadline).await?;
    Ok(
        EnvServiceClient::with_interceptor(channel, ClientSecurity::get()?.bearer()?)
            .max_decoding_message_size(256 << 20)
            .max_encoding_message_size(64 << 20),
    )
}

/// The gRPC health service's word on a worker's EnvService: Ok when SERVING.
pub async fn health_of(address: &str, deadline: Duration) -> Result<()> {
    let channel = channel_to(address, deadline).await?;
    let mut client = HealthClient::with_interceptor(channel, ClientSecurity::get()?.bearer()?);
    let request = tonic_health::pb::HealthCheckRequest {
        service: "vacm.env.v1.EnvService".into(),
    };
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
    client: &mut EnvServiceClient<Authorized>,
    address: &str,
    deadline: Duration,
) -> Result<WorkerSpec> {
    let spec = answer(address, deadline, client.get_spec(proto::GetSpecRequest {}))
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
        let requests_stream = ReceiverStream::new(receiver);
        let call = tokio::spawn(async move { client.session(requests_stream).await });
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
        self.reset_with_options(seeds, scenario, "").await
    }

    /// `reset` with the env's further reset options, a JSON object ("" for none; see
    /// `config::reset_options_json`).
    pub async fn reset_with_options(
        &mut self,
        seeds: &[i64],
        scenario: &str,
        options_json: &str,
    ) -> Result<Batch> {
        let envs = seeds
            .iter()
            .map(|&seed| proto::EnvReset {
                seed: Some(seed),
                scenario: scenario.into(),
                options_json: options_json.into(),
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
