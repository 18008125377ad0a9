//! Fair admission of PlanPath computations across tenants: a fixed number
//! of slots (`--plan-workers`), a cap on the slots one tenant holds at once
//! (`--quota-plan-slots`), and one queue per tenant, served round robin.
//!
//! A single FIFO (the semaphore this replaces) lets a tenant that floods
//! fill the queue, so every other tenant's plan waits behind its backlog. A
//! round robin alone bounds that wait to about one slot's release, but a
//! plan admitted beside a flood still shares the cores with every slot the
//! flood holds. The cap keeps part of the slots free of any one tenant (by
//! default half, which with two slots per core still keeps every core
//! busy), so another tenant's plan starts at once and runs beside fewer
//! competing threads.
//!
//! Cancellation: a waiting request whose future is dropped (its client went
//! away, its deadline passed) leaves its queue in the drop; a slot granted
//! to a waiter that is dropped before it saw the grant is given back. Both
//! under the one lock, so a slot is never lost nor given twice.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};
use tokio::sync::oneshot;

/// The slots and queues; every field changes under the one mutex, held for
/// a few queue operations and never across an `.await`.
#[derive(Debug, Default)]
struct State {
    free: usize,
    tenants: HashMap<String, Tenant>,
    /// Tenants with a waiting request, in the order they are next served.
    ring: VecDeque<String>,
    next_id: u64,
}

#[derive(Debug, Default)]
struct Tenant {
    running: usize,
    /// The cap the tenant's latest request came with.
    cap: usize,
    waiting: VecDeque<(u64, oneshot::Sender<()>)>,
}

impl State {
    /// Grants free slots to waiters, one per tenant in turn, skipping
    /// tenants at their cap.
    fn dispatch(&mut self) {
        let mut skipped = 0;
        while self.free > 0 && skipped < self.ring.len() {
            let Some(name) = self.ring.pop_front() else { break };
            let Some(t) = self.tenants.get_mut(&name) else { continue };
            if t.running >= t.cap {
                self.ring.push_back(name);
                skipped += 1;
                continue;
            }
            let Some((_, tx)) = t.waiting.pop_front() else { continue };
            t.running += 1;
            self.free -= 1;
            // A receiver already gone is a waiter being dropped: its drop
            // finds itself out of the queue and gives the slot back.
            let _ = tx.send(());
            if !t.waiting.is_empty() {
                self.ring.push_back(name);
            }
            skipped = 0;
        }
    }

    /// Gives a slot of `tenant` back and passes it on.
    fn release(&mut self, tenant: &str) {
        if let Some(t) = self.tenants.get_mut(tenant) {
            t.running -= 1;
            if t.running == 0 && t.waiting.is_empty() {
                self.tenants.remove(tenant);
            }
        }
        self.free += 1;
        self.dispatch();
    }
}

/// The planning slots of one server.
#[derive(Debug, Clone)]
pub struct FairSlots {
    state: Arc<Mutex<State>>,
}

/// The slots were dropped while a request waited (the server is gone).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Closed;

/// A request's place: a slot now, or a place in its tenant's queue.
#[derive(Debug)]
pub enum Admission {
    Now(Slot),
    Queued(Waiter),
}

impl FairSlots {
    pub fn new(slots: usize) -> FairSlots {
        FairSlots { state: Arc::new(Mutex::new(State { free: slots.max(1), ..State::default() })) }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A slot for `tenant`, which may hold `cap` at once: at once when one
    /// is free, the tenant is under its cap and has nobody waiting ahead;
    /// else after its turn.
    pub async fn acquire(&self, tenant: &str, cap: usize) -> Result<Slot, Closed> {
        match self.enter(tenant, cap) {
            Admission::Now(slot) => Ok(slot),
            Admission::Queued(waiter) => waiter.granted().await,
        }
    }

    /// [`FairSlots::acquire`] without the wait.
    pub fn enter(&self, tenant: &str, cap: usize) -> Admission {
        let mut st = self.lock();
        let st = &mut *st;
        let t = st.tenants.entry(tenant.to_string()).or_default();
        t.cap = cap.max(1);
        if st.free > 0 && t.running < t.cap && t.waiting.is_empty() {
            t.running += 1;
            st.free -= 1;
            return Admission::Now(Slot { state: self.state.clone(), tenant: tenant.into() });
        }
        let id = st.next_id;
        st.next_id += 1;
        let (tx, rx) = oneshot::channel();
        t.waiting.push_back((id, tx));
        if t.waiting.len() == 1 {
            st.ring.push_back(tenant.into());
        }
        Admission::Queued(Waiter { state: self.state.clone(), tenant: tenant.into(), id, rx, done: false })
    }

    /// Slots free now.
    pub fn free(&self) -> usize {
        self.lock().free
    }

    /// Requests waiting now, over all tenants.
    pub fn waiting(&self) -> usize {
        self.lock().tenants.values().map(|t| t.waiting.len()).sum()
    }
}

/// A held planning slot; dropping it passes the slot on.
#[derive(Debug)]
pub struct Slot {
    state: Arc<Mutex<State>>,
    tenant: String,
}

impl Drop for Slot {
    fn drop(&mut self) {
        self.state.lock().unwrap_or_else(|e| e.into_inner()).release(&self.tenant);
    }
}

/// A request in its tenant's queue. Dropping it leaves the queue (or gives
/// back the slot it was granted and had not taken yet).
#[derive(Debug)]
pub struct Waiter {
    state: Arc<Mutex<State>>,
    tenant: String,
    id: u64,
    rx: oneshot::Receiver<()>,
    done: bool,
}

impl Waiter {
    /// Waits for the grant.
    pub async fn granted(mut self) -> Result<Slot, Closed> {
        let got = (&mut self.rx).await;
        self.done = true;
        got.map(|()| Slot { state: self.state.clone(), tenant: self.tenant.clone() }).map_err(|_| Closed)
    }

