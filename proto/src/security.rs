//! Transport security shared by the coordinator, the workers and the command-line client.
//!
//! - [`ServerSecurity`]: a server's TLS identity (optionally demanding client certificates)
//!   and the bearer token it requires; [`ServerSecurity::guard`] wraps a service so every call
//!   must carry the token. Health (`grpc.health.v1`) is left unwrapped on purpose, so probes
//!   need no secret.
//! - [`ClientSecurity`]: the CA a client verifies servers with, the certificate it presents,
//!   and the token it attaches to every call ([`AuthChannel`]).
//! - [`Token`]: the cluster's shared secret. Its `Debug` and `Display` print `***`, it is
//!   compared in constant time, and no error message ever contains it.
//!
//! The default of each is plain text with no token: what the in-process cluster of
//! `clothfit fit` uses on loopback.

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use rustls_pki_types::pem::PemObject;
use rustls_pki_types::{CertificateDer, PrivateKeyDer};
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;
use tonic::metadata::{AsciiMetadataValue, MetadataMap};
use tonic::service::interceptor::InterceptedService;
use tonic::service::Interceptor;
use tonic::transport::{
    Certificate, Channel, ClientTlsConfig, Endpoint, Identity, Server, ServerTlsConfig,
};
use tonic::{Request, Status};
use tracing::warn;

/// The flags the command lines give these settings under; errors name them.
pub mod flags {
    pub const TLS_CERT: &str = "--tls-cert";
    pub const TLS_KEY: &str = "--tls-key";
    pub const TLS_CLIENT_CA: &str = "--tls-client-ca";
    pub const TLS_CA: &str = "--tls-ca";
    pub const TLS_CLIENT_CERT: &str = "--tls-client-cert";
    pub const TLS_CLIENT_KEY: &str = "--tls-client-key";
    pub const TOKEN_FILE: &str = "--token-file";
    pub const TOKEN_ENV: &str = "CLOTHFIT_TOKEN";
}

/// A TLS handshake that has not finished by then is dropped, so idle sockets cannot pile up.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// Why a security setting cannot be used. Messages name the flag and the file; none contains
/// a token.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SecurityError {
    #[error("{flag} {}: cannot read the file: {error}", path.display())]
    Read {
        flag: &'static str,
        path: PathBuf,
        // In the message, not a `source`, so chains print it once.
        error: std::io::Error,
    },
    #[error("{flag} {}: {reason}", path.display())]
    File {
        flag: &'static str,
        path: PathBuf,
        reason: String,
    },
    /// A token given in the environment or on the command line is unusable.
    #[error("{origin}: the token {reason}")]
    Token {
        origin: String,
        reason: &'static str,
    },
    /// Certificates and keys that parse but do not make a TLS configuration together.
    #[error("{flags}: {reason}")]
    Tls { flags: String, reason: String },
    #[error("{url:?} {reason}")]
    Url { url: String, reason: String },
}

/// The cluster's bearer token.
#[derive(Clone)]
pub struct Token(Arc<str>);

impl Token {
    /// Checks a token from `origin` (a flag and file, or an environment variable, named in
    /// errors); trailing newlines are dropped.
    pub fn new(value: &str, origin: &str) -> Result<Token, SecurityError> {
        let value = value.trim_end_matches(['\n', '\r']);
        let reason = if value.is_empty() {
            Some("is empty")
        } else if !value.bytes().all(|b| b.is_ascii_graphic()) {
            // It travels in an HTTP header: `Bearer <token>`.
            Some("must be printable ASCII without spaces")
        } else {
            None
        };
        match reason {
            Some(reason) => Err(SecurityError::Token {
                origin: origin.to_string(),
                reason,
            }),
            None => Ok(Token(value.into())),
        }
    }

