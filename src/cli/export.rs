//! `tig export`, `tig import` and `tig backup`: a store as JSON lines
//! (docs/backup.md). Export and import work on a stopped server's data
//! directory (redb locks the file of a running one); `backup` asks a running
//! server for the same lines over its `Backup` RPC. Exit codes: 0 ok, 1 bad
//! or unreadable input, a store in use, an unreachable server; 64 usage.

use super::connect::{endpoint, ClientTlsArgs};
use anyhow::Context as _;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;
use tig_planner::service::pb;
use tig_planner::service::storage::export::{self, Summary};
use tig_planner::service::storage::redb::{RedbBackend, FILE_NAME};
use tig_planner::service::storage::{Backend, Storage, StorageError, StoreChoice};

#[derive(clap::Args)]
pub struct ExportArgs {
    /// The data directory of a stopped server (holding tig.redb).
    #[arg(long, env = "TIG_DATA_DIR")]
    data_dir: PathBuf,
    /// Where the lines go; `-` is standard output.
    #[arg(long, default_value = "-")]
    out: PathBuf,
}

#[derive(clap::Args)]
pub struct ImportArgs {
    /// The data directory to fill (created if missing); it must hold no store
    /// yet (a store with nothing in it is fine) unless --force.
    #[arg(long, env = "TIG_DATA_DIR")]
    data_dir: PathBuf,
    /// Replace the store in --data-dir: the file is checked whole first, so a
    /// bad file leaves the old store as it was.
    #[arg(long)]
    force: bool,
    /// The export to read (`tig export` or `tig backup`); `-` is standard
    /// input (not with --force, which reads it twice).
    file: PathBuf,
}

#[derive(clap::Args)]
pub struct BackupArgs {
    /// The running server, HOST:PORT (or a full http:// or https:// URI).
    #[arg(long, env = "TIG_BACKUP_ADDR", default_value = "127.0.0.1:50051")]
    addr: String,
    /// Where the lines go; `-` is standard output. A file is written beside
    /// itself first and renamed when complete.
    #[arg(long, default_value = "-")]
    out: PathBuf,
    /// A bearer token with the scope planner.admin (servers with --auth jwt or tokens).
    #[arg(long, env = "TIG_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// Give up when no chunk arrived for this many milliseconds.
    #[arg(long, default_value_t = 30_000)]
    timeout_ms: u64,
    #[command(flatten)]
    tls: ClientTlsArgs,
}

/// Exit 1 with the message; every failure here is input, store or server.
fn fail(e: anyhow::Error) -> ExitCode {
    eprintln!("tig: {e:#}");
    ExitCode::from(1)
}

fn report(what: &str, s: &Summary) {
    eprintln!(
        "{what}: {} maps ({} versions), {} flights, {} request ids, {} records",
        s.maps, s.versions, s.flights, s.requests, s.records
    );
}

pub fn run_export(args: &ExportArgs) -> ExitCode {
    match export_store(args) {
        Ok(s) => {
            report("exported", &s);
            ExitCode::SUCCESS
        }
        Err(e) => fail(e),
    }
}

pub fn run_import(args: &ImportArgs) -> ExitCode {
    match import_file(args) {
        Ok(s) => {
            report("imported", &s);
            ExitCode::SUCCESS
        }
        Err(e) => fail(e),
    }
}

pub fn run_backup(args: &BackupArgs) -> ExitCode {
    match backup(args) {
        Ok(bytes) => {
            eprintln!("backup: {bytes} bytes");
            ExitCode::SUCCESS
        }
        Err(e) => fail(e),
    }
}

/// Opens the redb store in `dir`, with the message a user needs when a
/// server holds it.
fn open_store(dir: &Path) -> anyhow::Result<Arc<dyn Backend>> {
    match RedbBackend::open(dir) {
        Ok(b) => Ok(Arc::new(b)),
        Err(StorageError::Locked(file)) => anyhow::bail!(
            "{file} is in use by a running server (tig serve holds its lock): stop it first, or back it up \
             online with `tig backup --addr HOST:PORT --out FILE`"
        ),
        Err(e) => Err(e.into()),
    }
}

