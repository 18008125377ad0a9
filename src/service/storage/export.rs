//! The export format: a store as JSON lines, in the service's domain (maps
//! with their versions, flights, request ids, counters), never raw backend
//! bytes, so a backup outlives a change of backend or key layout.
//!
//! `tig export` writes it from a stopped store, the `Backup` RPC from a
//! running one (both read one [`Snapshot`], so the file is one consistent
//! point in time), and `tig import` reads it into an empty store. The
//! format is documented line by line in docs/backup.md:
//!
//! ```text
//! {"format":"tig-export","format_version":1,"schema_version":2}
//! {"record":"map","tenant":"default","id":"m","created":0,"base_version":1,"map":{...},"deltas":[{"version":2,"changes":[...]}]}
//! {"record":"feed","tenant":"default","map_id":"m","reserved":4096}
//! {"record":"flight","tenant":"default","id":"f-1","flight":{...},"known":[...]}
//! {"record":"request","tenant":"default","id":"r-1","fingerprint":1,"at_unix_ms":2,"answer":"0a01"}
//! {"record":"meta","tenant":"default","name":"next_created","value":1}
//! {"record":"end","records":5}
//! ```
//!
//! The last line counts the records before it, so a file cut short (a full
//! disk, a dropped connection) is refused rather than imported in part. An
//! import is all or nothing: on any error the store is left empty again.

use super::keys::{self, Kind};
use super::{
    json, Backend, ChangeRecord, Check, FlightRecord, MapRecord, RequestRecord, Snapshot, Storage,
    StorageError, StoreChoice, Txn, SCHEMA_VERSION,
};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::io::{BufRead, Write};
use std::sync::Arc;
use tig_core::map::{validate_id, validate_obstacle, Map, Obstacle, ObstacleId};

/// The `format` of the header line.
pub const FORMAT: &str = "tig-export";

/// The layout of the lines this build writes and reads. A change that an
/// older reader would misread bumps it; new optional fields do not.
pub const FORMAT_VERSION: u32 = 1;

/// An import writes its records in transactions of about this many bytes,
/// so a large file never becomes one huge transaction in memory.
const BATCH_BYTES: usize = 4 << 20;

/// The first line.
#[derive(Serialize, Deserialize)]
struct Header {
    format: String,
    format_version: u32,
    /// The store's schema version the records were read at.
    schema_version: u32,
}

/// One version's changes.
#[derive(Serialize, Deserialize)]
struct Delta {
    version: u64,
    changes: Vec<ChangeRecord>,
}

/// Every line after the header.
#[derive(Serialize, Deserialize)]
#[serde(tag = "record", rename_all = "snake_case")]
enum Line {
    /// A map: its oldest retained version in full and the changes of every
    /// later one; its latest version is `base_version + deltas.len()`.
    Map {
        tenant: String,
        id: String,
        created: u64,
        base_version: u64,
        #[serde(with = "super::explicit_clearance")]
        map: Map,
        deltas: Vec<Delta>,
    },
    /// How far a map's event sequence was given out.
    Feed { tenant: String, map_id: String, reserved: u64 },
    /// A flight and the obstacles it knows.
    Flight {
        tenant: String,
        id: String,
        flight: FlightRecord,
        #[serde(default)]
        known: Vec<Obstacle>,
    },
    /// A write's `request_id`: its fingerprint, time and answer (hex of the
    /// encoded proto answer, absent when it was not saved).
    Request {
        tenant: String,
        id: String,
        fingerprint: u64,
        at_unix_ms: u64,
        #[serde(default)]
        answer: Option<String>,
    },
    /// A counter that must not go back (`next_created`, `next_flight`).
    Meta { tenant: String, name: String, value: u64 },
    /// The last line: how many records came before it.
    End { records: u64 },
}

/// What an export or import carried.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Summary {
    pub maps: u64,
    pub versions: u64,
    pub flights: u64,
    pub requests: u64,
    /// Record lines (every line but the header and the end).
    pub records: u64,
}

impl Summary {
    fn count(&mut self, line: &Line) {
        self.records += 1;
        match line {
            Line::Map { deltas, .. } => {
                self.maps += 1;
                self.versions += 1 + deltas.len() as u64;
            }
            Line::Flight { .. } => self.flights += 1,
            Line::Request { .. } => self.requests += 1,
            Line::Feed { .. } | Line::Meta { .. } | Line::End { .. } => {}
        }
    }
}

