//! Who is calling, and may they: the bearer-token check at the edge
//! ([`Authenticate`], a tower layer around the planner service alone) and
//! the one table of scopes per RPC ([`required_scopes`]).
//!
//! Three modes (`tig serve --auth`):
//! - `none`: every request is tenant `default` with every scope (the default,
//!   meant for loopback; see [`warn_if_open`]).
//! - `jwt`: `authorization: Bearer <JWT>` signed with RS256, ES256 or EdDSA
//!   by a key of `--jwt-key` (a PEM public key or a JWKS file); `iss`, `aud`,
//!   `exp` must be present and right, `nbf` is checked when present, both
//!   times with [`LEEWAY_S`] of clock skew. The tenant is the string claim
//!   `tenant` (renamed with `--jwt-tenant-claim`); a token without it is
//!   refused. Scopes are the space-separated `scope` claim.
//! - `tokens`: static tokens from `--tokens-file` ([`TokenTable`]), reloaded
//!   on SIGHUP ([`reload_on_sighup`]).
//!
//! Why a tower layer rather than a tonic interceptor: the scope a request
//! needs depends on its RPC, which an interceptor cannot see (it gets the
//! metadata, not the path); and wrapping only the planner service leaves
//! health and reflection open by construction, not by a list of exceptions.
//!
//! A refused token gets UNAUTHENTICATED with no more than RFC 6750 lets a
//! resource server say (`www-authenticate: Bearer`, plus
//! `error="invalid_token"` when a token was sent); which check failed is
//! logged here at debug, never sent. A missing scope gets PERMISSION_DENIED
//! naming the scope the RPC needs.

use super::status::{to_status, ServiceError};
use jsonwebtoken::jwk::JwkSet;
use jsonwebtoken::{Algorithm, DecodingKey, Validation};
use std::collections::BTreeSet;
use std::convert::Infallible;
use std::future::Future;
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::{Arc, RwLock};
use std::task::{Context, Poll};
use tonic::body::Body;
use tonic::codegen::http;
use tonic::server::NamedService;
use tower::{Service, ServiceExt};

/// Seconds of clock skew allowed on `exp` and `nbf`: small enough that an
/// expired token is refused within half a minute, large enough for hosts
/// kept by NTP.
pub const LEEWAY_S: u64 = 30;

/// The tenant of every request under `--auth none`, and of data stored
/// before auth was turned on.
pub use super::tenant::DEFAULT_TENANT;

/// A permission a token carries, from its `scope` claim.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Scope {
    /// Get, list, plan and watch.
    Read,
    /// Create, update and delete maps; start and end flights.
    Write,
    /// ReportProgress (and watch): what a vehicle's token carries.
    Report,
    /// Backup: reads every tenant's records at once, so no planner scope
    /// implies it.
    Admin,
}

impl Scope {
    pub const ALL: [Scope; 4] = [Scope::Read, Scope::Write, Scope::Report, Scope::Admin];

    /// The scope's name in a token.
    pub fn name(self) -> &'static str {
        match self {
            Scope::Read => "planner.read",
            Scope::Write => "planner.write",
            Scope::Report => "planner.report",
            Scope::Admin => "planner.admin",
        }
    }

    pub fn parse(name: &str) -> Option<Scope> {
        Scope::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// The verified caller of one request, put in its extensions by
/// [`Authenticate`] for the handlers to read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    /// Whose maps, flights and request ids the request may see (the
    /// handlers key every lookup by it, [`super::tenant`]).
    pub tenant: String,
    /// The token's subject (`sub`, or the name of a static token), for logs.
    pub subject: String,
    pub scopes: BTreeSet<Scope>,
}

impl Identity {
    /// The caller under `--auth none`: tenant `default`, every scope.
    pub fn anonymous() -> Identity {
        Identity {
            tenant: DEFAULT_TENANT.into(),
            subject: "anonymous".into(),
            scopes: Scope::ALL.into_iter().collect(),
        }
    }

    /// Space-separated scope names; names this server does not know are
    /// ignored (a token may carry scopes of other services).
    fn scopes_from(names: &str) -> BTreeSet<Scope> {
        names.split_ascii_whitespace().filter_map(Scope::parse).collect()
    }
}

