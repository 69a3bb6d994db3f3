//! The security flags of the coordinator, the worker and the client commands, and the
//! validated settings ([`ServerSecurity`], [`ClientSecurity`]) they become.

use std::convert::Infallible;
use std::fmt;
use std::path::PathBuf;

use crate::security::{flags, ClientSecurity, SecurityError, ServerSecurity, Token};
use clap::Args;

/// A token as typed, kept out of `Debug` until [`Token::new`] checks it.
#[derive(Clone)]
pub struct SecretArg(String);

impl fmt::Debug for SecretArg {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("***")
    }
}

/// Never fails, so clap never quotes the value in an error message.
fn secret(value: &str) -> Result<SecretArg, Infallible> {
    Ok(SecretArg(value.to_string()))
}

/// How a client (the client commands, a worker registering, the coordinator calling its
/// workers) reaches a server.
#[derive(Args, Debug, Clone, Default)]
#[command(next_help_heading = "Security")]
pub struct ClientSecurityArgs {
    /// CA certificate(s), PEM, to verify the server's certificate with; needed for https://
    /// URLs (only these CAs are trusted).
    #[arg(long, value_name = "FILE")]
    pub tls_ca: Option<PathBuf>,
    /// Certificate chain, PEM, presented to servers that demand client certificates.
    #[arg(long, value_name = "FILE", requires_all = ["tls_client_key", "tls_ca"])]
    pub tls_client_cert: Option<PathBuf>,
    /// Private key, PEM, of --tls-client-cert.
    #[arg(long, value_name = "FILE", requires = "tls_client_cert")]
    pub tls_client_key: Option<PathBuf>,
    /// File holding the cluster's bearer token (a trailing newline is dropped).
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
    /// The cluster's bearer token itself. Prefer the environment variable or --token-file:
    /// other users can read command lines.
    #[arg(
        long,
        value_name = "TOKEN",
        env = "CLOTHFIT_TOKEN",
        hide_env_values = true,
        value_parser = secret
    )]
    pub token: Option<SecretArg>,
}

impl ClientSecurityArgs {
    /// The token, from --token-file or CLOTHFIT_TOKEN / --token; `None` when neither is set.
    pub fn token(&self) -> Result<Option<Token>, SecurityError> {
        match (&self.token_file, &self.token) {
            (Some(_), Some(_)) => Err(SecurityError::Token {
                origin: format!("{} and {}", flags::TOKEN_FILE, flags::TOKEN_ENV),
                reason: "is given twice: set one of them",
            }),
            (Some(path), None) => Token::from_file(path).map(Some),
            (None, Some(SecretArg(value))) => {
                Token::new(value, &format!("{} (or --token)", flags::TOKEN_ENV)).map(Some)
            }
            (None, None) => Ok(None),
        }
    }

    /// The client settings: TLS when --tls-ca is given, and the token.
    pub fn client(&self) -> Result<ClientSecurity, SecurityError> {
        let security = ClientSecurity::default().with_token(self.token()?);
        let identity = match (&self.tls_client_cert, &self.tls_client_key) {
            (Some(cert), Some(key)) => Some((cert.as_path(), key.as_path())),
            _ => None,
        };
        match &self.tls_ca {
            Some(ca) => security.with_tls(ca, identity),
            None => Ok(security),
        }
    }
}

/// A server's flags (coordinator, worker): its own TLS identity and client-certificate CA,
/// plus the client flags it uses to call the other side and the shared token.
#[derive(Args, Debug, Clone, Default)]
#[command(next_help_heading = "Security")]
pub struct ServiceSecurityArgs {
    /// This server's certificate chain, PEM: serve TLS (with --tls-key).
    #[arg(long, value_name = "FILE", requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// Private key, PEM, of --tls-cert.
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Accept only clients presenting a certificate signed by this CA, PEM (mutual TLS;
    /// needs --tls-cert).
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    pub tls_client_ca: Option<PathBuf>,
    #[command(flatten)]
    pub client: ClientSecurityArgs,
}

impl ServiceSecurityArgs {
    /// The server settings: TLS when --tls-cert is given, and the token every call but
    /// health's must carry.
    pub fn server(&self) -> Result<ServerSecurity, SecurityError> {
        let security = ServerSecurity::default().with_token(self.client.token()?);
        match (&self.tls_cert, &self.tls_key) {
            (Some(cert), Some(key)) => security.with_tls(cert, key, self.tls_client_ca.as_deref()),
            (None, None) if self.tls_client_ca.is_some() => Err(missing(flags::TLS_CERT)),
            (None, None) => Ok(security),
            (Some(_), None) => Err(missing(flags::TLS_KEY)),
            (None, Some(_)) => Err(missing(flags::TLS_CERT)),
        }
    }

