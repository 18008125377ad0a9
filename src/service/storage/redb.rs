//! The embedded durable backend: one redb file, `DIR/tig.redb`.
//!
//! redb (pure Rust, copy-on-write B-trees) commits a write transaction with
//! an fsync before `commit` returns (`Durability::Immediate`, its default),
//! and after a crash opens at the last committed transaction: a commit is
//! all there or not at all. It locks the file, so a second server (or `tig
//! export`) on the same directory is refused with a message saying so. Every
//! use of redb's API is in this file: its major versions change that API.

use super::{Backend, Entry, Snapshot, StorageError, Txn, Visitor};
use redb::{Database, ReadOnlyTable, ReadableDatabase, ReadableTable, TableDefinition};
use std::path::{Path, PathBuf};

const DATA: TableDefinition<&[u8], &[u8]> = TableDefinition::new("tig");

/// The file name inside the data directory.
pub const FILE_NAME: &str = "tig.redb";

pub struct RedbBackend {
    db: Database,
    path: PathBuf,
}

/// A redb read transaction's view of the table: MVCC, so writers go on
/// committing beside it (the pages it sees are kept until it is dropped).
struct RedbSnapshot {
    table: ReadOnlyTable<&'static [u8], &'static [u8]>,
    path: PathBuf,
}

impl RedbSnapshot {
    fn fail(&self, e: impl Into<redb::Error>) -> StorageError {
        fail(&self.path, e)
    }
}

impl RedbBackend {
    /// Opens (or creates) `dir/tig.redb`, creating `dir` if needed.
    pub fn open(dir: &Path) -> Result<RedbBackend, StorageError> {
        let path = dir.join(FILE_NAME);
        let io = |e: std::io::Error| StorageError::from_io(&path, e);
        std::fs::create_dir_all(dir).map_err(|e| StorageError::from_io(dir, e))?;
        let db = Database::create(&path).map_err(|e| match e {
            redb::DatabaseError::DatabaseAlreadyOpen => StorageError::Locked(path.display().to_string()),
            // redb reports a file that is not its format as invalid data.
            redb::DatabaseError::Storage(redb::StorageError::Io(e))
                if e.kind() == std::io::ErrorKind::InvalidData =>
            {
                StorageError::Corrupt { file: path.display().to_string(), detail: e.to_string() }
            }
            redb::DatabaseError::Storage(redb::StorageError::Io(e)) => io(e),
            other => StorageError::Corrupt { file: path.display().to_string(), detail: other.to_string() },
        })?;
        let backend = RedbBackend { db, path };
        // Makes the table, so that reads of a new file find it.
        backend.commit(&Txn::default())?;
        Ok(backend)
    }

    fn fail(&self, e: impl Into<redb::Error>) -> StorageError {
        fail(&self.path, e)
    }
}

fn fail(path: &Path, e: impl Into<redb::Error>) -> StorageError {
    match e.into() {
        redb::Error::Io(e) => StorageError::from_io(path, e),
        redb::Error::Corrupted(detail) => StorageError::Corrupt { file: path.display().to_string(), detail },
        other => StorageError::Unavailable(format!("{}: {other}", path.display())),
    }
}

impl Backend for RedbBackend {
    fn commit(&self, txn: &Txn) -> Result<(), StorageError> {
        let w = self.db.begin_write().map_err(|e| self.fail(e))?;
        {
            let mut table = w.open_table(DATA).map_err(|e| self.fail(e))?;
            for check in &txn.checks {
                let found = table.get(check.key()).map_err(|e| self.fail(e))?;
                if !check.holds(found.as_ref().map(|v| v.value())) {
                    return Err(StorageError::Conflict(super::keys::show(check.key())));
                }
            }
            for p in &txn.delete_prefixes {
                let mut doomed = Vec::new();
                for entry in table.range(p.as_slice()..).map_err(|e| self.fail(e))? {
                    let (k, _) = entry.map_err(|e| self.fail(e))?;
                    if !k.value().starts_with(p) {
                        break;
                    }
                    doomed.push(k.value().to_vec());
                }
                for k in doomed {
                    table.remove(k.as_slice()).map_err(|e| self.fail(e))?;
                }
            }
            for k in &txn.deletes {
                table.remove(k.as_slice()).map_err(|e| self.fail(e))?;
            }
            for (k, v) in &txn.puts {
                table.insert(k.as_slice(), v.as_slice()).map_err(|e| self.fail(e))?;
            }
        }
        w.commit().map_err(|e| self.fail(e))
    }

    fn scan(&self, prefix: &[u8]) -> Result<Vec<Entry>, StorageError> {
        let r = self.db.begin_read().map_err(|e| self.fail(e))?;
        let table = r.open_table(DATA).map_err(|e| self.fail(e))?;
        let mut out = Vec::new();
        for entry in table.range(prefix..).map_err(|e| self.fail(e))? {
            let (k, v) = entry.map_err(|e| self.fail(e))?;
            if !k.value().starts_with(prefix) {
                break;
            }
            out.push((k.value().to_vec(), v.value().to_vec()));
        }
        Ok(out)
    }

    fn get(&self, key: &[u8]) -> Result<Option<Vec<u8>>, StorageError> {
        let r = self.db.begin_read().map_err(|e| self.fail(e))?;
        let table = r.open_table(DATA).map_err(|e| self.fail(e))?;
        let found = table.get(key).map_err(|e| self.fail(e))?;
        Ok(found.map(|v| v.value().to_vec()))
    }

    fn snapshot(&self) -> Result<Box<dyn Snapshot>, StorageError> {
        let r = self.db.begin_read().map_err(|e| self.fail(e))?;
        let table = r.open_table(DATA).map_err(|e| self.fail(e))?;
        Ok(Box::new(RedbSnapshot { table, path: self.path.clone() }))
    }

    fn describe(&self) -> String {
        let size = std::fs::metadata(&self.path).map_or(0, |m| m.len());
        format!("redb file {} ({:.1} MiB)", self.path.display(), size as f64 / (1024.0 * 1024.0))
    }
}

impl Snapshot for RedbSnapshot {
    fn visit(&self, from: &[u8], visit: &mut Visitor<'_>) -> Result<(), StorageError> {
        for entry in self.table.range(from..).map_err(|e| self.fail(e))? {
            let (k, v) = entry.map_err(|e| self.fail(e))?;
            if !visit(k.value(), v.value())? {
                break;
            }
        }
        Ok(())
    }

    fn get(&self, key: &[u8]) -> Result<Option<Vec<u8>>, StorageError> {
        let found = self.table.get(key).map_err(|e| self.fail(e))?;
        Ok(found.map(|v| v.value().to_vec()))
    }
}
