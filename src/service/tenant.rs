//! Tenants: whose maps, versions, flights, request ids and event streams a
//! request may see.
//!
//! Every resource belongs to one tenant and is found by `(tenant, id)`: in
//! the registries in memory ([`Scoped`] keys) and in the store (its keys
//! start with the tenant, `storage::keys`). The tenant of a request comes
//! only from its verified caller (`auth::Identity`, read once per request
//! by the handlers in `api`); nothing a client sends in a message names a
//! tenant. Two tenants may therefore use the same ids, and an id of another
//! tenant is simply not there: the same NOT_FOUND as an id nobody used.
//!
//! Numbers a server hands out (the `map-N` and `flight-N` ids it picks, a
//! map's creation number, which page tokens carry) count per tenant
//! ([`Counters`]), so none of them tells a tenant how busy the others are.

use dashmap::DashMap;
use std::sync::Arc;

/// The tenant of every request under `--auth none`, and of everything
/// stored before tenants were kept apart (whose keys always started with it).
pub const DEFAULT_TENANT: &str = "default";

/// A tenant's name, cheap to clone (it is part of every registry key).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Tenant(Arc<str>);

/// The key of one resource in a registry: its tenant and its id.
pub type Scoped = (Tenant, String);

impl Tenant {
    /// The tenant `name`, as verified by `auth` (or read back from a key
    /// the store wrote for such a tenant).
    pub fn new(name: &str) -> Tenant {
        Tenant(name.into())
    }

    /// Tenant [`DEFAULT_TENANT`].
    pub fn default_tenant() -> Tenant {
        Tenant::new(DEFAULT_TENANT)
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The registry key of this tenant's resource `id`.
    pub fn key(&self, id: &str) -> Scoped {
        (self.clone(), id.to_string())
    }
}

impl std::fmt::Display for Tenant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// One counter per tenant, each starting at `first`.
///
/// A `DashMap` entry per tenant: an increment holds only its tenant's entry
/// lock for one addition.
pub struct Counters {
    first: u64,
    next: DashMap<Tenant, u64>,
}

impl Counters {
    pub fn new(first: u64) -> Counters {
        Counters { first, next: DashMap::new() }
    }

    /// `tenant`'s next number (and counts it as taken).
    pub fn take(&self, tenant: &Tenant) -> u64 {
        let mut n = self.next.entry(tenant.clone()).or_insert(self.first);
        let taken = *n;
        *n += 1;
        taken
    }

    /// The number `tenant` would take next.
    pub fn peek(&self, tenant: &Tenant) -> u64 {
        self.next.get(tenant).map_or(self.first, |n| *n)
    }

    /// Makes `tenant`'s next number at least `n` (a counter restored from
    /// the store never goes back).
    pub fn raise(&self, tenant: &Tenant, n: u64) {
        let mut next = self.next.entry(tenant.clone()).or_insert(self.first);
        *next = (*next).max(n);
    }
}

/// How many live resources (maps, or active flights) each tenant holds:
/// the count its quota is checked against. One `DashMap` entry per tenant
/// that holds any, so an addition and its check hold one entry's lock.
#[derive(Default)]
pub struct Live(DashMap<Tenant, usize>);

impl Live {
    /// Counts one more for `tenant`; the count with it.
    pub fn add(&self, tenant: &Tenant) -> usize {
        let mut n = self.0.entry(tenant.clone()).or_insert(0);
        *n += 1;
        *n
    }

    /// Every tenant that holds any, with its count (for the metrics).
    pub fn counts(&self) -> Vec<(Tenant, usize)> {
        self.0.iter().map(|e| (e.key().clone(), *e.value())).collect()
    }

    /// Counts one fewer for `tenant`.
    pub fn remove(&self, tenant: &Tenant) {
        if let dashmap::Entry::Occupied(mut n) = self.0.entry(tenant.clone()) {
            *n.get_mut() = n.get().saturating_sub(1);
            if *n.get() == 0 {
                n.remove();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn live_counts_are_per_tenant_and_go_back_to_zero() {
        let live = Live::default();
        let (a, b) = (Tenant::new("a"), Tenant::new("b"));
        assert_eq!((live.add(&a), live.add(&a), live.add(&b)), (1, 2, 1));
        live.remove(&a);
        assert_eq!((live.add(&a), live.add(&b)), (2, 2), "each tenant's own count");
        for _ in 0..3 {
            live.remove(&a);
        }
        assert_eq!(live.add(&a), 1, "a removal below zero is not remembered");
    }

    #[test]
    fn each_tenant_counts_on_its_own() {
        let c = Counters::new(1);
        let (a, b) = (Tenant::new("a"), Tenant::new("b"));
        assert_eq!((c.take(&a), c.take(&a), c.take(&a)), (1, 2, 3));
        assert_eq!(c.take(&b), 1, "b's numbers say nothing of a's");
        c.raise(&b, 7);
        c.raise(&b, 3);
        assert_eq!((c.peek(&b), c.take(&b), c.peek(&a)), (7, 7, 4));
    }
}
