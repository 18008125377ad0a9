//! The embedded durable backend: one redb file, `DIR/tig.redb`.
//!
//! redb (pure Rust, copy-on-write B-trees) commits a write transaction with
//! an fsync before `commit` returns (`Durability::Immediate`, its default),
//! and after a crash opens at the last committed transaction: a commit is
//! all there or not at all. It locks the file, so a second server (or `tig
//! export`) on the same directory is refused with a message saying so. Every
//! use of redb's API is in this file: its major versions change that API.
//!
//! # Group commit
//!
//! redb has one writer at a time and an fsync costs about a millisecond, so
//! one write transaction per request caps the writes at one per fsync
//! whatever the number of writers. Instead, [`Backend::commit`] hands its
//! txn to one committer thread and waits for its own result; the thread
//! takes every txn queued while the previous batch was syncing and commits
//! them as one redb write transaction with one fsync (the rules of
//! [`Backend::commit_batch`]: in order, each txn's checks against the state
//! the earlier ones of the batch left; a failed check refuses that txn
//! alone; a failed write or sync fails the whole batch and nothing of it is
//! acknowledged). Under one writer a batch is one txn and nothing waits for
//! a batch to fill; under many, they share the fsync.
//!
//! # After a failed write
//!
//! A write or sync that fails (a full disk, an I/O error) leaves redb
//! refusing every later write ("Previous I/O error occurred. Please close
//! and re-open the database") until the file is opened again, and the
//! server does not reopen it in place: the batch that failed may still be on
//! disk whole (its pages written, only the sync failed), which the server's
//! memory does not have. So the store stays unwritable (health NOT_SERVING)
//! until the server restarts and loads what the disk holds; a restart after
//! the disk has room again serves every acknowledged write, and each
//! unacknowledged txn whole or not at all.

use super::{Backend, Entry, Snapshot, StorageError, Txn, Visitor};
use redb::{Database, ReadOnlyTable, ReadableDatabase, ReadableTable, TableDefinition};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};

const DATA: TableDefinition<&[u8], &[u8]> = TableDefinition::new("tig");

/// The file name inside the data directory.
pub const FILE_NAME: &str = "tig.redb";

/// Most txns in one batch, and about the most bytes of keys and values: a
/// batch is one redb transaction, held in memory until its commit.
const MAX_BATCH_TXNS: usize = 1024;
const MAX_BATCH_BYTES: usize = 64 * 1024 * 1024;

pub struct RedbBackend {
    shared: Arc<Shared>,
    /// Feeds the committer thread; taken (closing the queue) on drop.
    queue: Option<mpsc::Sender<Job>>,
    committer: Option<std::thread::JoinHandle<()>>,
}

/// What the callers and the committer thread share.
struct Shared {
    db: Database,
    path: PathBuf,
    /// Txns handed to the committer and not yet taken into a batch.
    queued: AtomicUsize,
    batches: AtomicU64,
    txns: AtomicU64,
    /// How long each batch's redb transaction took, begin to durable (the
    /// fsync is most of it), and how long each caller waited for its
    /// result (queued behind the batch in hand, then its own batch): logged
    /// when the store closes, to tell the disk's share of a write's latency.
    batch_us: Histogram,
    wait_us: Histogram,
    max_batch: AtomicUsize,
}

/// One caller's txn and where its result goes.
struct Job {
    txn: Txn,
    reply: mpsc::SyncSender<Result<(), StorageError>>,
}

/// How many batches the committer wrote, and how many txns they held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BatchStats {
    pub batches: u64,
    pub txns: u64,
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

impl RedbBackend {
    /// Opens (or creates) `dir/tig.redb`, creating `dir` if needed.
    pub fn open(dir: &Path) -> Result<RedbBackend, StorageError> {
        let path = dir.join(FILE_NAME);
        std::fs::create_dir_all(dir).map_err(|e| StorageError::from_io(dir, e))?;
        let db = Database::create(&path).map_err(|e| open_error(&path, e))?;
        RedbBackend::on(db, path)
    }