/// The RPCs of `tig.v1.PlannerService`, for the scope table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rpc {
    CreateMap,
    GetMap,
    ListMaps,
    DeleteMap,
    UpdateObstacles,
    PlanPath,
    StartFlight,
    GetFlight,
    ListFlights,
    ReportProgress,
    EndFlight,
    WatchFlight,
    WatchMap,
    Backup,
}

impl Rpc {
    pub const ALL: [Rpc; 14] = [
        Rpc::CreateMap,
        Rpc::GetMap,
        Rpc::ListMaps,
        Rpc::DeleteMap,
        Rpc::UpdateObstacles,
        Rpc::PlanPath,
        Rpc::StartFlight,
        Rpc::GetFlight,
        Rpc::ListFlights,
        Rpc::ReportProgress,
        Rpc::EndFlight,
        Rpc::WatchFlight,
        Rpc::WatchMap,
        Rpc::Backup,
    ];

    /// The method's name in the proto (and in the request path).
    pub fn name(self) -> &'static str {
        match self {
            Rpc::CreateMap => "CreateMap",
            Rpc::GetMap => "GetMap",
            Rpc::ListMaps => "ListMaps",
            Rpc::DeleteMap => "DeleteMap",
            Rpc::UpdateObstacles => "UpdateObstacles",
            Rpc::PlanPath => "PlanPath",
            Rpc::StartFlight => "StartFlight",
            Rpc::GetFlight => "GetFlight",
            Rpc::ListFlights => "ListFlights",
            Rpc::ReportProgress => "ReportProgress",
            Rpc::EndFlight => "EndFlight",
            Rpc::WatchFlight => "WatchFlight",
            Rpc::WatchMap => "WatchMap",
            Rpc::Backup => "Backup",
        }
    }

    /// The RPC of a request path `/<service>/<Method>`.
    pub fn from_path(service: &str, path: &str) -> Option<Rpc> {
        let method = path.strip_prefix('/')?.strip_prefix(service)?.strip_prefix('/')?;
        Rpc::ALL.into_iter().find(|r| r.name() == method)
    }
}

/// The scope table: a caller may make `rpc` when it holds any of these.
/// Exhaustive, so a new RPC cannot be served without a decision here.
pub fn required_scopes(rpc: Rpc) -> &'static [Scope] {
    match rpc {
        Rpc::GetMap | Rpc::ListMaps | Rpc::PlanPath | Rpc::GetFlight | Rpc::ListFlights => &[Scope::Read],
        Rpc::WatchFlight | Rpc::WatchMap => &[Scope::Read, Scope::Report],
        Rpc::CreateMap | Rpc::UpdateObstacles | Rpc::DeleteMap | Rpc::StartFlight | Rpc::EndFlight => {
            &[Scope::Write]
        }
        Rpc::ReportProgress => &[Scope::Report],
        Rpc::Backup => &[Scope::Admin],
    }
}

/// Whether `identity` may make `rpc`; the error names the scope it needs.
pub fn authorize(identity: &Identity, rpc: Rpc) -> Result<(), ServiceError> {
    let needed = required_scopes(rpc);
    if needed.iter().any(|s| identity.scopes.contains(s)) {
        return Ok(());
    }
    let names: Vec<&str> = needed.iter().map(|s| s.name()).collect();
    Err(ServiceError::PermissionDenied { rpc: rpc.name(), scope: names.join(" or ") })
}

