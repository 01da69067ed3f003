//! `mars-sim`: a simulated robot for demos and end-to-end tests. It
//! long-polls the robot API, "executes" each command in a simulated world
//! (its own pose and the objects it moved), heartbeats while busy and acks.
//! `--vanish-after N` makes it disappear after leasing N commands, without
//! acking, as a robot that dies mid-command would.

use anyhow::{Context, bail};
use mars_core::command::{CommandKind, Pose2D};
use mars_wire::{
    AckOutcome, AckRequest, Feedback, HeartbeatRequest, Lease, Pose2, RobotMode, StateReport,
};
use std::collections::BTreeMap;
use std::io::Write;
use std::time::Duration;

/// Arguments of `mars-sim`.
#[derive(Debug, clap::Args)]
pub struct RobotArgs {
    /// The server, e.g. http://127.0.0.1:8080.
    #[arg(long)]
    pub server: String,
    /// This robot's token (from `mars add-robot`).
    #[arg(long, env = "MARS_ROBOT_TOKEN")]
    pub token: String,
    /// Stop after this many empty long polls (0: never).
    #[arg(long, default_value_t = 0)]
    pub idle_polls: u32,
    /// Seconds each long poll waits.
    #[arg(long, default_value_t = 5)]
    pub wait_s: u64,
    /// Simulated seconds per real second (a 10 s wait takes 0.1 s at 100).
    #[arg(long, default_value_t = 100.0)]
    pub speed: f64,
    /// Exit without acking after leasing this many commands.
    #[arg(long)]
    pub vanish_after: Option<u32>,
    /// Before polling, file what the robot's camera sees in the simulated
    /// doorway world (`mars_sim::world`): an RGB-D frame whose doorway is
    /// 0.80 m wide.
    #[arg(long, conflicts_with = "observe")]
    pub observe_world: bool,
    /// Before polling, file this observation: a photo, or a SUN RGB-D frame
    /// folder (image/*.jpg, depth_bfx/ or depth/*.png, intrinsics.txt).
    #[arg(long)]
    pub observe: Option<std::path::PathBuf>,
    /// The camera's pose for --observe, in the robot's map: x,y,z in metres, yaw and downward pitch in degrees.
    #[arg(long, default_value = "0,0,1.2,0,15", value_parser = camera_pose)]
    pub camera: mars_wire::CameraPose,
    /// The room the observation shows (an id from the dashboard's rooms).
    #[arg(long)]
    pub room: Option<i64>,
    /// The camera's frame for a watch's `observe` commands: a photo, read
    /// anew at each one (what it shows may change between them).
    #[arg(long)]
    pub frames: Option<std::path::PathBuf>,
    /// What the person answers an `ask` command; without it nobody answers.
    #[arg(long)]
    pub answer: Option<String>,
}

fn camera_pose(text: &str) -> Result<mars_wire::CameraPose, String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|p| p.trim().parse::<f64>().map_err(|e| format!("{p:?}: {e}")))
        .collect::<Result<_, _>>()?;
    let [x_m, y_m, z_m, yaw, pitch] = v[..] else {
        return Err(format!(
            "five numbers x,y,z,yaw_deg,pitch_deg; got {}",
            v.len()
        ));
    };
    Ok(mars_wire::CameraPose {
        x_m,
        y_m,
        z_m,
        yaw_rad: yaw.to_radians(),
        pitch_rad: pitch.to_radians(),
    })
}

/// Milliseconds since the Unix epoch (0 on a clock set before it).
fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
}

/// An observation to file: its JSON and its parts' bytes.
struct ToFile {
    observation: mars_wire::Observation,
    photo: (String, Vec<u8>),
    depth: Option<Vec<u8>>,
}

