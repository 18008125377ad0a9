//! The in-memory backend (`tig serve --store memory`): an ordered map under
//! one lock, with the same transaction rule as the durable one. Nothing
//! survives the process; tests share one between servers to restart a
//! server on the "same" store without a disk.

use super::{Backend, Entry, Snapshot, StorageError, Txn, Visitor};
use std::collections::BTreeMap;
use std::sync::Mutex;

#[derive(Default)]
pub struct MemoryBackend {
    data: Mutex<BTreeMap<Vec<u8>, Vec<u8>>>,
}

impl MemoryBackend {
    pub fn new() -> MemoryBackend {
        MemoryBackend::default()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, BTreeMap<Vec<u8>, Vec<u8>>> {
        // Every critical section applies a whole transaction or nothing.
        self.data.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Backend for MemoryBackend {
    fn commit(&self, txn: &Txn) -> Result<(), StorageError> {
        apply(&mut self.lock(), txn)
    }

    fn commit_batch(&self, txns: &[&Txn]) -> Vec<Result<(), StorageError>> {
        // One critical section: no other commit falls between two txns of
        // the batch, as in one redb write transaction.
        let mut data = self.lock();
        txns.iter().map(|txn| apply(&mut data, txn)).collect()
    }

    fn scan(&self, prefix: &[u8]) -> Result<Vec<Entry>, StorageError> {
        let data = self.lock();
        Ok(data
            .range(prefix.to_vec()..)
            .take_while(|(k, _)| k.starts_with(prefix))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect())
    }

    fn get(&self, key: &[u8]) -> Result<Option<Vec<u8>>, StorageError> {
        Ok(self.lock().get(key).cloned())
    }

    fn snapshot(&self) -> Result<Box<dyn Snapshot>, StorageError> {
        // A copy under the lock: writers wait for one clone of the map (a
        // memory store is for tests and throwaway runs, never large).
        Ok(Box::new(MemorySnapshot(self.lock().clone())))
    }

    fn describe(&self) -> String {
        "memory (nothing survives a restart)".into()
    }
}

/// A copy of a [`MemoryBackend`]'s map.
struct MemorySnapshot(BTreeMap<Vec<u8>, Vec<u8>>);

impl Snapshot for MemorySnapshot {
    fn visit(&self, from: &[u8], visit: &mut Visitor<'_>) -> Result<(), StorageError> {
        for (k, v) in self.0.range(from.to_vec()..) {
            if !visit(k, v)? {
                break;
            }
        }
        Ok(())
    }

    fn get(&self, key: &[u8]) -> Result<Option<Vec<u8>>, StorageError> {
        Ok(self.0.get(key).cloned())
    }
}

/// Checks `txn` against `data` and applies it, or changes nothing.
fn apply(data: &mut BTreeMap<Vec<u8>, Vec<u8>>, txn: &Txn) -> Result<(), StorageError> {
    for check in &txn.checks {
        if !check.holds(data.get(check.key()).map(Vec::as_slice)) {
            return Err(StorageError::Conflict(super::keys::show(check.key())));
        }
    }
    for p in &txn.delete_prefixes {
        let doomed: Vec<Vec<u8>> =
            data.range(p.clone()..).take_while(|(k, _)| k.starts_with(p)).map(|(k, _)| k.clone()).collect();
        for k in doomed {
            data.remove(&k);
        }
    }
    for k in &txn.deletes {
        data.remove(k);
    }
    for (k, v) in &txn.puts {
        data.insert(k.clone(), v.clone());
    }
    Ok(())
}
