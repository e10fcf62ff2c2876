//! Intake: the one rule for what a receiver does with a message that arrives — validate
//! it, place it in its run (epoch) and order (cycle), and notice the end of the run.
//!
//! Every receiving node (the estimator's frames; the controller's frames and estimates)
//! puts each message through an [`Intake`] before looking at it, so "what is dropped and
//! counted" is decided in one place:
//!
//! 0. origin: only the publisher that owns the stream (the one holding the role's claim,
//!    [`Intake::follow`]) is believed; a message of any other publisher — or of anyone
//!    before an owner is known — is rejected, whatever it says: a forged end of run or a
//!    jump to epoch `u64::MAX` changes nothing;
//! 1. content ([`LoopMessage::validate`]): a bad version, NaN or out-of-range value →
//!    rejected;
//! 2. the end-of-run flag → [`Admission::EndOfRun`];
//! 3. order ([`Sequencer`]): a newer epoch always wins (a restarted plant is followed, with
//!    [`Sequence::Restart`]); within the epoch an older or repeated cycle is rejected, so a
//!    replay cannot rewind a filter; a jump forward is a [`Sequence::Gap`].
//!
//! ```
//! use omnifuzz_common::intake::{Admission, Intake, Sequence};
//! use omnifuzz_common::messages::SensorFrame;
//! use omnifuzz_common::intake::Origin;
//! let mut intake = Intake::default();
//! let plant = Origin(1);
//! intake.follow(plant);
//! let f = |epoch, cycle| SensorFrame { epoch, cycle, ..Default::default() };
//! assert_eq!(intake.admit(&f(7, 0), plant), Admission::Accepted(Sequence::Restart));
//! assert_eq!(intake.admit(&f(7, 1), plant), Admission::Accepted(Sequence::Next));
//! assert!(matches!(intake.admit(&f(7, 1), plant), Admission::Rejected(_)));
//! assert!(matches!(intake.admit(&f(8, 0), Origin(666)), Admission::Rejected(_)));
//! assert_eq!(intake.admit(&f(7, 4), plant), Admission::Accepted(Sequence::Gap(2)));
//! assert_eq!(intake.rejected(), 2);
//! ```

use crate::messages::{LoopMessage, Reject};

/// Who sent a message: its publisher's system-wide id (iceoryx2's `UniquePublisherId`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Origin(pub u128);

/// Where a message stands in its stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sequence {
    /// The next cycle of the current run.
    Next,
    /// A later cycle of the current run, after this many missing ones.
    Gap(u64),
    /// A new run (or the first message): reset, then use it.
    Restart,
}

/// Sequencing of one input stream: which epoch, which cycle came last.
#[derive(Debug, Clone, Default)]
pub struct Sequencer {
    epoch: Option<u64>,
    last: Option<u64>,
}

impl Sequencer {
    /// Places a message of `epoch` and `cycle`; `Err` for a stale epoch or an old or
    /// repeated cycle (the message is to be dropped), and the stream's state is unchanged.
    pub fn classify(&mut self, epoch: u64, cycle: u64) -> Result<Sequence, Reject> {
        match (self.epoch, self.last) {
            (Some(e), Some(l)) if e == epoch => {
                if cycle <= l {
                    return Err(Reject::Cycle);
                }
                self.last = Some(cycle);
                Ok(if cycle == l + 1 { Sequence::Next } else { Sequence::Gap(cycle - l - 1) })
            }
            (Some(e), _) if epoch < e => Err(Reject::Epoch),
            _ => {
                self.epoch = Some(epoch);
                self.last = Some(cycle);
                Ok(Sequence::Restart)
            }
        }
    }

    /// The epoch of the run being followed.
    pub fn epoch(&self) -> Option<u64> {
        self.epoch
    }
}

/// What to do with one message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admission {
    /// Use it; this is where it stands.
    Accepted(Sequence),
    /// The run is over.
    EndOfRun,
    /// Drop it (counted).
    Rejected(Reject),
}

/// Validation, sequencing and the end of run for one stream, with its reject count.
#[derive(Debug, Clone, Default)]
pub struct Intake {
    owner: Option<Origin>,
    sequencer: Sequencer,
    rejected: u64,
    foreign: u64,
    malformed: u64,
}

impl Intake {
    /// From now on, believe only `owner` (the publisher that holds the role's claim; a
    /// restarted role claims anew and is followed). Until the first call nobody is
    /// believed.
    pub fn follow(&mut self, owner: Origin) {
        self.owner = Some(owner);
    }

    /// The publisher believed, if one is known.
    pub fn owner(&self) -> Option<Origin> {
        self.owner
    }