    /// Reads a token file (`--token-file`).
    pub fn from_file(path: &Path) -> Result<Token, SecurityError> {
        let text = read(flags::TOKEN_FILE, path)?;
        let text = String::from_utf8(text)
            .map_err(|_| file_error(flags::TOKEN_FILE, path, "is not UTF-8 text"))?;
        if text.trim_end_matches(['\n', '\r']).is_empty() {
            return Err(file_error(flags::TOKEN_FILE, path, "the file is empty"));
        }
        Token::new(&text, &format!("{} {}", flags::TOKEN_FILE, path.display()))
    }

    /// Whether `presented` is this token. Both sides are hashed first, so the comparison
    /// takes the same time whatever the lengths and contents.
    pub fn matches(&self, presented: &str) -> bool {
        let ours = Sha256::digest(self.0.as_bytes());
        let theirs = Sha256::digest(presented.as_bytes());
        ours.ct_eq(&theirs).into()
    }

    /// Checks the `authorization: Bearer <token>` metadata of a call.
    pub fn check(&self, metadata: &MetadataMap) -> Result<(), Status> {
        let Some(value) = metadata.get("authorization") else {
            return Err(Status::unauthenticated(
                "this server requires `authorization: Bearer <token>` metadata (the cluster token)",
            ));
        };
        let presented = value
            .to_str()
            .ok()
            .and_then(|v| v.split_once(' '))
            .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
            .map(|(_, token)| token.trim());
        match presented {
            Some(token) if self.matches(token) => Ok(()),
            Some(_) => Err(Status::unauthenticated(
                "authorization: the bearer token is not this cluster's token",
            )),
            None => Err(Status::unauthenticated(
                "authorization: expected `Bearer <token>`",
            )),
        }
    }

    fn header(&self) -> Option<AsciiMetadataValue> {
        // `new` admits only printable ASCII, which always makes a header value.
        let mut value = AsciiMetadataValue::try_from(format!("Bearer {}", self.0)).ok()?;
        // Never indexed by HPACK, and printed as "Sensitive".
        value.set_sensitive(true);
        Some(value)
    }
}

impl fmt::Debug for Token {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Token(***)")
    }
}

impl fmt::Display for Token {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("***")
    }
}

/// Rejects calls without the token; passes every call when there is none.
#[derive(Clone, Debug, Default)]
pub struct RequireToken(Option<Token>);

impl Interceptor for RequireToken {
    fn call(&mut self, request: Request<()>) -> Result<Request<()>, Status> {
        if let Some(token) = &self.0 {
            if let Err(status) = token.check(request.metadata()) {
                warn!(peer = ?request.remote_addr(), "refused a call: {}", status.message());
                return Err(status);
            }
        }
        Ok(request)
    }
}

/// Adds `authorization: Bearer <token>` to every call when there is a token.
#[derive(Clone, Default)]
pub struct AttachToken(Option<AsciiMetadataValue>);

impl Interceptor for AttachToken {
    fn call(&mut self, mut request: Request<()>) -> Result<Request<()>, Status> {
        if let Some(value) = &self.0 {
            request
                .metadata_mut()
                .insert("authorization", value.clone());
        }
        Ok(request)
    }
}

impl fmt::Debug for AttachToken {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let token = if self.0.is_some() { "***" } else { "none" };
        f.debug_tuple("AttachToken").field(&token).finish()
    }
}

/// A channel whose calls carry the client's token.
pub type AuthChannel = InterceptedService<Channel, AttachToken>;

/// A service whose calls must carry the server's token.
pub type Guarded<S> = InterceptedService<S, RequireToken>;

/// How a server secures its port. The default is plain text and no token.
#[derive(Clone, Default)]
pub struct ServerSecurity {
    tls: Option<ServerTlsConfig>,
    client_auth: bool,
    token: Option<Token>,
}

