//! TLS and mutual TLS, in the server and in `tig health` and `tig serve`,
//! with a throwaway CA made at test time.

use std::time::{Duration, Instant};
use tig_planner::service::pb;
use tig_planner::service::pb::planner_service_client::PlannerServiceClient;
use tig_planner::service::{self, ServiceConfig};

use crate::support::{config, corridor, create, Client, Server};

/// A throwaway CA, a server certificate for "localhost" and a client
/// certificate, all signed by the CA, as PEM.
struct TestPki {
    ca: String,
    server_cert: String,
    server_key: String,
    client_cert: String,
    client_key: String,
}

fn test_pki() -> TestPki {
    use rcgen::{BasicConstraints, CertificateParams, CertifiedIssuer, DnType, IsCa, KeyPair};
    let mut params = CertificateParams::new(Vec::<String>::new()).unwrap();
    params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    params.distinguished_name.push(DnType::CommonName, "tig test CA");
    let ca = CertifiedIssuer::self_signed(params, KeyPair::generate().unwrap()).unwrap();
    let leaf = |name: &str| {
        let key = KeyPair::generate().unwrap();
        let cert = CertificateParams::new(vec![name.to_string()]).unwrap().signed_by(&key, &ca).unwrap();
        (cert.pem(), key.serialize_pem())
    };
    let (server_cert, server_key) = leaf("localhost");
    let (client_cert, client_key) = leaf("uav-dispatcher");
    TestPki { ca: ca.pem(), server_cert, server_key, client_cert, client_key }
}

fn tls_config(pki: &TestPki, mutual: bool) -> ServiceConfig {
    ServiceConfig {
        tls: Some(service::tls::TlsPem {
            cert: pki.server_cert.clone().into_bytes(),
            key: pki.server_key.clone().into_bytes(),
            client_ca: mutual.then(|| pki.ca.clone().into_bytes()),
        }),
        ..config()
    }
}

/// A client over TLS trusting `ca`, with a client certificate if given.
async fn tls_client(server: &Server, ca: &str, identity: Option<(&str, &str)>) -> Result<Client, String> {
    use tonic::transport::{Certificate, ClientTlsConfig, Identity};
    let mut tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(ca)).domain_name("localhost");
    if let Some((cert, key)) = identity {
        tls = tls.identity(Identity::from_pem(cert, key));
    }
    let uri = server.addr.replace("http://", "https://");
    let channel = tonic::transport::Endpoint::from_shared(uri)
        .unwrap()
        .tls_config(tls)
        .unwrap()
        .connect()
        .await
        .map_err(|e| format!("{e:?}"))?;
    Ok(PlannerServiceClient::new(channel))
}

/// Whether a client can list maps: connecting or the call may fail.
async fn can_list(client: Result<Client, String>) -> bool {
    match client {
        Ok(mut c) => c.list_maps(pb::ListMapsRequest::default()).await.is_ok(),
        Err(_) => false,
    }
}