    /// Judges one message from `origin` (see the module docs for the order of the checks).
    pub fn admit<M: LoopMessage>(&mut self, m: &M, origin: Origin) -> Admission {
        let verdict = match m.validate() {
            _ if self.owner != Some(origin) => {
                self.foreign += 1;
                Admission::Rejected(Reject::Foreign)
            }
            Err(why) => Admission::Rejected(why),
            Ok(()) if m.end_of_run() => Admission::EndOfRun,
            Ok(()) => match self.sequencer.classify(m.epoch(), m.cycle()) {
                Ok(s) => Admission::Accepted(s),
                Err(why) => Admission::Rejected(why),
            },
        };
        if let Admission::Rejected(why) = verdict {
            self.rejected += 1;
            self.malformed += why.is_malformed() as u64;
        }
        verdict
    }

    /// Messages rejected as malformed ([`Reject::is_malformed`]).
    pub fn malformed(&self) -> u64 {
        self.malformed
    }

    /// Messages rejected so far (foreign ones included).
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Messages rejected because another publisher than the owner sent them.
    pub fn foreign(&self) -> u64 {
        self.foreign
    }

    /// The epoch of the run being followed.
    pub fn epoch(&self) -> Option<u64> {
        self.sequencer.epoch()
    }
}

/// What the plant does with a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AnswerAdmission {
    /// The answer to the frame awaited: take it.
    Accepted,
    /// An answer to an earlier frame, after its deadline (counted).
    Late,
    /// Drop it (counted).
    Rejected(Reject),
}

/// The plant's side of the intake: the answers to its own frames. A command is taken only
/// from the stream's owner (once known), with valid content, of the plant's own epoch, and
/// answering the one frame awaited now, once; an answer to an earlier frame is late.
#[derive(Debug, Clone)]
pub struct AnswerIntake {
    epoch: u64,
    owner: Option<Origin>,
    late: u64,
    rejected: u64,
    foreign: u64,
    malformed: u64,
}

impl AnswerIntake {
    /// The intake of a plant whose run is `epoch`.
    pub fn new(epoch: u64) -> AnswerIntake {
        AnswerIntake { epoch, owner: None, late: 0, rejected: 0, foreign: 0, malformed: 0 }
    }

    /// From now on, believe only `owner` (the publisher holding the controller's claim);
    /// until then, nobody.
    pub fn follow(&mut self, owner: Origin) {
        self.owner = Some(owner);
    }

    /// The publisher believed, if one is known.
    pub fn owner(&self) -> Option<Origin> {
        self.owner
    }

    /// Judges a command from `origin` while the answer to frame `awaited` is wanted (None:
    /// no frame is waiting for an answer, or it has one already).
    pub fn admit<M: LoopMessage>(&mut self, m: &M, origin: Origin, awaited: Option<u64>) -> AnswerAdmission {
        let verdict = if self.owner != Some(origin) {
            self.foreign += 1;
            AnswerAdmission::Rejected(Reject::Foreign)
        } else if let Err(why) = m.validate() {
            AnswerAdmission::Rejected(why)
        } else if m.epoch() != self.epoch {
            AnswerAdmission::Rejected(Reject::Epoch)
        } else if awaited == Some(m.cycle()) {
            AnswerAdmission::Accepted
        } else if awaited.is_some_and(|a| m.cycle() < a) {
            AnswerAdmission::Late
        } else {
            AnswerAdmission::Rejected(Reject::Cycle)
        };
        match verdict {
            AnswerAdmission::Late => self.late += 1,
            AnswerAdmission::Rejected(why) => {
                self.rejected += 1;
                self.malformed += why.is_malformed() as u64;
            }
            AnswerAdmission::Accepted => {}
        }
        verdict
    }

    /// Answers that came after their deadline.
    pub fn late(&self) -> u64 {
        self.late
    }

    /// Commands rejected (foreign ones included).
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Commands rejected because another publisher than the owner sent them.
    pub fn foreign(&self) -> u64 {
        self.foreign
    }

