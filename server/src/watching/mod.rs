//! The watching service: rooms looked at on a schedule, and what their
//! frames mean over time (behaviour.md §8).
//!
//! - Every second, each due watch is claimed (one instance looks) and
//!   looks: a camera watch fetches its snapshot; a robot watch queues an
//!   `observe` command (none to a stopped robot, none while the last is
//!   still out), whose frame comes back as an observation naming the watch.
//! - A frame unchanged since the last analysed one ([`mars_core::watch`])
//!   is recorded as seen without running the models; a changed one is
//!   analysed like an upload of that room.
//! - The person is followed across frames: on the floor by evidence, or
//!   unknown and still for `long_lie_s`, is critical; the alert says how
//!   long; a robot there asks them whether they are all right. Seen up
//!   again, the alert resolves with that frame.
//! - Looks that fail in a row (camera down, robot stopped or not doing its
//!   command, frame unreadable) say so on the room's card and raise a
//!   warning after [`FAILURES_TO_WARN`]; a look that works resolves it.

pub mod camera;
pub mod setup;
pub mod worker;

use crate::admission::Asker;
use crate::analyzer::{DepthSource, PhotoInput, RobotView, Subject};
use crate::error::AppError;
use crate::service::analysis::{
    analyse, image_error, probe, profile_of, room_context, store_analysis_for,
};
use crate::state::AppState;
use mars_core::command::{Command, CommandKind, PROTOCOL_VERSION, ViewpointMsg};
use mars_core::watch::{FrameChange, Sight, Signature, Track, Verdict, step, track_words};
use mars_storage::alerts::{Raise, Raised};
use mars_storage::jobs::NewJob;
use mars_storage::now_ms;
use mars_storage::plans::NewAnalysis;
use mars_storage::watches::{Look, Seen};
use mars_wire::Actor;
use mars_wire::{AlertLevel, Change, ProfileBody, ProfileKind, WatchKind, WatchView};
use std::time::Duration;

/// How long a claimed look may take before another instance may take it
/// again, milliseconds.
pub const LOOK_LEASE_MS: i64 = 120_000;
/// Failed looks in a row that raise a warning.
pub const FAILURES_TO_WARN: u32 = 3;
/// How often due watches are looked for.
pub const TICK: Duration = Duration::from_secs(1);
/// Looks started per tick at most.
const DUE_PER_TICK: i64 = 32;
/// What a robot asks a person it sees down or still.
pub const ASK_TEXT: &str = "Are you all right? Say yes or press my button.";
/// How long it waits for the answer, seconds.
pub const ASK_WAIT_S: f64 = 60.0;

/// The alert key of the person in a room: one open alert per place, family and person.
pub fn person_key(room_id: i64) -> String {
    format!("room:{room_id}/people")
}

/// A watch in words: `camera http://...`, `robot 2`.
fn source(w: &WatchView) -> String {
    match (w.kind, &w.url, w.robot_id) {
        (WatchKind::Camera, Some(url), _) => format!("camera {url}"),
        (WatchKind::Robot, _, Some(r)) => format!("robot {r}"),
        _ => format!("watch {}", w.id),
    }
}

/// `14:02:05 UTC`: a time of day for messages.
fn clock(ms: i64) -> String {
    let s = ms.div_euclid(1000).rem_euclid(86_400);
    format!("{:02}:{:02}:{:02} UTC", s / 3600, (s % 3600) / 60, s % 60)
}

/// One frame of a watched viewpoint.
pub struct Frame {
    /// The encoded photo.
    pub bytes: Vec<u8>,
    /// Its depth map (hash, source), when the robot has depth.
    pub depth: Option<(String, DepthSource)>,
    /// The depth file to keep with an analysed frame: bytes, type, size.
    pub depth_file: Option<(Vec<u8>, &'static str, u32, u32)>,
    /// Where a robot's camera stood.
    pub view: Option<Box<RobotView>>,
    /// The robot's own profile, for a robot's frame.
    pub robot_profile: Option<i64>,
}

/// What became of a frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Framed {
    /// It did not change since the last frame: seen, and no model ran.
    Unchanged {
        /// The last analysis of the watch's frames.
        analysis_id: Option<i64>,
        /// What the look saw, in words.
        result: String,
    },
    /// It changed: queued for analysis ([`worker`]).
    Queued {
        /// The analysis job.
        job: i64,
        /// Frames of the viewpoint still waiting that it replaced.
        superseded: u64,
    },
}