/// Why a token was refused: logged at debug, never sent to the client.
#[derive(Debug, thiserror::Error)]
pub enum Refused {
    #[error("no authorization header")]
    Missing,
    #[error("the authorization header is not `Bearer <token>`")]
    Malformed,
    #[error("jwt: {0}")]
    Jwt(#[from] jsonwebtoken::errors::Error),
    #[error("jwt: no key for algorithm {alg:?} and kid {kid:?}")]
    NoKey { alg: Algorithm, kid: Option<String> },
    #[error("jwt: no string claim `{0}` (the tenant)")]
    NoTenant(String),
    #[error("jwt: tenant `{0}` is not a valid id")]
    BadTenant(String),
    #[error("no static token matches")]
    UnknownToken,
}

/// A bad auth setup, found at startup (or at a reload of the tokens file).
#[derive(Debug, thiserror::Error)]
pub enum AuthSetupError {
    #[error("{flag} {path}: {error}")]
    Read { flag: &'static str, path: PathBuf, error: std::io::Error },
    #[error("--jwt-key {path}: {message}")]
    Key { path: PathBuf, message: String },
    #[error("--tokens-file {path} line {line}: {message}")]
    TokenLine { path: PathBuf, line: usize, message: String },
}

/// A tenant name: 1 to 64 ASCII letters, digits, `.`, `_` or `-`, since it
/// will prefix storage keys and appear in logs.
pub fn valid_tenant(tenant: &str) -> bool {
    (1..=64).contains(&tenant.len())
        && tenant.bytes().all(|c| c.is_ascii_alphanumeric() || matches!(c, b'.' | b'_' | b'-'))
}

/// One verification key with the algorithm it verifies.
struct Key {
    kid: Option<String>,
    alg: Algorithm,
    key: DecodingKey,
}

/// JWT verification: the keys, the expected issuer and audience, the tenant
/// claim's name.
pub struct JwtVerifier {
    keys: Vec<Key>,
    issuer: String,
    audience: String,
    tenant_claim: String,
}

impl JwtVerifier {
    /// `key_file` holds a PEM public key (RSA, P-256 or Ed25519) or a JWKS
    /// (JSON `{"keys": [...]}`).
    pub fn from_file(
        key_file: &Path,
        issuer: &str,
        audience: &str,
        tenant_claim: &str,
    ) -> Result<JwtVerifier, AuthSetupError> {
        let bytes = std::fs::read(key_file).map_err(|error| AuthSetupError::Read {
            flag: "--jwt-key",
            path: key_file.into(),
            error,
        })?;
        let bad = |message: String| AuthSetupError::Key { path: key_file.into(), message };
        let keys = parse_keys(&bytes).map_err(bad)?;
        if issuer.is_empty() || audience.is_empty() {
            return Err(bad("--jwt-issuer and --jwt-audience are required with --auth jwt".into()));
        }
        Ok(JwtVerifier {
            keys,
            issuer: issuer.into(),
            audience: audience.into(),
            tenant_claim: tenant_claim.into(),
        })
    }