/// Why an export stopped.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The store could not be read, or holds what this build cannot export.
    #[error(transparent)]
    Storage(#[from] StorageError),
    /// The output could not be written (or the backup's client went away).
    #[error("writing the export: {0}")]
    Write(#[from] std::io::Error),
}

/// Why an import refused its input or could not write it.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The input is not a valid export: the 1-based line and what is wrong
    /// with it (the field, when one is).
    #[error("line {line}: {detail}")]
    Line { line: u64, detail: String },
    /// The target store already holds records.
    #[error("{0} already holds a store; import needs an empty one (or --force to replace it)")]
    NotEmpty(String),
    /// Reading the input, or the store, failed.
    #[error("reading the input: {0}")]
    Read(std::io::Error),
    #[error(transparent)]
    Storage(#[from] StorageError),
}

/// Writes every record of `snapshot` to `out` as JSON lines: every
/// tenant's, or with `only` that tenant's alone.
pub fn export(
    snapshot: &dyn Snapshot,
    only: Option<&str>,
    out: &mut dyn Write,
) -> Result<Summary, ExportError> {
    let schema = match snapshot.get(keys::SCHEMA)? {
        Some(v) => <[u8; 4]>::try_from(v.as_slice()).map(u32::from_be_bytes).ok(),
        None => None,
    };
    if schema != Some(SCHEMA_VERSION) {
        // Storage::open migrates before anything reads the store, so only a
        // store of a newer build (or none) gets here.
        let found = schema.map_or("none".to_string(), |s| s.to_string());
        return Err(StorageError::Schema { what: "the store to export".into(), found }.into());
    }
    let header =
        Header { format: FORMAT.into(), format_version: FORMAT_VERSION, schema_version: SCHEMA_VERSION };
    serde_json::to_writer(&mut *out, &header).map_err(std::io::Error::from)?;
    out.write_all(b"\n")?;
    let mut writer = LineWriter { out, summary: Summary::default() };
    // Tenants are found by skipping: every key of tenant `t` starts with
    // `t\0`, and `t\x01` sorts after all of them and before the next tenant.
    let mut from = vec![1u8];
    loop {
        let mut next = None;
        snapshot.visit(&from, &mut |k, _| {
            next = Some(k.to_vec());
            Ok(false)
        })?;
        let Some(key) = next else { break };
        let tenant = key
            .iter()
            .position(|b| *b == 0)
            .and_then(|end| std::str::from_utf8(&key[..end]).ok())
            .ok_or_else(|| corrupt(&key, "not a (tenant, kind, id) key"))?
            .to_string();
        if only.is_none_or(|t| t == tenant) {
            export_tenant(snapshot, &tenant, &mut writer)?;
        }
        from = tenant.into_bytes();
        from.push(1);
    }
    let summary = writer.summary;
    serde_json::to_writer(&mut *writer.out, &Line::End { records: summary.records })
        .map_err(std::io::Error::from)?;
    writer.out.write_all(b"\n")?;
    writer.out.flush()?;
    Ok(summary)
}

struct LineWriter<'a> {
    out: &'a mut dyn Write,
    summary: Summary,
}

impl LineWriter<'_> {
    fn line(&mut self, line: &Line) -> Result<(), StorageError> {
        self.summary.count(line);
        // Errors of the output are carried out of the snapshot's visitor as
        // a storage error and turned back at the top (`export`).
        let written = serde_json::to_writer(&mut *self.out, line)
            .map_err(std::io::Error::from)
            .and_then(|()| self.out.write_all(b"\n"));
        written.map_err(|e| StorageError::Unavailable(format!("{OUTPUT_FAILED}{e}")))
    }
}

const OUTPUT_FAILED: &str = "export output: ";

fn corrupt(key: &[u8], detail: impl std::fmt::Display) -> StorageError {
    StorageError::Corrupt { file: "the store".into(), detail: format!("{}: {detail}", keys::show(key)) }
}

fn number(key: &[u8], v: &[u8]) -> Result<u64, StorageError> {
    <[u8; 8]>::try_from(v).map(u64::from_be_bytes).map_err(|_| corrupt(key, "not 8 bytes"))
}

fn decode<T: serde::de::DeserializeOwned>(key: &[u8], v: &[u8]) -> Result<T, StorageError> {
    serde_json::from_slice(v).map_err(|e| corrupt(key, e))
}