    /// The backend on an open database, with its committer thread.
    fn on(db: Database, path: PathBuf) -> Result<RedbBackend, StorageError> {
        let shared = Arc::new(Shared {
            db,
            path,
            queued: AtomicUsize::new(0),
            batches: AtomicU64::new(0),
            txns: AtomicU64::new(0),
            batch_us: Histogram::new(),
            wait_us: Histogram::new(),
            max_batch: AtomicUsize::new(0),
        });
        let (queue, jobs) = mpsc::channel();
        let worker = shared.clone();
        let committer = std::thread::Builder::new()
            .name("tig-store-commit".into())
            .spawn(move || worker.run_committer(jobs))
            .map_err(|e| StorageError::from_io(&shared.path, e))?;
        let backend = RedbBackend { shared, queue: Some(queue), committer: Some(committer) };
        // Makes the table, so that reads of a new file find it.
        backend.commit(&Txn::default())?;
        Ok(backend)
    }

    /// Batches committed so far (see the module docs).
    pub fn batch_stats(&self) -> BatchStats {
        BatchStats {
            batches: self.shared.batches.load(Ordering::Relaxed),
            txns: self.shared.txns.load(Ordering::Relaxed),
        }
    }
}

fn open_error(path: &Path, e: redb::DatabaseError) -> StorageError {
    let file = path.display().to_string();
    match e {
        redb::DatabaseError::DatabaseAlreadyOpen => StorageError::Locked(file),
        // redb reports a file that is not its format as invalid data.
        redb::DatabaseError::Storage(redb::StorageError::Io(e))
            if e.kind() == std::io::ErrorKind::InvalidData =>
        {
            StorageError::Corrupt { file, detail: e.to_string() }
        }
        redb::DatabaseError::Storage(redb::StorageError::Io(e)) => StorageError::from_io(path, e),
        other => StorageError::Corrupt { file, detail: other.to_string() },
    }
}

impl Drop for RedbBackend {
    fn drop(&mut self) {
        // Closing the queue ends the thread after the batch in hand; joining
        // it releases the database (and the file's lock) before drop returns.
        drop(self.queue.take());
        if let Some(t) = self.committer.take() {
            let _ = t.join();
        }
        let BatchStats { batches, txns } = self.batch_stats();
        let s = &self.shared;
        // How much the group commit shared (txns per fsync over the run),
        // and where a write's time in the store went.
        tracing::info!(
            file = %s.path.display(),
            batches,
            txns,
            max_batch = s.max_batch.load(Ordering::Relaxed),
            batch_p50_us = s.batch_us.quantile(0.5),
            batch_p99_us = s.batch_us.quantile(0.99),
            wait_p50_us = s.wait_us.quantile(0.5),
            wait_p99_us = s.wait_us.quantile(0.99),
            "store closed"
        );
    }
}

impl Shared {
    fn run_committer(&self, jobs: mpsc::Receiver<Job>) {
        while let Ok(first) = jobs.recv() {
            let mut bytes = txn_bytes(&first.txn);
            let mut batch = vec![first];
            while batch.len() < MAX_BATCH_TXNS && bytes < MAX_BATCH_BYTES {
                let Ok(job) = jobs.try_recv() else { break };
                bytes += txn_bytes(&job.txn);
                batch.push(job);
            }
            self.queued.fetch_sub(batch.len(), Ordering::Relaxed);
            self.max_batch.fetch_max(batch.len(), Ordering::Relaxed);
            let txns: Vec<&Txn> = batch.iter().map(|j| &j.txn).collect();
            let t = std::time::Instant::now();
            let results = self.commit_batch(&txns);
            self.batch_us.record(t.elapsed());
            self.batches.fetch_add(1, Ordering::Relaxed);
            self.txns.fetch_add(batch.len() as u64, Ordering::Relaxed);
            for (job, result) in batch.into_iter().zip(results) {
                // A caller that is gone has nobody to tell.
                let _ = job.reply.send(result);
            }
        }
    }

    /// One redb write transaction for all of `txns` (the rules of
    /// [`Backend::commit_batch`]).
    fn commit_batch(&self, txns: &[&Txn]) -> Vec<Result<(), StorageError>> {
        let mut results = Vec::with_capacity(txns.len());
        let mut written = || {
            let w = self.db.begin_write().map_err(|e| self.fail(e))?;
            {
                let mut table = w.open_table(DATA).map_err(|e| self.fail(e))?;
                for txn in txns {
                    results.push(self.apply(&mut table, txn)?);
                }
            }
            w.commit().map_err(|e| self.fail(e))
        };
        match written() {
            Ok(()) => results,
            // Dropping the unfinished transaction aborted it: nothing of
            // the batch is on disk, and every caller hears so.
            Err(e) => vec![Err(e); txns.len()],
        }
    }