/// The doorway world's frame, as the robot's camera sees it.
fn world_observation(room: Option<i64>) -> ToFile {
    use crate::world::BoxWorld;
    let cam = BoxWorld::doorway_camera();
    let frame = BoxWorld::doorway().render(&cam);
    ToFile {
        observation: mars_wire::Observation {
            watch_id: None,
            room_id: room,
            captured_ms: now_ms(),
            frame_id: "map".into(),
            camera: cam.pose,
            robot: BoxWorld::doorway_robot(),
            intrinsics: Some(cam.matrix()),
            depth: Some(mars_wire::ObservationDepth {
                intrinsics: cam.matrix(),
                encoding: mars_wire::DepthEncoding::Mm,
                scale: None,
            }),
        },
        photo: ("world.png".into(), frame.rgb_png()),
        depth: Some(frame.depth_png()),
    }
}

/// The only file in `dir` ending in `ext`.
fn only_file(dir: &std::path::Path, ext: &str) -> anyhow::Result<std::path::PathBuf> {
    let mut found: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case(ext)))
        .collect();
    found.sort();
    found
        .into_iter()
        .next()
        .with_context(|| format!("no .{ext} file in {}", dir.display()))
}

/// A photo, or a SUN RGB-D frame folder with its depth and camera matrix.
fn file_observation(a: &RobotArgs, path: &std::path::Path) -> anyhow::Result<ToFile> {
    let mut observation = mars_wire::Observation {
        watch_id: None,
        room_id: a.room,
        captured_ms: now_ms(),
        frame_id: "map".into(),
        camera: a.camera,
        robot: Pose2 {
            x_m: a.camera.x_m,
            y_m: a.camera.y_m,
            yaw_rad: a.camera.yaw_rad,
        },
        intrinsics: None,
        depth: None,
    };
    if !path.is_dir() {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        return Ok(ToFile {
            observation,
            photo: (path.display().to_string(), bytes),
            depth: None,
        });
    }
    let photo = only_file(&path.join("image"), "jpg")?;
    let depth_dir = if path.join("depth_bfx").is_dir() {
        path.join("depth_bfx")
    } else {
        path.join("depth")
    };
    let depth = only_file(&depth_dir, "png")?;
    let k_text = std::fs::read_to_string(path.join("intrinsics.txt"))
        .with_context(|| format!("reading {}/intrinsics.txt", path.display()))?;
    let k: Vec<f64> = k_text
        .split_whitespace()
        .map(str::parse)
        .collect::<Result<_, _>>()
        .context("intrinsics.txt: nine numbers")?;
    let k: [f64; 9] = k
        .try_into()
        .map_err(|v: Vec<f64>| anyhow::anyhow!("intrinsics.txt: nine numbers, not {}", v.len()))?;
    observation.intrinsics = Some(k);
    observation.depth = Some(mars_wire::ObservationDepth {
        intrinsics: k,
        encoding: mars_wire::DepthEncoding::Sunrgbd,
        scale: None,
    });
    Ok(ToFile {
        observation,
        photo: (
            photo.display().to_string(),
            std::fs::read(&photo).with_context(|| format!("reading {}", photo.display()))?,
        ),
        depth: Some(std::fs::read(&depth).with_context(|| format!("reading {}", depth.display()))?),
    })
}

/// A client for filing observations: an analysis takes a while, longer
/// than a poll's timeout.
fn slow_client() -> anyhow::Result<reqwest::blocking::Client> {
    reqwest::blocking::Client::builder()
        .timeout(Duration::from_secs(120))
        .build()
        .context("building the HTTP client")
}

/// The frame a watch's `observe` command asked for: `--frames` as it is
/// now, taken from the command's viewpoint.
fn watch_frame(
    a: &RobotArgs,
    watch_id: i64,
    room_id: i64,
    v: &mars_core::command::ViewpointMsg,
) -> anyhow::Result<ToFile> {
    let path = a
        .frames
        .as_deref()
        .context("this robot has no camera frames (--frames)")?;
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(ToFile {
        observation: mars_wire::Observation {
            watch_id: Some(watch_id),
            room_id: Some(room_id),
            captured_ms: now_ms(),
            frame_id: "map".into(),
            camera: mars_wire::CameraPose {
                x_m: v.x_m,
                y_m: v.y_m,
                z_m: v.z_m,
                yaw_rad: v.yaw_rad,
                pitch_rad: v.pitch_rad,
            },
            robot: Pose2 {
                x_m: v.x_m,
                y_m: v.y_m,
                yaw_rad: v.yaw_rad,
            },
            intrinsics: None,
            depth: None,
        },
        photo: (path.display().to_string(), bytes),
        depth: None,
    })
}