impl ServerSecurity {
    /// Serves TLS with the certificate chain in `cert` and its key in `key`; with `client_ca`,
    /// accepts only clients presenting a certificate signed by that CA (mutual TLS).
    pub fn with_tls(
        mut self,
        cert: &Path,
        key: &Path,
        client_ca: Option<&Path>,
    ) -> Result<ServerSecurity, SecurityError> {
        let identity = identity(cert, key, (flags::TLS_CERT, flags::TLS_KEY))?;
        let mut config = ServerTlsConfig::new()
            .identity(identity)
            .timeout(HANDSHAKE_TIMEOUT);
        if let Some(ca) = client_ca {
            config = config.client_ca_root(certificates(flags::TLS_CLIENT_CA, ca)?);
        }
        // Building the acceptor now reports a key that does not fit its certificate here,
        // naming the flags, rather than when serving starts.
        Server::builder()
            .tls_config(config.clone())
            .map_err(|e| SecurityError::Tls {
                flags: tls_flags(
                    &[flags::TLS_CERT, flags::TLS_KEY],
                    client_ca.map(|_| flags::TLS_CLIENT_CA),
                ),
                reason: error_chain(&e),
            })?;
        self.tls = Some(config);
        self.client_auth = client_ca.is_some();
        Ok(self)
    }

    /// Requires `token` on every call but health's.
    pub fn with_token(mut self, token: Option<Token>) -> ServerSecurity {
        self.token = token;
        self
    }

    pub fn is_tls(&self) -> bool {
        self.tls.is_some()
    }

    pub fn has_token(&self) -> bool {
        self.token.is_some()
    }

    /// Turns on TLS in `builder` when configured.
    pub fn apply<L>(&self, builder: Server<L>) -> Result<Server<L>, tonic::transport::Error> {
        match &self.tls {
            Some(config) => builder.tls_config(config.clone()),
            None => Ok(builder),
        }
    }

    /// Wraps `service` so its calls need the token (when there is one).
    pub fn guard<S>(&self, service: S) -> Guarded<S> {
        InterceptedService::new(service, RequireToken(self.token.clone()))
    }
}

impl fmt::Debug for ServerSecurity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ServerSecurity")
            .field("tls", &self.tls.is_some())
            .field("client_auth", &self.client_auth)
            .field("token", &self.token)
            .finish()
    }
}

/// How a client reaches a server. The default is plain text and no token.
#[derive(Clone, Default)]
pub struct ClientSecurity {
    tls: Option<ClientTlsConfig>,
    token: Option<Token>,
}

impl ClientSecurity {
    /// Verifies servers against the CA certificates in `ca` (and only those); with
    /// `identity` (certificate chain, key), presents that certificate to servers that demand
    /// one.
    pub fn with_tls(
        mut self,
        ca: &Path,
        identity: Option<(&Path, &Path)>,
    ) -> Result<ClientSecurity, SecurityError> {
        let mut config = ClientTlsConfig::new()
            .ca_certificate(certificates(flags::TLS_CA, ca)?)
            .timeout(HANDSHAKE_TIMEOUT);
        if let Some((cert, key)) = identity {
            config = config.identity(self::identity(
                cert,
                key,
                (flags::TLS_CLIENT_CERT, flags::TLS_CLIENT_KEY),
            )?);
        }
        // As for servers: a mismatched key shows up now, naming the flags.
        Endpoint::from_static("https://localhost")
            .tls_config(config.clone())
            .map_err(|e| SecurityError::Tls {
                flags: tls_flags(
                    &[flags::TLS_CA],
                    identity.map(|_| "--tls-client-cert/--tls-client-key"),
                ),
                reason: error_chain(&e),
            })?;
        self.tls = Some(config);
        Ok(self)
    }

    /// Attaches `token` to every call.
    pub fn with_token(mut self, token: Option<Token>) -> ClientSecurity {
        self.token = token;
        self
    }

    pub fn is_tls(&self) -> bool {
        self.tls.is_some()
    }