    /// Commands rejected as malformed ([`Reject::is_malformed`]).
    pub fn malformed(&self) -> u64 {
        self.malformed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{FrameFlags, ObstacleEstimate, SensorFrame};

    fn frame(epoch: u64, cycle: u64) -> SensorFrame {
        SensorFrame { epoch, cycle, ..Default::default() }
    }

    #[test]
    fn the_sequencer_follows_new_epochs_and_drops_replays() {
        let mut s = Sequencer::default();
        assert_eq!(s.classify(10, 0), Ok(Sequence::Restart));
        assert_eq!(s.classify(10, 1), Ok(Sequence::Next));
        assert_eq!(s.classify(10, 1), Err(Reject::Cycle));
        assert_eq!(s.classify(10, 0), Err(Reject::Cycle));
        assert_eq!(s.classify(10, 5), Ok(Sequence::Gap(3)));
        assert_eq!(s.classify(9, 6), Err(Reject::Epoch));
        assert_eq!(s.classify(11, 0), Ok(Sequence::Restart));
        assert_eq!(s.classify(11, 1), Ok(Sequence::Next));
    }

    #[test]
    fn intake_rejects_stale_epochs_old_cycles_and_bad_content_and_sees_the_end() {
        let mut i = Intake::default();
        let o = Origin::default();
        assert_eq!(i.admit(&frame(5, 3), o), Admission::Rejected(Reject::Foreign), "no owner known yet");
        i.follow(o);
        assert_eq!(i.admit(&frame(5, 3), o), Admission::Accepted(Sequence::Restart));
        assert_eq!(i.admit(&frame(4, 9), o), Admission::Rejected(Reject::Epoch));
        assert_eq!(i.admit(&frame(5, 2), o), Admission::Rejected(Reject::Cycle));
        assert_eq!(i.admit(&frame(5, 3), o), Admission::Rejected(Reject::Cycle));
        let mut nan = frame(5, 4);
        nan.robot[2] = f64::NAN;
        assert_eq!(i.admit(&nan, o), Admission::Rejected(Reject::NotFinite));
        assert_eq!(
            i.admit(&SensorFrame { version: 9, ..frame(5, 4) }, o),
            Admission::Rejected(Reject::Version)
        );
        // A rejected message leaves the stream where it was.
        assert_eq!(i.admit(&frame(5, 4), o), Admission::Accepted(Sequence::Next));
        let end = SensorFrame { flags: FrameFlags::END_OF_RUN, ..frame(5, 5) };
        assert_eq!(i.admit(&end, o), Admission::EndOfRun);
        assert_eq!(i.rejected(), 6);
        assert_eq!(i.malformed(), 2, "the NaN and the wrong version; not the stale ones");
        assert_eq!(i.epoch(), Some(5));
    }

    #[test]
    fn estimates_go_through_the_same_intake() {
        let mut i = Intake::default();
        let o = Origin::default();
        i.follow(o);
        let e = |cycle| ObstacleEstimate { epoch: 1, cycle, ..Default::default() };
        assert_eq!(i.admit(&e(0), o), Admission::Accepted(Sequence::Restart));
        assert_eq!(
            i.admit(&ObstacleEstimate { status: 9, ..e(1) }, o),
            Admission::Rejected(Reject::OutOfRange)
        );
        assert_eq!(i.admit(&e(1), o), Admission::Accepted(Sequence::Next));
    }

    #[test]
    fn the_plant_takes_the_awaited_answer_once_counts_late_ones_and_rejects_the_rest() {
        use crate::messages::WheelCommand;
        let mut i = AnswerIntake::new(9);
        let ctl = Origin(3);
        i.follow(ctl);
        let c = |epoch, cycle| WheelCommand { epoch, cycle, ..Default::default() };
        assert_eq!(i.admit(&c(9, 4), ctl, Some(4)), AnswerAdmission::Accepted);
        assert_eq!(
            i.admit(&c(9, 4), ctl, None),
            AnswerAdmission::Rejected(Reject::Cycle),
            "answered already"
        );
        assert_eq!(i.admit(&c(9, 3), ctl, Some(5)), AnswerAdmission::Late);
        assert_eq!(
            i.admit(&c(9, 6), ctl, Some(5)),
            AnswerAdmission::Rejected(Reject::Cycle),
            "a frame not sent yet"
        );
        assert_eq!(i.admit(&c(8, 5), ctl, Some(5)), AnswerAdmission::Rejected(Reject::Epoch));
        assert_eq!(i.admit(&c(9, 5), Origin(4), Some(5)), AnswerAdmission::Rejected(Reject::Foreign));
        let bad = WheelCommand { torques: [f64::NAN, 0.0, 0.0], ..c(9, 5) };
        assert_eq!(i.admit(&bad, ctl, Some(5)), AnswerAdmission::Rejected(Reject::NotFinite));
        assert_eq!((i.late(), i.rejected(), i.foreign(), i.malformed()), (1, 5, 1, 1));
    }

    #[test]
    fn only_the_owner_is_believed_once_known_whatever_it_claims() {
        let mut i = Intake::default();
        let (plant, rogue) = (Origin(10), Origin(11));
        i.follow(plant);
        assert_eq!(i.admit(&frame(5, 0), plant), Admission::Accepted(Sequence::Restart));
        // A forged end of run, a jump to the last epoch, a jump to the last cycle.
        let end = SensorFrame { flags: FrameFlags::END_OF_RUN, ..frame(5, 1) };
        for forged in [end, frame(u64::MAX, 0), frame(5, u64::MAX)] {
            assert_eq!(i.admit(&forged, rogue), Admission::Rejected(Reject::Foreign));
        }
        // The real stream goes on where it was.
        assert_eq!(i.admit(&frame(5, 1), plant), Admission::Accepted(Sequence::Next));
        assert_eq!((i.rejected(), i.foreign()), (3, 3));
        // A restarted plant claims anew: followed, and the old one is foreign now.
        let restarted = Origin(12);
        i.follow(restarted);
        assert_eq!(i.admit(&frame(6, 0), restarted), Admission::Accepted(Sequence::Restart));
        assert_eq!(i.admit(&frame(5, 2), plant), Admission::Rejected(Reject::Foreign));
    }
}
