//! The hand-off from the RT loop to the writer thread.
//!
//! [`LogSink`] is the only thing the loop knows about logging. [`ChannelSink`] implements it
//! with `try_send` on a crossbeam `bounded` channel (the array flavour, allocated once when the
//! writer is spawned): `push` never blocks and never allocates. When the queue is full the
//! record is dropped and counted in a shared counter ([`ChannelSink::drops`]); the next record
//! that gets through carries the number dropped before it ([`Envelope::dropped_before`]), so
//! the writer logs the loss as a `/log` warning and the file says where the gap is.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use crossbeam_channel::{Sender, TrySendError};

use crate::records::Record;

/// A record that could not be handed off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum Dropped {
    /// The queue was full (the writer is behind); the record was counted as dropped.
    #[error("log queue full: record dropped")]
    QueueFull,
    /// The writer thread has gone (finished or failed); the record was counted as dropped.
    #[error("log writer gone: record dropped")]
    WriterGone,
}

/// Where the loop sends its records.
///
/// # Contract
///
/// `push` returns at once: it never blocks, sleeps or allocates, whatever the consumer does.
/// A record it cannot take is lost, and the loss is accounted for by the implementation.
pub trait LogSink {
    /// Hands `r` off, or drops it.
    fn push(&mut self, r: &Record) -> Result<(), Dropped>;
}

/// A record in the queue with the number of records dropped just before it by the same sink.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// The record.
    pub record: Record,
    /// Records this sink dropped since its previous successful push.
    pub dropped_before: u64,
}

/// A [`LogSink`] over a bounded crossbeam channel; see the module docs.
///
/// Cloning gives another producer on the same queue sharing the drop counter.
#[derive(Debug, Clone)]
pub struct ChannelSink {
    tx: Sender<Envelope>,
    drops: Arc<AtomicU64>,
    pending: u64,
}

impl ChannelSink {
    /// A sink on `tx`, counting drops in `drops`.
    pub fn new(tx: Sender<Envelope>, drops: Arc<AtomicU64>) -> Self {
        Self {
            tx,
            drops,
            pending: 0,
        }
    }

    /// A sink with its own queue of `capacity` records (at least 1); returns the receiving end.
    pub fn with_capacity(capacity: usize) -> (Self, crossbeam_channel::Receiver<Envelope>) {
        let (tx, rx) = crossbeam_channel::bounded(capacity.max(1));
        (Self::new(tx, Arc::new(AtomicU64::new(0))), rx)
    }

    /// The shared drop counter (all clones of this sink count into it).
    pub fn drops(&self) -> Arc<AtomicU64> {
        Arc::clone(&self.drops)
    }

    /// Records dropped so far by all clones of this sink.
    pub fn drops_total(&self) -> u64 {
        self.drops.load(Ordering::Relaxed)
    }

    /// Hands a record over, waiting while the queue is full: for off-line producers (the
    /// simulator, tools) that must not lose a record and have no deadline. Never call it from
    /// the real-time loop. Fails only when the writer is gone (counted as a drop).
    pub fn push_blocking(&mut self, r: &Record) -> Result<(), Dropped> {
        let env = Envelope {
            record: *r,
            dropped_before: self.pending,
        };
        match self.tx.send(env) {
            Ok(()) => {
                self.pending = 0;
                Ok(())
            }
            Err(_) => {
                self.count_drop();
                Err(Dropped::WriterGone)
            }
        }
    }

    fn count_drop(&mut self) {
        self.pending = self.pending.saturating_add(1);
        self.drops.fetch_add(1, Ordering::Relaxed);
    }
}

impl LogSink for ChannelSink {
    fn push(&mut self, r: &Record) -> Result<(), Dropped> {
        let env = Envelope {
            record: *r,
            dropped_before: self.pending,
        };
        match self.tx.try_send(env) {
            Ok(()) => {
                self.pending = 0;
                Ok(())
            }
            Err(TrySendError::Full(_)) => {
                self.count_drop();
                Err(Dropped::QueueFull)
            }
            Err(TrySendError::Disconnected(_)) => {
                self.count_drop();
                Err(Dropped::WriterGone)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::StateSample;

    #[test]
    fn push_blocking_waits_instead_of_dropping() {
        let (mut sink, rx) = ChannelSink::with_capacity(2);
        let reader = std::thread::spawn(move || rx.iter().count());
        for i in 0..1000 {
            sink.push_blocking(&state(f64::from(i))).unwrap();
        }
        let drops = sink.drops_total();
        drop(sink);
        assert_eq!(reader.join().unwrap(), 1000);
        assert_eq!(drops, 0);
    }

    fn state(t: f64) -> Record {
        Record::State(StateSample {
            t,
            ..StateSample::default()
        })
    }

    #[test]
    fn a_full_queue_drops_counts_and_the_next_push_carries_the_count() {
        let (mut sink, rx) = ChannelSink::with_capacity(2);
        assert_eq!(sink.push(&state(0.0)), Ok(()));
        assert_eq!(sink.push(&state(1.0)), Ok(()));
        assert_eq!(sink.push(&state(2.0)), Err(Dropped::QueueFull));
        assert_eq!(sink.push(&state(3.0)), Err(Dropped::QueueFull));
        assert_eq!(sink.drops_total(), 2);
        assert_eq!(rx.recv().unwrap().dropped_before, 0);
        assert_eq!(sink.push(&state(4.0)), Ok(()));
        assert_eq!(rx.recv().unwrap().dropped_before, 0);
        let e = rx.recv().unwrap();
        assert_eq!(e.record, state(4.0));
        assert_eq!(e.dropped_before, 2);
        assert_eq!(sink.push(&state(5.0)), Ok(()));
        assert_eq!(rx.recv().unwrap().dropped_before, 0);
    }

    #[test]
    fn a_gone_writer_is_a_counted_drop_not_a_hang() {
        let (mut sink, rx) = ChannelSink::with_capacity(4);
        drop(rx);
        assert_eq!(sink.push(&state(0.0)), Err(Dropped::WriterGone));
        let clone = sink.clone();
        assert_eq!(clone.drops_total(), 1);
    }
}