/// What an analysis job needs besides its photo.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub(crate) struct JobFrame {
    depth: Option<JobDepth>,
    view: Option<RobotView>,
    robot_profile: Option<i64>,
}

/// A job's depth map: the stored file and how to read it.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct JobDepth {
    hash: String,
    name: String,
    encoding: mars_wire::DepthEncoding,
    intrinsics: mars_core::perception::depth::Intrinsics,
    scale: Option<f64>,
}

/// Looks at the frame of watch `w`: unchanged since its last frame, it is
/// recorded at once (the person's step, their alert, the look); changed,
/// it is stored and queued for a worker, replacing the viewpoint's frame
/// still waiting.
pub async fn frame(state: &AppState, w: &WatchView, f: Frame) -> Result<Framed, AppError> {
    let now = now_ms();
    let mut memory = state.store.watches().watch_memory(w.id).await?;
    let hash = mars_storage::photos::content_hash(&f.bytes);
    let compared = if memory.frame_hash.as_deref() == Some(hash.as_str()) {
        Compared::Unchanged(FrameChange {
            mean_levels: 0.0,
            changed_share: 0.0,
        })
    } else {
        let bytes = f.bytes.clone();
        let sig =
            tokio::task::spawn_blocking(move || mars_perception::signature::signature(&bytes))
                .await
                .map_err(|e| AppError::Internal(e.to_string()))?
                .map_err(image_error)?;
        match memory.signature.take().and_then(|s| Signature::new(s).ok()) {
            Some(p) if !sig.compare(&p).changed() => Compared::Unchanged(sig.compare(&p)),
            _ => Compared::Changed(sig),
        }
    };
    let next = next_look(state, w, now);
    match compared {
        Compared::Unchanged(c) => {
            let person = profile_of(state, None, ProfileKind::Person, "default").await?;
            let result = after(
                state,
                w,
                Saw {
                    seen: Seen::Unchanged {
                        frame_hash: hash.clone(),
                    },
                    sight: Sight::Unchanged,
                    report: None,
                },
                Following::of(&memory, &person),
                Timing {
                    at_ms: now,
                    next_run_ms: Some(next),
                },
                format!("seen unchanged ({c}): no model ran"),
            )
            .await?;
            looking_again(state, w, &result, w.last_analysis_id).await?;
            Ok(Framed::Unchanged {
                analysis_id: w.last_analysis_id,
                result,
            })
        }
        Compared::Changed(sig) => {
            let (mime, width, height) = probe(&f.bytes).await?.map_err(image_error)?;
            let photo = state
                .store
                .photos()
                .put_photo(&f.bytes, mime, width, height)
                .await?;
            if let Some((bytes, mime, w, h)) = &f.depth_file {
                state.store.photos().put_photo(bytes, mime, *w, *h).await?;
            }
            let job = JobFrame {
                depth: f.depth.map(|(hash, d)| JobDepth {
                    hash,
                    name: d.name,
                    encoding: d.encoding,
                    intrinsics: d.intrinsics,
                    scale: d.scale,
                }),
                view: f.view.map(|v| *v),
                robot_profile: f.robot_profile,
            };
            let json =
                serde_json::to_string(&job).map_err(|e| AppError::Internal(e.to_string()))?;
            let (job, superseded) = state
                .store
                .jobs()
                .enqueue_job(
                    &NewJob {
                        watch_id: w.id,
                        photo_hash: &photo.hash,
                        frame: &json,
                        max_attempts: worker::JOB_ATTEMPTS,
                        signature: sig.cells(),
                        frame_hash: &hash,
                    },
                    now,
                    next,
                    "changed: queued for analysis",
                )
                .await?;
            looking_again(state, w, &format!("queued for analysis (job {job})"), None).await?;
            state.changes.publish(Change::Watch { room: w.room_id });
            Ok(Framed::Queued { job, superseded })
        }
    }
}