    /// The slot, if it was granted already (for tests and polling).
    pub fn try_granted(&mut self) -> Option<Slot> {
        self.rx.try_recv().ok()?;
        self.done = true;
        Some(Slot { state: self.state.clone(), tenant: self.tenant.clone() })
    }
}

impl Drop for Waiter {
    fn drop(&mut self) {
        if self.done {
            return;
        }
        let mut st = self.state.lock().unwrap_or_else(|e| e.into_inner());
        let queued = st.tenants.get_mut(&self.tenant).and_then(|t| {
            let at = t.waiting.iter().position(|(id, _)| *id == self.id)?;
            t.waiting.remove(at);
            Some((t.waiting.is_empty(), t.running == 0))
        });
        match queued {
            Some((emptied, idle)) => {
                // A tenant is in the ring while it has someone waiting.
                if emptied {
                    st.ring.retain(|n| *n != self.tenant);
                    if idle {
                        st.tenants.remove(&self.tenant);
                    }
                }
            }
            // Granted while being dropped: the slot goes back.
            None => st.release(&self.tenant),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn now(a: Admission) -> Slot {
        match a {
            Admission::Now(s) => s,
            Admission::Queued(_) => panic!("expected a slot at once"),
        }
    }

    fn queued(a: Admission) -> Waiter {
        match a {
            Admission::Queued(w) => w,
            Admission::Now(_) => panic!("expected to wait"),
        }
    }

    #[test]
    fn a_tenant_at_its_cap_waits_while_another_starts_at_once() {
        let slots = FairSlots::new(4);
        let _a1 = now(slots.enter("a", 2));
        let _a2 = now(slots.enter("a", 2));
        let mut a3 = queued(slots.enter("a", 2));
        assert_eq!(slots.free(), 2, "a's third plan waits though slots are free");
        let b1 = now(slots.enter("b", 2));
        assert!(a3.try_granted().is_none());
        drop(b1);
        assert!(a3.try_granted().is_none(), "a free slot does not lift a's cap");
        drop(_a1);
        assert!(a3.try_granted().is_some(), "a's own release admits its next");
    }

    #[test]
    fn queues_are_served_round_robin_not_first_come() {
        let slots = FairSlots::new(2);
        let s1 = now(slots.enter("a", 2));
        let s2 = now(slots.enter("a", 2));
        // a floods first, then b queues two.
        let mut waiting: Vec<(&str, Waiter)> = Vec::new();
        for t in ["a", "a", "a", "b", "b"] {
            waiting.push((t, queued(slots.enter(t, 2))));
        }
        let mut order = Vec::new();
        let mut held = vec![s1, s2];
        while !waiting.is_empty() {
            drop(held.remove(0));
            let granted: Vec<usize> = (0..waiting.len())
                .filter(|&i| waiting[i].1.try_granted().map(|s| held.push(s)).is_some())
                .collect();
            assert_eq!(granted.len(), 1, "one release, one grant");
            order.push(waiting.remove(granted[0]).0);
        }
        assert_eq!(order, ["a", "b", "a", "b", "a"]);
    }

    #[test]
    fn a_dropped_waiter_leaves_the_queue_and_its_turn_passes_on() {
        let slots = FairSlots::new(1);
        let held = now(slots.enter("a", 1));
        let gone = queued(slots.enter("b", 1));
        let mut next = queued(slots.enter("b", 1));
        assert_eq!(slots.waiting(), 2);
        drop(gone);
        assert_eq!(slots.waiting(), 1, "the vanished client left the queue");
        drop(held);
        let _slot = next.try_granted().expect("the next waiter got the slot");
        assert_eq!(slots.free(), 0);
    }

    #[test]
    fn a_slot_granted_to_a_waiter_dropped_before_it_looked_comes_back() {
        let slots = FairSlots::new(1);
        let held = now(slots.enter("a", 1));
        let w = queued(slots.enter("b", 1));
        drop(held);
        assert_eq!(slots.free(), 0, "granted to b");
        drop(w);
        assert_eq!(slots.free(), 1, "b never took it: back in the pool");
        let _again = now(slots.enter("c", 1));
    }

    #[tokio::test]
    async fn acquire_waits_for_the_grant() {
        let slots = FairSlots::new(1);
        let held = slots.acquire("a", 1).await.unwrap();
        let s = slots.clone();
        let waiter = tokio::spawn(async move { s.acquire("b", 1).await.map(drop) });
        while slots.waiting() == 0 {
            tokio::task::yield_now().await;
        }
        drop(held);
        waiter.await.unwrap().unwrap();
        assert_eq!(slots.free(), 1);
    }
}