/// Runs `tig ARGS` off the async threads (the server under test shares
/// them), giving up after 20 s; returns the exit code and stdout + stderr.
async fn tig(args: Vec<String>) -> (Option<i32>, String) {
    tokio::task::spawn_blocking(move || {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_tig"))
            .args(&args)
            .env_remove("TIG_TLS_CERT")
            .env_remove("TIG_TLS_KEY")
            .env_remove("TIG_TLS_CLIENT_CA")
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let t = Instant::now();
        while child.try_wait().unwrap().is_none() {
            if t.elapsed() > Duration::from_secs(20) {
                let _ = child.kill();
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let out = child.wait_with_output().unwrap();
        let text =
            format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        (out.status.code(), text)
    })
    .await
    .unwrap()
}

/// A directory of its own for one test's files.
fn scratch_dir(test: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("tig-service-{test}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn write(dir: &std::path::Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

#[tokio::test]
async fn tls_serves_clients_that_trust_its_ca_and_refuses_plaintext() {
    let pki = test_pki();
    let server = Server::start(tls_config(&pki, false)).await;
    let mut c = tls_client(&server, &pki.ca, None).await.unwrap();
    create(&mut c, "m", corridor()).await;
    let maps = c.list_maps(pb::ListMapsRequest::default()).await.unwrap().into_inner().maps;
    assert_eq!(maps.len(), 1);
    assert!(!can_list(server.try_client().await.map_err(|e| e.to_string())).await, "plaintext is refused");
    let stranger = test_pki();
    assert!(!can_list(tls_client(&server, &stranger.ca, None).await).await, "another CA is not trusted");

    // `tig health` over TLS.
    let dir = scratch_dir("tls");
    let ca = write(&dir, "ca.pem", &pki.ca);
    let addr = server.addr.trim_start_matches("http://").to_string();
    let health = |extra: &[&str]| {
        let mut args = vec!["health".to_string(), "--addr".into(), addr.clone()];
        args.extend(extra.iter().map(|s| s.to_string()));
        tig(args)
    };
    let (code, out) = health(&["--tls-ca", &ca, "--tls-domain", "localhost"]).await;
    assert_eq!((code, out.trim()), (Some(0), "SERVING"));
    let (code, out) = health(&[]).await;
    assert_eq!(code, Some(1), "plaintext health check of a TLS server: {out}");
    assert!(out.starts_with("UNREACHABLE"), "{out}");
    let key = write(&dir, "server.key", &pki.server_key);
    let (code, out) = health(&["--tls-ca", &key]).await;
    assert_eq!(code, Some(1));
    assert!(out.contains("--tls-ca: no PEM certificate"), "a key is not a CA: {out}");
    std::fs::remove_dir_all(dir).unwrap();
    server.shutdown().await;
}

#[tokio::test]
async fn mutual_tls_requires_a_client_certificate_signed_by_the_client_ca() {
    let pki = test_pki();
    let server = Server::start(tls_config(&pki, true)).await;
    let identity = Some((pki.client_cert.as_str(), pki.client_key.as_str()));
    assert!(can_list(tls_client(&server, &pki.ca, identity).await).await);
    assert!(!can_list(tls_client(&server, &pki.ca, None).await).await, "no client certificate");
    let stranger = test_pki();
    let foreign = Some((stranger.client_cert.as_str(), stranger.client_key.as_str()));
    assert!(!can_list(tls_client(&server, &pki.ca, foreign).await).await, "a certificate of another CA");

    let dir = scratch_dir("mtls");
    let ca = write(&dir, "ca.pem", &pki.ca);
    let cert = write(&dir, "client.pem", &pki.client_cert);
    let key = write(&dir, "client.key", &pki.client_key);
    let addr = server.addr.trim_start_matches("http://").to_string();
    let args = |extra: &[&str]| {
        let mut args: Vec<String> = ["health", "--addr", &addr, "--tls-ca", &ca, "--tls-domain", "localhost"]
            .map(String::from)
            .into();
        args.extend(extra.iter().map(|s| s.to_string()));
        args
    };
    let (code, out) = tig(args(&["--tls-client-cert", &cert, "--tls-client-key", &key])).await;
    assert_eq!((code, out.trim()), (Some(0), "SERVING"));
    let (code, out) = tig(args(&[])).await;
    assert_eq!(code, Some(1), "{out}");
    let (code, out) = tig(args(&["--tls-client-cert", &cert])).await;
    assert_eq!(code, Some(1));
    assert!(out.contains("--tls-client-cert needs --tls-client-key"), "{out}");
    let (code, out) = tig(args(&["--tls-client-cert", &key, "--tls-client-key", &key])).await;
    assert_eq!(code, Some(1));
    assert!(out.contains("--tls-client-cert: no PEM certificate"), "{out}");
    std::fs::remove_dir_all(dir).unwrap();
    server.shutdown().await;
}

#[tokio::test]
async fn tls_flags_and_files_are_checked_before_the_server_listens() {
    let pki = test_pki();
    let dir = scratch_dir("tls-flags");
    let cert = write(&dir, "server.pem", &pki.server_cert);
    let key = write(&dir, "server.key", &pki.server_key);
    let garbage = write(&dir, "garbage.pem", "not a certificate\n");
    let missing = dir.join("missing.pem").to_string_lossy().into_owned();
    let serve = |extra: &[&str]| {
        let mut args: Vec<String> = ["serve", "--addr", "127.0.0.1:0"].map(String::from).into();
        args.extend(extra.iter().map(|s| s.to_string()));
        tig(args)
    };
    let cases: Vec<(Vec<&str>, String)> = vec![
        (vec!["--tls-cert", &cert], "--tls-cert needs --tls-key".into()),
        (vec!["--tls-key", &key], "--tls-key needs --tls-cert".into()),
        (vec!["--tls-client-ca", &cert], "--tls-client-ca needs --tls-cert and --tls-key".into()),
        (vec!["--tls-cert", &missing, "--tls-key", &key], format!("--tls-cert {missing}: cannot read")),
        (vec!["--tls-cert", &garbage, "--tls-key", &key], "--tls-cert: no PEM certificate".into()),
        (vec!["--tls-cert", &cert, "--tls-key", &cert], "--tls-key: no PEM private key".into()),
        (
            vec!["--tls-cert", &cert, "--tls-key", &key, "--tls-client-ca", &garbage],
            "--tls-client-ca: no PEM certificate".into(),
        ),
    ];
    for (extra, want) in cases {
        let (code, out) = serve(&extra).await;
        assert_eq!(code, Some(1), "{extra:?}: {out}");
        assert!(out.contains(&want), "{extra:?}: wanted {want:?} in {out}");
    }
    // A key of another certificate: each file parses, rustls refuses the pair.
    let other_key = write(&dir, "other.key", &pki.client_key);
    let (code, out) = serve(&["--tls-cert", &cert, "--tls-key", &other_key]).await;
    assert_eq!(code, Some(1), "{out}");
    assert!(out.contains("--tls-cert and --tls-key:"), "{out}");
    std::fs::remove_dir_all(dir).unwrap();
}