/// What a frame showed: unchanged or its analysis, and the person in it.
pub(crate) struct Saw<'a> {
    /// Unchanged, or the analysis.
    pub(crate) seen: Seen,
    /// The person.
    pub(crate) sight: Sight,
    /// The analysis's report.
    pub(crate) report: Option<&'a mars_core::Report>,
}

/// When a look happened, and its watch's next look (kept when `None`).
struct Timing {
    at_ms: i64,
    next_run_ms: Option<i64>,
}

/// What follows a frame once it is known: the person's step and their
/// alert, the alerts waiting for this frame, the look recorded, the
/// warning of failed looks resolved. The look's words, with the person.
async fn after(
    state: &AppState,
    w: &WatchView,
    saw: Saw<'_>,
    person: Following,
    t: Timing,
    result: String,
) -> Result<String, AppError> {
    let Saw {
        seen,
        sight,
        report,
    } = saw;
    let Following { track, long_lie_ms } = person;
    let analysis_id = match &seen {
        Seen::Analysed { analysis_id } => Some(*analysis_id),
        Seen::Unchanged { .. } => w.last_analysis_id,
    };
    let now = t.at_ms;
    let verdict = step(track, sight, now, long_lie_ms);
    let newly = verdict.track().is_some_and(|t| t.is_critical(long_lie_ms))
        && !track.is_some_and(|t| t.is_critical(long_lie_ms));
    let person_words = follow(state, w, newly, &verdict, analysis_id, now).await?;
    let result = match &person_words {
        Some(p) => format!("{result}; the person: {p}"),
        None => result,
    };
    verify(state, w, report, analysis_id, now).await?;
    state
        .store
        .watches()
        .record_look(
            w.id,
            &Look {
                at_ms: now,
                next_run_ms: t.next_run_ms,
                result: result.clone(),
                seen,
                track: verdict.track().and_then(|t| serde_json::to_string(&t).ok()),
                person: person_words,
                superseded: 0,
            },
        )
        .await?;
    state.changes.publish(Change::Watch { room: w.room_id });
    Ok(result)
}

/// The person as a watch left them, and the profile's long lie.
pub(crate) struct Following {
    /// The run so far.
    pub(crate) track: Option<Track>,
    /// The profile's `long_lie_s`, milliseconds.
    pub(crate) long_lie_ms: i64,
}

impl Following {
    /// What `memory` keeps of the person, judged with `person`'s profile.
    pub(crate) fn of(
        memory: &mars_storage::watches::WatchMemory,
        person: &mars_storage::profiles::ProfileVersion,
    ) -> Following {
        Following {
            track: memory
                .track
                .as_deref()
                .and_then(|t| serde_json::from_str(t).ok()),
            long_lie_ms: match &person.body {
                ProfileBody::Person(p) => (p.thresholds.long_lie_s.get() * 1000.0) as i64,
                ProfileBody::Robot(_) => 300_000,
            },
        }
    }
}

/// The next look of `w` after `now`, on its schedule in local time.
fn next_look(state: &AppState, w: &WatchView, now: i64) -> i64 {
    let utc_offset_min = state
        .alerting
        .as_ref()
        .map_or(0, |d| d.settings().ladder.utc_offset_min);
    now + setup::schedule(w).interval_ms(now, utc_offset_min)
}

/// Ends the warning of looks that failed once a look works again.
async fn looking_again(
    state: &AppState,
    w: &WatchView,
    result: &str,
    analysis_id: Option<i64>,
) -> Result<(), AppError> {
    // Raised at FAILURES_TO_WARN in a row, and a working look resets the count.
    if w.failures >= FAILURES_TO_WARN {
        state
            .store
            .alerts()
            .resolve_alert_key(
                &failing_key(w.id),
                &Actor::Watch(w.id),
                &format!("looking again: {result}"),
                analysis_id,
            )
            .await?;
    }
    Ok(())
}