/// One tenant's records. Every key of the tenant must end up in a line: a
/// kind this build does not know, or a version, head, feed or known set
/// without its map or flight, fails the export instead of being left out.
fn export_tenant(snapshot: &dyn Snapshot, t: &str, w: &mut LineWriter<'_>) -> Result<(), ExportError> {
    let tenant_prefix = [t.as_bytes(), &[0]].concat();
    let mut n_keys = 0u64;
    snapshot.visit(&tenant_prefix, &mut |k, _| {
        if !k.starts_with(&tenant_prefix) {
            return Ok(false);
        }
        n_keys += 1;
        Ok(true)
    })?;
    let mut n_exported = 0u64;
    let result = (|| {
        let map_prefix = keys::prefix(t, Kind::Map);
        visit_prefix(snapshot, &map_prefix, &mut |k, v| {
            let id = keys::id_of(&map_prefix, k).ok_or_else(|| corrupt(k, "bad key"))?;
            let rec: MapRecord = decode(k, v)?;
            let head_key = keys::key(t, Kind::Head, &id);
            let head = snapshot.get(&head_key)?.ok_or_else(|| corrupt(&head_key, "missing"))?;
            let head = number(&head_key, &head)?;
            let delta_prefix = keys::seq_prefix(t, Kind::Delta, &id);
            let mut deltas = Vec::new();
            visit_prefix(snapshot, &delta_prefix, &mut |dk, dv| {
                let version = keys::seq_of(&delta_prefix, dk).ok_or_else(|| corrupt(dk, "bad key"))?;
                deltas.push(Delta { version, changes: decode(dk, dv)? });
                Ok(())
            })?;
            let last = rec.base_version + deltas.len() as u64;
            if last != head || deltas.iter().zip(rec.base_version + 1..).any(|(d, v)| d.version != v) {
                return Err(corrupt(
                    &head_key,
                    format!("head {head}, stored versions not contiguous up to it"),
                ));
            }
            n_exported += 2 + deltas.len() as u64;
            let feed_key = keys::key(t, Kind::Feed, &id);
            let feed = snapshot.get(&feed_key)?.map(|v| number(&feed_key, &v)).transpose()?;
            w.line(&Line::Map {
                tenant: t.into(),
                id: id.clone(),
                created: rec.created,
                base_version: rec.base_version,
                map: rec.map,
                deltas,
            })?;
            if let Some(reserved) = feed {
                n_exported += 1;
                w.line(&Line::Feed { tenant: t.into(), map_id: id, reserved })?;
            }
            Ok(())
        })?;
        let flight_prefix = keys::prefix(t, Kind::Flight);
        visit_prefix(snapshot, &flight_prefix, &mut |k, v| {
            let id = keys::id_of(&flight_prefix, k).ok_or_else(|| corrupt(k, "bad key"))?;
            let flight: FlightRecord = decode(k, v)?;
            let known_key = keys::key(t, Kind::Known, &id);
            let known = match snapshot.get(&known_key)? {
                Some(v) => {
                    n_exported += 1;
                    decode(&known_key, &v)?
                }
                None => Vec::new(),
            };
            n_exported += 1;
            w.line(&Line::Flight { tenant: t.into(), id, flight, known })
        })?;
        let request_prefix = keys::prefix(t, Kind::Request);
        visit_prefix(snapshot, &request_prefix, &mut |k, v| {
            let id = keys::id_of(&request_prefix, k).ok_or_else(|| corrupt(k, "bad key"))?;
            let rec: RequestRecord = decode(k, v)?;
            n_exported += 1;
            w.line(&Line::Request {
                tenant: t.into(),
                id,
                fingerprint: rec.fingerprint,
                at_unix_ms: rec.at_unix_ms,
                answer: rec.answer,
            })
        })?;
        let meta_prefix = keys::prefix(t, Kind::Meta);
        visit_prefix(snapshot, &meta_prefix, &mut |k, v| {
            let name = keys::id_of(&meta_prefix, k).ok_or_else(|| corrupt(k, "bad key"))?;
            n_exported += 1;
            w.line(&Line::Meta { tenant: t.into(), name, value: number(k, v)? })
        })
    })();
    match result {
        Err(StorageError::Unavailable(m)) if m.starts_with(OUTPUT_FAILED) => {
            return Err(ExportError::Write(std::io::Error::other(m[OUTPUT_FAILED.len()..].to_string())));
        }
        r => r?,
    }
    if n_exported != n_keys {
        return Err(corrupt(
            &tenant_prefix,
            format!(
                "{} of its {n_keys} records are of a kind this build cannot export, or belong to no \
                 map or flight",
                n_keys - n_exported
            ),
        )
        .into());
    }
    Ok(())
}

type EachEntry<'a> = dyn FnMut(&[u8], &[u8]) -> Result<(), StorageError> + 'a;

/// Visits the entries whose key starts with `prefix`.
fn visit_prefix(
    snapshot: &dyn Snapshot,
    prefix: &[u8],
    visit: &mut EachEntry<'_>,
) -> Result<(), StorageError> {
    snapshot.visit(prefix, &mut |k, v| {
        if !k.starts_with(prefix) {
            return Ok(false);
        }
        visit(k, v)?;
        Ok(true)
    })
}

