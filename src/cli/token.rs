//! `tig token`: credentials for development and tests. `tig token --key
//! PRIVATE.pem ...` prints a signed JWT; `tig token keygen` writes an Ed25519
//! key pair; `tig token hash` makes a static token and its tokens-file line.
//! Exit 0 ok, 1 an unreadable or unusable key or file, 64 a usage error.

use base64::Engine as _;
use jsonwebtoken::{Algorithm, EncodingKey, Header};
use ring::rand::{SecureRandom, SystemRandom};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, SystemTime, UNIX_EPOCH};
use tig_planner::service::auth::{token_line, valid_tenant, Scope};

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct TokenArgs {
    #[command(subcommand)]
    command: Option<TokenCommand>,
    #[command(flatten)]
    sign: SignArgs,
}

#[derive(clap::Subcommand)]
enum TokenCommand {
    /// Write a new Ed25519 key pair (PEM): the private key signs tokens, the
    /// public one is `tig serve --jwt-key`.
    Keygen {
        /// Where to write the private key (PKCS#8 PEM, mode 0600); never overwritten.
        #[arg(long)]
        private: PathBuf,
        /// Where to write the public key (SPKI PEM); never overwritten.
        #[arg(long)]
        public: PathBuf,
    },
    /// Make a random static token: prints its tokens-file line on stdout and
    /// the token itself on stderr (it is stored nowhere).
    Hash {
        /// The tenant the token acts for.
        #[arg(long)]
        tenant: String,
        /// A name for the token in the server's logs (no spaces).
        #[arg(long)]
        name: String,
        /// Space-separated scopes: planner.read, planner.write, planner.report, planner.admin.
        #[arg(long)]
        scope: String,
    },
}

#[derive(clap::Args)]
struct SignArgs {
    /// The private key (PEM: RSA -> RS256, P-256 -> ES256, Ed25519 -> EdDSA).
    #[arg(long, required = true)]
    key: Option<PathBuf>,
    /// The `iss` claim (the server's --jwt-issuer).
    #[arg(long, required = true)]
    issuer: Option<String>,
    /// The `aud` claim (the server's --jwt-audience).
    #[arg(long, required = true)]
    audience: Option<String>,
    /// The tenant claim.
    #[arg(long, required = true)]
    tenant: Option<String>,
    /// The name of the tenant claim (the server's --jwt-tenant-claim).
    #[arg(long, default_value = "tenant")]
    tenant_claim: String,
    /// The `scope` claim: space-separated scopes.
    #[arg(long, default_value = "planner.read")]
    scope: String,
    /// The `sub` claim.
    #[arg(long, default_value = "tig-token")]
    subject: String,
    /// Lifetime: a number and a unit, s m h or d (e.g. 90s, 15m, 1h, 7d).
    #[arg(long, default_value = "1h", value_parser = parse_ttl)]
    ttl: Duration,
    /// A `kid` header, to pick the key in a JWKS.
    #[arg(long)]
    kid: Option<String>,
}

fn parse_ttl(s: &str) -> Result<Duration, String> {
    let bad = || format!("{s:?}: expected a number and a unit s, m, h or d (e.g. 1h)");
    let (digits, unit) = s.split_at(s.len().checked_sub(1).ok_or_else(bad)?);
    let n: u64 = digits.parse().map_err(|_| bad())?;
    let unit = match unit {
        "s" => 1,
        "m" => 60,
        "h" => 3600,
        "d" => 86_400,
        _ => return Err(bad()),
    };
    n.checked_mul(unit).filter(|&t| t > 0).map(Duration::from_secs).ok_or_else(bad)
}

fn scopes(list: &str) -> anyhow::Result<Vec<Scope>> {
    let scopes: Vec<Scope> = list
        .split_ascii_whitespace()
        .map(|s| Scope::parse(s).ok_or_else(|| anyhow::anyhow!("--scope: unknown scope {s:?}")))
        .collect::<anyhow::Result<_>>()?;
    anyhow::ensure!(
        !scopes.is_empty(),
        "--scope: at least one of planner.read, planner.write, planner.report, planner.admin"
    );
    Ok(scopes)
}

pub fn run(args: &TokenArgs) -> anyhow::Result<ExitCode> {
    match &args.command {
        Some(TokenCommand::Keygen { private, public }) => keygen(private, public)?,
        Some(TokenCommand::Hash { tenant, name, scope }) => hash(tenant, name, scope)?,
        None => sign(&args.sign)?,
    }
    Ok(ExitCode::SUCCESS)
}

