//! A client of the server's REST API (`/api/v1`, on the server's `--http-addr`): sessions,
//! recordings, replays and comparisons, for `motion-cli sessions` and `motion-cli plot`.
//!
//! Answers are JSON values as the server's OpenAPI document (`GET /api/v1/openapi.json`)
//! describes them; an error answer is an RFC 9457 problem whose `detail` becomes the error
//! message.

use serde_json::Value;

/// The REST API's default base URL.
pub const DEFAULT_URL: &str = "http://127.0.0.1:8080";

/// A REST failure.
#[derive(Debug, thiserror::Error)]
pub enum RestError {
    /// The server could not be reached.
    #[error("{url}: {error}")]
    Connect {
        /// The URL.
        url: String,
        /// Why.
        error: reqwest::Error,
    },
    /// The server answered with an error.
    #[error("{url}: {status}: {detail}")]
    Problem {
        /// The URL.
        url: String,
        /// The HTTP status.
        status: u16,
        /// The problem's detail.
        detail: String,
    },
    /// The answer was not what the API promises.
    #[error("{url}: the answer did not decode: {error}")]
    Decode {
        /// The URL.
        url: String,
        /// Why.
        error: String,
    },
}

/// A connection to a server's REST API.
#[derive(Debug, Clone)]
pub struct RestClient {
    base: String,
    http: reqwest::Client,
    token: Option<String>,
}

impl RestClient {
    /// A client of the API at `base` (e.g. `http://127.0.0.1:8080`), sending `token` as a bearer
    /// token when the server requires one.
    pub fn new(base: &str, token: Option<&str>) -> Self {
        Self {
            base: base.trim_end_matches('/').to_owned(),
            http: reqwest::Client::new(),
            token: token.map(str::to_owned),
        }
    }

    /// As [`RestClient::new`], trusting only the certificate authority `ca_pem` (PEM) for an
    /// `https://` API (a server started with `--tls-cert`).
    pub fn with_ca(base: &str, token: Option<&str>, ca_pem: &[u8]) -> Result<Self, RestError> {
        let failed = |error| RestError::Connect {
            url: base.to_owned(),
            error,
        };
        let ca = reqwest::Certificate::from_pem(ca_pem).map_err(failed)?;
        let http = reqwest::Client::builder()
            .tls_built_in_root_certs(false)
            .add_root_certificate(ca)
            .build()
            .map_err(failed)?;
        Ok(Self {
            base: base.trim_end_matches('/').to_owned(),
            http,
            token: token.map(str::to_owned),
        })
    }

    fn url(&self, path: &str) -> String {
        format!("{}/api/v1{path}", self.base)
    }

    async fn send(
        &self,
        request: reqwest::RequestBuilder,
        url: &str,
    ) -> Result<reqwest::Response, RestError> {
        let request = match &self.token {
            Some(t) => request.bearer_auth(t),
            None => request,
        };
        let response = request.send().await.map_err(|error| RestError::Connect {
            url: url.to_owned(),
            error,
        })?;
        let status = response.status();
        if status.is_success() {
            return Ok(response);
        }
        let text = response.text().await.unwrap_or_default();
        let detail = serde_json::from_str::<Value>(&text)
            .ok()
            .and_then(|p| p["detail"].as_str().map(str::to_owned))
            .unwrap_or(text);
        Err(RestError::Problem {
            url: url.to_owned(),
            status: status.as_u16(),
            detail,
        })
    }

    async fn json(&self, request: reqwest::RequestBuilder, url: &str) -> Result<Value, RestError> {
        self.send(request, url)
            .await?
            .json()
            .await
            .map_err(|e| RestError::Decode {
                url: url.to_owned(),
                error: e.to_string(),
            })
    }

    /// `GET path` (under `/api/v1`) with query parameters.
    pub async fn get(&self, path: &str, query: &[(&str, String)]) -> Result<Value, RestError> {
        let url = self.url(path);
        self.json(self.http.get(&url).query(query), &url).await
    }

    /// `POST path` (under `/api/v1`) with a JSON body.
    pub async fn post(&self, path: &str, body: &Value) -> Result<Value, RestError> {
        let url = self.url(path);
        self.json(self.http.post(&url).json(body), &url).await
    }

    /// `POST path` with a JSON body, for an answer without one (204).
    pub async fn post_empty(&self, path: &str, body: &Value) -> Result<(), RestError> {
        let url = self.url(path);
        self.send(self.http.post(&url).json(body), &url)
            .await
            .map(|_| ())
    }

    /// `GET path` as text (CSV).
    pub async fn text(&self, path: &str, query: &[(&str, String)]) -> Result<String, RestError> {
        let url = self.url(path);
        let response = self.send(self.http.get(&url).query(query), &url).await?;
        response
            .text()
            .await
            .map_err(|error| RestError::Connect { url, error })
    }

    /// A session's MCAP recording.
    pub async fn recording(&self, session_id: &str) -> Result<Vec<u8>, RestError> {
        let url = self.url(&format!("/sessions/{session_id}/recording"));
        let response = self.send(self.http.get(&url), &url).await?;
        response
            .bytes()
            .await
            .map(|b| b.to_vec())
            .map_err(|error| RestError::Connect { url, error })
    }
}
