//! The wait-free mailbox between the daemon's control thread and the loop (issue 21): two
//! single-producer single-consumer rings ([`rtrb`], allocated once by [`mailbox`]), requests
//! to the loop and replies from it. The loop takes at most [`PER_PERIOD`] requests at a period
//! boundary (`Runtime::cycle`) and answers each in the same period; neither side ever waits,
//! locks or allocates: a full ring refuses the request on the sender's side, and the loop drops
//! a reply the control thread has not made room for (the sender then times out).
//!
//! Requests and replies are `Copy` and of fixed size (`&'static str` texts), so a command in
//! flight is whole or absent, never torn.

use pendubot_control::operate::{Command, DaemonState};
use rtrb::{Consumer, Producer, RingBuffer};

/// The most requests the loop takes in one period (a flood waits in the ring, the loop's
/// period stays short).
pub const PER_PERIOD: usize = 4;

/// A command for the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Request {
    /// The sender's number for the reply.
    pub id: u64,
    /// Who asks (`"ctl"`, `"foxglove"`): logged with the event.
    pub source: &'static str,
    /// The command.
    pub command: Command,
}

/// The loop's answer to a [`Request`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reply {
    /// The request's `id`.
    pub id: u64,
    /// Applied (with a note, "" if none), or refused with the reason.
    pub result: Result<&'static str, &'static str>,
    /// The daemon's state after it.
    pub state: DaemonState,
    /// The loop time it was applied at, s.
    pub t: f64,
}

/// The control thread's side: send requests, collect replies.
#[derive(Debug)]
pub struct Post {
    requests: Producer<Request>,
    replies: Consumer<Reply>,
}

/// The loop's side.
#[derive(Debug)]
pub struct Mailbox {
    requests: Consumer<Request>,
    replies: Producer<Reply>,
}

/// A mailbox holding up to `capacity` requests and replies in flight.
pub fn mailbox(capacity: usize) -> (Post, Mailbox) {
    let (rq_tx, rq_rx) = RingBuffer::new(capacity.max(1));
    let (rp_tx, rp_rx) = RingBuffer::new(capacity.max(1));
    (
        Post {
            requests: rq_tx,
            replies: rp_rx,
        },
        Mailbox {
            requests: rq_rx,
            replies: rp_tx,
        },
    )
}

impl Post {
    /// Hands `r` to the loop; the request back if the ring is full.
    pub fn send(&mut self, r: Request) -> Result<(), Request> {
        self.requests.push(r).map_err(|rtrb::PushError::Full(r)| r)
    }

    /// The next reply, if one arrived.
    pub fn reply(&mut self) -> Option<Reply> {
        self.replies.pop().ok()
    }

    /// Whether the loop's side was dropped (the loop has ended).
    pub fn is_abandoned(&self) -> bool {
        self.requests.is_abandoned()
    }
}

impl Mailbox {
    /// The next request, if any (the loop's side: wait-free).
    #[inline]
    pub fn take(&mut self) -> Option<Request> {
        self.requests.pop().ok()
    }

    /// Answers a request; dropped if the control thread has not made room.
    #[inline]
    pub fn answer(&mut self, r: Reply) {
        let _ = self.replies.push(r);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_and_replies_pass_whole_and_a_full_ring_refuses() {
        let (mut post, mut mb) = mailbox(2);
        let rq = |id| Request {
            id,
            source: "ctl",
            command: Command::Arm,
        };
        assert!(post.send(rq(1)).is_ok());
        assert!(post.send(rq(2)).is_ok());
        assert_eq!(post.send(rq(3)), Err(rq(3)));
        assert_eq!(mb.take(), Some(rq(1)));
        mb.answer(Reply {
            id: 1,
            result: Err("no"),
            state: DaemonState::Disarmed,
            t: 0.5,
        });
        assert_eq!(post.reply().map(|r| (r.id, r.result)), Some((1, Err("no"))));
        assert_eq!(post.reply(), None);
        drop(mb);
        assert!(post.is_abandoned());
    }
}
