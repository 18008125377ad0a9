//! Authentication and scopes: the matrix of every RPC against every way a
//! token can be wrong or short of a scope, for each key type (EdDSA, ES256,
//! RS256, a JWKS); the same answer for every refusal; clock skew; the tenant
//! claim renamed; the scope table end to end; health and reflection open;
//! the loud warning of an open server; static tokens reloaded on SIGHUP.

use crate::support::{self, circle, corridor, create, num, p, plan_on, Server, Tig};
use base64::Engine as _;
use jsonwebtoken::{Algorithm, EncodingKey, Header};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};
use tig_planner::service::auth::{
    required_scopes, token_line, AuthMode, JwtVerifier, Rpc, Scope, TokensFile,
};
use tig_planner::service::pb;
use tig_planner::service::pb::planner_service_client::PlannerServiceClient;
use tig_planner::service::ServiceConfig;
use tonic::transport::Channel;
use tonic::Code;

const ISS: &str = "https://issuer.test";
const AUD: &str = "tig-planner";

/// A signing key, and the file the server verifies its tokens with.
struct Keys {
    public: PathBuf,
    signing: EncodingKey,
    alg: Algorithm,
    /// The `kid` header of its tokens (a JWKS picks the key by it).
    kid: Option<String>,
}

fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tig-auth-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A fresh key pair of `alg` (Ed25519 or P-256; rcgen makes no RSA keys),
/// its public half in a PEM file; and the public key's JWK.
fn generated(
    alg: &'static rcgen::SignatureAlgorithm,
    jwt_alg: Algorithm,
    tag: &str,
) -> (Keys, serde_json::Value) {
    let pair = rcgen::KeyPair::generate_for(alg).unwrap();
    let public = scratch(tag).join("public.pem");
    std::fs::write(&public, pair.public_key_pem()).unwrap();
    let pem = pair.serialize_pem();
    let b64 = |b: &[u8]| base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(b);
    let raw = pair.public_key_raw();
    let (signing, jwk) = match jwt_alg {
        Algorithm::EdDSA => (
            EncodingKey::from_ed_pem(pem.as_bytes()).unwrap(),
            serde_json::json!({"kty": "OKP", "crv": "Ed25519", "x": b64(raw)}),
        ),
        // An uncompressed point: 0x04, then x and y.
        _ => (
            EncodingKey::from_ec_pem(pem.as_bytes()).unwrap(),
            serde_json::json!({"kty": "EC", "crv": "P-256", "x": b64(&raw[1..33]), "y": b64(&raw[33..])}),
        ),
    };
    (Keys { public, signing, alg: jwt_alg, kid: None }, jwk)
}

fn ed25519(tag: &str) -> Keys {
    generated(&rcgen::PKCS_ED25519, Algorithm::EdDSA, tag).0
}

fn es256(tag: &str) -> Keys {
    generated(&rcgen::PKCS_ECDSA_P256_SHA256, Algorithm::ES256, tag).0
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/auth").join(name)
}

/// An RSA key of tests/fixtures/auth (`rsa-a` has its public half there
/// too, `rsa-b` is only ever "another key").
fn rs256(name: &str) -> Keys {
    let signing =
        EncodingKey::from_rsa_pem(&std::fs::read(fixture(&format!("{name}.key"))).unwrap()).unwrap();
    Keys { public: fixture(&format!("{name}.pub")), signing, alg: Algorithm::RS256, kid: None }
}

fn now() -> i64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_secs() as i64
}

type Claims = serde_json::Map<String, serde_json::Value>;