    /// An endpoint for `url`: `https://` when TLS is configured, `http://` when not. A plain
    /// URL with TLS configured is refused rather than silently sent in the clear.
    pub fn endpoint(&self, url: &str) -> Result<Endpoint, SecurityError> {
        let refuse = |reason: String| SecurityError::Url {
            url: url.to_string(),
            reason,
        };
        let endpoint = Endpoint::from_shared(url.to_string())
            .map_err(|e| refuse(format!("is not a usable URL: {}", error_chain(&e))))?;
        let uri = endpoint.uri();
        if uri.host().is_none_or(str::is_empty) {
            return Err(refuse("has no host (e.g. http://10.0.0.7:50061)".into()));
        }
        match (uri.scheme_str(), &self.tls) {
            (Some("https"), Some(tls)) => endpoint
                .tls_config(tls.clone())
                .map_err(|e| refuse(format!("cannot use TLS: {}", error_chain(&e)))),
            (Some("http"), None) => Ok(endpoint),
            (Some("https"), None) => Err(refuse(format!(
                "is https:// but no {} names the CA to verify the server's certificate with",
                flags::TLS_CA
            ))),
            (Some("http"), Some(_)) => Err(refuse(format!(
                "is plain-text http:// but {} is set: use https://",
                flags::TLS_CA
            ))),
            _ => Err(refuse("is neither an http:// nor an https:// URL".into())),
        }
    }

    /// Wraps `channel` so its calls carry the token.
    pub fn intercept(&self, channel: Channel) -> AuthChannel {
        InterceptedService::new(
            channel,
            AttachToken(self.token.as_ref().and_then(Token::header)),
        )
    }
}

impl fmt::Debug for ClientSecurity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // `ClientTlsConfig`'s own Debug would print the client key.
        f.debug_struct("ClientSecurity")
            .field("tls", &self.tls.is_some())
            .field("token", &self.token)
            .finish()
    }
}

fn read(flag: &'static str, path: &Path) -> Result<Vec<u8>, SecurityError> {
    std::fs::read(path).map_err(|error| SecurityError::Read {
        flag,
        path: path.to_path_buf(),
        error,
    })
}

