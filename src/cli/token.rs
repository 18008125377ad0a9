//! `tig token`: credentials for development and tests. `tig token --key
//! PRIVATE.pem ...` prints a signed JWT; `tig token keygen` writes an Ed25519
//! or P-256 key pair; `tig token hash` makes a static token and its
//! tokens-file line.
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
    /// Write a new key pair (PEM): the private key signs tokens, the public
    /// one is `tig serve --jwt-key`.
    Keygen {
        /// The key type: ed25519 (tokens signed EdDSA) or es256 (P-256, ES256).
        /// RSA keys: openssl (docs/service.md).
        #[arg(long, default_value = "ed25519", value_parser = ["ed25519", "es256"])]
        alg: String,
        /// Where to write the private key (PKCS#8 PEM, mode 0600); never overwritten.
        #[arg(long)]
        private: PathBuf,
        /// Where to write the public key (SPKI PEM); never overwritten.
        #[arg(long)]
        public: PathBuf,
        /// When both files exist already, keep them and exit 0 (a first-start
        /// init job that runs on every start); one without the other is an error.
        #[arg(long)]
        keep: bool,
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
    /// Sign as if issued this long ago (same units as --ttl): `iat`, `nbf`
    /// and `exp` all move back, so `--ttl 1h --backdate 2h` is a token that
    /// expired an hour ago. For testing expiry and clock skew.
    #[arg(long, value_parser = parse_ttl)]
    backdate: Option<Duration>,
    /// Write the token to this file (mode 0600, replaced) instead of stdout:
    /// for an image without a shell to redirect with.
    #[arg(long)]
    out: Option<PathBuf>,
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
        Some(TokenCommand::Keygen { alg, private, public, keep }) => keygen(alg, private, public, *keep)?,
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
    let now = now.saturating_sub(a.backdate.map_or(0, |d| d.as_secs()));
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
    match &a.out {
        Some(path) => write_private(path, &format!("{token}\n"))?,
        None => outln!("{token}"),
    }
    Ok(())
}

/// Fixed DER prefixes of Ed25519 keys (RFC 8410): PKCS#8 v1 before the
/// 32-byte seed, SubjectPublicKeyInfo before the 32-byte public key.
const ED25519_PKCS8_PREFIX: [u8; 16] =
    [0x30, 0x2e, 0x02, 0x01, 0x00, 0x30, 0x05, 0x06, 0x03, 0x2b, 0x65, 0x70, 0x04, 0x22, 0x04, 0x20];
const ED25519_SPKI_PREFIX: [u8; 12] =
    [0x30, 0x2a, 0x30, 0x05, 0x06, 0x03, 0x2b, 0x65, 0x70, 0x03, 0x21, 0x00];
/// The SubjectPublicKeyInfo prefix of a P-256 key (RFC 5480: id-ecPublicKey,
/// prime256v1) before its 65-byte uncompressed point.
const P256_SPKI_PREFIX: [u8; 26] = [
    0x30, 0x59, 0x30, 0x13, 0x06, 0x07, 0x2a, 0x86, 0x48, 0xce, 0x3d, 0x02, 0x01, 0x06, 0x08, 0x2a, 0x86,
    0x48, 0xce, 0x3d, 0x03, 0x01, 0x07, 0x03, 0x42, 0x00,
];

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

/// Writes a secret, replacing the file: through a new file renamed over
/// it, so a reader never sees half a token and the mode is 0600 from the
/// first byte.
fn write_private(path: &Path, text: &str) -> anyhow::Result<()> {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    let tmp = path.with_file_name(name);
    let _ = std::fs::remove_file(&tmp);
    write_new(&tmp, text, true)?;
    std::fs::rename(&tmp, path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// A new key pair of `alg` as (PKCS#8 DER, SubjectPublicKeyInfo DER).
fn key_pair(alg: &str) -> anyhow::Result<(Vec<u8>, Vec<u8>)> {
    use ring::signature::KeyPair as _;
    if alg == "es256" {
        let signing = &ring::signature::ECDSA_P256_SHA256_FIXED_SIGNING;
        let rng = SystemRandom::new();
        let cannot = || anyhow::anyhow!("cannot make a P-256 key");
        let pkcs8 = ring::signature::EcdsaKeyPair::generate_pkcs8(signing, &rng).map_err(|_| cannot())?;
        let pair =
            ring::signature::EcdsaKeyPair::from_pkcs8(signing, pkcs8.as_ref(), &rng).map_err(|_| cannot())?;
        let spki = [&P256_SPKI_PREFIX[..], pair.public_key().as_ref()].concat();
        return Ok((pkcs8.as_ref().to_vec(), spki));
    }
    let seed: [u8; 32] = random()?;
    let pair = ring::signature::Ed25519KeyPair::from_seed_unchecked(&seed)
        .map_err(|_| anyhow::anyhow!("cannot make an Ed25519 key"))?;
    let spki = [&ED25519_SPKI_PREFIX[..], pair.public_key().as_ref()].concat();
    Ok(([&ED25519_PKCS8_PREFIX[..], &seed].concat(), spki))
}

fn keygen(alg: &str, private: &Path, public: &Path, keep: bool) -> anyhow::Result<()> {
    if keep {
        match (private.exists(), public.exists()) {
            (true, true) => return Ok(()),
            (false, false) => {}
            _ => anyhow::bail!(
                "--keep: only one of {} and {} exists; remove it or restore the other",
                private.display(),
                public.display()
            ),
        }
    }
    let (pkcs8, spki) = key_pair(alg)?;
    write_new(private, &pem("PRIVATE KEY", &pkcs8), true)?;
    write_new(public, &pem("PUBLIC KEY", &spki), false)?;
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