/// Reads an export into `backend`, which must hold no records (a schema
/// key alone is allowed) unless `replace`. Every line is checked before
/// anything is written: ids by the one id rule, every map by the map rules,
/// versions contiguous, no record twice, and the end line's count. With
/// `replace` the whole input is first read once without writing (`open` is
/// called twice), so a bad file never costs the store it was to replace.
/// Each line of an older schema is brought to this build's as it is read
/// (the steps `Storage::open`'s migration makes to a store), the records
/// are written at this build's schema version, and the store is then opened
/// the way a server opens it and loaded back as a check. On an error after the
/// first write the store is left empty.
pub fn import(
    open: &mut dyn FnMut() -> std::io::Result<Box<dyn BufRead>>,
    backend: Arc<dyn Backend>,
    replace: bool,
) -> Result<Summary, ImportError> {
    let mut n_keys = 0;
    let mut only_schema = true;
    backend.snapshot()?.visit(b"", &mut |k, _| {
        n_keys += 1;
        only_schema &= k == keys::SCHEMA;
        Ok(n_keys < 2)
    })?;
    if !only_schema {
        if !replace {
            return Err(ImportError::NotEmpty(backend.describe()));
        }
        Importer::new(None).run(&mut *open().map_err(ImportError::Read)?)?;
    }
    let mut input = open().map_err(ImportError::Read)?;
    if n_keys > 0 {
        wipe(&*backend)?;
    }
    let mut importer = Importer::new(Some(&*backend));
    let result = importer.run(&mut *input).and_then(|summary| {
        importer.flush()?;
        let storage = Storage::open(&StoreChoice::Backend(backend.clone()))?;
        storage.load()?;
        Ok(summary)
    });
    if result.is_err() {
        // The import's own error is the one to report; a store that cannot
        // even be wiped has no schema key, so no server starts on it.
        let _ = wipe(&*backend);
    }
    result
}

fn wipe(backend: &dyn Backend) -> Result<(), StorageError> {
    let mut txn = Txn::default();
    txn.delete_prefixes.push(Vec::new());
    backend.commit(&txn)
}

struct Importer<'a> {
    /// `None`: a dry run, which only checks.
    backend: Option<&'a dyn Backend>,
    txn: Txn,
    bytes: usize,
    /// `(tenant, kind, id)` of each record read, and its line.
    seen: HashMap<(String, &'static str, String), u64>,
}