/// Files an observation; writes what became of it to `log`.
fn file(
    log: &mut dyn Write,
    client: &reqwest::blocking::Client,
    base: &str,
    token: &str,
    o: ToFile,
) -> anyhow::Result<()> {
    use reqwest::blocking::multipart::{Form, Part};
    let json = serde_json::to_string(&o.observation).context("the observation's JSON")?;
    let mut form = Form::new()
        .part(
            "observation",
            Part::text(json).mime_str("application/json")?,
        )
        .part("photo", Part::bytes(o.photo.1).file_name(o.photo.0.clone()));
    if let Some(d) = o.depth {
        form = form.part("depth", Part::bytes(d).file_name("depth.png"));
    }
    let res = client
        .post(format!("{base}/api/v1/robot/observations"))
        .bearer_auth(token)
        .multipart(form)
        .send()
        .context("filing the observation")?;
    match res.status().as_u16() {
        201 => {
            let a: mars_wire::ObservationAnswer =
                res.json().context("reading the observation's answer")?;
            writeln!(
                log,
                "robot: observation of {} filed: analysis {}{}, {} risks ({} High), {} things not checked, plan {}",
                o.photo.0,
                a.analysis_id,
                if a.unchanged {
                    " (unchanged: no model ran)"
                } else {
                    ""
                },
                a.risks,
                a.high_risks,
                a.unresolved,
                a.plan_id.as_deref().unwrap_or("none")
            )?;
            Ok(())
        }
        202 => {
            let q: mars_wire::ObservationQueued =
                res.json().context("reading the observation's answer")?;
            writeln!(
                log,
                "robot: observation of {} filed: queued for analysis as job {}",
                o.photo.0, q.job_id
            )?;
            Ok(())
        }
        401 => bail!("the server refused this robot's token"),
        s => bail!(
            "the observation was refused ({s}): {}",
            res.text().unwrap_or_default()
        ),
    }
}

/// The robot's simulated world.
#[derive(Debug, Default)]
struct World {
    pose: Option<Pose2D>,
    moved: BTreeMap<String, Pose2D>,
}

impl World {
    /// Carries out a command; returns what happened, in words, and its simulated duration.
    fn execute(&mut self, kind: &CommandKind) -> (String, f64) {
        match kind {
            CommandKind::Navigate { path } | CommandKind::Guide { path } => {
                let len: f64 = path
                    .poses
                    .windows(2)
                    .map(|w| (w[1].x_m - w[0].x_m).hypot(w[1].y_m - w[0].y_m))
                    .sum();
                self.pose = path.poses.last().copied().or(self.pose);
                let verb = if matches!(kind, CommandKind::Guide { .. }) {
                    "guided"
                } else {
                    "drove"
                };
                (
                    format!("{verb} {len:.2} m along {} poses", path.poses.len()),
                    len / 0.5,
                )
            }
            CommandKind::Manipulate {
                action,
                target,
                goal,
            } => {
                if let Some(g) = goal {
                    self.moved.insert(target.id.clone(), *g);
                    self.pose = Some(*g);
                }
                (
                    format!("{action} {} ({})", target.id, target.class_id),
                    15.0,
                )
            }
            CommandKind::Speak { text, .. } => (format!("said: {text}"), 3.0),
            CommandKind::Wait { seconds } => (format!("waited {seconds:.0} s"), *seconds),
            CommandKind::RequestHuman { text } => (format!("asked a person: {text}"), 1.0),
            CommandKind::Observe {
                viewpoint, room_id, ..
            } => {
                self.pose = Some(Pose2D {
                    x_m: viewpoint.x_m,
                    y_m: viewpoint.y_m,
                    yaw_rad: viewpoint.yaw_rad,
                });
                (
                    format!(
                        "went to ({:.2}, {:.2}) and looked at room {room_id}",
                        viewpoint.x_m, viewpoint.y_m
                    ),
                    5.0,
                )
            }
            CommandKind::Ask { text, wait_s } => (format!("asked: {text}"), *wait_s),
            // A newer server's kind (`Unknown`), or one this build has no arm for.
            _ => (
                "skipped a command kind this robot does not know".into(),
                0.0,
            ),
        }
    }
}