/// A frame against the last analysed one.
enum Compared {
    /// Within the thresholds (or the same bytes).
    Unchanged(FrameChange),
    /// Changed: its signature, kept once it is analysed.
    Changed(Signature),
}

/// Analyses a changed frame as an upload of the watch's room, stored
/// while `job`'s lease holds.
pub(crate) async fn analyse_frame(
    state: &AppState,
    w: &WatchView,
    f: &Frame,
    photo_hash: &str,
    person: &mars_storage::profiles::ProfileVersion,
    job: (i64, &str),
) -> Result<(mars_wire::AnalysisRecord, mars_core::Report), AppError> {
    let robot = profile_of(state, f.robot_profile, ProfileKind::Robot, "assistant").await?;
    let (ProfileBody::Person(profile), ProfileBody::Robot(robot_body)) =
        (person.body.clone(), robot.body.clone())
    else {
        return Err(AppError::Internal(
            "the preset profiles are of the wrong kind".into(),
        ));
    };
    let room = room_context(state, w.room_id).await?;
    let subject = Subject::Photo(PhotoInput {
        bytes: f.bytes.clone(),
        depth: f.depth.as_ref().map(|(_, d)| d.clone()),
        detections: None,
        view: f.view.clone(),
    });
    let report = analyse(
        state,
        Asker::Watch,
        subject,
        *profile,
        robot_body,
        Some(room),
    )
    .await?;
    let actor = format!("watch:{}", w.id);
    let record = store_analysis_for(
        state,
        &NewAnalysis {
            created_by: &actor,
            parent_id: None,
            photo_hash: Some(photo_hash),
            depth_hash: f.depth.as_ref().map(|(h, _)| h.as_str()),
            profile_version_id: person.version_id,
            robot_version_id: robot.version_id,
            report: &report,
            room_id: Some(w.room_id),
        },
        Some(job),
    )
    .await?;
    Ok((record, report))
}

/// Keeps the person's alert in step with the verdict: a long lie raised,
/// how long written on the open alert, a robot's check sent, the alert
/// resolved when they are seen up. The person in words, when followed.
async fn follow(
    state: &AppState,
    w: &WatchView,
    newly: bool,
    verdict: &Verdict,
    analysis_id: Option<i64>,
    now: i64,
) -> Result<Option<String>, AppError> {
    let key = person_key(w.room_id);
    let by = Actor::Watch(w.id);
    match verdict {
        Verdict::Clear | Verdict::Gone => Ok(None),
        Verdict::Following(t) => Ok(Some(format!(
            "followed, {}",
            track_words(t).replacen("for", "so far for", 1)
        ))),
        Verdict::Critical(t) => {
            let words = track_words(t);
            if t.down == mars_core::watch::Down::Unknown {
                let raised = state
                    .store
                    .alerts().raise_alert(&Raise {
                        key: key.clone(),
                        level: AlertLevel::Critical,
                        subject: analysis_id.map_or(by.to_string(), |a| format!("analysis:{a}")),
                        message: format!(
                            "Long lie: the person's {words} in the room watched by {}, at least the profile's long_lie_s",
                            source(w)
                        ),
                        room_id: Some(w.room_id),
                        family: Some("people".into()),
                        analysis_id,
                    })
                    .await?;
                if matches!(raised, Raised::New(_) | Raised::Rose(_)) {
                    tracing::warn!(watch = w.id, room = w.room_id, "long lie raised");
                }
            }
            if let Some(alert) = state.store.watches().note_watched(&key, &words).await? {
                state.changes.publish(Change::Alert { alert: None });
                if newly {
                    ask(state, w, alert, now).await?;
                }
            }
            Ok(Some(words))
        }
        Verdict::Settled(why) => {
            let reason = format!(
                "{why}: seen by {} at {}{}",
                source(w),
                clock(now),
                analysis_id.map_or(String::new(), |a| format!(" in analysis {a}"))
            );
            if state
                .store
                .alerts()
                .resolve_alert_key(&key, &by, &reason, analysis_id)
                .await?
                .is_some()
            {
                state.changes.publish(Change::Alert { alert: None });
            }
            Ok(None)
        }
    }
}

