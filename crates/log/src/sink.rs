//! The hand-off from the RT loop to the writer thread.
//!
//! [`LogSink`] is the only thing the loop knows about logging. [`RingSink`] implements it with a
//! wait-free single-producer single-consumer ring ([`rtrb`], allocated once when the writer is
//! spawned): `push` is a few loads and one release store, with no lock, no allocation and no
//! system call. In particular it never wakes the writer: the writer drains the ring on its own
//! timer ([`WriterOptions::drain_interval`](crate::WriterOptions::drain_interval), 2 ms by
//! default), so the loop thread never enters the kernel for logging.
//!
//! When the ring is full the record is dropped and counted in a shared counter
//! ([`RingSink::drops`]); the next record that gets through carries the number dropped before
//! it ([`Envelope::dropped_before`]), so the writer logs the loss as a `/log` warning and the
//! file says where the gap is. Once the writer has gone (finished or failed and ended), every
//! push is a counted [`Dropped::WriterGone`].

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use rtrb::{Consumer, Producer, PushError, RingBuffer};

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
/// `push` returns at once: it never blocks, sleeps, allocates or makes a system call, whatever
/// the consumer does. A record it cannot take is lost, and the loss is accounted for by the
/// implementation.
pub trait LogSink {
    /// Hands `r` off, or drops it.
    fn push(&mut self, r: &Record) -> Result<(), Dropped>;
}

/// A sink that keeps nothing (a run whose records nobody logs: the benches, the design
/// trials). Not a loss: nothing was asked to be logged.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NoLog;

impl LogSink for NoLog {
    #[inline]
    fn push(&mut self, _: &Record) -> Result<(), Dropped> {
        Ok(())
    }
}

impl<S: LogSink + ?Sized> LogSink for &mut S {
    #[inline]
    fn push(&mut self, r: &Record) -> Result<(), Dropped> {
        (**self).push(r)
    }
}

/// A record in the queue with the number of records dropped just before it by the same sink.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// The record.
    pub record: Record,
    /// Records this sink dropped since its previous successful push.
    pub dropped_before: u64,
}

/// A [`LogSink`] over a wait-free SPSC ring; see the module docs.
///
/// There is one producer per ring: the sink is `Send` (it moves to the loop thread) but not
/// `Clone`.
#[derive(Debug)]
pub struct RingSink {
    tx: Producer<Envelope>,
    drops: Arc<AtomicU64>,
    pending: u64,
}

/// The former name of [`RingSink`] (a crossbeam channel before the ring).
pub type ChannelSink = RingSink;

/// The writer's end of a [`RingSink`]'s ring: it polls, nothing ever wakes it.
#[derive(Debug)]
pub struct RingReceiver {
    rx: Consumer<Envelope>,
}

impl RingReceiver {
    /// The next record, if one is queued.
    pub fn try_recv(&mut self) -> Option<Envelope> {
        self.rx.pop().ok()
    }

    /// The records queued now, oldest first (ends when the ring is empty).
    pub fn try_iter(&mut self) -> impl Iterator<Item = Envelope> + '_ {
        std::iter::from_fn(move || self.try_recv())
    }

    /// Records queued now.
    pub fn len(&self) -> usize {
        self.rx.slots()
    }

    /// Whether nothing is queued now.
    pub fn is_empty(&self) -> bool {
        self.rx.is_empty()
    }

    /// Whether the sink has been dropped: nothing more will arrive after what is queued.
    /// Read it *before* a final drain: everything pushed before the drop is then in the ring.
    pub fn is_abandoned(&self) -> bool {
        self.rx.is_abandoned()
    }

    /// The next record, polling every `poll` while the ring is empty; `None` once the sink has
    /// been dropped and everything it pushed has been taken. For tests and tools, not the loop.
    pub fn recv_polling(&mut self, poll: Duration) -> Option<Envelope> {
        loop {
            let abandoned = self.rx.is_abandoned();
            if let Some(e) = self.try_recv() {
                return Some(e);
            }
            if abandoned {
                return None;
            }
            std::thread::sleep(poll);
        }
    }
}

/// How long [`RingSink::push_blocking`] sleeps between two tries while the ring is full.
const BLOCKING_RETRY: Duration = Duration::from_micros(200);

impl RingSink {
    /// A sink with its own ring of `capacity` records (at least 1), counting drops in `drops`;
    /// returns the writer's end too.
    pub fn with_counter(capacity: usize, drops: Arc<AtomicU64>) -> (Self, RingReceiver) {
        let (tx, rx) = RingBuffer::new(capacity.max(1));
        (
            Self {
                tx,
                drops,
                pending: 0,
            },
            RingReceiver { rx },
        )
    }