    /// The settings for calling the other side.
    pub fn client(&self) -> Result<ClientSecurity, SecurityError> {
        self.client.client()
    }
}

/// Clap enforces the pairs; this covers settings built in code.
fn missing(flag: &'static str) -> SecurityError {
    SecurityError::Tls {
        flags: flag.to_string(),
        reason: "is required by the other TLS flags given".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser, Debug)]
    struct Server {
        #[command(flatten)]
        security: ServiceSecurityArgs,
    }

    #[derive(Parser, Debug)]
    struct Client {
        #[command(flatten)]
        security: ClientSecurityArgs,
    }

    #[test]
    fn tls_flags_parse_and_come_in_pairs() {
        let parsed = Server::try_parse_from([
            "s",
            "--tls-cert",
            "c.pem",
            "--tls-key",
            "k.pem",
            "--tls-client-ca",
            "ca.pem",
            "--tls-ca",
            "peer-ca.pem",
            "--tls-client-cert",
            "cc.pem",
            "--tls-client-key",
            "ck.pem",
            "--token-file",
            "t",
        ])
        .expect("parses");
        let s = parsed.security;
        assert_eq!(s.tls_cert, Some(PathBuf::from("c.pem")));
        assert_eq!(s.tls_key, Some(PathBuf::from("k.pem")));
        assert_eq!(s.tls_client_ca, Some(PathBuf::from("ca.pem")));
        assert_eq!(s.client.tls_ca, Some(PathBuf::from("peer-ca.pem")));
        assert_eq!(s.client.tls_client_cert, Some(PathBuf::from("cc.pem")));
        assert_eq!(s.client.tls_client_key, Some(PathBuf::from("ck.pem")));
        assert_eq!(s.client.token_file, Some(PathBuf::from("t")));

        for (args, needed) in [
            (&["s", "--tls-cert", "c.pem"][..], "--tls-key"),
            (&["s", "--tls-key", "k.pem"][..], "--tls-cert"),
            (&["s", "--tls-client-ca", "ca.pem"][..], "--tls-cert"),
            (
                &["s", "--tls-client-cert", "c.pem", "--tls-ca", "a"][..],
                "--tls-client-key",
            ),
            (
                &["s", "--tls-client-cert", "c.pem", "--tls-client-key", "k"][..],
                "--tls-ca",
            ),
        ] {
            let e = Server::try_parse_from(args)
                .expect_err("an incomplete pair")
                .to_string();
            assert!(e.contains(needed), "{args:?}: {e}");
        }
    }

    #[test]
    fn a_token_given_twice_is_refused_and_never_printed() {
        let parsed = Client::try_parse_from([
            "c",
            "--token",
            "very-secret-value",
            "--token-file",
            "/nonexistent",
        ])
        .expect("parses");
        assert!(!format!("{parsed:?}").contains("very-secret"), "{parsed:?}");
        let e = parsed.security.token().expect_err("twice").to_string();
        assert!(
            e.contains("--token-file") && e.contains("CLOTHFIT_TOKEN"),
            "{e}"
        );
        assert!(!e.contains("very-secret"), "{e}");
    }

    #[test]
    fn a_bad_token_is_refused_without_quoting_it() {
        let parsed = Client::try_parse_from(["c", "--token", "has space"]).expect("parses");
        let e = parsed.security.client().expect_err("a space").to_string();
        assert!(
            e.contains("CLOTHFIT_TOKEN") && !e.contains("has space"),
            "{e}"
        );
    }

    #[test]
    fn no_flags_is_plain_text_without_a_token() {
        let parsed = Server::try_parse_from(["s"]).expect("parses");
        let server = parsed.security.server().expect("plain");
        assert!(!server.is_tls() && !server.has_token());
        assert!(!parsed.security.client().expect("plain").is_tls());
    }
}
