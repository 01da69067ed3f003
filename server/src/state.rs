//! What every handler, worker and command of a running server shares: the
//! store, the settings, the analysis service, the robots' waiting long
//! polls, the change hub, the alert dispatcher and the keys.

use crate::admission::Admission;
use crate::analyzer::Analyzer;
use crate::changes::Changes;
use crate::http::device::DeviceKey;
use mars_storage::Store;
use std::sync::{Arc, Mutex};

/// Settings the handlers read.
#[derive(Debug, Clone)]
pub struct Settings {
    /// How long a lease lasts before the command is redelivered, milliseconds.
    pub lease_ms: i64,
    /// A robot whose last state report is older has lost its connection, milliseconds.
    pub heartbeat_limit_ms: i64,
    /// A plan whose view of the home is older at delivery is held, milliseconds.
    pub max_plan_age_ms: i64,
    /// Observations one robot may file a minute.
    pub observations_per_min: u32,
    /// Deliveries of a command before it fails.
    pub max_attempts: u32,
    /// Mark the session cookie `Secure` (off only for plain-HTTP development).
    pub secure_cookies: bool,
    /// The host names this server answers to (any when empty): a request
    /// for another name is refused, against DNS rebinding.
    pub allowed_hosts: Vec<String>,
    /// Analyses (and, in a line of their own, uploaded photos being
    /// checked) that run at once.
    pub analysis_workers: usize,
    /// Analyses (and uploads) that may wait for a worker beyond those
    /// running; past them a request is answered 503 at once.
    pub analysis_queue: usize,
    /// What viewers may do beyond looking.
    pub viewers: crate::service::access::ViewerRights,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            lease_ms: 30_000,
            heartbeat_limit_ms: 30_000,
            max_plan_age_ms: 3_600_000,
            observations_per_min: 12,
            max_attempts: 3,
            secure_cookies: true,
            allowed_hosts: Vec::new(),
            analysis_workers: crate::admission::default_analysis_workers(),
            analysis_queue: crate::admission::DEFAULT_ANALYSIS_QUEUE,
            viewers: crate::service::access::ViewerRights::default(),
        }
    }
}

/// The long polls waiting in this process, and how to wake them.
///
/// An approval wakes its robot's poll at once (PostgreSQL's NOTIFY carries
/// the wake-up to the other instances), so a waiting poll does not ask the
/// database over and over. A robot has at most one waiting poll (a new one
/// ends the one before), and at most [`MAX_WAITING_POLLS`] wait in all;
/// beyond that a poll is answered at once. So polls cannot crowd out an
/// emergency stop.
#[derive(Debug, Clone, Default)]
pub struct Wakers(Arc<WakersInner>);

#[derive(Debug, Default)]
struct WakersInner {
    robots: Mutex<std::collections::HashMap<i64, Arc<RobotWaker>>>,
    waiting: std::sync::atomic::AtomicUsize,
}

/// One robot's wake-up, the generation of its newest poll and when its
/// next poll may start.
#[derive(Debug, Default)]
pub struct RobotWaker {
    /// Woken on approvals, stops, resumes and newer polls.
    pub notify: tokio::sync::Notify,
    generation: std::sync::atomic::AtomicU64,
    next_turn: Mutex<Option<tokio::time::Instant>>,
}

/// Least time between the starts of two polls of one robot: a newer poll
/// ends the older one, so without it clients sharing a token would end
/// each other's polls as fast as they can send them.
pub const POLL_FLOOR: std::time::Duration = std::time::Duration::from_millis(250);
/// A poll whose turn is further off than this is refused (429) rather than
/// held.
pub const POLL_QUEUE: std::time::Duration = std::time::Duration::from_secs(1);

impl RobotWaker {
    /// The newest poll's generation.
    pub fn generation(&self) -> u64 {
        self.generation.load(std::sync::atomic::Ordering::SeqCst)
    }

    /// When a poll arriving at `now` may start: [`POLL_FLOOR`] after the
    /// previous poll's turn, or at once; `None` when that is more than
    /// [`POLL_QUEUE`] away (the turn is then not taken).
    pub fn turn(&self, now: tokio::time::Instant) -> Option<tokio::time::Instant> {
        let mut next = self.next_turn.lock().unwrap_or_else(|p| p.into_inner());
        let at = next.map_or(now, |t| t.max(now));
        if at > now + POLL_QUEUE {
            return None;
        }
        *next = Some(at + POLL_FLOOR);
        Some(at)
    }
}

/// Polls waiting at once in one process, at most.
pub const MAX_WAITING_POLLS: usize = 256;

/// A waiting poll's place; given back when dropped.
#[derive(Debug)]
pub struct PollSlot {
    wakers: Wakers,
    /// This poll's generation: when the robot's differs, a newer poll came.
    pub generation: u64,
}