impl<'a> Importer<'a> {
    fn new(backend: Option<&'a dyn Backend>) -> Importer<'a> {
        Importer { backend, txn: Txn::default(), bytes: 0, seen: HashMap::new() }
    }

    fn run(&mut self, input: &mut dyn BufRead) -> Result<Summary, ImportError> {
        let mut n = 0u64;
        let mut text = String::new();
        let mut read = |text: &mut String, n: &mut u64| -> Result<bool, ImportError> {
            text.clear();
            *n += 1;
            let at = *n;
            match input.read_line(text) {
                Ok(0) => Ok(false),
                Ok(_) => Ok(true),
                Err(e) if e.kind() == std::io::ErrorKind::InvalidData => {
                    Err(ImportError::Line { line: at, detail: "not UTF-8".into() })
                }
                Err(e) => Err(ImportError::Read(e)),
            }
        };
        if !read(&mut text, &mut n)? {
            return Err(ImportError::Line { line: 1, detail: "empty input: no header".into() });
        }
        let schema = header(&text).map_err(|detail| ImportError::Line { line: 1, detail })?;
        let mut summary = Summary::default();
        loop {
            if !read(&mut text, &mut n)? {
                return Err(ImportError::Line {
                    line: n,
                    detail: format!(
                        "the input ends after {} records without its end line (cut short?)",
                        summary.records
                    ),
                });
            }
            let at = n;
            let bad = |detail: String| ImportError::Line { line: at, detail };
            if !text.ends_with('\n') {
                return Err(bad("the last line has no newline (the input was cut short)".into()));
            }
            let line = parse_line(&text, schema).map_err(bad)?;
            if let Line::End { records } = line {
                if records != summary.records {
                    return Err(bad(format!("records: {records}, but {} came before it", summary.records)));
                }
                if read(&mut text, &mut n)? {
                    return Err(ImportError::Line { line: n, detail: "a line after the end line".into() });
                }
                break;
            }
            self.check(&line, at).map_err(bad)?;
            summary.count(&line);
            self.put(line);
            if self.bytes >= BATCH_BYTES {
                self.flush()?;
            }
        }
        // Every line was brought to this build's schema as it was read.
        self.txn.puts.push((keys::SCHEMA.to_vec(), SCHEMA_VERSION.to_be_bytes().to_vec()));
        Ok(summary)
    }

    /// The checks a line passes before it is written.
    fn check(&mut self, line: &Line, at: u64) -> Result<(), String> {
        let (tenant, kind, id) = match line {
            Line::Map { tenant, id, .. } => (tenant, "map", id),
            Line::Feed { tenant, map_id, .. } => (tenant, "feed", map_id),
            Line::Flight { tenant, id, .. } => (tenant, "flight", id),
            Line::Request { tenant, id, .. } => (tenant, "request", id),
            Line::Meta { tenant, name, .. } => (tenant, "meta", name),
            Line::End { .. } => return Ok(()),
        };
        validate_id("tenant", tenant).map_err(|e| e.to_string())?;
        let id_field = match line {
            Line::Feed { .. } => "map_id",
            Line::Meta { .. } => "name",
            _ => "id",
        };
        validate_id(id_field, id).map_err(|e| e.to_string())?;
        if let Some(first) = self.seen.insert((tenant.clone(), kind, id.clone()), at) {
            return Err(format!("{kind} {id} of tenant {tenant} is already on line {first}"));
        }
        if let Line::Feed { .. } = line {
            if !self.seen.contains_key(&(tenant.clone(), "map", id.clone())) {
                return Err(format!("map_id: the feed of map {id} comes before (or without) its map"));
            }
        }
        match line {
            Line::Map { map, base_version, deltas, .. } => check_map(map, *base_version, deltas),
            Line::Flight { flight, known, .. } => {
                validate_id("flight.map_id", &flight.map_id).map_err(|e| e.to_string())?;
                known.iter().try_for_each(|o| validate_obstacle(o).map_err(|e| format!("known: {e}")))
            }
            Line::Request { answer: Some(hex), .. } if super::from_hex(hex).is_none() => {
                Err("answer: not an even number of hex digits".into())
            }
            _ => Ok(()),
        }
    }

    /// Stages `line`'s records in the current transaction.
    fn put(&mut self, line: Line) {
        if self.backend.is_none() {
            return;
        }
        let mut put = |txn: &mut Txn, k: Vec<u8>, v: Vec<u8>| {
            self.bytes += k.len() + v.len();
            txn.puts.push((k, v));
        };
        let txn = &mut self.txn;
        match line {
            Line::Map { tenant, id, created, base_version, map, deltas } => {
                let head = base_version + deltas.len() as u64;
                put(txn, keys::key(&tenant, Kind::Map, &id), json(&MapRecord { created, base_version, map }));
                put(txn, keys::key(&tenant, Kind::Head, &id), head.to_be_bytes().to_vec());
                for d in deltas {
                    put(txn, keys::seq_key(&tenant, Kind::Delta, &id, d.version), json(&d.changes));
                }
            }
            Line::Feed { tenant, map_id, reserved } => {
                put(txn, keys::key(&tenant, Kind::Feed, &map_id), reserved.to_be_bytes().to_vec());
            }
            Line::Flight { tenant, id, flight, known } => {
                put(txn, keys::key(&tenant, Kind::Flight, &id), json(&flight));
                put(txn, keys::key(&tenant, Kind::Known, &id), json(&known));
            }
            Line::Request { tenant, id, fingerprint, at_unix_ms, answer } => {
                let rec = RequestRecord { fingerprint, at_unix_ms, answer };
                put(txn, keys::key(&tenant, Kind::Request, &id), json(&rec));
            }
            Line::Meta { tenant, name, value } => {
                put(txn, keys::key(&tenant, Kind::Meta, &name), value.to_be_bytes().to_vec());
            }
            Line::End { .. } => {}
        }
    }

    fn flush(&mut self) -> Result<(), StorageError> {
        let mut txn = std::mem::take(&mut self.txn);
        // No schema key until the last batch: a store cut off mid-import is
        // "not a tig store" to a server, never a partial one.
        if !txn.puts.iter().any(|(k, _)| k == keys::SCHEMA) {
            txn.checks.push(Check::Absent(keys::SCHEMA.to_vec()));
        }
        self.bytes = 0;
        match self.backend {
            Some(backend) => backend.commit(&txn),
            None => Ok(()),
        }
    }
}

/// One record line of an export of schema `schema`, brought to this
/// build's schema: the map of a schema-1 line without `clearance` is `eq1`
/// ([`super::upgrade_map_json`], the step `migrate` applies to a store).
fn parse_line(text: &str, schema: u32) -> Result<Line, String> {
    if schema == SCHEMA_VERSION {
        return serde_json::from_str(text).map_err(|e| e.to_string());
    }
    let mut v: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
    if v.get("record").and_then(|r| r.as_str()) == Some("map") {
        if let Some(map) = v.get_mut("map") {
            super::upgrade_map_json(map, schema);
        }
    }
    serde_json::from_value(v).map_err(|e| e.to_string())
}

/// The schema version a header announces, or what is wrong with it.
fn header(text: &str) -> Result<u32, String> {
    let h: Header = serde_json::from_str(text).map_err(|e| format!("not a tig export header: {e}"))?;
    if h.format != FORMAT {
        return Err(format!("format: {:?}, expected {FORMAT:?}", h.format));
    }
    if h.format_version != FORMAT_VERSION {
        return Err(format!(
            "format_version: {}; this build reads format version {FORMAT_VERSION} (import with the tig that \
             wrote it, or a newer one)",
            h.format_version
        ));
    }
    match h.schema_version {
        0 => Err("schema_version: 0; schema versions start at 1".into()),
        v if v > SCHEMA_VERSION => Err(format!(
            "schema_version: {v} is newer than this build knows (it reads up to {SCHEMA_VERSION}); \
             import with a newer tig"
        )),
        v => Ok(v),
    }
}

/// A map line: the base is a valid map, and each delta is the next version
/// and leaves a valid map (the checks a server makes when it restores it).
fn check_map(base: &Map, base_version: u64, deltas: &[Delta]) -> Result<(), String> {
    if base_version == 0 {
        return Err("base_version: 0; versions start at 1".into());
    }
    base.validate().map_err(|e| format!("map: {e}"))?;
    if deltas.is_empty() {
        return Ok(());
    }
    let mut index: HashMap<&ObstacleId, &Obstacle> = base.obstacles.iter().map(|o| (&o.id, o)).collect();
    for (i, (d, want)) in deltas.iter().zip(base_version + 1..).enumerate() {
        if d.version != want {
            return Err(format!("deltas[{i}].version: {}, where {want} was due", d.version));
        }
        for c in &d.changes {
            match c {
                ChangeRecord::Upsert(o) => {
                    index.insert(&o.id, o);
                }
                ChangeRecord::Remove(id) => {
                    if index.remove(id).is_none() {
                        return Err(format!("deltas[{i}]: removes obstacle {id}, which is not in the map"));
                    }
                }
            }
        }
    }
    let latest = Map { obstacles: index.into_values().cloned().collect(), ..base.clone() };
    latest.validate().map_err(|e| format!("deltas: version {}: {e}", base_version + deltas.len() as u64))
}

/// A [`Write`] that hands its bytes on in pieces of `size` bytes (the last
/// one shorter), as the `Backup` stream sends them; `send` failing (the
/// client went away, the server stops) fails the write, which stops the
/// export.
pub struct Chunks<F: FnMut(Vec<u8>) -> std::io::Result<()>> {
    buf: Vec<u8>,
    size: usize,
    send: F,
}

impl<F: FnMut(Vec<u8>) -> std::io::Result<()>> Chunks<F> {
    pub fn new(size: usize, send: F) -> Chunks<F> {
        Chunks { buf: Vec::with_capacity(size), size: size.max(1), send }
    }
}

impl<F: FnMut(Vec<u8>) -> std::io::Result<()>> Write for Chunks<F> {
    fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
        let n = data.len().min(self.size - self.buf.len());
        self.buf.extend_from_slice(&data[..n]);
        if self.buf.len() == self.size {
            let full = std::mem::replace(&mut self.buf, Vec::with_capacity(self.size));
            (self.send)(full)?;
        }
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if self.buf.is_empty() {
            return Ok(());
        }
        (self.send)(std::mem::take(&mut self.buf))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::service::storage::memory::MemoryBackend;
    use crate::service::storage::tests::map;
    use crate::service::tenant::Tenant;
    use tig_core::dynamic::ObstacleChange;
    use tig_core::map::Clearance;

