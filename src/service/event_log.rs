//! A bounded, numbered log of one stream's events: what lets a watcher that
//! went away resume where it left off.
//!
//! Each appended event gets the next sequence number (1, 2, 3, ...); the
//! log keeps the last `capacity` of them. A reader asks for the events after
//! the last number it saw and gets them in order, or learns that some are
//! gone (compacted, or from before a restart whose log was not kept) and it
//! must start again from a snapshot, or that the number was never given out.
//!
//! Plain values in, plain values out: no locks, channels or proto. Its owner
//! (a map's feed in [`super::fleet`]) puts it behind its lock together with
//! the live fan-out, so that reading the log and subscribing are one step. A
//! durable store can keep the same numbers: [`EventLog::continuing`] starts a
//! log after a restart at the last number given out before it.

use std::collections::VecDeque;

/// The last `capacity` events of one stream (at least the last one),
/// numbered from 1.
#[derive(Debug, Clone)]
pub struct EventLog<E> {
    entries: VecDeque<(u64, E)>,
    /// The number of the last event appended (0: none yet).
    last: u64,
    capacity: usize,
}

/// Why the events after a number cannot be given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gap {
    /// Some of them are no longer kept: the oldest kept is `oldest` (or
    /// none is kept when `oldest` is past `last`).
    Compacted { oldest: u64, last: u64 },
    /// The number asked after was never given out: the last one is `last`.
    Ahead { last: u64 },
}

impl<E> EventLog<E> {
    /// An empty log of a new stream, keeping at most `capacity` events.
    pub fn new(capacity: usize) -> EventLog<E> {
        EventLog::continuing(capacity, 0)
    }

    /// An empty log whose next event is numbered `last + 1`: the stream's
    /// events up to `last` were given out before and are not kept (a resume
    /// from before it is [`Gap::Compacted`]).
    pub fn continuing(capacity: usize, last: u64) -> EventLog<E> {
        // At least one: `append` hands back the event it kept.
        let capacity = capacity.max(1);
        // Grown as events come, not reserved: a server holds one log per
        // map, most of them quiet (10,000 maps x 1,024 reserved entries
        // was 300 MB before any event).
        EventLog { entries: VecDeque::new(), last, capacity }
    }

    /// The number of the last event appended, 0 if none.
    pub fn last_seq(&self) -> u64 {
        self.last
    }

    /// Appends the event `make` builds from its number (so the event can
    /// carry it) and returns the event; the oldest goes once the log holds
    /// `capacity`.
    pub fn append(&mut self, make: impl FnOnce(u64) -> E) -> &E {
        self.last += 1;
        if self.entries.len() == self.capacity {
            self.entries.pop_front();
        }
        self.entries.push_back((self.last, make(self.last)));
        &self.entries.back().expect("just pushed").1
    }

    /// The events numbered after `seq`, oldest first, or why they cannot be
    /// given. `seq == last_seq()` is the empty list: nothing was missed.
    pub fn after(&self, seq: u64) -> Result<impl Iterator<Item = (u64, &E)> + '_, Gap> {
        if seq > self.last {
            return Err(Gap::Ahead { last: self.last });
        }
        // The oldest number still kept; past `last` when none is.
        let oldest = self.entries.front().map_or(self.last + 1, |(n, _)| *n);
        if seq + 1 < oldest {
            return Err(Gap::Compacted { oldest, last: self.last });
        }
        // Numbers are consecutive in the deque: the first wanted is at
        // `seq + 1 - oldest`.
        let skip = (seq + 1 - oldest) as usize;
        Ok(self.entries.iter().skip(skip).map(|(n, e)| (*n, e)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log_of(capacity: usize, n: u64) -> EventLog<String> {
        let mut log = EventLog::new(capacity);
        for _ in 0..n {
            log.append(|seq| format!("e{seq}"));
        }
        log
    }

    fn after(log: &EventLog<String>, seq: u64) -> Result<Vec<(u64, String)>, Gap> {
        log.after(seq).map(|it| it.map(|(n, e)| (n, e.clone())).collect())
    }

    #[test]
    fn events_are_numbered_from_one_and_carry_their_number() {
        let mut log = EventLog::new(4);
        assert_eq!(log.last_seq(), 0);
        assert_eq!(log.append(|seq| seq * 10), &10);
        assert_eq!(log.append(|seq| seq * 10), &20);
        assert_eq!(log.last_seq(), 2);
    }

    #[test]
    fn a_reader_gets_exactly_the_events_after_its_number_in_order() {
        let log = log_of(8, 5);
        assert_eq!(after(&log, 0).unwrap().len(), 5);
        assert_eq!(after(&log, 3).unwrap(), vec![(4, "e4".to_string()), (5, "e5".to_string())]);
        assert_eq!(after(&log, 5).unwrap(), vec![], "up to date: nothing missed");
        assert_eq!(after(&EventLog::<String>::new(8), 0).unwrap(), vec![], "a new stream");
    }

    #[test]
    fn the_bound_compacts_the_oldest_and_says_so() {
        let log = log_of(3, 10);
        assert_eq!(after(&log, 7).unwrap().iter().map(|(n, _)| *n).collect::<Vec<_>>(), vec![8, 9, 10]);
        assert_eq!(after(&log, 6), Err(Gap::Compacted { oldest: 8, last: 10 }), "7 is gone");
        assert_eq!(after(&log, 0), Err(Gap::Compacted { oldest: 8, last: 10 }));
        assert_eq!(after(&log, 10).unwrap(), vec![]);
    }

    #[test]
    fn a_number_never_given_out_is_ahead() {
        let log = log_of(3, 10);
        assert_eq!(after(&log, 11), Err(Gap::Ahead { last: 10 }));
        assert_eq!(after(&log, u64::MAX), Err(Gap::Ahead { last: 10 }));
    }

    #[test]
    fn a_log_asked_to_keep_nothing_keeps_the_last_event() {
        let log = log_of(0, 4);
        assert_eq!(after(&log, 4).unwrap(), vec![]);
        assert_eq!(after(&log, 3).unwrap(), vec![(4, "e4".to_string())]);
        assert_eq!(after(&log, 2), Err(Gap::Compacted { oldest: 4, last: 4 }));
    }

    #[test]
    fn a_log_continued_after_a_restart_numbers_on_and_cannot_answer_before_it() {
        let mut log: EventLog<String> = EventLog::continuing(8, 41);
        assert_eq!(after(&log, 41).unwrap(), vec![], "the last number before the restart");
        assert_eq!(after(&log, 40), Err(Gap::Compacted { oldest: 42, last: 41 }));
        log.append(|seq| format!("e{seq}"));
        assert_eq!(after(&log, 41).unwrap(), vec![(42, "e42".to_string())]);
        assert_eq!(after(&log, 43), Err(Gap::Ahead { last: 42 }));
    }
}