impl Drop for PollSlot {
    fn drop(&mut self) {
        self.wakers
            .0
            .waiting
            .fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
    }
}

impl Wakers {
    /// The robot's waker.
    pub fn of(&self, robot: i64) -> Arc<RobotWaker> {
        let mut map = self.0.robots.lock().unwrap_or_else(|p| p.into_inner());
        map.entry(robot).or_default().clone()
    }
    /// Wakes the robot's waiting long poll, if any.
    pub fn wake(&self, robot: i64) {
        self.of(robot).notify.notify_waiters();
    }
    /// A place to wait for the robot's next command, ending its older poll;
    /// `None` when [`MAX_WAITING_POLLS`] already wait.
    pub fn wait_slot(&self, robot: i64) -> Option<PollSlot> {
        use std::sync::atomic::Ordering;
        if self.0.waiting.fetch_add(1, Ordering::SeqCst) >= MAX_WAITING_POLLS {
            self.0.waiting.fetch_sub(1, Ordering::SeqCst);
            return None;
        }
        let w = self.of(robot);
        let generation = w.generation.fetch_add(1, Ordering::SeqCst) + 1;
        w.notify.notify_waiters();
        Some(PollSlot {
            wakers: self.clone(),
            generation,
        })
    }
    /// Polls waiting now.
    pub fn waiting(&self) -> usize {
        self.0.waiting.load(std::sync::atomic::Ordering::SeqCst)
    }
}

/// What every handler shares.
#[derive(Debug, Clone)]
pub struct AppState {
    /// Storage and the queue.
    pub store: Store,
    /// Settings.
    pub settings: Arc<Settings>,
    /// The analysis service: perception and the agents.
    pub analyzer: Arc<Analyzer>,
    /// Long polls waiting in this process.
    pub wakers: Wakers,
    /// What the live pages hear of changes.
    pub changes: Changes,
    /// The alert channels and their dispatcher, when `mars serve` runs one.
    pub alerting: Option<crate::alerting::Dispatcher>,
    /// Each robot's observations taken in this process in the rate window
    /// (ms since the epoch), counted when taken, before their bodies are read.
    pub observation_slots:
        Arc<std::sync::Mutex<std::collections::HashMap<i64, std::collections::VecDeque<i64>>>>,
    /// The installation's key, which seals secrets kept to be sent (a
    /// camera's password), when `mars serve` loaded one.
    pub secrets: Option<crate::alerting::sealed::SecretKey>,
    /// Analyses running and waiting, bounded.
    pub analyses: Admission,
    /// Uploaded photos being read and checked, bounded alike.
    pub uploads: Admission,
    /// Signs the device cookies of browsers that signed in.
    pub device_key: Arc<DeviceKey>,
}

impl AppState {
    /// State with the given settings and no perception models (scene
    /// analyses and robots only).
    pub fn new(store: Store, settings: Settings) -> Self {
        Self::with_analyzer(store, settings, Arc::new(Analyzer::without_models(None)))
    }

    /// State whose analyses run through `analyzer`.
    pub fn with_analyzer(store: Store, settings: Settings, analyzer: Arc<Analyzer>) -> Self {
        let (workers, queue) = (settings.analysis_workers, settings.analysis_queue);
        AppState {
            analyses: Admission::new("analyses", workers, queue),
            uploads: Admission::new("photo uploads", workers, queue),
            device_key: Arc::new(DeviceKey::random()),
            changes: Changes::new(store.clone()),
            store,
            settings: Arc::new(settings),
            analyzer,
            wakers: Wakers::default(),
            alerting: None,
            observation_slots: Arc::default(),
            secrets: None,
        }
    }

    /// The same state with the alert dispatcher whose channels the
    /// settings page shows and tests.
    pub fn with_alerting(mut self, d: crate::alerting::Dispatcher) -> Self {
        self.alerting = Some(d);
        self
    }

    /// The same state with the key that seals secrets.
    pub fn with_secrets(mut self, key: crate::alerting::sealed::SecretKey) -> Self {
        self.device_key = Arc::new(DeviceKey::from_secret(&key));
        self.secrets = Some(key);
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waiting_polls_are_capped_and_given_back() {
        let w = Wakers::default();
        let slots: Vec<PollSlot> = (0..MAX_WAITING_POLLS as i64)
            .filter_map(|r| w.wait_slot(r))
            .collect();
        assert_eq!(slots.len(), MAX_WAITING_POLLS);
        assert!(w.wait_slot(9999).is_none(), "one over the cap");
        assert_eq!(w.waiting(), MAX_WAITING_POLLS);
        drop(slots);
        assert_eq!(w.waiting(), 0);
        // A newer poll of a robot gets a newer generation.
        let a = w.wait_slot(1).expect("slot");
        let b = w.wait_slot(1).expect("slot");
        assert!(b.generation > a.generation);
        assert_eq!(w.of(1).generation(), b.generation);
    }
}