    /// A store with a map at version 3 (a delta of each kind), a flight and
    /// an answered request id: the export of it.
    fn sample() -> Vec<u8> {
        let s = Storage::open(&StoreChoice::Memory).unwrap();
        let mut w = s.write(&Tenant::default_tenant());
        w.create_map("m/1", 0, &map(2)).reserve_feed("m/1", 4096);
        s.commit(w).unwrap();
        let mut w = s.write(&Tenant::default_tenant());
        w.append_version("m/1", 2, &[ObstacleChange::Remove(ObstacleId::Int(0))]);
        s.commit(w).unwrap();
        let mut w = s.write(&Tenant::default_tenant());
        let o = Obstacle { id: ObstacleId::Str("x".into()), x: 60.0, y: 60.0, a: 2.0, b: 1.0, theta: 0.5 };
        w.append_version("m/1", 3, &[ObstacleChange::Upsert(o.clone())]);
        let record = FlightRecord {
            map_id: "m/1".into(),
            map_created: 0,
            vehicle_id: "v".into(),
            mode: tig_core::dynamic::Mode::Known,
            sensor_range_m: 0.0,
            raw_path: vec![
                tig_core::geometry::Point::new(1.0, 1.0),
                tig_core::geometry::Point::new(99.0, 99.0),
            ],
            seq: 3,
            map_version: 3,
            known_version: 3,
            planning: Default::default(),
        };
        w.start_flight("f-1", &record, &[&o], 1).request("r-1", 42, 7, Some(&[1, 2, 255]));
        s.commit(w).unwrap();
        let mut out = Vec::new();
        let summary = export(&*s.snapshot().unwrap(), None, &mut out).unwrap();
        assert_eq!((summary.maps, summary.versions, summary.flights, summary.requests), (1, 3, 1, 1));
        out
    }