    /// Applies `txn` to `table` if its checks hold. The inner result is the
    /// txn's own (a conflict), the outer a failure of the whole write.
    fn apply(
        &self,
        table: &mut redb::Table<'_, &'static [u8], &'static [u8]>,
        txn: &Txn,
    ) -> Result<Result<(), StorageError>, StorageError> {
        for check in &txn.checks {
            let found = table.get(check.key()).map_err(|e| self.fail(e))?;
            if !check.holds(found.as_ref().map(|v| v.value())) {
                return Ok(Err(StorageError::Conflict(super::keys::show(check.key()))));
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
        Ok(Ok(()))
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
        let stopped =
            || StorageError::Unavailable(format!("{}: the committer stopped", self.shared.path.display()));
        let queue = self.queue.as_ref().ok_or_else(stopped)?;
        let (reply, result) = mpsc::sync_channel(1);
        // A copy: the caller keeps its txn, the committer needs one it owns.
        let job = Job { txn: txn.clone(), reply };
        let t = std::time::Instant::now();
        self.shared.queued.fetch_add(1, Ordering::Relaxed);
        if queue.send(job).is_err() {
            self.shared.queued.fetch_sub(1, Ordering::Relaxed);
            return Err(stopped());
        }
        let r = result.recv().unwrap_or_else(|_| Err(stopped()));
        self.shared.wait_us.record(t.elapsed());
        r
    }

    fn commit_batch(&self, txns: &[&Txn]) -> Vec<Result<(), StorageError>> {
        self.shared.commit_batch(txns)
    }

    fn scan(&self, prefix: &[u8]) -> Result<Vec<Entry>, StorageError> {
        let s = &self.shared;
        let r = s.db.begin_read().map_err(|e| s.fail(e))?;
        let table = r.open_table(DATA).map_err(|e| s.fail(e))?;
        let mut out = Vec::new();
        for entry in table.range(prefix..).map_err(|e| s.fail(e))? {
            let (k, v) = entry.map_err(|e| s.fail(e))?;
            if !k.value().starts_with(prefix) {
                break;
            }
            out.push((k.value().to_vec(), v.value().to_vec()));
        }
        Ok(out)
    }

    fn get(&self, key: &[u8]) -> Result<Option<Vec<u8>>, StorageError> {
        let s = &self.shared;
        let r = s.db.begin_read().map_err(|e| s.fail(e))?;
        let table = r.open_table(DATA).map_err(|e| s.fail(e))?;
        let found = table.get(key).map_err(|e| s.fail(e))?;
        Ok(found.map(|v| v.value().to_vec()))
    }

    fn snapshot(&self) -> Result<Box<dyn Snapshot>, StorageError> {
        let s = &self.shared;
        let r = s.db.begin_read().map_err(|e| s.fail(e))?;
        let table = r.open_table(DATA).map_err(|e| s.fail(e))?;
        Ok(Box::new(RedbSnapshot { table, path: s.path.clone() }))
    }

    fn describe(&self) -> String {
        let path = &self.shared.path;
        let size = std::fs::metadata(path).map_or(0, |m| m.len());
        format!("redb file {} ({:.1} MiB)", path.display(), size as f64 / (1024.0 * 1024.0))
    }
}

/// A histogram of durations in microseconds: exact below 32 µs, then 32
/// buckets per doubling (each about 3% wide), up to `u64::MAX` µs. Lock
/// free, so callers record beside each other.
struct Histogram {
    counts: Box<[AtomicU64]>,
}

/// Sub-buckets per doubling, as a power of two.
const SUB_BITS: u32 = 5;
const SUB: u64 = 1 << SUB_BITS;

impl Histogram {
    fn new() -> Histogram {
        let n = SUB as usize * (65 - SUB_BITS as usize);
        Histogram { counts: (0..n).map(|_| AtomicU64::new(0)).collect() }
    }

    fn bucket(us: u64) -> usize {
        if us < SUB {
            return us as usize;
        }
        let octave = 63 - us.leading_zeros(); // at least SUB_BITS
        let sub = (us >> (octave - SUB_BITS)) - SUB;
        (SUB + u64::from(octave - SUB_BITS) * SUB + sub) as usize
    }

    /// The smallest duration in bucket `i`.
    fn lower(i: usize) -> u64 {
        let i = i as u64;
        if i < SUB {
            return i;
        }
        let (octave, sub) = ((i - SUB) / SUB, (i - SUB) % SUB);
        (SUB + sub) << octave
    }

    fn record(&self, d: std::time::Duration) {
        let us = u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        self.counts[Histogram::bucket(us)].fetch_add(1, Ordering::Relaxed);
    }

    /// The `q` quantile in microseconds, to about 3% (the lower edge of its
    /// bucket); 0 when nothing was recorded.
    fn quantile(&self, q: f64) -> u64 {
        let counts: Vec<u64> = self.counts.iter().map(|c| c.load(Ordering::Relaxed)).collect();
        let n: u64 = counts.iter().sum();
        let rank = ((q * n as f64).ceil() as u64).clamp(1, n.max(1));
        let mut seen = 0;
        for (i, c) in counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return Histogram::lower(i);
            }
        }
        0
    }
}