    /// The caller a token proves, or why it proves none.
    pub fn verify(&self, token: &str) -> Result<Identity, Refused> {
        let header = jsonwebtoken::decode_header(token)?;
        let key = self
            .keys
            .iter()
            .find(|k| k.alg == header.alg && (header.kid.is_none() || k.kid.is_none() || k.kid == header.kid))
            .ok_or_else(|| Refused::NoKey { alg: header.alg, kid: header.kid.clone() })?;
        let mut validation = Validation::new(key.alg);
        validation.set_issuer(&[&self.issuer]);
        validation.set_audience(&[&self.audience]);
        validation.set_required_spec_claims(&["exp", "iss", "aud"]);
        validation.validate_nbf = true;
        validation.leeway = LEEWAY_S;
        let data =
            jsonwebtoken::decode::<serde_json::Map<String, serde_json::Value>>(token, &key.key, &validation)?;
        let claims = data.claims;
        let tenant = claims
            .get(&self.tenant_claim)
            .and_then(|t| t.as_str())
            .ok_or_else(|| Refused::NoTenant(self.tenant_claim.clone()))?;
        if !valid_tenant(tenant) {
            return Err(Refused::BadTenant(tenant.chars().take(64).collect()));
        }
        Ok(Identity {
            tenant: tenant.into(),
            subject: claims.get("sub").and_then(|s| s.as_str()).unwrap_or("").into(),
            scopes: Identity::scopes_from(claims.get("scope").and_then(|s| s.as_str()).unwrap_or("")),
        })
    }
}

/// The algorithm a key verifies: RS256, ES256 or EdDSA (the others are
/// refused: HMAC would need the secret on every server, and the larger
/// curves and PSS are not asked for).
fn algorithm_of(key: &DecodingKey) -> Option<Algorithm> {
    use jsonwebtoken::AlgorithmFamily;
    match key.family() {
        AlgorithmFamily::Rsa => Some(Algorithm::RS256),
        AlgorithmFamily::Ec => Some(Algorithm::ES256),
        AlgorithmFamily::Ed => Some(Algorithm::EdDSA),
        AlgorithmFamily::Hmac => None,
    }
}

fn parse_keys(bytes: &[u8]) -> Result<Vec<Key>, String> {
    let text = std::str::from_utf8(bytes).map_err(|_| "not UTF-8 (expected PEM or JWKS JSON)".to_string())?;
    if text.trim_start().starts_with('{') {
        let set: JwkSet = serde_json::from_str(text).map_err(|e| format!("not a JWKS: {e}"))?;
        let mut keys = Vec::new();
        for (i, jwk) in set.keys.iter().enumerate() {
            let key = DecodingKey::from_jwk(jwk).map_err(|e| format!("keys[{i}]: {e}"))?;
            let alg =
                algorithm_of(&key).ok_or_else(|| format!("keys[{i}]: only RSA, P-256 and Ed25519 keys"))?;
            if let Some(declared) = jwk.common.key_algorithm {
                if declared.to_string() != format!("{alg:?}") {
                    return Err(format!("keys[{i}]: alg {declared} (only RS256, ES256 and EdDSA)"));
                }
            }
            keys.push(Key { kid: jwk.common.key_id.clone(), alg, key });
        }
        if keys.is_empty() {
            return Err("the JWKS has no keys".into());
        }
        return Ok(keys);
    }
    let key = DecodingKey::from_ed_pem(bytes)
        .or_else(|_| DecodingKey::from_ec_pem(bytes))
        .or_else(|_| DecodingKey::from_rsa_pem(bytes))
        .map_err(|_| "not a PEM public key of RSA, P-256 or Ed25519, nor a JWKS".to_string())?;
    let alg = algorithm_of(&key).ok_or("only RSA, P-256 and Ed25519 keys")?;
    Ok(vec![Key { kid: None, alg, key }])
}

/// One line of a tokens file.
#[derive(Debug, Clone)]
struct StaticToken {
    salt: Vec<u8>,
    digest: [u8; 32],
    identity: Identity,
}

/// The static tokens of `--auth tokens`, read from a file.
///
/// # Format
///
/// One token per line, `#` starts a comment line:
///
/// ```text
/// sha256:<salt hex>:<SHA-256(salt || token) hex> <tenant> <name> <scope> [<scope> ...]
/// ```
///
/// `tig token hash` makes a token and its line. The token itself is never
/// stored. A plain salted SHA-256 rather than a password hash (argon2): the
/// tokens are 256 random bits that `tig token hash` draws, not passwords, so
/// there is nothing for a slow hash to protect against guessing, and a slow
/// hash would cost every request milliseconds.
#[derive(Debug, Clone, Default)]
pub struct TokenTable {
    tokens: Vec<StaticToken>,
}

impl TokenTable {
    pub fn parse(text: &str, path: &Path) -> Result<TokenTable, AuthSetupError> {
        let mut tokens = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let bad = |message: &str| AuthSetupError::TokenLine {
                path: path.into(),
                line: i + 1,
                message: message.into(),
            };
            let fields: Vec<&str> = line.split_ascii_whitespace().collect();
            let [hash, tenant, name, scopes @ ..] = fields.as_slice() else {
                return Err(bad("expected `sha256:SALT:DIGEST TENANT NAME SCOPE...`"));
            };
            let mut parts = hash.split(':');
            let (Some("sha256"), Some(salt), Some(digest), None) =
                (parts.next(), parts.next(), parts.next(), parts.next())
            else {
                return Err(bad("the hash must be `sha256:SALT_HEX:DIGEST_HEX`"));
            };
            let salt =
                hex_decode(salt).filter(|s| s.len() >= 8).ok_or_else(|| bad("salt: 16+ hex digits"))?;
            let digest: [u8; 32] = hex_decode(digest)
                .and_then(|d| d.try_into().ok())
                .ok_or_else(|| bad("digest: 64 hex digits (SHA-256)"))?;
            if !valid_tenant(tenant) {
                return Err(bad("tenant: 1 to 64 of A-Z a-z 0-9 . _ -"));
            }
            if scopes.is_empty() {
                return Err(bad("no scope (planner.read, planner.write, planner.report)"));
            }
            let mut set = BTreeSet::new();
            for s in scopes {
                set.insert(Scope::parse(s).ok_or_else(|| bad(&format!("unknown scope {s}")))?);
            }
            tokens.push(StaticToken {
                salt,
                digest,
                identity: Identity { tenant: (*tenant).into(), subject: (*name).into(), scopes: set },
            });
        }
        Ok(TokenTable { tokens })
    }