    fn import_bytes(bytes: &[u8], backend: Arc<dyn Backend>, replace: bool) -> Result<Summary, ImportError> {
        let mut open =
            || -> std::io::Result<Box<dyn BufRead>> { Ok(Box::new(std::io::Cursor::new(bytes.to_vec()))) };
        import(&mut open, backend, replace)
    }

    fn import_err(bytes: &[u8]) -> (u64, String) {
        let backend = Arc::new(MemoryBackend::new());
        match import_bytes(bytes, backend.clone(), false) {
            Err(ImportError::Line { line, detail }) => {
                let mut left = 0;
                backend
                    .snapshot()
                    .unwrap()
                    .visit(b"", &mut |_, _| {
                        left += 1;
                        Ok(true)
                    })
                    .unwrap();
                assert_eq!(left, 0, "a refused import leaves the store empty");
                (line, detail)
            }
            other => panic!("expected a line error, got {other:?}"),
        }
    }

    fn lines(bytes: &[u8]) -> Vec<String> {
        String::from_utf8(bytes.to_vec()).unwrap().lines().map(str::to_string).collect()
    }

    fn join(lines: &[String]) -> Vec<u8> {
        lines.iter().flat_map(|l| format!("{l}\n").into_bytes()).collect()
    }

    #[test]
    fn an_export_imports_back_to_the_same_records_and_exports_the_same_lines() {
        let file = sample();
        let backend = Arc::new(MemoryBackend::new());
        let summary = import_bytes(&file, backend.clone(), false).unwrap();
        assert_eq!(summary.records, 6, "map, feed, flight, request, two counters");
        let storage = Storage::open(&StoreChoice::Backend(backend.clone())).unwrap();
        let loaded = storage.load().unwrap();
        assert_eq!(loaded.maps[0].deltas.len(), 2);
        assert_eq!(loaded.maps[0].feed_mark, 4096);
        assert_eq!(loaded.requests[0].answer.as_deref(), Some(&[1u8, 2, 255][..]));
        assert_eq!(loaded.flights[0].known.len(), 1);
        let default = Tenant::default_tenant();
        assert_eq!((loaded.next_created[&default], loaded.next_flight[&default]), (1, 1));
        let mut again = Vec::new();
        export(&*storage.snapshot().unwrap(), None, &mut again).unwrap();
        assert_eq!(lines(&again), lines(&file));
        // Into a store that holds records: refused, and --force replaces it.
        assert!(matches!(import_bytes(&file, backend.clone(), false), Err(ImportError::NotEmpty(_))));
        assert_eq!(import_bytes(&file, backend, true).unwrap(), summary);
    }

