//! Admission to costly work (analyses, the decoding of uploaded photos): at
//! most `workers` run at once, at most `queue` more wait their turn, and one
//! asker (a person or a robot) holds at most half of those places. Beyond
//! that a request is refused at once with a time to retry, before its photo
//! is read, so a flood costs neither memory nor the blocking threads that
//! sign-in's password check and the emergency stop need.
//!
//! A request whose client has gone leaves the line (its future is dropped
//! with its place); one already running is told through its [`Cancel`] and
//! stops at its next stage. Its worker's turn is held until the work has
//! really ended, so the count of running work is never an undercount.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

/// Analyses that may wait beyond those running, by default.
pub const DEFAULT_ANALYSIS_QUEUE: usize = 8;

/// Analyses run at once by default: one a core, at most 4 (perception
/// takes one photo at a time; a second analysis decodes its photo or runs
/// the agents meanwhile).
pub fn default_analysis_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get().min(4))
}

/// What a new line starts from as one piece of work's time, milliseconds
/// (a photo through every default model on two cores).
const FIRST_GUESS_MS: u64 = 500;
/// The longest retry time ever given, seconds.
const MAX_RETRY_S: u64 = 60;

/// Who asks, for the per-asker share.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Asker {
    /// A signed-in person, by user id.
    Person(i64),
    /// A robot, by robot id.
    Robot(i64),
    /// A watch's analysis job: it waits its turn however long the line is
    /// (the job table is its queue), and counts against no share.
    Watch,
}

/// Why a request was not admitted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Busy {
    /// Every place is taken.
    #[error(
        "MARS is busy: {held} {what} are running or waiting, the most it takes at once; try again in {retry_after_s} s"
    )]
    Full {
        /// What the line holds.
        what: &'static str,
        /// Places taken.
        held: usize,
        /// Seconds until a place is likely free.
        retry_after_s: u64,
    },
    /// This asker holds its share.
    #[error(
        "you have {held} {what} running or waiting, the most one person or robot may have at once; try again in {retry_after_s} s"
    )]
    Share {
        /// What the line holds.
        what: &'static str,
        /// Places this asker holds.
        held: usize,
        /// Seconds until a place is likely free.
        retry_after_s: u64,
    },
}

impl Busy {
    /// Seconds until a retry is likely admitted.
    pub fn retry_after_s(&self) -> u64 {
        match self {
            Busy::Full { retry_after_s, .. } | Busy::Share { retry_after_s, .. } => *retry_after_s,
        }
    }
}

/// One line of costly work.
#[derive(Debug, Clone)]
pub struct Admission(Arc<Line>);

#[derive(Debug)]
struct Line {
    /// What the line holds, plural ("analyses").
    what: &'static str,
    workers: usize,
    places: usize,
    share: usize,
    turns: Arc<Semaphore>,
    held: Mutex<Held>,
    /// Recent work's time, milliseconds (a moving average).
    recent_ms: AtomicU64,
}

#[derive(Debug, Default)]
struct Held {
    all: usize,
    by: HashMap<Asker, usize>,
}

impl Admission {
    /// A line where `workers` (at least 1) run at once and `queue` more wait.
    pub fn new(what: &'static str, workers: usize, queue: usize) -> Self {
        let workers = workers.max(1);
        let places = workers + queue;
        Admission(Arc::new(Line {
            what,
            workers,
            places,
            share: places.div_ceil(2),
            turns: Arc::new(Semaphore::new(workers)),
            held: Mutex::default(),
            recent_ms: AtomicU64::new(FIRST_GUESS_MS),
        }))
    }

    /// Places one asker may hold.
    pub fn share(&self) -> usize {
        self.0.share
    }

    /// Takes a place for `who` and waits for a worker's turn; refused at
    /// once when the line or `who`'s share is full. Dropping the future
    /// while it waits gives the place back.
    pub async fn admit(&self, who: Asker) -> Result<Admitted, Busy> {
        Ok(self.reserve(who)?.turn().await)
    }

    /// Takes a place for `who` without waiting (refused at once when the
    /// line or `who`'s share is full): taken before a request's body is
    /// read, it bounds the bodies read at once too.
    pub fn reserve(&self, who: Asker) -> Result<Reserved, Busy> {
        Ok(Reserved(self.place(who)?))
    }

    fn place(&self, who: Asker) -> Result<Place, Busy> {
        let mut held = self.0.held.lock().unwrap_or_else(PoisonError::into_inner);
        if who != Asker::Watch {
            let mine = held.by.get(&who).copied().unwrap_or(0);
            if held.all >= self.0.places {
                return Err(Busy::Full {
                    what: self.0.what,
                    held: held.all,
                    retry_after_s: self.retry_after_s(held.all),
                });
            }
            if mine >= self.0.share {
                return Err(Busy::Share {
                    what: self.0.what,
                    held: mine,
                    retry_after_s: self.retry_after_s(held.all),
                });
            }
        }
        held.all += 1;
        *held.by.entry(who.clone()).or_default() += 1;
        Ok(Place {
            line: self.0.clone(),
            who,
        })
    }

    /// When `ahead` pieces of work are before a new one: each worker's share
    /// of them times recent work's time, at least 1 s.
    fn retry_after_s(&self, ahead: usize) -> u64 {
        let ms = self.0.recent_ms.load(Ordering::Relaxed);
        let waits = (ahead as u64).div_ceil(self.0.workers as u64).max(1);
        (waits * ms).div_ceil(1000).clamp(1, MAX_RETRY_S)
    }
}