    pub fn len(&self) -> usize {
        self.tokens.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tokens.is_empty()
    }

    pub fn verify(&self, token: &str) -> Result<Identity, Refused> {
        self.tokens
            .iter()
            // A plain comparison: what it could leak by its timing is how
            // many leading bytes of a salted hash match, which tells nothing
            // of the token that would make them match.
            .find(|t| salted_sha256(&t.salt, token) == t.digest)
            .map(|t| t.identity.clone())
            .ok_or(Refused::UnknownToken)
    }
}

/// SHA-256 of `salt || token`.
pub fn salted_sha256(salt: &[u8], token: &str) -> [u8; 32] {
    let mut ctx = ring::digest::Context::new(&ring::digest::SHA256);
    ctx.update(salt);
    ctx.update(token.as_bytes());
    ctx.finish().as_ref().try_into().expect("SHA-256 is 32 bytes")
}

/// The tokens-file line for `token`, with a fresh random salt.
pub fn token_line(token: &str, salt: &[u8], tenant: &str, name: &str, scopes: &[Scope]) -> String {
    let names: Vec<&str> = scopes.iter().map(|s| s.name()).collect();
    format!(
        "sha256:{}:{} {tenant} {name} {}",
        hex_encode(salt),
        hex_encode(&salted_sha256(salt, token)),
        names.join(" ")
    )
}

pub fn hex_encode(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn hex_decode(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) || !s.bytes().all(|c| c.is_ascii_hexdigit()) {
        return None;
    }
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).ok()).collect()
}

/// `--tokens-file`: the table in force and the file it came from.
pub struct TokensFile {
    path: PathBuf,
    table: RwLock<Arc<TokenTable>>,
}

impl TokensFile {
    pub fn load(path: &Path) -> Result<TokensFile, AuthSetupError> {
        let table = Self::read(path)?;
        Ok(TokensFile { path: path.into(), table: RwLock::new(Arc::new(table)) })
    }

    fn read(path: &Path) -> Result<TokenTable, AuthSetupError> {
        let text = std::fs::read_to_string(path).map_err(|error| AuthSetupError::Read {
            flag: "--tokens-file",
            path: path.into(),
            error,
        })?;
        TokenTable::parse(&text, path)
    }

    /// Reads the file again. A file that does not parse leaves the tokens in
    /// force as they were (a typo must not lock every client out, nor let
    /// anyone in) and is logged at error.
    pub fn reload(&self) -> Result<usize, AuthSetupError> {
        match Self::read(&self.path) {
            Ok(table) => {
                let n = table.len();
                *self.table.write().unwrap_or_else(|e| e.into_inner()) = Arc::new(table);
                tracing::info!(path = %self.path.display(), tokens = n, "tokens file reloaded");
                Ok(n)
            }
            Err(e) => {
                tracing::error!(error = %e, "TOKENS FILE NOT RELOADED: keeping the tokens in force");
                Err(e)
            }
        }
    }

    fn current(&self) -> Arc<TokenTable> {
        self.table.read().unwrap_or_else(|e| e.into_inner()).clone()
    }
}

/// How the server authenticates planner requests (`--auth`).
#[derive(Clone, Default)]
pub enum AuthMode {
    /// Everyone is tenant `default` with every scope.
    #[default]
    None,
    Jwt(Arc<JwtVerifier>),
    Tokens(Arc<TokensFile>),
}

impl std::fmt::Debug for AuthMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl AuthMode {
    pub fn name(&self) -> &'static str {
        match self {
            AuthMode::None => "none",
            AuthMode::Jwt(_) => "jwt",
            AuthMode::Tokens(_) => "tokens",
        }
    }

    /// The caller of a request with these headers.
    pub fn identify(&self, headers: &http::HeaderMap) -> Result<Identity, Refused> {
        match self {
            AuthMode::None => Ok(Identity::anonymous()),
            AuthMode::Jwt(v) => v.verify(bearer(headers)?),
            AuthMode::Tokens(f) => f.current().verify(bearer(headers)?),
        }
    }
}

