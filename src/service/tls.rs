//! TLS for the server, optionally mutual (client certificates signed by a
//! given CA), with tonic's rustls (`tls-ring`).
//!
//! The PEM material is checked when the server starts, file by file, so a
//! wrong or mangled file is a startup error naming its flag rather than a
//! handshake that fails for every client later.

use rustls_pki_types::pem::PemObject;
use rustls_pki_types::{CertificateDer, PrivateKeyDer};
use std::fmt;
use tonic::transport::{Certificate, Identity, ServerTlsConfig};

/// The server's certificate chain and key, and the CA that signs the
/// client certificates it accepts (mutual TLS) if any. All PEM.
#[derive(Clone)]
pub struct TlsPem {
    /// The server's certificate, then any intermediates.
    pub cert: Vec<u8>,
    pub key: Vec<u8>,
    /// With it, every client must present a certificate this CA signed.
    pub client_ca: Option<Vec<u8>>,
}

/// Which TLS file a [`TlsError`] is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TlsFile {
    Cert,
    Key,
    ClientCa,
}

impl TlsFile {
    /// The `tig serve` flag that names the file.
    pub fn flag(self) -> &'static str {
        match self {
            TlsFile::Cert => "--tls-cert",
            TlsFile::Key => "--tls-key",
            TlsFile::ClientCa => "--tls-client-ca",
        }
    }
}

/// Why the TLS material cannot serve.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TlsError {
    /// One file is not the PEM it should be.
    #[error("{}: {message}", .file.flag())]
    Invalid { file: TlsFile, message: String },
    /// Each file parses, but rustls refuses them together (e.g. a key that
    /// is not the certificate's).
    #[error("--tls-cert and --tls-key: rustls refuses them together (is the key the certificate's?): {0}")]
    Rejected(String),
}

// The key stays out of logs and panics.
impl fmt::Debug for TlsPem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TlsPem")
            .field("cert_bytes", &self.cert.len())
            .field("key", &"<redacted>")
            .field("client_ca_bytes", &self.client_ca.as_ref().map(Vec::len))
            .finish()
    }
}

impl TlsPem {
    /// Checks that each file holds what it should (certificates, one
    /// private key), then that rustls accepts them together.
    pub fn check(&self) -> Result<(), TlsError> {
        let invalid = |file| move |message| TlsError::Invalid { file, message };
        check_certificates(&self.cert).map_err(invalid(TlsFile::Cert))?;
        check_private_key(&self.key).map_err(invalid(TlsFile::Key))?;
        if let Some(ca) = &self.client_ca {
            check_certificates(ca).map_err(invalid(TlsFile::ClientCa))?;
        }
        let built = tonic::transport::Server::builder().tls_config(self.tonic_config());
        built.map(|_| ()).map_err(|e| TlsError::Rejected(error_chain(&e)))
    }

    /// The checked material as tonic's server configuration. Mutual TLS
    /// requires a client certificate (it is not optional).
    pub fn server_config(&self) -> Result<ServerTlsConfig, TlsError> {
        self.check()?;
        Ok(self.tonic_config())
    }

    fn tonic_config(&self) -> ServerTlsConfig {
        let config = ServerTlsConfig::new().identity(Identity::from_pem(&self.cert, &self.key));
        match &self.client_ca {
            Some(ca) => config.client_ca_root(Certificate::from_pem(ca)),
            None => config,
        }
    }

    /// Whether clients must present a certificate.
    pub fn mutual(&self) -> bool {
        self.client_ca.is_some()
    }
}

/// `e` and its sources: tonic's own message is only "transport error".
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(&format!(": {s}"));
        source = s.source();
    }
    text
}

/// Checks that `pem` holds one or more certificates and nothing mangled;
/// the error says what is wrong (the caller names the file).
pub fn check_certificates(pem: &[u8]) -> Result<(), String> {
    let certs = CertificateDer::pem_slice_iter(pem)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| format!("not PEM certificates: {e}"))?;
    if certs.is_empty() {
        return Err("no PEM certificate (-----BEGIN CERTIFICATE-----) found".into());
    }
    Ok(())
}

/// Checks that `pem` holds a private key.
pub fn check_private_key(pem: &[u8]) -> Result<(), String> {
    PrivateKeyDer::from_pem_slice(pem)
        .map(|_| ())
        .map_err(|e| format!("no PEM private key (PKCS#8, PKCS#1 or SEC1): {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_files_are_named_by_their_flag() {
        let pair = rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).unwrap();
        let good = TlsPem {
            cert: pair.cert.pem().into_bytes(),
            key: pair.signing_key.serialize_pem().into_bytes(),
            client_ca: None,
        };
        good.check().unwrap();
        assert!(good.server_config().is_ok());
        let stranger = rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).unwrap();
        let other_key = stranger.signing_key.serialize_pem().into_bytes();
        let e = TlsPem { key: other_key, ..good.clone() }.check().unwrap_err();
        assert!(matches!(e, TlsError::Rejected(_)), "a key of another certificate: {e}");
        assert!(e.to_string().starts_with("--tls-cert and --tls-key: "), "{e}");
        let e = TlsPem { cert: b"hello".to_vec(), ..good.clone() }.check().unwrap_err();
        assert_eq!(e.to_string(), "--tls-cert: no PEM certificate (-----BEGIN CERTIFICATE-----) found");
        // Swapped files: the key where the certificate goes, and vice versa.
        let swapped = TlsPem { cert: good.key.clone(), key: good.cert.clone(), client_ca: None };
        assert!(swapped.check().unwrap_err().to_string().starts_with("--tls-cert: "));
        let e = TlsPem { key: good.cert.clone(), ..good.clone() }.check().unwrap_err();
        assert!(e.to_string().starts_with("--tls-key: no PEM private key"), "{e}");
        let mangled = String::from_utf8(good.cert.clone()).unwrap().replacen('M', "*", 3);
        let e = TlsPem { client_ca: Some(mangled.into_bytes()), ..good.clone() }.check().unwrap_err();
        assert!(e.to_string().starts_with("--tls-client-ca: not PEM certificates"), "{e}");
        assert!(!format!("{good:?}").contains("PRIVATE"), "Debug hides the key");
    }
}