/// Decides the alerts of the room that wait for a frame after their plan
/// was done: gone from this frame's analysis, resolved with it; still
/// there (or the view unchanged), kept open with what was seen.
async fn verify(
    state: &AppState,
    w: &WatchView,
    report: Option<&mars_core::Report>,
    analysis_id: Option<i64>,
    now: i64,
) -> Result<(), AppError> {
    let waiting = state.store.alerts().awaiting_frame(w.room_id).await?;
    if waiting.is_empty() {
        return Ok(());
    }
    let seen = report.map(crate::alerting::policy::analysis_alerts);
    let by = Actor::Watch(w.id);
    let at = format!("by {} at {}", source(w), clock(now));
    let analysis = analysis_id.map_or(String::new(), |a| format!("analysis {a}"));
    for (id, key, plan) in waiting {
        let concern = key.rsplit('/').next().unwrap_or_default();
        match &seen {
            None => {
                let detail = format!(
                    "still there after {plan} was done: the view has not changed since {analysis} (seen {at})"
                );
                state
                    .store
                    .alerts()
                    .alert_checked(id, &by, &detail, true)
                    .await?;
            }
            Some(s) if s.seen.iter().any(|s| s.concern == concern) => {
                let detail = format!("still there after {plan} was done: seen {at} in {analysis}");
                state
                    .store
                    .alerts()
                    .alert_checked(id, &by, &detail, true)
                    .await?;
            }
            Some(_) => {
                let reason = format!("gone after {plan} was done: not seen {at} in {analysis}");
                state
                    .store
                    .alerts()
                    .resolve_alert_key(&key, &by, &reason, analysis_id)
                    .await?;
            }
        }
        state.changes.publish(Change::Alert { alert: None });
    }
    Ok(())
}

/// What a person answered a robot's question, or that nobody did: an
/// answer acknowledges the alert in the person's name; none climbs its
/// ladder at once (the next contact is told).
pub async fn answered(
    state: &AppState,
    robot: i64,
    command: &Command,
    answer: Option<&str>,
) -> Result<(), AppError> {
    let CommandKind::Ask { wait_s, .. } = &command.kind else {
        return Ok(());
    };
    let Some(alert) = command
        .answers
        .iter()
        .find_map(|a| a.strip_prefix("alert:")?.parse::<i64>().ok())
    else {
        return Ok(());
    };
    let name = state
        .store
        .watches()
        .robot_ready(robot)
        .await?
        .map_or(format!("robot {robot}"), |r| r.name);
    match answer.map(str::trim).filter(|a| !a.is_empty()) {
        Some(words) => {
            let note = format!("answered {name}'s question {ASK_TEXT:?}: {words:?}");
            match state
                .store
                .alerts()
                .acknowledge_alert(alert, &Actor::from(format!("person:{name}")), &note)
                .await
            {
                Ok(_) | Err(mars_storage::alerts::AlertError::Resolved { .. }) => {}
                Err(e) => return Err(AppError::Internal(e.to_string())),
            }
        }
        None => {
            let why = format!(
                "no answer to {name}'s question {ASK_TEXT:?} within {wait_s:.0} s: the next contact is told now"
            );
            match &state.alerting {
                Some(d) => {
                    d.escalate_now(alert, &Actor::Robot(robot), &why).await?;
                }
                None => {
                    state
                        .store
                        .alerts()
                        .climb(alert, &Actor::Robot(robot), &why)
                        .await?;
                }
            }
        }
    }
    state.changes.publish(Change::Alert { alert: None });
    Ok(())
}

