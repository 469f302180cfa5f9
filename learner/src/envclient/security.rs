//! How the learner authenticates to env workers: the token and the TLS settings, read from
//! the environment once.

use std::sync::OnceLock;

use tonic::metadata::{Ascii, MetadataValue};
use tonic::service::Interceptor;
use tonic::Status;

use crate::error::{LearnerError, Result};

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

    /// The interceptor that sends the token on every call (none without a token).
    pub fn bearer(&self) -> Result<BearerToken> {
        let header = match &self.token {
            Some(token) => Some(format!("Bearer {token}").parse().map_err(|_| {
                LearnerError::Config(
                    "VACM_ENV_TOKEN holds characters gRPC metadata cannot carry".into(),
                )
            })?),
            None => None,
        };
        Ok(BearerToken { header })
    }
}

/// Adds `authorization: Bearer TOKEN` to every request of the client it wraps: the token
/// is sent by the channel, not by each call site.
#[derive(Clone, Debug, Default)]
pub struct BearerToken {
    header: Option<MetadataValue<Ascii>>,
}

impl Interceptor for BearerToken {
    fn call(
        &mut self,
        mut request: tonic::Request<()>,
    ) -> std::result::Result<tonic::Request<()>, Status> {
        if let Some(header) = &self.header {
            request
                .metadata_mut()
                .insert("authorization", header.clone());
        }
        Ok(request)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_token_goes_on_every_request_and_a_bad_one_is_named() {
        let security = ClientSecurity {
            token: Some("s3cret".into()),
            ..Default::default()
        };
        let mut bearer = security.bearer().unwrap();
        for _ in 0..2 {
            let request = bearer.call(tonic::Request::new(())).unwrap();
            assert_eq!(
                request.metadata().get("authorization").unwrap(),
                "Bearer s3cret"
            );
        }
        let mut none = ClientSecurity::default().bearer().unwrap();
        assert!(none
            .call(tonic::Request::new(()))
            .unwrap()
            .metadata()
            .is_empty());
        let bad = ClientSecurity {
            token: Some("line\nbreak".into()),
            ..Default::default()
        };
        assert!(bad
            .bearer()
            .unwrap_err()
            .to_string()
            .contains("VACM_ENV_TOKEN"));
    }
}