    /// A sink with its own ring of `capacity` records (at least 1) and its own drop counter;
    /// returns the writer's end too.
    pub fn with_capacity(capacity: usize) -> (Self, RingReceiver) {
        Self::with_counter(capacity, Arc::new(AtomicU64::new(0)))
    }

    /// The shared drop counter.
    pub fn drops(&self) -> Arc<AtomicU64> {
        Arc::clone(&self.drops)
    }

    /// Records dropped so far.
    pub fn drops_total(&self) -> u64 {
        self.drops.load(Ordering::Relaxed)
    }

    /// Hands a record over, waiting (sleeping 200 µs at a time) while the ring is full: for
    /// off-line producers (the simulator, tools) that must not lose a record and have no
    /// deadline. Never call it from the real-time loop. Fails only when the writer is gone
    /// (counted as a drop).
    pub fn push_blocking(&mut self, r: &Record) -> Result<(), Dropped> {
        let mut env = Envelope {
            record: *r,
            dropped_before: self.pending,
        };
        loop {
            if self.tx.is_abandoned() {
                self.count_drop();
                return Err(Dropped::WriterGone);
            }
            match self.tx.push(env) {
                Ok(()) => {
                    self.pending = 0;
                    return Ok(());
                }
                Err(PushError::Full(back)) => {
                    env = back;
                    std::thread::sleep(BLOCKING_RETRY);
                }
            }
        }
    }

    fn count_drop(&mut self) {
        self.pending = self.pending.saturating_add(1);
        self.drops.fetch_add(1, Ordering::Relaxed);
    }
}

impl LogSink for RingSink {
    #[inline]
    fn push(&mut self, r: &Record) -> Result<(), Dropped> {
        // One acquire load of a flag; the writer sets it when its end is dropped.
        if self.tx.is_abandoned() {
            self.count_drop();
            return Err(Dropped::WriterGone);
        }
        let env = Envelope {
            record: *r,
            dropped_before: self.pending,
        };
        match self.tx.push(env) {
            Ok(()) => {
                self.pending = 0;
                Ok(())
            }
            Err(PushError::Full(_)) => {
                self.count_drop();
                Err(Dropped::QueueFull)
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
        let (mut sink, mut rx) = RingSink::with_capacity(2);
        let reader = std::thread::spawn(move || {
            let mut n = 0u64;
            let mut dropped = 0u64;
            while let Some(e) = rx.recv_polling(Duration::from_micros(50)) {
                n += 1;
                dropped += e.dropped_before;
            }
            (n, dropped)
        });
        for i in 0..1000 {
            sink.push_blocking(&state(f64::from(i))).unwrap();
        }
        let drops = sink.drops_total();
        drop(sink);
        assert_eq!(reader.join().unwrap(), (1000, 0));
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
        let (mut sink, mut rx) = RingSink::with_capacity(2);
        assert_eq!(sink.push(&state(0.0)), Ok(()));
        assert_eq!(sink.push(&state(1.0)), Ok(()));
        assert_eq!(sink.push(&state(2.0)), Err(Dropped::QueueFull));
        assert_eq!(sink.push(&state(3.0)), Err(Dropped::QueueFull));
        assert_eq!(sink.drops_total(), 2);
        assert_eq!(rx.len(), 2);
        assert_eq!(rx.try_recv().unwrap().dropped_before, 0);
        assert_eq!(sink.push(&state(4.0)), Ok(()));
        assert_eq!(rx.try_recv().unwrap().dropped_before, 0);
        let e = rx.try_recv().unwrap();
        assert_eq!(e.record, state(4.0));
        assert_eq!(e.dropped_before, 2);
        assert!(rx.is_empty());
        assert_eq!(sink.push(&state(5.0)), Ok(()));
        assert_eq!(rx.try_recv().unwrap().dropped_before, 0);
        assert_eq!(rx.try_recv(), None);
    }

    #[test]
    fn a_gone_writer_is_a_counted_drop_not_a_hang() {
        let (mut sink, rx) = RingSink::with_capacity(4);
        drop(rx);
        assert_eq!(sink.push(&state(0.0)), Err(Dropped::WriterGone));
        assert_eq!(sink.push_blocking(&state(1.0)), Err(Dropped::WriterGone));
        assert_eq!(sink.drops_total(), 2);
    }

    #[test]
    fn the_receiver_sees_the_end_only_after_everything_pushed() {
        let (mut sink, mut rx) = RingSink::with_capacity(8);
        for i in 0..3 {
            sink.push(&state(f64::from(i))).unwrap();
        }
        assert!(!rx.is_abandoned());
        drop(sink);
        assert!(rx.is_abandoned());
        let ts: Vec<f64> = rx.try_iter().map(|e| e.record.t()).collect();
        assert_eq!(ts, [0.0, 1.0, 2.0]);
        assert_eq!(rx.recv_polling(Duration::from_millis(1)), None);
    }
}