/// The token of `authorization: Bearer <token>` (the scheme is
/// case-insensitive, RFC 6750 section 2.1).
fn bearer(headers: &http::HeaderMap) -> Result<&str, Refused> {
    let value = headers.get(http::header::AUTHORIZATION).ok_or(Refused::Missing)?;
    let value = value.to_str().map_err(|_| Refused::Malformed)?;
    let (scheme, token) = value.split_once(' ').ok_or(Refused::Malformed)?;
    let token = token.trim();
    if !scheme.eq_ignore_ascii_case("bearer") || token.is_empty() {
        return Err(Refused::Malformed);
    }
    Ok(token)
}

/// Logs loudly when anyone who can reach `addr` may do anything: no auth,
/// no TLS, an address other hosts can reach.
pub fn warn_if_open(addr: Option<std::net::SocketAddr>, mode: &AuthMode, tls: bool) {
    let Some(addr) = addr.filter(|a| !a.ip().is_loopback()) else { return };
    if matches!(mode, AuthMode::None) && !tls {
        tracing::warn!(
            %addr,
            "AUTH IS OFF on a non-loopback address without TLS: anyone who can reach this port can \
             read, change and delete every map and flight (use --auth jwt or --auth tokens)"
        );
    }
}

/// A file read at startup and again on SIGHUP: the tokens file, the quota
/// file (`super::quota`). A reload that fails keeps what is in force.
pub trait Reload: Send + Sync {
    /// Reads the file again, logging the outcome.
    fn reload(&self);
    /// What the file is, for the log.
    fn what(&self) -> &'static str;
}

impl Reload for TokensFile {
    fn reload(&self) {
        let _ = TokensFile::reload(self);
    }

    fn what(&self) -> &'static str {
        "the tokens file"
    }
}

/// Reloads `file` on every SIGHUP, until the runtime stops. Returns once the
/// handler is installed, so a SIGHUP sent after it returns is caught. Each
/// file gets a task of its own; every one of them sees each signal.
#[cfg(unix)]
pub fn reload_on_sighup<F: Reload + 'static>(file: Arc<F>) -> std::io::Result<tokio::task::JoinHandle<()>> {
    let mut hup = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::hangup())?;
    Ok(tokio::spawn(async move {
        while hup.recv().await.is_some() {
            tracing::info!("SIGHUP: reloading {}", file.what());
            file.reload();
        }
    }))
}

/// The planner service behind the token check: a request is answered
/// UNAUTHENTICATED or PERMISSION_DENIED here, or passed on with its
/// [`Identity`] in its extensions.
#[derive(Clone)]
pub struct Authenticate<S> {
    inner: S,
    mode: AuthMode,
}

impl<S> Authenticate<S> {
    pub fn new(inner: S, mode: AuthMode) -> Authenticate<S> {
        Authenticate { inner, mode }
    }
}

impl<S: NamedService> NamedService for Authenticate<S> {
    const NAME: &'static str = S::NAME;
}

/// The status of a refused token: UNAUTHENTICATED, and only what RFC 6750
/// section 3 allows a resource server to say.
fn unauthenticated(refused: &Refused) -> http::Response<Body> {
    let mut status = to_status(ServiceError::Unauthenticated);
    let challenge = match refused {
        Refused::Missing => "Bearer",
        _ => "Bearer error=\"invalid_token\"",
    };
    status.metadata_mut().insert("www-authenticate", tonic::metadata::MetadataValue::from_static(challenge));
    status.into_http()
}