fn txn_bytes(txn: &Txn) -> usize {
    txn.puts.iter().map(|(k, v)| k.len() + v.len()).sum::<usize>()
        + txn.deletes.iter().map(Vec::len).sum::<usize>()
}

#[cfg(test)]
mod tests {
    use super::*;
    use redb::backends::InMemoryBackend;
    use redb::{BackendError, StorageBackend};
    use std::sync::atomic::AtomicBool;
    use std::sync::{Condvar, Mutex};

    /// redb's in-memory storage (shared, so a database can be opened on it
    /// again, as after a restart) whose sync can be made to fail or to wait.
    #[derive(Debug, Default)]
    struct Disk {
        bytes: Arc<InMemoryBackend>,
        fail_sync: Arc<AtomicBool>,
        /// While true, a sync waits (and says so in `.1`).
        hold: Arc<(Mutex<(bool, usize)>, Condvar)>,
    }

    impl Disk {
        fn again(&self) -> Disk {
            Disk { bytes: self.bytes.clone(), fail_sync: self.fail_sync.clone(), hold: self.hold.clone() }
        }

        fn open(&self) -> RedbBackend {
            let db = Database::builder().create_with_backend(self.again()).unwrap();
            RedbBackend::on(db, PathBuf::from("test.redb")).unwrap()
        }

        fn set_hold(&self, on: bool) {
            self.hold.0.lock().unwrap().0 = on;
            self.hold.1.notify_all();
        }

        fn syncs_waiting(&self) -> usize {
            self.hold.0.lock().unwrap().1
        }
    }

    impl StorageBackend for Disk {
        fn len(&self) -> Result<u64, BackendError> {
            self.bytes.len()
        }
        fn read(&self, offset: u64, out: &mut [u8]) -> Result<(), BackendError> {
            self.bytes.read(offset, out)
        }
        fn set_len(&self, len: u64) -> Result<(), BackendError> {
            self.bytes.set_len(len)
        }
        fn write(&self, offset: u64, data: &[u8]) -> Result<(), BackendError> {
            self.bytes.write(offset, data)
        }
        fn sync_data(&self) -> Result<(), BackendError> {
            let (lock, cvar) = &*self.hold;
            let mut hold = lock.lock().unwrap();
            if hold.0 {
                hold.1 += 1;
                cvar.notify_all();
                hold = cvar.wait_while(hold, |h| h.0).unwrap();
                hold.1 -= 1;
            }
            drop(hold);
            if self.fail_sync.load(Ordering::SeqCst) {
                return Err(BackendError::Io(std::io::Error::other("injected fsync failure")));
            }
            self.bytes.sync_data()
        }
    }

    fn put(key: &str, value: &str) -> Txn {
        Txn { puts: vec![(key.into(), value.into())], ..Txn::default() }
    }

