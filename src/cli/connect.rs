//! How the command line's clients (`tig health`, `tig loadgen`) reach a
//! server: plaintext, or TLS trusting one CA, optionally with a client
//! certificate for a server that requires mutual TLS.

use std::path::{Path, PathBuf};
use tig_planner::service::tls::{check_certificates, check_private_key};
use tonic::transport::{Certificate, ClientTlsConfig, Endpoint, Identity};

/// The client's TLS flags, shared by the subcommands that connect.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ClientTlsArgs {
    /// Connect with TLS, trusting only this CA certificate (PEM); plaintext without it.
    #[arg(long, env = "TIG_CLIENT_TLS_CA")]
    pub tls_ca: Option<PathBuf>,
    /// The name the server's certificate must carry (default: the host in --addr).
    #[arg(long, env = "TIG_CLIENT_TLS_DOMAIN")]
    pub tls_domain: Option<String>,
    /// Client certificate (PEM) for a server with mutual TLS; needs --tls-client-key.
    #[arg(long, env = "TIG_CLIENT_TLS_CERT")]
    pub tls_client_cert: Option<PathBuf>,
    /// The client certificate's private key (PEM).
    #[arg(long, env = "TIG_CLIENT_TLS_KEY")]
    pub tls_client_key: Option<PathBuf>,
}

/// Reads a PEM file named by `flag`, saying which flag when it cannot.
pub fn read_pem(flag: &str, path: &Path) -> anyhow::Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| anyhow::anyhow!("{flag} {}: cannot read: {e}", path.display()))
}

/// `HOST:PORT` as a URI: `http://`, or `https://` with TLS. A full URI is
/// kept as given.
pub fn endpoint_uri(addr: &str, tls: bool) -> String {
    if addr.contains("://") {
        addr.to_string()
    } else if tls {
        format!("https://{addr}")
    } else {
        format!("http://{addr}")
    }
}

/// The endpoint for `addr` with the TLS the flags ask for.
pub fn endpoint(addr: &str, tls: &ClientTlsArgs) -> anyhow::Result<Endpoint> {
    let Some(ca_path) = &tls.tls_ca else {
        for (set, flag) in [
            (tls.tls_domain.is_some(), "--tls-domain"),
            (tls.tls_client_cert.is_some(), "--tls-client-cert"),
            (tls.tls_client_key.is_some(), "--tls-client-key"),
        ] {
            anyhow::ensure!(!set, "{flag} needs --tls-ca (the CA that signed the server's certificate)");
        }
        return Ok(Endpoint::from_shared(endpoint_uri(addr, false))?);
    };
    let uri = endpoint_uri(addr, true);
    anyhow::ensure!(uri.starts_with("https://"), "--tls-ca needs an https:// address, not {uri}");
    // tonic takes a file without certificates as an empty trust store, and
    // every handshake would then fail as if the server were wrong.
    let ca = read_pem("--tls-ca", ca_path)?;
    check_certificates(&ca).map_err(|e| anyhow::anyhow!("--tls-ca: {e}"))?;
    let mut config = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(ca));
    if let Some(domain) = &tls.tls_domain {
        config = config.domain_name(domain);
    }
    match (&tls.tls_client_cert, &tls.tls_client_key) {
        (Some(cert), Some(key)) => {
            let (cert, key) = (read_pem("--tls-client-cert", cert)?, read_pem("--tls-client-key", key)?);
            check_certificates(&cert).map_err(|e| anyhow::anyhow!("--tls-client-cert: {e}"))?;
            check_private_key(&key).map_err(|e| anyhow::anyhow!("--tls-client-key: {e}"))?;
            config = config.identity(Identity::from_pem(cert, key));
        }
        (None, None) => {}
        (Some(_), None) => anyhow::bail!("--tls-client-cert needs --tls-client-key"),
        (None, Some(_)) => anyhow::bail!("--tls-client-key needs --tls-client-cert"),
    }
    Endpoint::from_shared(uri)?.tls_config(config).map_err(|e| anyhow::anyhow!("TLS client: {e:#}"))
}