impl<S> Service<http::Request<Body>> for Authenticate<S>
where
    S: Service<http::Request<Body>, Response = http::Response<Body>, Error = Infallible>
        + NamedService
        + Clone
        + Send
        + 'static,
    S::Future: Send + 'static,
{
    type Response = http::Response<Body>;
    type Error = Infallible;
    type Future = Pin<Box<dyn Future<Output = Result<http::Response<Body>, Infallible>> + Send>>;

    fn poll_ready(&mut self, _cx: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        // Like `Shed`: the inner service is cloned per request and driven
        // with `oneshot`, which waits for its readiness.
        Poll::Ready(Ok(()))
    }

    fn call(&mut self, mut request: http::Request<Body>) -> Self::Future {
        let identity = match self.mode.identify(request.headers()) {
            Ok(identity) => identity,
            Err(refused) => {
                tracing::debug!(reason = %refused, "unauthenticated");
                return Box::pin(std::future::ready(Ok(unauthenticated(&refused))));
            }
        };
        // An unknown method passes on: the service answers UNIMPLEMENTED.
        if let Some(rpc) = Rpc::from_path(S::NAME, request.uri().path()) {
            if let Err(e) = authorize(&identity, rpc) {
                tracing::debug!(tenant = %identity.tenant, subject = %identity.subject, error = %e, "denied");
                return Box::pin(std::future::ready(Ok(to_status(e).into_http())));
            }
        }
        request.extensions_mut().insert(identity);
        let inner = self.inner.clone();
        Box::pin(inner.oneshot(request))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scope_table_matches_the_issue() {
        let only = |s: Scope| Identity { tenant: "t".into(), subject: "s".into(), scopes: [s].into() };
        let allowed = |s: Scope| -> Vec<&str> {
            Rpc::ALL.into_iter().filter(|r| authorize(&only(s), *r).is_ok()).map(|r| r.name()).collect()
        };
        assert_eq!(
            allowed(Scope::Read),
            ["GetMap", "ListMaps", "PlanPath", "GetFlight", "ListFlights", "WatchFlight", "WatchMap"]
        );
        assert_eq!(
            allowed(Scope::Write),
            ["CreateMap", "DeleteMap", "UpdateObstacles", "StartFlight", "EndFlight"]
        );
        assert_eq!(allowed(Scope::Report), ["ReportProgress", "WatchFlight", "WatchMap"]);
        assert_eq!(allowed(Scope::Admin), ["Backup"]);
        let e = authorize(&only(Scope::Report), Rpc::CreateMap).unwrap_err();
        assert_eq!(e.to_string(), "CreateMap needs the scope planner.write");
    }

    #[test]
    fn bearer_header_forms() {
        let with = |v: &str| {
            let mut h = http::HeaderMap::new();
            h.insert(http::header::AUTHORIZATION, v.parse().unwrap());
            h
        };
        assert_eq!(bearer(&with("Bearer abc")).unwrap(), "abc");
        assert_eq!(bearer(&with("bearer abc")).unwrap(), "abc");
        assert!(matches!(bearer(&with("Basic abc")), Err(Refused::Malformed)));
        assert!(matches!(bearer(&with("Bearer ")), Err(Refused::Malformed)));
        assert!(matches!(bearer(&with("Bearer")), Err(Refused::Malformed)));
        assert!(matches!(bearer(&http::HeaderMap::new()), Err(Refused::Missing)));
    }

    #[test]
    fn tokens_file_lines() {
        let salt = [7u8; 16];
        let line = token_line("secret-token", &salt, "acme", "truck-1", &[Scope::Report]);
        let table = TokenTable::parse(&format!("# comment\n\n{line}\n"), Path::new("t")).unwrap();
        let who = table.verify("secret-token").unwrap();
        assert_eq!((who.tenant.as_str(), who.subject.as_str()), ("acme", "truck-1"));
        assert_eq!(who.scopes, [Scope::Report].into());
        assert!(table.verify("secret-tokeN").is_err());
        assert!(table.verify("").is_err());
        for (bad, what) in [
            ("sha256:00:11 acme n planner.read", "salt"),
            ("md5:0011223344556677:00 acme n planner.read", "hash"),
            (&line.replace("planner.report", "planner.owner"), "unknown scope planner.owner"),
            (&line.replace(" planner.report", ""), "no scope"),
            (&line.replace("acme", "a/b"), "tenant"),
            ("just-one-field", "expected"),
        ] {
            let e = TokenTable::parse(&format!("# c\n{bad}\n"), Path::new("f")).unwrap_err().to_string();
            assert!(e.contains("line 2") && e.contains(what), "{bad}: {e}");
        }
    }
}