/// The alert key of a watch whose looks keep failing.
pub fn failing_key(watch: i64) -> String {
    format!("watch:{watch}/failing")
}

/// Sends the watch's robot to ask the person whether they are all right,
/// when it can: the answer acknowledges the alert, no answer escalates it.
async fn ask(state: &AppState, w: &WatchView, alert: i64, now: i64) -> Result<(), AppError> {
    let Some(robot) = w.robot_id else {
        return Ok(());
    };
    let Some(ready) = state.store.watches().robot_ready(robot).await? else {
        return Ok(());
    };
    if ready.stopped_ms.is_some() || ready.out_of_service_ms.is_some() {
        return Ok(());
    }
    let plan = format!("ask-{alert}-{now}");
    let command = Command {
        protocol: PROTOCOL_VERSION,
        seq: 0,
        action_id: format!("ask-alert-{alert}"),
        kind: CommandKind::Ask {
            text: ASK_TEXT.into(),
            wait_s: ASK_WAIT_S,
        },
        zones: Vec::new(),
        max_speed_mps: None,
        force_limit_n: None,
        requires_consent: false,
        reason: format!("checking on the person of alert {alert}"),
        answers: vec![format!("alert:{alert}")],
    };
    state
        .store
        .queue()
        .enqueue(
            &plan,
            mars_storage::robots::RobotId(robot),
            &[command],
            1,
            &Actor::Watch(w.id),
        )
        .await?;
    state.wakers.wake(robot);
    Ok(())
}

/// The watching service of one instance.
#[derive(Clone)]
pub struct Watcher {
    state: AppState,
    client: reqwest::Client,
}

impl Watcher {
    /// A watcher over `state`'s store, sealing key and analyser.
    pub fn new(state: AppState) -> Watcher {
        Watcher {
            state,
            client: camera::client(),
        }
    }

    /// Takes the due looks once; how many it took.
    pub async fn tick(&self) -> Result<usize, AppError> {
        let now = now_ms();
        let mut took = 0;
        for (id, due) in self
            .state
            .store
            .watches()
            .due_watches(now, DUE_PER_TICK)
            .await?
        {
            if !self
                .state
                .store
                .watches()
                .claim_watch(id, due, now + LOOK_LEASE_MS)
                .await?
            {
                continue;
            }
            let Some(w) = self.state.store.watches().watch(id).await? else {
                continue;
            };
            took += 1;
            if let Err(reason) = self.look(&w, now).await {
                self.failed(&w, now, &reason).await?;
            }
        }
        Ok(took)
    }

    /// One look; why it failed, in words.
    async fn look(&self, w: &WatchView, now: i64) -> Result<(), String> {
        match w.kind {
            WatchKind::Camera => {
                let memory = self
                    .state
                    .store
                    .watches()
                    .watch_memory(w.id)
                    .await
                    .map_err(|e| e.to_string())?;
                let auth = setup::camera_auth(
                    w,
                    memory.sealed_secret.as_deref(),
                    self.state.secrets.as_ref(),
                )?;
                let url = w.url.as_deref().ok_or("the watch has no url")?;
                let bytes = camera::snapshot(&self.client, url, &auth).await?;
                frame(
                    &self.state,
                    w,
                    Frame {
                        bytes,
                        depth: None,
                        depth_file: None,
                        view: None,
                        robot_profile: None,
                    },
                )
                .await
                .map(|_| ())
                .map_err(|e| match e {
                    AppError::Internal(m) => {
                        tracing::error!(watch = w.id, "a look failed: {m}");
                        "the frame could not be looked at (see the server log)".into()
                    }
                    e => format!("the frame could not be used: {e}"),
                })
            }
            WatchKind::Robot => self.send_observe(w, now).await,
        }
    }