/// Feedback on `kind` with `done` (0..1) of its `sim_s` simulated seconds
/// behind it: time left, and for a route the distance left and the pose
/// that far along it.
fn feedback(kind: &CommandKind, done: f64, sim_s: f64) -> Feedback {
    let done = done.clamp(0.0, 1.0);
    let mut f = Feedback {
        estimated_time_remaining_s: Some(sim_s * (1.0 - done)),
        ..Feedback::default()
    };
    if let CommandKind::Navigate { path } | CommandKind::Guide { path } = kind {
        let legs: Vec<(Pose2D, Pose2D, f64)> = path
            .poses
            .windows(2)
            .map(|w| (w[0], w[1], (w[1].x_m - w[0].x_m).hypot(w[1].y_m - w[0].y_m)))
            .collect();
        let len: f64 = legs.iter().map(|l| l.2).sum();
        let mut at = len * done;
        f.distance_remaining_m = Some(len - at);
        f.current_pose = path.poses.first().map(|p| Pose2 {
            x_m: p.x_m,
            y_m: p.y_m,
            yaw_rad: p.yaw_rad,
        });
        for (a, b, d) in legs {
            if d <= 0.0 {
                continue;
            }
            let k = (at / d).min(1.0);
            f.current_pose = Some(Pose2 {
                x_m: a.x_m + k * (b.x_m - a.x_m),
                y_m: a.y_m + k * (b.y_m - a.y_m),
                yaw_rad: (b.y_m - a.y_m).atan2(b.x_m - a.x_m),
            });
            if at <= d {
                break;
            }
            at -= d;
        }
    }
    f
}

