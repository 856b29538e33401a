// Patched (brake suite, PATCHES.md): writer quarantine.
//
// An application that finds a remote writer sending nothing but samples it rejects (a
// "babbling" writer: thousands of invalid samples a second) can quarantine it for a
// while. Its DATA and DATA_FRAG submessages are then acknowledged and discarded on
// arrival, before the topic cache, the reader's notification and the application's take
// and decode, which is where a flood costs a receiving participant most. Acknowledging
// keeps the writer from repeating them (a reliable writer would resend what is not
// acknowledged) and decouples it from us; its HEARTBEATs and GAPs are handled as before.
// A quarantine ends by itself after its duration, so a writer that recovers is heard
// again. DDS's `ignore_publication` is permanent and cannot be undone; this is not.

use std::{
  collections::HashMap,
  sync::{
    atomic::{AtomicBool, Ordering},
    Mutex,
  },
  time::{Duration, Instant},
};

use crate::structure::guid::GUID;

/// At most this many writers are remembered; an expired entry (else the one ending
/// soonest) makes room for a new one.
const MAX_ENTRIES: usize = 64;

#[derive(Debug, Clone, Copy)]
struct Entry {
  until: Instant,
  discarded: u64,
}

/// The writers whose samples a participant discards, shared between the application's
/// handle and the participant's event loop.
#[derive(Debug, Default)]
pub struct WriterQuarantine {
  /// True while any entry may still be in force: with no quarantine the event loop pays
  /// one atomic load per DATA.
  active: AtomicBool,
  entries: Mutex<HashMap<GUID, Entry>>,
}

impl WriterQuarantine {
  /// Discards `writer`'s samples for `duration` from `now` (replacing an earlier
  /// quarantine of it; its discarded count starts again at zero).
  pub fn quarantine(&self, writer: GUID, duration: Duration, now: Instant) {
    let until = now
      .checked_add(duration)
      .unwrap_or(now + Duration::from_secs(86_400 * 365));
    let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
    if !e.contains_key(&writer) && e.len() >= MAX_ENTRIES {
      let evict = e.iter().min_by_key(|(_, v)| v.until).map(|(k, _)| *k);
      if let Some(k) = evict {
        e.remove(&k);
      }
    }
    e.insert(
      writer,
      Entry {
        until,
        discarded: 0,
      },
    );
    self.active.store(true, Ordering::Release);
  }

  /// Ends `writer`'s quarantine now; returns the samples discarded during it.
  pub fn lift(&self, writer: GUID) -> Option<u64> {
    let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
    let r = e.remove(&writer).map(|x| x.discarded);
    if e.is_empty() {
      self.active.store(false, Ordering::Release);
    }
    r
  }

  /// The samples of `writer` discarded in its latest quarantine (also after it ended,
  /// until it is quarantined again or forgotten), and whether it is still in force.
  pub fn status(&self, writer: GUID, now: Instant) -> Option<(u64, bool)> {
    let e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
    e.get(&writer).map(|x| (x.discarded, now < x.until))
  }

  /// True if `writer` is in quarantine now (nothing counted): its HEARTBEATs then move
  /// no cache marker and wake no reader, as there is nothing of it to deliver.
  pub(crate) fn in_force(&self, writer: &GUID) -> bool {
    if !self.active.load(Ordering::Acquire) {
      return false;
    }
    let e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
    e.get(writer).is_some_and(|x| Instant::now() < x.until)
  }

  /// The event loop's check for one DATA / DATA_FRAG of `writer`: true (and counted)
  /// if it is to be discarded.
  pub(crate) fn discards(&self, writer: &GUID) -> bool {
    if !self.active.load(Ordering::Acquire) {
      return false;
    }
    let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
    let Some(x) = e.get_mut(writer) else {
      return false;
    };
    let now = Instant::now();
    if now < x.until {
      x.discarded += 1;
      return true;
    }
    // This one has ended; with none left in force the fast path returns.
    if e.values().all(|x| x.until <= now) {
      self.active.store(false, Ordering::Release);
    }
    false
  }
}

#[cfg(test)]
mod tests {
  use super::*;
  use crate::structure::guid::{EntityId, GuidPrefix};

  fn guid(i: u8) -> GUID {
    GUID::new(GuidPrefix::new(&[i; 12]), EntityId::UNKNOWN)
  }

  #[test]
  fn discards_and_counts_only_while_in_force() {
    let q = WriterQuarantine::default();
    assert!(!q.discards(&guid(1)));
    q.quarantine(guid(1), Duration::from_millis(50), Instant::now());
    assert!(q.discards(&guid(1)) && q.discards(&guid(1)));
    assert!(!q.discards(&guid(2)), "another writer is heard");
    assert_eq!(q.status(guid(1), Instant::now()), Some((2, true)));
    std::thread::sleep(Duration::from_millis(60));
    assert!(
      !q.discards(&guid(1)),
      "heard again once the quarantine ended"
    );
    assert!(!q.active.load(Ordering::Acquire));
    assert_eq!(q.status(guid(1), Instant::now()), Some((2, false)));
    q.quarantine(guid(1), Duration::from_secs(60), Instant::now());
    assert_eq!(q.lift(guid(1)), Some(0));
    assert!(!q.discards(&guid(1)));
  }

  #[test]
  fn many_writers_do_not_grow_memory() {
    let q = WriterQuarantine::default();
    for i in 0..=255u8 {
      q.quarantine(guid(i), Duration::from_secs(i.into()), Instant::now());
    }
    assert!(q.entries.lock().unwrap().len() <= MAX_ENTRIES);
    assert!(q.discards(&guid(255)), "the newest is kept");
  }
}