    /// Queues the robot's `observe` command, unless it cannot take one.
    async fn send_observe(&self, w: &WatchView, now: i64) -> Result<(), String> {
        let store = &self.state.store;
        let (Some(robot), Some(v)) = (w.robot_id, w.viewpoint) else {
            return Err("the watch has no robot or viewpoint".into());
        };
        let ready = store
            .watches()
            .robot_ready(robot)
            .await
            .map_err(|e| e.to_string())?
            .ok_or_else(|| format!("robot {robot} is gone"))?;
        if ready.stopped_ms.is_some() {
            return Err(format!(
                "{} is under an emergency stop: no observe command sent",
                ready.name
            ));
        }
        if ready.out_of_service_ms.is_some() {
            return Err(format!(
                "{} is out of service: no observe command sent",
                ready.name
            ));
        }
        let memory = store
            .watches()
            .watch_memory(w.id)
            .await
            .map_err(|e| e.to_string())?;
        if let Some(c) = memory.command_id
            && let Some((status, _)) = store
                .watches()
                .command_state(c)
                .await
                .map_err(|e| e.to_string())?
            && matches!(status.as_str(), "queued" | "leased")
        {
            return Err(format!(
                "{} has not done the last observe command (command {c} is {status})",
                ready.name
            ));
        }
        let plan = format!("watch-{}-{now}", w.id);
        let command = Command {
            protocol: PROTOCOL_VERSION,
            seq: 0,
            action_id: format!("observe-watch-{}", w.id),
            kind: CommandKind::Observe {
                watch_id: w.id,
                room_id: w.room_id,
                viewpoint: ViewpointMsg {
                    x_m: v.x_m,
                    y_m: v.y_m,
                    z_m: v.z_m,
                    yaw_rad: v.yaw_rad,
                    pitch_rad: v.pitch_rad,
                },
            },
            zones: Vec::new(),
            max_speed_mps: None,
            force_limit_n: None,
            requires_consent: false,
            reason: format!(
                "look at room {} for its watch (route approved by {})",
                w.room_id, w.created_by
            ),
            answers: Vec::new(),
        };
        store
            .queue()
            .enqueue(
                &plan,
                mars_storage::robots::RobotId(robot),
                &[command],
                1,
                &Actor::Watch(w.id),
            )
            .await
            .map_err(|e| e.to_string())?;
        let id = store
            .watches()
            .first_command_of(&plan)
            .await
            .map_err(|e| e.to_string())?
            .ok_or("the observe command vanished")?;
        let next = next_look(&self.state, w, now);
        store
            .watches()
            .watch_sent(
                w.id,
                id,
                now,
                next,
                &format!("sent {} to look (command {id})", ready.name),
            )
            .await
            .map_err(|e| e.to_string())?;
        self.state.wakers.wake(robot);
        self.state
            .changes
            .publish(Change::Watch { room: w.room_id });
        Ok(())
    }

    /// Records a failed look; a warning after [`FAILURES_TO_WARN`] in a row.
    async fn failed(&self, w: &WatchView, now: i64, reason: &str) -> Result<(), AppError> {
        let next = next_look(&self.state, w, now);
        let n = self
            .state
            .store
            .watches()
            .record_watch_failure(w.id, now, next, reason)
            .await?;
        tracing::warn!(watch = w.id, failures = n, "a look failed: {reason}");
        if n >= FAILURES_TO_WARN {
            self.state
                .store
                .alerts()
                .raise_alert(&Raise {
                    room_id: Some(w.room_id),
                    ..Raise::event(
                        AlertLevel::Warning,
                        format!("watch:{}", w.id),
                        "failing",
                        format!(
                            "The watch of room {} by {} failed {n} times in a row: {reason}",
                            w.room_id,
                            source(w)
                        ),
                    )
                })
                .await?;
            self.state.changes.publish(Change::Alert { alert: None });
        }
        self.state
            .changes
            .publish(Change::Watch { room: w.room_id });
        Ok(())
    }
}

/// Looks for due watches every [`TICK`], for as long as the server runs.
pub async fn run(w: Watcher) {
    let mut every = tokio::time::interval(TICK);
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        every.tick().await;
        if let Err(e) = w.tick().await {
            tracing::warn!("watching: {e}");
        }
    }
}