    #[test]
    fn the_histogram_is_exact_below_32_us_and_within_3_percent_above() {
        let h = Histogram::new();
        assert_eq!(h.quantile(0.99), 0, "empty");
        for us in [0, 1, 31, 32, 33, 1000, 123_456, u64::MAX] {
            let lower = Histogram::lower(Histogram::bucket(us));
            assert!(lower <= us && us - lower <= us / 32, "{us} -> {lower}");
        }
        for us in 1..=1000 {
            h.record(std::time::Duration::from_micros(us));
        }
        assert_eq!(h.quantile(0.0), 1);
        let (p50, p99) = (h.quantile(0.5), h.quantile(0.99));
        assert!((485..=500).contains(&p50), "{p50}");
        assert!((960..=990).contains(&p99), "{p99}");
    }

    #[test]
    fn a_batch_follows_the_txn_rules() {
        super::super::tests::assert_batch_rules(&Disk::default().open());
    }

    #[test]
    fn a_failed_sync_fails_the_whole_batch_and_keeps_what_was_acknowledged() {
        let disk = Disk::default();
        let backend = disk.open();
        backend.commit(&put("kept", "1")).unwrap();
        disk.fail_sync.store(true, Ordering::SeqCst);
        let (a, b) = (put("a", "1"), put("b", "1"));
        let results = backend.commit_batch(&[&a, &b]);
        assert_eq!(results.len(), 2);
        for r in &results {
            assert!(matches!(r, Err(StorageError::Unavailable(m)) if m.contains("injected")), "{r:?}");
        }
        disk.fail_sync.store(false, Ordering::SeqCst);
        // The batch is not visible, and redb takes no write after a failed
        // one until the file is opened again (see the module docs).
        assert_eq!(backend.get(b"a").unwrap(), None);
        let refused = backend.commit(&put("next", "1"));
        assert!(
            matches!(&refused, Err(StorageError::Unavailable(m)) if m.contains("re-open")),
            "{refused:?}"
        );
        drop(backend);
        // After a restart on the same bytes: the acknowledged write, and the
        // failed batch whole or not at all (here its pages had been written
        // before the sync failed, so it is whole: unacknowledged, not lost).
        let backend = disk.open();
        assert_eq!(backend.get(b"kept").unwrap(), Some(b"1".to_vec()));
        assert_eq!(backend.get(b"next").unwrap(), None);
        let (a, b) = (backend.get(b"a").unwrap(), backend.get(b"b").unwrap());
        assert_eq!(a.is_some(), b.is_some(), "never half a batch");
        backend.commit(&put("after", "1")).unwrap();
    }

    #[test]
    fn writers_queued_behind_a_sync_share_the_next_batch() {
        let disk = Disk::default();
        let backend = Arc::new(disk.open());
        let before = backend.batch_stats();
        disk.set_hold(true);
        let first = {
            let b = backend.clone();
            std::thread::spawn(move || b.commit(&put("first", "1")))
        };
        while disk.syncs_waiting() == 0 {
            std::thread::yield_now();
        }
        // Eight writers race for one key while the first batch syncs: all
        // queue, go in one batch, and exactly one wins.
        let racers: Vec<_> = (0..8)
            .map(|i| {
                let b = backend.clone();
                std::thread::spawn(move || {
                    let mut txn = put("x", &i.to_string());
                    txn.checks.push(super::super::Check::Absent(b"x".to_vec()));
                    txn.puts.push((format!("mine/{i}").into(), b"1".to_vec()));
                    b.commit(&txn)
                })
            })
            .collect();
        while backend.shared.queued.load(Ordering::Relaxed) < 8 {
            std::thread::yield_now();
        }
        disk.set_hold(false);
        first.join().unwrap().unwrap();
        let results: Vec<_> = racers.into_iter().map(|t| t.join().unwrap()).collect();
        let winners: Vec<usize> = (0..8).filter(|&i| results[i].is_ok()).collect();
        assert_eq!(winners.len(), 1, "{results:?}");
        assert!(results.iter().filter(|r| r.is_err()).all(|r| matches!(r, Err(StorageError::Conflict(_)))));
        let w = winners[0];
        assert_eq!(backend.get(b"x").unwrap(), Some(w.to_string().into_bytes()));
        for i in 0..8 {
            let mine = backend.get(format!("mine/{i}").as_bytes()).unwrap();
            assert_eq!(mine.is_some(), i == w, "a refused txn leaves nothing");
        }
        let after = backend.batch_stats();
        assert_eq!((after.batches - before.batches, after.txns - before.txns), (2, 9));
    }
}