/// A place in the line, not yet a worker's turn.
#[derive(Debug)]
pub struct Reserved(Place);

impl Reserved {
    /// Waits for a worker's turn (first come, first served). Dropping the
    /// future while it waits gives the place back.
    pub async fn turn(self) -> Admitted {
        let turn = self
            .0
            .line
            .turns
            .clone()
            .acquire_owned()
            .await
            .expect("the line's semaphore is never closed");
        Admitted {
            _turn: turn,
            place: self.0,
            started: Instant::now(),
            cancel: Cancel::default(),
        }
    }
}

/// A taken place, given back when dropped.
#[derive(Debug)]
struct Place {
    line: Arc<Line>,
    who: Asker,
}

impl Drop for Place {
    fn drop(&mut self) {
        let mut held = self
            .line
            .held
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        held.all = held.all.saturating_sub(1);
        if let Some(n) = held.by.get_mut(&self.who) {
            *n -= 1;
            if *n == 0 {
                held.by.remove(&self.who);
            }
        }
    }
}

/// A worker's turn: move it into the blocking task that does the work, so
/// the turn ends when the work does, even when its request is gone.
#[derive(Debug)]
pub struct Admitted {
    _turn: OwnedSemaphorePermit,
    place: Place,
    started: Instant,
    cancel: Cancel,
}

impl Admitted {
    /// The flag the request's side sets when it is gone.
    pub fn cancel(&self) -> Cancel {
        self.cancel.clone()
    }
}

impl Drop for Admitted {
    fn drop(&mut self) {
        // Cancelled work ended early: its time says nothing of the next.
        if !self.cancel.is_set() {
            let took = u64::try_from(self.started.elapsed().as_millis()).unwrap_or(u64::MAX);
            let recent = &self.place.line.recent_ms;
            let before = recent.load(Ordering::Relaxed);
            recent.store((before * 3 + took) / 4, Ordering::Relaxed);
        }
    }
}

/// Set when the request that asked for some work is gone: the work stops
/// at its next stage.
#[derive(Debug, Clone, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    /// Whether the asker is gone.
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// A guard that sets the flag when dropped: held by the request's
    /// future, it fires when the client hangs up or the request times out.
    pub fn on_drop(&self) -> CancelOnDrop {
        CancelOnDrop(self.clone())
    }
}

/// Sets its [`Cancel`] when dropped.
#[derive(Debug)]
pub struct CancelOnDrop(Cancel);

impl CancelOnDrop {
    /// The work ended on its own: dropping the guard now changes nothing.
    pub fn disarm(self) {
        std::mem::forget(self);
    }
}

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.0.store(true, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_full_line_refuses_at_once_and_a_dropped_wait_gives_its_place_back() {
        let line = Admission::new("analyses", 1, 2);
        let first = line.admit(Asker::Person(1)).await.expect("a free line");
        // Two more wait (one from each of two people): the line is full.
        let a = line.clone();
        let waiting_a = tokio::spawn(async move { a.admit(Asker::Person(2)).await.map(|_| ()) });
        let b = line.clone();
        let waiting_b = tokio::spawn(async move { b.admit(Asker::Person(3)).await.map(|_| ()) });
        tokio::task::yield_now().await;
        while line.0.held.lock().unwrap().all < 3 {
            tokio::task::yield_now().await;
        }
        let refused = line
            .admit(Asker::Person(4))
            .await
            .expect_err("no place left");
        assert!(matches!(refused, Busy::Full { held: 3, .. }), "{refused:?}");
        assert!(refused.retry_after_s() >= 1);
        // A waiting client hangs up: its place is free again.
        waiting_b.abort();
        let _ = waiting_b.await;
        assert_eq!(line.0.held.lock().unwrap().all, 2);
        drop(first);
        waiting_a.await.unwrap().expect("its turn came");
        assert_eq!(line.0.held.lock().unwrap().all, 0);
    }

    #[tokio::test]
    async fn one_asker_holds_at_most_half_the_places() {
        let line = Admission::new("analyses", 2, 2);
        assert_eq!(line.share(), 2);
        let _a = line.admit(Asker::Robot(7)).await.unwrap();
        let _b = line.admit(Asker::Robot(7)).await.unwrap();
        let refused = line.admit(Asker::Robot(7)).await.expect_err("share taken");
        assert!(
            matches!(refused, Busy::Share { held: 2, .. }),
            "{refused:?}"
        );
        // Someone else still gets a place (and waits for a turn); a person
        // 7 is not robot 7.
        assert!(line.place(Asker::Person(7)).is_ok());
    }

    #[tokio::test]
    async fn a_watch_waits_its_turn_however_full_the_line_is() {
        let line = Admission::new("analyses", 1, 0);
        let first = line.admit(Asker::Person(1)).await.unwrap();
        assert!(line.admit(Asker::Person(2)).await.is_err());
        let l = line.clone();
        let watch = tokio::spawn(async move { l.admit(Asker::Watch).await.map(|_| ()) });
        tokio::task::yield_now().await;
        assert!(!watch.is_finished(), "it waits for the running one");
        drop(first);
        watch.await.unwrap().expect("a watch is never refused");
    }

    #[test]
    fn the_guard_cancels_unless_disarmed() {
        let c = Cancel::default();
        c.on_drop().disarm();
        assert!(!c.is_set());
        drop(c.on_drop());
        assert!(c.is_set());
    }
}