/// Claims of a good token with `scope`; tests change one of them.
fn claims(scope: &str) -> Claims {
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

fn with(mut c: Claims, claim: &str, value: serde_json::Value) -> Claims {
    c.insert(claim.into(), value);
    c
}

fn without(mut c: Claims, claim: &str) -> Claims {
    c.remove(claim);
    c
}

fn sign(keys: &Keys, claims: &Claims) -> String {
    let mut header = Header::new(keys.alg);
    header.kid = keys.kid.clone();
    jsonwebtoken::encode(&header, claims, &keys.signing).unwrap()
}

async fn jwt_server_with(key_file: &Path, tenant_claim: &str) -> Server {
    let verifier = JwtVerifier::from_file(key_file, ISS, AUD, tenant_claim).unwrap();
    Server::start(ServiceConfig { auth: AuthMode::Jwt(Arc::new(verifier)), ..support::config() }).await
}

async fn jwt_server(keys: &Keys) -> Server {
    jwt_server_with(&keys.public, "tenant").await
}

/// Adds the bearer token to each call.
pub type AddToken = Box<dyn FnMut(tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> + Send>;
pub type Authed = PlannerServiceClient<tonic::service::interceptor::InterceptedService<Channel, AddToken>>;

/// A client that sends `token` (none when `None`) with every call.
pub async fn client(server: &Server, token: Option<String>) -> Authed {
    client_at(&server.addr, token).await
}

async fn client_at(addr: &str, token: Option<String>) -> Authed {
    let channel = tonic::transport::Endpoint::from_shared(addr.to_string()).unwrap().connect().await.unwrap();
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

/// What `rpc` must answer for a token whose only scope is `scope`: OK when
/// the scope table admits it, else PERMISSION_DENIED naming what it needs.
fn assert_scope(r: &Result<(), tonic::Status>, rpc: Rpc, scope: Scope) {
    let needed = required_scopes(rpc);
    if needed.contains(&scope) {
        assert!(r.is_ok(), "{} with {}: {r:?}", rpc.name(), scope.name());
        return;
    }
    let e = r.as_ref().expect_err(rpc.name());
    let names: Vec<&str> = needed.iter().map(|s| s.name()).collect();
    assert_eq!(
        (e.code(), e.message()),
        (Code::PermissionDenied, format!("{} needs the scope {}", rpc.name(), names.join(" or ")).as_str()),
        "{} with {}",
        rpc.name(),
        scope.name()
    );
}

/// The matrix for one key: every RPC (from `Rpc::ALL`, which a test below
/// holds to the proto) with no token and with each kind of bad token is
/// UNAUTHENTICATED; with a read-only and a vehicle token it is what
/// `required_scopes` says; and nothing refused changed anything.
async fn matrix(keys: &Keys, other: &Keys) {
    let server = jwt_server(keys).await;
    let good = claims("planner.read planner.write");
    let invalid = "Bearer error=\"invalid_token\"";
    let refusals: Vec<(&str, Option<String>, &str)> = vec![
        ("no token", None, "Bearer"),
        ("expired 60 s ago", Some(sign(keys, &with(good.clone(), "exp", (now() - 60).into()))), invalid),
        ("wrong issuer", Some(sign(keys, &with(good.clone(), "iss", "https://evil.test".into()))), invalid),
        ("wrong audience", Some(sign(keys, &with(good.clone(), "aud", "someone-else".into()))), invalid),
        ("another key", Some(sign(other, &good)), invalid),
        ("no tenant claim", Some(sign(keys, &without(good.clone(), "tenant"))), invalid),
    ];
    for (what, token, challenge) in refusals {
        let mut c = client(&server, token).await;
        for rpc in Rpc::ALL {
            assert_unauthenticated(call(&mut c, rpc).await, challenge, &format!("{what}: {}", rpc.name()));
        }
    }
    let mut writer = client(&server, Some(sign(keys, &good))).await;
    let maps = writer.list_maps(pb::ListMapsRequest::default()).await.unwrap().into_inner();
    assert!(maps.maps.is_empty(), "a refused CreateMap stored a map: {maps:?}");
    // A map and a flight, so that what a scope admits finds them and answers OK.
    call(&mut writer, Rpc::CreateMap).await.unwrap();
    call(&mut writer, Rpc::StartFlight).await.unwrap();
    for scope in [Scope::Read, Scope::Report] {
        let mut c = client(&server, Some(sign(keys, &claims(scope.name())))).await;
        for rpc in Rpc::ALL {
            assert_scope(&call(&mut c, rpc).await, rpc, scope);
        }
    }
    // The refused writes changed nothing: the map is at its first version,
    // the flight still flies.
    let map =
        writer.get_map(pb::GetMapRequest { map_id: "m".into(), version: 0 }).await.unwrap().into_inner();
    assert_eq!(map.version, 1);
    call(&mut writer, Rpc::GetFlight).await.unwrap();
    server.shutdown().await;
}

#[tokio::test]
async fn matrix_eddsa() {
    matrix(&ed25519("m-ed"), &ed25519("m-ed-other")).await;
}

#[tokio::test]
async fn matrix_es256() {
    matrix(&es256("m-es"), &es256("m-es-other")).await;
}

#[tokio::test]
async fn matrix_rs256() {
    matrix(&rs256("rsa-a"), &rs256("rsa-b")).await;
}

/// A JWKS of an RSA, a P-256 and an Ed25519 key, each with a `kid`; the
/// written file, and the three keys with their kids.
fn jwks() -> (PathBuf, [Keys; 3]) {
    let mut rsa = rs256("rsa-a");
    let rsa_jwk: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("rsa-a.jwk.json")).unwrap()).unwrap();
    rsa.kid = Some("rsa-a".into());
    let (mut ec, mut ec_jwk) = generated(&rcgen::PKCS_ECDSA_P256_SHA256, Algorithm::ES256, "jwks-ec");
    ec.kid = Some("ec-1".into());
    ec_jwk["kid"] = "ec-1".into();
    ec_jwk["alg"] = "ES256".into();
    let (mut ed, mut ed_jwk) = generated(&rcgen::PKCS_ED25519, Algorithm::EdDSA, "jwks-ed");
    ed.kid = Some("ed-1".into());
    ed_jwk["kid"] = "ed-1".into();
    let path = scratch("jwks").join("jwks.json");
    let set = serde_json::json!({"keys": [rsa_jwk, ec_jwk, ed_jwk]});
    std::fs::write(&path, serde_json::to_string_pretty(&set).unwrap()).unwrap();
    (path, [rsa, ec, ed])
}

#[tokio::test]
async fn matrix_jwks() {
    let (path, [mut rsa, ..]) = jwks();
    rsa.public = path;
    // "Another key" claims the JWKS key's kid.
    let other = Keys { kid: rsa.kid.clone(), ..rs256("rsa-b") };
    matrix(&rsa, &other).await;
}

#[tokio::test]
async fn a_jwks_picks_the_key_by_kid_and_algorithm() {
    let (path, keys) = jwks();
    let server = jwt_server_with(&path, "tenant").await;
    let read = claims("planner.read");
    for k in &keys {
        let mut c = client(&server, Some(sign(k, &read))).await;
        call(&mut c, Rpc::ListMaps).await.unwrap_or_else(|e| panic!("{:?} {:?}: {e:?}", k.alg, k.kid));
        // Without a kid, the key of its algorithm.
        let no_kid = Keys { kid: None, signing: k.signing.clone(), alg: k.alg, public: path.clone() };
        let mut c = client(&server, Some(sign(&no_kid, &read))).await;
        call(&mut c, Rpc::ListMaps).await.unwrap_or_else(|e| panic!("{:?} without kid: {e:?}", k.alg));
    }
    let [rsa, ec, _] = &keys;
    let invalid = "Bearer error=\"invalid_token\"";
    for (what, keys) in [
        ("unknown kid", Keys { kid: Some("rsa-z".into()), ..rs256("rsa-a") }),
        ("the kid of a key of another algorithm", Keys { kid: ec.kid.clone(), ..rs256("rsa-a") }),
        ("a P-256 key claiming the RSA key's kid", Keys { kid: rsa.kid.clone(), ..es256("jwks-stray") }),
    ] {
        let mut c = client(&server, Some(sign(&keys, &read))).await;
        assert_unauthenticated(call(&mut c, Rpc::ListMaps).await, invalid, what);
    }
    server.shutdown().await;
}

#[tokio::test]
async fn every_bad_token_gets_the_same_unauthenticated() {
    let keys = ed25519("bad");
    let server = jwt_server(&keys).await;
    let good = claims("planner.read planner.write");
    // The matrix's kinds are run on every RPC; these on a read and a write.
    let bad: Vec<(&str, String)> = vec![
        ("not yet valid", sign(&keys, &with(good.clone(), "nbf", (now() + 600).into()))),
        ("no audience", sign(&keys, &without(good.clone(), "aud"))),
        ("no issuer", sign(&keys, &without(good.clone(), "iss"))),
        ("no expiry", sign(&keys, &without(good.clone(), "exp"))),
        ("tenant not a string", sign(&keys, &with(good.clone(), "tenant", 7.into()))),
        ("tenant with a slash", sign(&keys, &with(good.clone(), "tenant", "a/b".into()))),
        ("an empty tenant", sign(&keys, &with(good.clone(), "tenant", "".into()))),
        ("an HMAC token", {
            let secret = EncodingKey::from_secret(b"guessable").unwrap();
            jsonwebtoken::encode(&Header::new(Algorithm::HS256), &good, &secret).unwrap()
        }),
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
    // Nothing of the refused writes was stored.
    let mut c = client(&server, Some(sign(&keys, &good))).await;
    let maps = c.list_maps(pb::ListMapsRequest::default()).await.unwrap().into_inner();
    assert!(maps.maps.is_empty());
    server.shutdown().await;
}

#[tokio::test]
async fn clock_skew_of_seconds_passes_and_of_a_minute_does_not() {
    let keys = es256("skew");
    let server = jwt_server(&keys).await;
    let read = claims("planner.read");
    for (what, claims, ok) in [
        ("expired 10 s ago", with(read.clone(), "exp", (now() - 10).into()), true),
        ("expired 60 s ago", with(read.clone(), "exp", (now() - 60).into()), false),
        ("valid in 10 s", with(read.clone(), "nbf", (now() + 10).into()), true),
        ("valid in 60 s", with(read.clone(), "nbf", (now() + 60).into()), false),
    ] {
        let mut c = client(&server, Some(sign(&keys, &claims))).await;
        let r = call(&mut c, Rpc::ListMaps).await;
        if ok {
            r.unwrap_or_else(|e| panic!("{what}: {e:?}"));
        } else {
            assert_unauthenticated(r, "Bearer error=\"invalid_token\"", what);
        }
    }
    server.shutdown().await;
}

/// Whether `rpc` got past authentication and the scope check (it may still
/// fail on its own terms: NOT_FOUND, ALREADY_EXISTS, ...).
fn passed(r: &Result<(), tonic::Status>) -> bool {
    !matches!(r, Err(e) if matches!(e.code(), Code::Unauthenticated | Code::PermissionDenied))
}

#[tokio::test]
async fn scopes_allow_exactly_the_table() {
    let keys = es256("scopes");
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

#[test]
fn auth_none_on_a_non_loopback_address_without_tls_warns_loudly() {
    let key = ed25519("warn").public;
    let key = key.to_str().unwrap();
    let jwt = ["--auth", "jwt", "--jwt-issuer", ISS, "--jwt-audience", AUD, "--jwt-key", key];
    // Every interface (it has to be one, to be warned about), port 0.
    for (what, args, warns) in [
        ("auth none on 0.0.0.0", vec!["--addr", "0.0.0.0:0"], true),
        ("auth none on loopback", vec!["--addr", "127.0.0.1:0"], false),
        ("auth jwt on 0.0.0.0", [&["--addr", "0.0.0.0:0"][..], &jwt].concat(), false),
    ] {
        let log = Tig::serve(&args).stop();
        let warning: Vec<&String> = log.iter().filter(|l| l.contains("AUTH IS OFF")).collect();
        assert_eq!(warning.len(), usize::from(warns), "{what}: {log:#?}");
        if let Some(line) = warning.first() {
            assert!(line.contains("\"level\":\"WARN\"") && line.contains("--auth jwt"), "{line}");
        }
    }
}

#[tokio::test]
async fn jwt_tenant_claim_renames_the_claim() {
    let keys = ed25519("claim");
    let key = keys.public.to_str().unwrap();
    let tig = Tig::serve(&[
        "--addr",
        "127.0.0.1:0",
        "--auth",
        "jwt",
        "--jwt-issuer",
        ISS,
        "--jwt-audience",
        AUD,
        "--jwt-key",
        key,
        "--jwt-tenant-claim",
        "org",
    ]);
    let renamed = with(without(claims("planner.read"), "tenant"), "org", "acme".into());
    let mut c = client_at(&tig.addr, Some(sign(&keys, &renamed))).await;
    call(&mut c, Rpc::ListMaps).await.unwrap();
    // The default claim name means nothing now.
    let mut c = client_at(&tig.addr, Some(sign(&keys, &claims("planner.read")))).await;
    assert_unauthenticated(call(&mut c, Rpc::ListMaps).await, "Bearer error=\"invalid_token\"", "tenant");
    tig.stop();
}