fn sign(a: &SignArgs) -> anyhow::Result<()> {
    // clap has checked these are present (they are optional only so that a
    // subcommand can stand without them).
    let (Some(key), Some(issuer), Some(audience), Some(tenant)) = (&a.key, &a.issuer, &a.audience, &a.tenant)
    else {
        anyhow::bail!("--key, --issuer, --audience and --tenant are required");
    };
    anyhow::ensure!(valid_tenant(tenant), "--tenant: 1 to 64 of A-Z a-z 0-9 . _ -");
    let pem = std::fs::read(key).map_err(|e| anyhow::anyhow!("--key {}: {e}", key.display()))?;
    let (alg, encoding) = if let Ok(k) = EncodingKey::from_ed_pem(&pem) {
        (Algorithm::EdDSA, k)
    } else if let Ok(k) = EncodingKey::from_ec_pem(&pem) {
        (Algorithm::ES256, k)
    } else if let Ok(k) = EncodingKey::from_rsa_pem(&pem) {
        (Algorithm::RS256, k)
    } else {
        anyhow::bail!("--key {}: not a PEM private key of Ed25519, P-256 or RSA", key.display());
    };
    let names: Vec<&str> = scopes(&a.scope)?.iter().map(|s| s.name()).collect();
    let now = SystemTime::now().duration_since(UNIX_EPOCH)?.as_secs();
    let mut claims = serde_json::Map::new();
    claims.insert("iss".into(), issuer.as_str().into());
    claims.insert("aud".into(), audience.as_str().into());
    claims.insert("sub".into(), a.subject.as_str().into());
    claims.insert("iat".into(), now.into());
    claims.insert("nbf".into(), now.into());
    claims.insert("exp".into(), (now + a.ttl.as_secs()).into());
    claims.insert("scope".into(), names.join(" ").into());
    claims.insert(a.tenant_claim.clone(), tenant.as_str().into());
    let mut header = Header::new(alg);
    header.kid = a.kid.clone();
    let token = jsonwebtoken::encode(&header, &claims, &encoding)
        .map_err(|e| anyhow::anyhow!("--key {}: cannot sign: {e}", key.display()))?;
    outln!("{token}");
    Ok(())
}

/// Fixed DER prefixes of Ed25519 keys (RFC 8410): PKCS#8 v1 before the
/// 32-byte seed, SubjectPublicKeyInfo before the 32-byte public key.
const ED25519_PKCS8_PREFIX: [u8; 16] =
    [0x30, 0x2e, 0x02, 0x01, 0x00, 0x30, 0x05, 0x06, 0x03, 0x2b, 0x65, 0x70, 0x04, 0x22, 0x04, 0x20];
const ED25519_SPKI_PREFIX: [u8; 12] =
    [0x30, 0x2a, 0x30, 0x05, 0x06, 0x03, 0x2b, 0x65, 0x70, 0x03, 0x21, 0x00];

fn pem(label: &str, der: &[u8]) -> String {
    let b64 = base64::engine::general_purpose::STANDARD.encode(der);
    let lines: Vec<&str> = b64.as_bytes().chunks(64).map(|c| std::str::from_utf8(c).unwrap_or("")).collect();
    format!("-----BEGIN {label}-----\n{}\n-----END {label}-----\n", lines.join("\n"))
}

fn random<const N: usize>() -> anyhow::Result<[u8; N]> {
    let mut bytes = [0u8; N];
    SystemRandom::new().fill(&mut bytes).map_err(|_| anyhow::anyhow!("the system's random source failed"))?;
    Ok(bytes)
}

fn write_new(path: &Path, text: &str, private: bool) -> anyhow::Result<()> {
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    if private {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let _ = private;
    let mut file = options.open(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    file.write_all(text.as_bytes()).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(())
}

fn keygen(private: &Path, public: &Path) -> anyhow::Result<()> {
    let seed: [u8; 32] = random()?;
    let pair = ring::signature::Ed25519KeyPair::from_seed_unchecked(&seed)
        .map_err(|_| anyhow::anyhow!("cannot make an Ed25519 key"))?;
    let public_key = ring::signature::KeyPair::public_key(&pair).as_ref();
    write_new(private, &pem("PRIVATE KEY", &[&ED25519_PKCS8_PREFIX[..], &seed].concat()), true)?;
    write_new(public, &pem("PUBLIC KEY", &[&ED25519_SPKI_PREFIX[..], public_key].concat()), false)?;
    Ok(())
}

fn hash(tenant: &str, name: &str, scope: &str) -> anyhow::Result<()> {
    anyhow::ensure!(valid_tenant(tenant), "--tenant: 1 to 64 of A-Z a-z 0-9 . _ -");
    anyhow::ensure!(
        !name.is_empty() && !name.chars().any(|c| c.is_whitespace() || c.is_control()),
        "--name: a word without spaces"
    );
    let scopes = scopes(scope)?;
    let token = format!("tig_{}", base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(random::<32>()?));
    let salt: [u8; 16] = random()?;
    outln!("{}", token_line(&token, &salt, tenant, name, &scopes));
    eprintln!("{token}");
    Ok(())
}