fn export_store(args: &ExportArgs) -> anyhow::Result<Summary> {
    let file = args.data_dir.join(FILE_NAME);
    // Opening would create an empty store: a mistyped directory is an error.
    anyhow::ensure!(
        file.is_file(),
        "--data-dir {}: no store there (no {FILE_NAME})",
        args.data_dir.display()
    );
    let backend = open_store(&args.data_dir)?;
    // As a server opens it: the schema is checked and an older one migrated.
    let storage = Storage::open(&StoreChoice::Backend(backend))?;
    let snapshot = storage.snapshot()?;
    write_out(&args.out, |out| Ok(export::export(&*snapshot, None, out)?))
}

/// Writes to `path` (`-`: standard output) through `f`; a file is written
/// as `path.partial` and renamed when `f` succeeded, so a failed run never
/// leaves a file under the name asked for.
fn write_out<T>(path: &Path, f: impl FnOnce(&mut dyn Write) -> anyhow::Result<T>) -> anyhow::Result<T> {
    if path == Path::new("-") {
        let stdout = std::io::stdout();
        let mut out = std::io::BufWriter::new(stdout.lock());
        return f(&mut out);
    }
    let mut partial = path.as_os_str().to_owned();
    partial.push(".partial");
    let partial = PathBuf::from(partial);
    let file = std::fs::File::create(&partial)
        .with_context(|| format!("--out {}: cannot create {}", path.display(), partial.display()))?;
    let mut out = std::io::BufWriter::new(file);
    let result = f(&mut out).and_then(|v| {
        out.flush()?;
        out.get_ref().sync_all()?;
        std::fs::rename(&partial, path).with_context(|| format!("--out {}", path.display()))?;
        Ok(v)
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    result
}

fn import_file(args: &ImportArgs) -> anyhow::Result<Summary> {
    let stdin = args.file == Path::new("-");
    anyhow::ensure!(!(stdin && args.force), "--force reads the file twice: give a file, not -");
    let mut used = false;
    let mut open = || -> std::io::Result<Box<dyn BufRead>> {
        if stdin {
            // Without --force the input is read once.
            if std::mem::replace(&mut used, true) {
                return Err(std::io::Error::other("standard input was already read"));
            }
            return Ok(Box::new(BufReader::new(std::io::stdin())));
        }
        let file = std::fs::File::open(&args.file)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", args.file.display())))?;
        Ok(Box::new(BufReader::with_capacity(1 << 20, file)))
    };
    let backend = open_store(&args.data_dir)?;
    Ok(export::import(&mut open, backend, args.force)?)
}

fn backup(args: &BackupArgs) -> anyhow::Result<u64> {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let endpoint = endpoint(&args.addr, &args.tls)?;
    let header = args
        .token
        .as_ref()
        .map(|t| format!("Bearer {t}").parse::<tonic::metadata::MetadataValue<_>>())
        .transpose()
        .context("--token: not a valid header value")?;
    let timeout = Duration::from_millis(args.timeout_ms);
    write_out(&args.out, |out| {
        runtime.block_on(async {
            let channel =
                endpoint.connect_timeout(timeout).connect().await.with_context(|| args.addr.clone())?;
            let mut client = pb::planner_service_client::PlannerServiceClient::new(channel);
            let mut request = tonic::Request::new(pb::BackupRequest {});
            if let Some(h) = header {
                request.metadata_mut().insert("authorization", h);
            }
            let mut stream = client.backup(request).await.map_err(status)?.into_inner();
            let mut bytes = 0u64;
            let mut last = Vec::new();
            loop {
                let chunk = tokio::time::timeout(timeout, stream.message())
                    .await
                    .map_err(|_| anyhow::anyhow!("no data for {} ms", args.timeout_ms))?
                    .map_err(status)?;
                let Some(chunk) = chunk else { break };
                bytes += chunk.data.len() as u64;
                out.write_all(&chunk.data)?;
                last = chunk.data;
            }
            // A stream that ended OK carried the whole file, end line
            // included; say so if it did not rather than keep a cut file.
            anyhow::ensure!(last.ends_with(b"\n"), "the backup stream ended before its end line");
            out.flush()?;
            Ok(bytes)
        })
    })
}

fn status(s: tonic::Status) -> anyhow::Error {
    anyhow::anyhow!("{:?}: {}", s.code(), s.message())
}