fn file_error(flag: &'static str, path: &Path, reason: impl Into<String>) -> SecurityError {
    SecurityError::File {
        flag,
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// The PEM certificates in a file; at least one.
fn certificates(flag: &'static str, path: &Path) -> Result<Certificate, SecurityError> {
    let pem = read(flag, path)?;
    let found = CertificateDer::pem_slice_iter(&pem)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| file_error(flag, path, format!("not a PEM certificate file: {e}")))?;
    if found.is_empty() {
        return Err(file_error(
            flag,
            path,
            "holds no PEM certificate (-----BEGIN CERTIFICATE-----)",
        ));
    }
    Ok(Certificate::from_pem(pem))
}

/// A certificate chain and its private key.
fn identity(
    cert: &Path,
    key: &Path,
    (cert_flag, key_flag): (&'static str, &'static str),
) -> Result<Identity, SecurityError> {
    let chain = certificates(cert_flag, cert)?;
    let key_pem = read(key_flag, key)?;
    PrivateKeyDer::from_pem_slice(&key_pem).map_err(|e| {
        file_error(
            key_flag,
            key,
            format!("holds no PEM private key (PKCS#8, PKCS#1 or SEC1): {e}"),
        )
    })?;
    Ok(Identity::from_pem(chain.into_inner(), key_pem))
}

fn tls_flags(always: &[&str], extra: Option<&str>) -> String {
    always
        .iter()
        .copied()
        .chain(extra)
        .collect::<Vec<_>>()
        .join("/")
}

/// An error with its sources, `a: b: c` (tonic's transport errors say little on their own).
pub fn error_chain(error: &(dyn std::error::Error + 'static)) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(e) = source {
        let next = e.to_string();
        if !text.ends_with(&next) {
            text.push_str(": ");
            text.push_str(&next);
        }
        source = e.source();
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metadata(value: &str) -> MetadataMap {
        let mut map = MetadataMap::new();
        map.insert("authorization", value.parse().expect("ascii"));
        map
    }

    #[test]
    fn the_token_never_shows_in_debug_or_display() {
        let token = Token::new("hunter2-secret", "test").expect("a valid token");
        assert_eq!(format!("{token:?}"), "Token(***)");
        assert_eq!(token.to_string(), "***");
        let client = ClientSecurity::default().with_token(Some(token.clone()));
        let server = ServerSecurity::default().with_token(Some(token));
        for text in [format!("{client:?}"), format!("{server:?}")] {
            assert!(!text.contains("hunter2"), "{text}");
        }
    }

    #[test]
    fn tokens_are_checked_without_echoing_them() {
        let token = Token::new("right-token\n", "test").expect("a valid token");
        assert!(token.check(&metadata("Bearer right-token")).is_ok());
        assert!(token.check(&metadata("bearer right-token")).is_ok());
        for (value, expected) in [
            ("Bearer wrong-token", "not this cluster's"),
            ("Bearer right-token-and-more", "not this cluster's"),
            ("Basic right-token", "expected `Bearer"),
            ("right-token", "expected `Bearer"),
        ] {
            let status = token.check(&metadata(value)).expect_err(value);
            assert_eq!(status.code(), tonic::Code::Unauthenticated, "{value}");
            assert!(
                status.message().contains(expected),
                "{value}: {}",
                status.message()
            );
            assert!(!status.message().contains("token-"), "{}", status.message());
        }
        let missing = token.check(&MetadataMap::new()).expect_err("no metadata");
        assert_eq!(missing.code(), tonic::Code::Unauthenticated);
    }

    #[test]
    fn token_files_lose_their_trailing_newline_and_must_not_be_empty() {
        let dir = std::env::temp_dir().join(format!("clothfit-token-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("a temp dir");
        let good = dir.join("good");
        std::fs::write(&good, "abc123\r\n").expect("written");
        assert!(Token::from_file(&good).expect("reads").matches("abc123"));
        let empty = dir.join("empty");
        std::fs::write(&empty, "\n").expect("written");
        let e = Token::from_file(&empty).expect_err("empty").to_string();
        assert!(
            e.contains("--token-file")
                && e.contains("empty")
                && e.contains(&*empty.to_string_lossy()),
            "{e}"
        );
        let spaced = dir.join("spaced");
        std::fs::write(&spaced, "two words\n").expect("written");
        let e = Token::from_file(&spaced).expect_err("a space").to_string();
        assert!(
            e.contains("printable ASCII") && !e.contains("two words"),
            "{e}"
        );
        let e = Token::from_file(&dir.join("missing"))
            .expect_err("missing")
            .to_string();
        assert!(
            e.contains("--token-file") && e.contains("cannot read"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn pem_files_are_checked_and_named() {
        let dir = std::env::temp_dir().join(format!("clothfit-pem-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("a temp dir");
        let junk = dir.join("junk.pem");
        std::fs::write(&junk, "not a certificate\n").expect("written");
        let e = ClientSecurity::default()
            .with_tls(&junk, None)
            .expect_err("no certificate")
            .to_string();
        assert!(
            e.starts_with("--tls-ca ") && e.contains("no PEM certificate"),
            "{e}"
        );
        let e = ServerSecurity::default()
            .with_tls(&dir.join("absent.pem"), &junk, None)
            .expect_err("no file")
            .to_string();
        assert!(
            e.starts_with("--tls-cert ") && e.contains("cannot read"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn urls_must_match_the_tls_setting() {
        let plain = ClientSecurity::default();
        assert!(plain.endpoint("http://127.0.0.1:1").is_ok());
        let e = plain
            .endpoint("https://127.0.0.1:1")
            .expect_err("no CA")
            .to_string();
        assert!(e.contains("--tls-ca"), "{e}");
        let e = plain
            .endpoint("ftp://127.0.0.1:1")
            .expect_err("scheme")
            .to_string();
        assert!(e.contains("neither"), "{e}");
        let e = plain.endpoint("not a url").expect_err("junk").to_string();
        assert!(e.contains("\"not a url\" is not a usable URL"), "{e}");
    }
}
