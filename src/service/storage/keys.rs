//! Key layout of the store: `(tenant, kind, id)` and, for records in an
//! ordered sequence (a map's versions), `(tenant, kind, id, n)`.
//!
//! Parts are joined by a 0 byte. Tenants and ids obey the one id rule
//! (`tig_core::map::validate_id`: 1 to 128 bytes of UTF-8 without control
//! characters), so no part ever contains a 0 byte and any allowed id is a
//! safe key: the prefix of `(tenant, kind, "a", n)` matches no key of the id
//! "ab", and an id with a `/` is just bytes. A sequence number is
//! 8 big-endian bytes, so keys sort by number within one id. The schema key
//! starts with a 0 byte, which no tenant does.

/// The schema version record.
pub const SCHEMA: &[u8] = b"\0schema";

/// Kinds of record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A map: its creation number and its oldest retained version in full.
    Map,
    /// A map's latest version number: the compare-and-set key of updates.
    Head,
    /// One version's obstacle changes, `(tenant, delta, map id, version)`.
    Delta,
    /// A flight: what it needs to fly on after a restart.
    Flight,
    /// The obstacles a flight knows (written only when they change).
    Known,
    /// A write's `request_id`: the fingerprint and, once given, the answer.
    Request,
    /// Counters (`next_created`, `next_flight`).
    Meta,
    /// How far a map's event sequence has been given out (a reservation:
    /// every number issued is at most it), so a restart continues above.
    Feed,
}

impl Kind {
    fn tag(self) -> &'static [u8] {
        match self {
            Kind::Map => b"map",
            Kind::Head => b"head",
            Kind::Delta => b"delta",
            Kind::Flight => b"flight",
            Kind::Known => b"known",
            Kind::Request => b"request",
            Kind::Meta => b"meta",
            Kind::Feed => b"feed",
        }
    }
}

/// `(tenant, kind, id)`.
pub fn key(tenant: &str, kind: Kind, id: &str) -> Vec<u8> {
    let mut k = prefix(tenant, kind);
    k.extend_from_slice(id.as_bytes());
    k
}

/// `(tenant, kind, id, n)`.
pub fn seq_key(tenant: &str, kind: Kind, id: &str, n: u64) -> Vec<u8> {
    let mut k = seq_prefix(tenant, kind, id);
    k.extend_from_slice(&n.to_be_bytes());
    k
}

/// Every key of `kind` in `tenant` starts with this.
pub fn prefix(tenant: &str, kind: Kind) -> Vec<u8> {
    let mut k = Vec::with_capacity(tenant.len() + 16);
    k.extend_from_slice(tenant.as_bytes());
    k.push(0);
    k.extend_from_slice(kind.tag());
    k.push(0);
    k
}

/// Every `(tenant, kind, id, n)` starts with this.
pub fn seq_prefix(tenant: &str, kind: Kind, id: &str) -> Vec<u8> {
    let mut k = key(tenant, kind, id);
    k.push(0);
    k
}

/// Whether `key` is a `(tenant, kind, ..)` key of `kind`, of any tenant.
pub fn is_kind(key: &[u8], kind: Kind) -> bool {
    match key.iter().position(|&b| b == 0) {
        Some(end) if end > 0 => {
            key[end + 1..].strip_prefix(kind.tag()).is_some_and(|rest| rest.first() == Some(&0))
        }
        _ => false,
    }
}

/// The id of a key made by [`key`] with this `prefix`.
pub fn id_of(prefix: &[u8], key: &[u8]) -> Option<String> {
    let rest = key.strip_prefix(prefix)?;
    String::from_utf8(rest.to_vec()).ok()
}

/// The number of a key made by [`seq_key`] with this `seq_prefix`.
pub fn seq_of(seq_prefix: &[u8], key: &[u8]) -> Option<u64> {
    let rest: [u8; 8] = key.strip_prefix(seq_prefix)?.try_into().ok()?;
    Some(u64::from_be_bytes(rest))
}

/// A key as text for messages (0 bytes shown as `/`).
pub fn show(key: &[u8]) -> String {
    String::from_utf8_lossy(key).replace('\0', "/")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn any_allowed_id_is_a_safe_key_and_sequences_sort_by_number() {
        let ids = ["a", "ab", "a/b", "é", "x y", &"z".repeat(128)];
        for id in ids {
            tig_core::map::validate_id("id", id).unwrap();
            let p = prefix("default", Kind::Map);
            assert_eq!(id_of(&p, &key("default", Kind::Map, id)).as_deref(), Some(id));
            for other in ids.iter().filter(|o| **o != id) {
                let k = seq_key("default", Kind::Delta, other, 1);
                assert!(!k.starts_with(&seq_prefix("default", Kind::Delta, id)), "{id} vs {other}");
            }
        }
        let p = seq_prefix("default", Kind::Delta, "m");
        let (k2, k10) = (seq_key("default", Kind::Delta, "m", 2), seq_key("default", Kind::Delta, "m", 10));
        assert!(k2 < k10);
        assert_eq!(seq_of(&p, &k10), Some(10));
        assert!(!key("default", Kind::Map, "m").starts_with(SCHEMA));
        // A tenant or id spelled like a kind does not fool `is_kind`.
        assert!(is_kind(&key("map", Kind::Map, "head"), Kind::Map));
        assert!(!is_kind(&key("map", Kind::Head, "map"), Kind::Map));
        assert!(!is_kind(&seq_key("a", Kind::Delta, "m", 1), Kind::Map));
        assert!(!is_kind(SCHEMA, Kind::Map));
    }
}
