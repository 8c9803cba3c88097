//! The throw families: each of α_r→u, α_ur→r, α_ru→r of section III-C is a family of recorded
//! schedules ([`Schedules`]), and after a miss (a time-out, or a catch lost within
//! [`super::CATCH_HOLD_S`]) the supervisor retries a member that has landed once, then moves on
//! to the family's next member, cyclically. Not in the paper (`docs/deviations.md`); the
//! paper's controller is the one-member family. Called by [`Hybrid::step_elapsed`] at a jump.

use super::Hybrid;
use super::mode::{Mode, Q};
use crate::schedule::Schedule;

/// The three throws, each a non-empty family of recorded schedules. A family has one member
/// where one throw covers the design's uncertainty box; after a time-out the supervisor moves on
/// to the next member instead of repeating the miss (see [`Hybrid`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Schedules {
    /// α_r→u.
    pub r_to_u: Vec<Schedule>,
    /// α_ur→r.
    pub ur_to_r: Vec<Schedule>,
    /// α_ru→r.
    pub ru_to_r: Vec<Schedule>,
}

impl Schedules {
    /// One schedule per throw.
    pub fn single(r_to_u: Schedule, ur_to_r: Schedule, ru_to_r: Schedule) -> Schedules {
        Schedules {
            r_to_u: vec![r_to_u],
            ur_to_r: vec![ur_to_r],
            ru_to_r: vec![ru_to_r],
        }
    }

    /// The family of throw `i` (0: r→u, 1: ur→r, 2: ru→r).
    pub(super) fn family(&self, i: usize) -> &[Schedule] {
        match i {
            0 => &self.r_to_u,
            1 => &self.ur_to_r,
            _ => &self.ru_to_r,
        }
    }
}

impl Hybrid {
    /// The throw family index of a throw mode (0: r→u, 1: ur→r, 2: ru→r).
    pub(super) fn throw_index(mode: Mode) -> Option<usize> {
        match (mode.q, mode.p) {
            (Q::ThrowRToU, _) => Some(0),
            (Q::ThrowFromSaddle, 1) => Some(1),
            (Q::ThrowFromSaddle, _) => Some(2),
            _ => None,
        }
    }

    /// The member of each throw family the next throw of that kind uses.
    pub fn members(&self) -> [usize; 3] {
        self.member
    }

    /// A miss of the member in use of throw `i`. A member that has landed on this plant
    /// before is retried `family_retries` times (once by default: the miss may have been a
    /// knock); otherwise, or after that many misses in a row, the family moves on to its next
    /// member.
    pub(super) fn missed(&mut self, i: usize) {
        self.streak[i] = self.streak[i].saturating_add(1);
        if self.proven[i] == Some(self.member[i]) && self.streak[i] <= self.params.family_retries {
            return;
        }
        let n = self.params.schedules.family(i).len().max(1);
        self.member[i] = (self.member[i] + 1) % n;
        self.streak[i] = 0;
    }

    /// The member in use of throw `i` landed and its catch held.
    pub(super) fn proven(&mut self, i: usize) {
        self.proven[i] = Some(self.member[i]);
        self.streak[i] = 0;
    }
}
