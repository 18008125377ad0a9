//! Authentication and scopes: every RPC refused without a valid token, the
//! same answer for every way a token can be wrong, the scope table end to
//! end, health and reflection open, static tokens reloaded on SIGHUP.

use crate::support::{self, circle, corridor, create, num, p, plan_on, Server};
use jsonwebtoken::{Algorithm, EncodingKey, Header};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};
use tig_planner::service::auth::{token_line, AuthMode, JwtVerifier, Rpc, Scope, TokensFile};
use tig_planner::service::pb;
use tig_planner::service::pb::planner_service_client::PlannerServiceClient;
use tig_planner::service::ServiceConfig;
use tonic::transport::Channel;
use tonic::Code;

const ISS: &str = "https://issuer.test";
const AUD: &str = "tig-planner";

struct Keys {
    dir: std::path::PathBuf,
    signing: EncodingKey,
    alg: Algorithm,
}

/// A fresh key pair of `alg` (Ed25519 or P-256), its public half in a file.
fn keys(alg: &'static rcgen::SignatureAlgorithm, jwt_alg: Algorithm, tag: &str) -> Keys {
    let pair = rcgen::KeyPair::generate_for(alg).unwrap();
    let dir = std::env::temp_dir().join(format!("tig-auth-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("public.pem"), pair.public_key_pem()).unwrap();
    let pem = pair.serialize_pem();
    let signing = match jwt_alg {
        Algorithm::EdDSA => EncodingKey::from_ed_pem(pem.as_bytes()).unwrap(),
        _ => EncodingKey::from_ec_pem(pem.as_bytes()).unwrap(),
    };
    Keys { dir, signing, alg: jwt_alg }
}

fn ed25519(tag: &str) -> Keys {
    keys(&rcgen::PKCS_ED25519, Algorithm::EdDSA, tag)
}

fn now() -> i64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_secs() as i64
}

/// Claims of a good token with `scope`; tests change one of them.
fn claims(scope: &str) -> serde_json::Map<String, serde_json::Value> {
    let mut c = serde_json::Map::new();
    c.insert("iss".into(), ISS.into());
    c.insert("aud".into(), AUD.into());
    c.insert("sub".into(), "tester".into());
    c.insert("exp".into(), (now() + 600).into());
    c.insert("nbf".into(), (now() - 5).into());
    c.insert("tenant".into(), "acme".into());
    c.insert("scope".into(), scope.into());
    c
}

fn sign(keys: &Keys, claims: &serde_json::Map<String, serde_json::Value>) -> String {
    jsonwebtoken::encode(&Header::new(keys.alg), claims, &keys.signing).unwrap()
}

async fn jwt_server(keys: &Keys) -> Server {
    let verifier = JwtVerifier::from_file(&keys.dir.join("public.pem"), ISS, AUD, "tenant").unwrap();
    Server::start(ServiceConfig { auth: AuthMode::Jwt(Arc::new(verifier)), ..support::config() }).await
}

/// Adds the bearer token to each call.
pub type AddToken = Box<dyn FnMut(tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> + Send>;
pub type Authed = PlannerServiceClient<tonic::service::interceptor::InterceptedService<Channel, AddToken>>;

/// A client that sends `token` (none when `None`) with every call.
pub async fn client(server: &Server, token: Option<String>) -> Authed {
    let channel =
        tonic::transport::Endpoint::from_shared(server.addr.clone()).unwrap().connect().await.unwrap();
    let add: AddToken = Box::new(move |mut r: tonic::Request<()>| {
        if let Some(t) = &token {
            r.metadata_mut().insert("authorization", format!("Bearer {t}").parse().unwrap());
        }
        Ok(r)
    });
    PlannerServiceClient::with_interceptor(channel, add)
}

/// Makes `rpc` with a minimal request; the status it got (OK for a stream
/// that opened).
pub async fn call(c: &mut Authed, rpc: Rpc) -> Result<(), tonic::Status> {
    let map = || "m".to_string();
    match rpc {
        Rpc::CreateMap => c
            .create_map(pb::CreateMapRequest { map_id: map(), spec: Some(corridor()), ..Default::default() })
            .await
            .map(drop),
        Rpc::GetMap => c.get_map(pb::GetMapRequest { map_id: map(), version: 0 }).await.map(drop),
        Rpc::ListMaps => c.list_maps(pb::ListMapsRequest::default()).await.map(drop),
        Rpc::DeleteMap => {
            c.delete_map(pb::DeleteMapRequest { map_id: map(), ..Default::default() }).await.map(drop)
        }
        Rpc::UpdateObstacles => c
            .update_obstacles(pb::UpdateObstaclesRequest {
                map_id: map(),
                changes: vec![support::add(circle(num(9), 50.0, 150.0, 5.0))],
                ..Default::default()
            })
            .await
            .map(drop),
        Rpc::PlanPath => c.plan_path(plan_on("m", 0, p(10.0, 20.0), p(390.0, 20.0))).await.map(drop),
        Rpc::StartFlight => c
            .start_flight(pb::StartFlightRequest {
                map_id: map(),
                flight_id: "f".into(),
                start: Some(p(10.0, 20.0)),
                goal: Some(p(390.0, 20.0)),
                ..Default::default()
            })
            .await
            .map(drop),
        Rpc::GetFlight => c.get_flight(pb::GetFlightRequest { flight_id: "f".into() }).await.map(drop),
        Rpc::ListFlights => c.list_flights(pb::ListFlightsRequest::default()).await.map(drop),
        Rpc::ReportProgress => c
            .report_progress(pb::ReportProgressRequest {
                flight_id: "f".into(),
                position: Some(p(12.0, 20.0)),
                ..Default::default()
            })
            .await
            .map(drop),
        Rpc::EndFlight => {
            c.end_flight(pb::EndFlightRequest { flight_id: "f".into(), ..Default::default() }).await.map(drop)
        }
        Rpc::WatchFlight => c
            .watch_flight(pb::WatchFlightRequest { flight_id: "f".into(), ..Default::default() })
            .await
            .map(drop),
        Rpc::WatchMap => {
            c.watch_map(pb::WatchMapRequest { map_id: map(), ..Default::default() }).await.map(drop)
        }
        Rpc::Backup => c.backup(pb::BackupRequest {}).await.map(drop),
    }
}

fn assert_unauthenticated(r: Result<(), tonic::Status>, challenge: &str, what: &str) {
    let e = r.expect_err(what);
    assert_eq!(e.code(), Code::Unauthenticated, "{what}: {e:?}");
    // No hint of which check failed: one message for every refusal.
    assert_eq!(e.message(), "a valid bearer token is required", "{what}");
    let header = e.metadata().get("www-authenticate").map(|v| v.to_str().unwrap().to_string());
    assert_eq!(header.as_deref(), Some(challenge), "{what}");
}

#[test]
fn every_proto_method_has_an_rpc_and_a_scope() {
    use prost::Message;
    use tig_planner::service::auth::required_scopes;
    use tig_planner::service::SERVICE_NAME;
    let set = prost_types::FileDescriptorSet::decode(pb::FILE_DESCRIPTOR_SET).unwrap();
    let service = set
        .file
        .iter()
        .flat_map(|f| f.service.iter().map(move |s| (f.package(), s)))
        .find(|(p, s)| format!("{p}.{}", s.name()) == SERVICE_NAME)
        .unwrap()
        .1;
    assert_eq!(service.method.len(), Rpc::ALL.len());
    for m in &service.method {
        let rpc = Rpc::from_path(SERVICE_NAME, &format!("/{SERVICE_NAME}/{}", m.name()))
            .unwrap_or_else(|| panic!("no Rpc for {}", m.name()));
        assert!(!required_scopes(rpc).is_empty());
    }
}

#[tokio::test]
async fn every_rpc_without_a_token_is_unauthenticated() {
    let keys = ed25519("none");
    let server = jwt_server(&keys).await;
    let mut c = client(&server, None).await;
    for rpc in Rpc::ALL {
        assert_unauthenticated(call(&mut c, rpc).await, "Bearer", rpc.name());
    }
    server.shutdown().await;
}

#[tokio::test]
async fn every_bad_token_gets_the_same_unauthenticated() {
    let keys = ed25519("bad");
    let other = ed25519("other");
    let server = jwt_server(&keys).await;
    let good = claims("planner.read planner.write");
    let with = |k: &str, v: serde_json::Value| {
        let mut c = good.clone();
        c.insert(k.into(), v);
        c
    };
    let without = |k: &str| {
        let mut c = good.clone();
        c.remove(k);
        c
    };
    let bad: Vec<(&str, String)> = vec![
        ("expired", sign(&keys, &with("exp", (now() - 120).into()))),
        ("not yet valid", sign(&keys, &with("nbf", (now() + 600).into()))),
        ("wrong issuer", sign(&keys, &with("iss", "https://evil.test".into()))),
        ("wrong audience", sign(&keys, &with("aud", "someone-else".into()))),
        ("no audience", sign(&keys, &without("aud"))),
        ("no expiry", sign(&keys, &without("exp"))),
        ("no tenant", sign(&keys, &without("tenant"))),
        ("tenant not a string", sign(&keys, &with("tenant", 7.into()))),
        ("tenant with a slash", sign(&keys, &with("tenant", "a/b".into()))),
        ("another key", sign(&other, &good)),
        ("garbage", "not.a.jwt".into()),
        ("unsigned (alg none)", {
            let t = sign(&keys, &good);
            let parts: Vec<&str> = t.split('.').collect();
            format!("eyJhbGciOiJub25lIiwidHlwIjoiSldUIn0.{}.", parts[1])
        }),
    ];
    for (what, token) in bad {
        let mut c = client(&server, Some(token)).await;
        assert_unauthenticated(call(&mut c, Rpc::ListMaps).await, "Bearer error=\"invalid_token\"", what);
        assert_unauthenticated(call(&mut c, Rpc::CreateMap).await, "Bearer error=\"invalid_token\"", what);
    }
    // A token just past its expiry is still inside the leeway.
    let mut c = client(&server, Some(sign(&keys, &with("exp", (now() - 5).into())))).await;
    call(&mut c, Rpc::ListMaps).await.unwrap();
    // Nothing of the refused writes was stored.
    let mut c = client(&server, Some(sign(&keys, &good))).await;
    let maps = c.list_maps(pb::ListMapsRequest::default()).await.unwrap().into_inner();
    assert!(maps.maps.is_empty());
    server.shutdown().await;
}

/// Whether `rpc` got past authentication and the scope check (it may still
/// fail on its own terms: NOT_FOUND, ALREADY_EXISTS, ...).
fn passed(r: &Result<(), tonic::Status>) -> bool {
    !matches!(r, Err(e) if matches!(e.code(), Code::Unauthenticated | Code::PermissionDenied))
}

#[tokio::test]
async fn scopes_allow_exactly_the_table() {
    let keys = keys(&rcgen::PKCS_ECDSA_P256_SHA256, Algorithm::ES256, "scopes");
    let server = jwt_server(&keys).await;
    // A writer sets up a map and a flight, so reads and reports find them.
    let mut writer = client(&server, Some(sign(&keys, &claims("planner.write")))).await;
    call(&mut writer, Rpc::CreateMap).await.unwrap();
    call(&mut writer, Rpc::StartFlight).await.unwrap();
    for (scope, allowed) in [
        (
            "planner.read",
            vec!["GetMap", "ListMaps", "PlanPath", "GetFlight", "ListFlights", "WatchFlight", "WatchMap"],
        ),
        ("planner.report", vec!["ReportProgress", "WatchFlight", "WatchMap"]),
        ("planner.write", vec!["CreateMap", "DeleteMap", "UpdateObstacles", "StartFlight", "EndFlight"]),
        ("planner.admin", vec!["Backup"]),
        ("openid profile", vec![]),
    ] {
        let mut c = client(&server, Some(sign(&keys, &claims(scope)))).await;
        for rpc in Rpc::ALL {
            // Writes last, so that the reads find the map and the flight.
            if matches!(rpc, Rpc::DeleteMap | Rpc::EndFlight) {
                continue;
            }
            let r = call(&mut c, rpc).await;
            assert_eq!(passed(&r), allowed.contains(&rpc.name()), "{scope} {}: {r:?}", rpc.name());
            if let Err(e) = &r {
                if e.code() == Code::PermissionDenied {
                    assert!(
                        e.message().starts_with(&format!("{} needs the scope planner.", rpc.name())),
                        "{e:?}"
                    );
                }
            }
        }
    }
    // A read token plans on the map; a report token moves the flight.
    let mut reader = client(&server, Some(sign(&keys, &claims("planner.read")))).await;
    let plan = reader.plan_path(plan_on("m", 0, p(10.0, 20.0), p(390.0, 20.0))).await.unwrap().into_inner();
    assert_eq!(plan.status, pb::PlanStatus::Ok as i32);
    let (code, message) = support::code(
        reader.end_flight(pb::EndFlightRequest { flight_id: "f".into(), ..Default::default() }).await,
    );
    assert_eq!((code, message.as_str()), (Code::PermissionDenied, "EndFlight needs the scope planner.write"));
    let mut vehicle = client(&server, Some(sign(&keys, &claims("planner.report")))).await;
    let (code, message) = support::code(
        vehicle.end_flight(pb::EndFlightRequest { flight_id: "f".into(), ..Default::default() }).await,
    );
    assert_eq!((code, message.as_str()), (Code::PermissionDenied, "EndFlight needs the scope planner.write"));
    // The flight still exists: the refused EndFlight changed nothing.
    call(&mut reader, Rpc::GetFlight).await.unwrap();
    call(&mut writer, Rpc::EndFlight).await.unwrap();
    call(&mut writer, Rpc::DeleteMap).await.unwrap();
    server.shutdown().await;
}

#[tokio::test]
async fn health_and_reflection_need_no_token() {
    let keys = ed25519("open");
    let server = jwt_server(&keys).await;
    let channel =
        tonic::transport::Endpoint::from_shared(server.addr.clone()).unwrap().connect().await.unwrap();
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel.clone());
    let status = health
        .check(tonic_health::pb::HealthCheckRequest { service: "tig.v1.PlannerService".into() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(status.status, tonic_health::pb::health_check_response::ServingStatus::Serving as i32);
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    let mut reflection = ServerReflectionClient::new(channel);
    let request = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut answers =
        reflection.server_reflection_info(tokio_stream::iter([request])).await.unwrap().into_inner();
    let answer = answers.message().await.unwrap().unwrap();
    assert!(format!("{answer:?}").contains("tig.v1.PlannerService"));
    server.shutdown().await;
}

#[tokio::test]
async fn no_auth_is_tenant_default_with_every_scope() {
    let server = Server::start(support::config()).await;
    let mut c = client(&server, None).await;
    create(&mut server.client().await, "m", corridor()).await;
    for rpc in Rpc::ALL {
        let r = call(&mut c, rpc).await;
        assert!(passed(&r), "{}: {r:?}", rpc.name());
    }
    server.shutdown().await;
}

#[cfg(unix)]
#[tokio::test]
async fn static_tokens_reload_on_sighup_and_a_bad_file_keeps_the_old_set() {
    let dir = std::env::temp_dir().join(format!("tig-auth-{}-tokens", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tokens.txt");
    let salt = [3u8; 16];
    let old = "tig_old-token";
    let new = "tig_new-token";
    let line = |t: &str| token_line(t, &salt, "acme", "dispatcher", &[Scope::Read, Scope::Write]);
    std::fs::write(&path, format!("# tokens\n{}\n", line(old))).unwrap();
    let file = Arc::new(TokensFile::load(&path).unwrap());
    let hup = tig_planner::service::auth::reload_on_sighup(file.clone()).unwrap();
    let server = Server::start(ServiceConfig { auth: AuthMode::Tokens(file), ..support::config() }).await;
    let mut with_old = client(&server, Some(old.into())).await;
    let mut with_new = client(&server, Some(new.into())).await;
    call(&mut with_old, Rpc::CreateMap).await.unwrap();
    assert_unauthenticated(
        call(&mut with_new, Rpc::ListMaps).await,
        "Bearer error=\"invalid_token\"",
        "new before",
    );

    let sighup = || {
        let ok = std::process::Command::new("kill")
            .args(["-HUP", &std::process::id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok);
    };
    std::fs::write(&path, format!("{}\n", line(new))).unwrap();
    sighup();
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while !passed(&call(&mut with_new, Rpc::ListMaps).await) {
        assert!(std::time::Instant::now() < deadline, "the new token was not loaded");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_unauthenticated(
        call(&mut with_old, Rpc::ListMaps).await,
        "Bearer error=\"invalid_token\"",
        "old after",
    );

    // A broken file: the set in force stays.
    std::fs::write(&path, format!("{}\nsha256:zz broken\n", line(old))).unwrap();
    sighup();
    tokio::time::sleep(Duration::from_millis(300)).await;
    call(&mut with_new, Rpc::ListMaps).await.unwrap();
    assert_unauthenticated(
        call(&mut with_old, Rpc::ListMaps).await,
        "Bearer error=\"invalid_token\"",
        "old after bad",
    );
    hup.abort();
    server.shutdown().await;
    let _ = std::fs::remove_dir_all(dir);
}