/// Runs the simulated robot, writing what it does to `log` a line each,
/// until it is idle for `--idle-polls` polls or vanishes.
pub fn run(a: &RobotArgs, log: &mut dyn Write) -> anyhow::Result<()> {
    let client = reqwest::blocking::Client::builder()
        .timeout(Duration::from_secs(a.wait_s + 10))
        .build()
        .context("building the HTTP client")?;
    let base = a.server.trim_end_matches('/');
    let observation = match &a.observe {
        Some(path) => Some(file_observation(a, path)?),
        None if a.observe_world => Some(world_observation(a.room)),
        None => None,
    };
    if let Some(o) = observation {
        file(log, &slow_client()?, base, &a.token, o)?;
    }
    let mut world = World::default();
    let (mut idle, mut leased) = (0u32, 0u32);
    // Its state before each poll and each command: the server shows it
    // online, and "connection lost" once it goes silent.
    let report = |mode: RobotMode| -> anyhow::Result<()> {
        let res = client
            .post(format!("{base}/api/v1/robot/state"))
            .bearer_auth(&a.token)
            .json(&StateReport {
                mode,
                battery_pct: None,
            })
            .send()
            .context("reporting the robot's state")?;
        match res.status().as_u16() {
            200 => Ok(()),
            401 => bail!("the server refused this robot's token"),
            s => bail!(
                "unexpected answer {s} to a state report: {}",
                res.text().unwrap_or_default()
            ),
        }
    };
    loop {
        report(RobotMode::Idle)?;
        let res = client
            .post(format!("{base}/api/v1/robot/lease?wait_s={}", a.wait_s))
            .bearer_auth(&a.token)
            .send()
            .with_context(|| format!("polling {base}"))?;
        match res.status().as_u16() {
            204 => {
                idle += 1;
                if a.idle_polls > 0 && idle >= a.idle_polls {
                    report(RobotMode::Offline)?;
                    writeln!(log, "robot: idle, stopping")?;
                    return Ok(());
                }
                continue;
            }
            200 => idle = 0,
            401 => bail!("the server refused this robot's token"),
            429 => {
                // Polling faster than the server takes: its Retry-After.
                let s = res
                    .headers()
                    .get(reqwest::header::RETRY_AFTER)
                    .and_then(|v| v.to_str().ok())
                    .and_then(|v| v.parse().ok())
                    .unwrap_or(1u64);
                std::thread::sleep(Duration::from_secs(s.min(30)));
                continue;
            }
            423 => {
                // Emergency stop: hold still and ask again later.
                writeln!(log, "robot: emergency stop: holding still")?;
                std::thread::sleep(Duration::from_secs(1));
                continue;
            }
            s => bail!(
                "unexpected answer {s} from {base}: {}",
                res.text().unwrap_or_default()
            ),
        }
        let l: Lease = res.json().context("reading the leased command")?;
        leased += 1;
        if a.vanish_after.is_some_and(|n| leased >= n) {
            writeln!(
                log,
                "robot: vanishing with command {} (attempt {}) unacked",
                l.id, l.attempt
            )?;
            return Ok(());
        }
        report(RobotMode::Executing)?;
        let (what, sim_s) = world.execute(&l.command.kind);
        // Simulated time, heartbeating every second of real time.
        let total = Duration::from_secs_f64((sim_s / a.speed.max(1.0)).min(30.0));
        let mut left = total;
        let mut stopped = None;
        while !left.is_zero() {
            let step = left.min(Duration::from_secs(1));
            std::thread::sleep(step);
            left -= step;
            if !left.is_zero() {
                let hb = client
                    .post(format!("{base}/api/v1/robot/commands/{}/heartbeat", l.id))
                    .bearer_auth(&a.token)
                    .json(&HeartbeatRequest {
                        lease_token: l.lease_token.clone(),
                        feedback: Some(feedback(
                            &l.command.kind,
                            1.0 - left.as_secs_f64() / total.as_secs_f64(),
                            sim_s,
                        )),
                    })
                    .send()
                    .context("heartbeat")?;
                if hb.status().as_u16() == 409 {
                    // Cancelled or emergency-stopped: stop now, do not ack.
                    stopped = Some(hb.text().unwrap_or_default());
                    break;
                }
            }
        }
        if let Some(why) = stopped {
            // Confirm it stopped, as a ROS 2 action server confirms a cancel.
            let confirm = client
                .post(format!("{base}/api/v1/robot/commands/{}/ack", l.id))
                .bearer_auth(&a.token)
                .json(&AckRequest {
                    answer: None,
                    lease_token: l.lease_token.clone(),
                    outcome: AckOutcome::Canceled,
                    reason: None,
                })
                .send()
                .context("confirming a cancel")?;
            writeln!(
                log,
                "robot: command {} stopped: {why} -> confirmed {}",
                l.id,
                confirm.status().as_u16()
            )?;
            continue;
        }
        let (outcome, reason, answer) = match &l.command.kind {
            CommandKind::Observe {
                watch_id,
                room_id,
                viewpoint,
            } => match watch_frame(a, *watch_id, *room_id, viewpoint)
                .and_then(|o| file(log, &slow_client()?, base, &a.token, o))
            {
                Ok(()) => (AckOutcome::Succeeded, None, None),
                Err(e) => (AckOutcome::Failed, Some(format!("{e:#}")), None),
            },
            CommandKind::Ask { .. } => (AckOutcome::Succeeded, None, a.answer.clone()),
            _ => (AckOutcome::Succeeded, None, None),
        };
        let ack = client
            .post(format!("{base}/api/v1/robot/commands/{}/ack", l.id))
            .bearer_auth(&a.token)
            .json(&AckRequest {
                answer,
                lease_token: l.lease_token.clone(),
                outcome,
                reason,
            })
            .send()
            .context("ack")?;
        writeln!(
            log,
            "robot: command {} seq {} of {} attempt {}: {what} -> ack {}",
            l.id,
            l.command.seq,
            l.plan_id,
            l.attempt,
            ack.status().as_u16()
        )?;
    }
}