    #[test]
    fn a_schema_1_export_imports_its_maps_without_a_model_as_eq1() {
        let all = lines(&sample());
        assert!(all[0].contains(&format!(r#""schema_version":{SCHEMA_VERSION}"#)), "{}", all[0]);
        assert!(all[1].contains(r#""clearance":"offset""#), "the export states the model: {}", all[1]);
        // The same file as schema 1 wrote it: the default model of the time
        // (`eq1`) left out, any other written.
        let header =
            all[0].replace(&format!(r#""schema_version":{SCHEMA_VERSION}"#), r#""schema_version":1"#);
        let eq1 = all[1].replace(r#""clearance":"offset","#, "");
        assert_ne!(eq1, all[1]);
        let chosen = eq1
            .replace(r#""id":"m/1""#, r#""id":"m/2""#)
            .replace(r#""name":"m","#, r#""name":"m","clearance":"offset","#);
        assert!(chosen.contains(r#""clearance":"offset""#), "{chosen}");
        let mut old = vec![header, eq1, chosen];
        old.extend(all[2..].iter().cloned());
        let end = format!(r#"{{"record":"end","records":{}}}"#, old.len() - 2);
        *old.last_mut().unwrap() = end;
        let backend = Arc::new(MemoryBackend::new());
        import_bytes(&join(&old), backend.clone(), false).unwrap();
        let storage = Storage::open(&StoreChoice::Backend(backend.clone())).unwrap();
        let models: Vec<(String, Clearance)> =
            storage.load().unwrap().maps.into_iter().map(|m| (m.id, m.base.clearance)).collect();
        assert_eq!(models, [("m/1".to_string(), Clearance::Eq1), ("m/2".to_string(), Clearance::Offset)]);
        assert_eq!(backend.get(keys::SCHEMA).unwrap(), Some(SCHEMA_VERSION.to_be_bytes().to_vec()));
        // Exported again, the models are stated and the schema is this build's.
        let mut again = Vec::new();
        export(&*storage.snapshot().unwrap(), None, &mut again).unwrap();
        let again = lines(&again);
        assert!(again[0].contains(&format!(r#""schema_version":{SCHEMA_VERSION}"#)));
        assert!(again[1].contains(r#""clearance":"eq1""#), "{}", again[1]);
    }

    #[test]
    fn a_cut_or_garbled_file_is_refused_naming_the_line() {
        let file = sample();
        let all = lines(&file);
        // Cut after a whole line: no end line.
        let (line, detail) = import_err(&join(&all[..3]));
        assert_eq!(line, 4, "{detail}");
        assert!(detail.contains("without its end line"), "{detail}");
        // Cut inside a line.
        let cut = &file[..file.len() - 10];
        let (line, detail) = import_err(cut);
        assert_eq!(line as usize, all.len(), "{detail}");
        assert!(detail.contains("cut short"), "{detail}");
        // Garbage, a missing field, an unknown record, a bad id, a bad count.
        for (i, bad, want) in [
            (2, "not json".to_string(), "expected"),
            (2, all[1].replace(r#""created":0,"#, ""), "missing field `created`"),
            (2, r#"{"record":"zone","tenant":"default"}"#.to_string(), "unknown variant `zone`"),
            (2, all[1].replace(r#""id":"m/1""#, r#""id":"""#), r#"id "" is empty"#),
            (all.len(), r#"{"record":"end","records":99}"#.to_string(), "records: 99"),
        ] {
            let mut edited = all.clone();
            edited[i - 1] = bad;
            let (line, detail) = import_err(&join(&edited));
            assert_eq!(line as usize, i, "{detail}");
            assert!(detail.contains(want), "{want:?} in {detail:?}");
        }
        // A record twice, a version gap, a removal of what is not there.
        let mut twice = all.clone();
        twice.insert(2, all[1].clone());
        assert!(import_err(&join(&twice)).1.contains("already on line 2"));
        let gap = all[1].replace(r#""version":3"#, r#""version":4"#);
        assert!(import_err(&join(&[&all[..1], &[gap], &all[2..]].concat())).1.contains("where 3 was due"));
        let phantom = all[1].replace(r#"{"remove":0}"#, r#"{"remove":7}"#);
        assert_ne!(phantom, all[1], "the sample removes obstacle 0: {}", all[1]);
        assert!(import_err(&join(&[&all[..1], &[phantom], &all[2..]].concat())).1.contains("not in the map"));
        assert!(import_err(&[0xff, 0xfe, b'\n']).1.contains("UTF-8"));
    }

    #[test]
    fn a_wrong_format_version_or_a_newer_schema_is_refused_on_line_1() {
        let all = lines(&sample());
        for (header, want) in [
            (
                r#"{"format":"tig-export","format_version":2,"schema_version":1}"#.to_string(),
                "format_version: 2",
            ),
            (r#"{"format":"other","format_version":1,"schema_version":1}"#.to_string(), "format: \"other\""),
            (
                format!(
                    r#"{{"format":"tig-export","format_version":1,"schema_version":{}}}"#,
                    SCHEMA_VERSION + 1
                ),
                "newer than this build knows",
            ),
            (r#"{"format":"tig-export","format_version":1,"schema_version":0}"#.to_string(), "start at 1"),
        ] {
            let (line, detail) = import_err(&join(&[&[header][..], &all[1..]].concat()));
            assert_eq!(line, 1);
            assert!(detail.contains(want), "{want:?} in {detail:?}");
        }
    }

    #[test]
    fn chunks_are_full_but_the_last_and_add_up_to_the_export() {
        let file = sample();
        let mut chunks = Vec::new();
        let mut w = Chunks::new(7, |c: Vec<u8>| {
            chunks.push(c);
            Ok(())
        });
        w.write_all(&file).unwrap();
        w.flush().unwrap();
        drop(w);
        assert!(chunks[..chunks.len() - 1].iter().all(|c| c.len() == 7));
        assert_eq!(chunks.concat(), file);
        // A failing send fails the write, which is what stops a backup.
        let mut w = Chunks::new(7, |_| Err(std::io::Error::other("gone")));
        assert!(w.write_all(&file).is_err());
    }

    #[test]
    fn a_store_with_a_record_this_build_cannot_export_fails_the_export() {
        let backend = Arc::new(MemoryBackend::new());
        let storage = Storage::open(&StoreChoice::Backend(backend.clone())).unwrap();
        let mut txn = Txn::default();
        txn.puts.push((keys::key("default", Kind::Head, "orphan"), 1u64.to_be_bytes().to_vec()));
        backend.commit(&txn).unwrap();
        let e = export(&*storage.snapshot().unwrap(), None, &mut Vec::new()).unwrap_err();
        assert!(e.to_string().contains("cannot export"), "{e}");
    }
}
