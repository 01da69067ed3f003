//! Server-to-robot commands: an approved plan becomes an ordered list of
//! commands whose payloads a ROS 2 bridge maps one to one — paths as stamped
//! poses in a named frame (nav_msgs/Path), keep-out and speed zones as
//! polygons (the shape Nav2's costmap filters take), targets as objects with
//! class, score and box (vision_msgs/Detection2D). Enums are
//! `#[non_exhaustive]`: robot clients ignore kinds they do not know.

use crate::geometry::FloorPoint;
use crate::planning::action::{Action, ActionKind, Audience, Plan, UnknownCheck, ZoneKind};
use crate::scene::SceneDescription;
use crate::viewpoint::Viewpoint;
use serde::{Deserialize, Serialize};

/// Version of the command wire format.
pub const PROTOCOL_VERSION: u32 = 1;
/// The floor frame's name in commands.
pub const FLOOR_FRAME: &str = "mars_floor";

/// A header as in std_msgs/Header: where and when a message is valid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Coordinate frame.
    pub frame_id: String,
    /// When the assessment behind it was made, seconds since the Unix epoch.
    pub stamp_s: f64,
}

/// A pose on the floor: position in metres, heading in radians (geometry_msgs/PoseStamped, flattened to 2-D).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose2D {
    /// x, metres.
    pub x_m: f64,
    /// y, metres.
    pub y_m: f64,
    /// Heading, radians counter-clockwise from x.
    pub yaw_rad: f64,
}

/// nav_msgs/Path: poses in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathMsg {
    /// Frame and time.
    pub header: Header,
    /// Poses from start to goal.
    pub poses: Vec<Pose2D>,
}

/// A zone for Nav2's keepout or speed filter: a closed polygon in the floor frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ZoneMsg {
    /// Frame and time.
    pub header: Header,
    /// The zone's id in the plan.
    pub id: String,
    /// `keep_out`, or a speed limit.
    pub kind: ZoneKind,
    /// Vertices, metres.
    pub polygon: Vec<[f64; 2]>,
}

/// vision_msgs/Detection2D, reduced: the object to act on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetMsg {
    /// Object id in the scene.
    pub id: String,
    /// Class name.
    pub class_id: String,
    /// Detector score.
    pub score: f64,
    /// Box in image pixels `[xmin, ymin, xmax, ymax]`, when seen in an image.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bbox_px: Option<[f64; 4]>,
    /// Where it is on the floor, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position: Option<Pose2D>,
}

/// What a robot is asked to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "type")]
#[non_exhaustive]
pub enum CommandKind {
    /// Drive along the path to its last pose.
    Navigate {
        /// The route.
        path: PathMsg,
    },
    /// Pick up, push or bring an object.
    Manipulate {
        /// lift, push or fetch.
        action: ActionKind,
        /// The object.
        target: TargetMsg,
        /// Where it goes.
        #[serde(skip_serializing_if = "Option::is_none")]
        goal: Option<Pose2D>,
    },
    /// Lead the person along the path.
    Guide {
        /// The route.
        path: PathMsg,
    },
    /// Say or show something.
    Speak {
        /// Who it is for.
        audience: Audience,
        /// The words.
        text: String,
    },
    /// Stay still.
    Wait {
        /// How long, seconds.
        seconds: f64,
    },
    /// Tell the caregiver a person must act.
    RequestHuman {
        /// What to do.
        text: String,
    },
    /// Go to a watch's viewpoint, take a frame (RGB-D when the robot has
    /// depth) and file it as an observation naming `watch_id` and
    /// `room_id`. Queued by a watch without a plan: its route was approved
    /// once, when the watch was made.
    Observe {
        /// The watch it looks for.
        watch_id: i64,
        /// The room to file the frame in.
        room_id: i64,
        /// Where the camera stands and looks.
        viewpoint: ViewpointMsg,
    },
    /// Ask the person a question aloud and report their answer in the
    /// ack's `answer` (none when nobody answered within `wait_s`): the
    /// check a watch makes on a person it sees down or still.
    Ask {
        /// The question.
        text: String,
        /// How long to wait for an answer, seconds.
        wait_s: f64,
    },
    /// A kind this build does not know (a newer server's): a robot reads
    /// the rest of the command and skips this one, as the protocol promises.
    #[serde(other)]
    Unknown,
}

/// A camera pose in the floor frame: position and height in metres,
/// heading and downward tilt in radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ViewpointMsg {
    /// x, metres.
    pub x_m: f64,
    /// y, metres.
    pub y_m: f64,
    /// Height above the floor, metres.
    pub z_m: f64,
    /// Heading, radians counter-clockwise from x.
    pub yaw_rad: f64,
    /// Tilt, radians; positive looks down.
    pub pitch_rad: f64,
}

/// One command of an approved plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Command {
    /// Wire format version.
    pub protocol: u32,
    /// Position in the plan, from 0; the next is leased only after this one is acked.
    pub seq: u32,
    /// The plan action it carries out.
    pub action_id: String,
    /// What to do.
    pub kind: CommandKind,
    /// Zones to respect while doing it.
    pub zones: Vec<ZoneMsg>,
    /// Highest speed, metres per second.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_speed_mps: Option<f64>,
    /// Highest contact force, newtons.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub force_limit_n: Option<f64>,
    /// Ask the person and wait for a yes first.
    pub requires_consent: bool,
    /// Why, in words (shown to the person on the robot's screen).
    pub reason: String,
    /// The risks it answers.
    pub answers: Vec<String>,
}

fn pose(p: FloorPoint, towards: Option<FloorPoint>) -> Pose2D {
    let yaw = towards.map_or(0.0, |t| (t.y_m - p.y_m).atan2(t.x_m - p.x_m));
    Pose2D {
        x_m: p.x_m,
        y_m: p.y_m,
        yaw_rad: yaw,
    }
}

/// Poses along waypoints, each facing the next; the last keeps the last leg's heading.
fn path(header: &Header, points: &[FloorPoint]) -> PathMsg {
    let ahead = |i: usize| -> Option<FloorPoint> {
        match (points.get(i + 1), i.checked_sub(1).map(|j| points[j])) {
            (Some(next), _) => Some(*next),
            (None, Some(prev)) => Some(FloorPoint::new(
                2.0 * points[i].x_m - prev.x_m,
                2.0 * points[i].y_m - prev.y_m,
            )),
            (None, None) => None,
        }
    };
    let poses = points
        .iter()
        .enumerate()
        .map(|(i, p)| pose(*p, ahead(i)))
        .collect();
    PathMsg {
        header: header.clone(),
        poses,
    }
}

fn target(scene: &SceneDescription, a: &Action) -> Option<TargetMsg> {
    let o = scene.object(a.target.as_ref()?)?;
    Some(TargetMsg {
        id: o.id.to_string(),
        class_id: o.label.clone(),
        score: o.confidence.get(),
        bbox_px: o.box_px.map(Into::into),
        position: o.position().map(|p| pose(p, None)),
    })
}

/// A plan as its approval sends it to a robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Approval {
    /// The commands, in order.
    pub commands: Vec<Command>,
    /// The plan's `request_human` checks not sent: they stay questions on
    /// the caregiver's page.
    pub checks_left: Vec<String>,
}

/// What approving `whole` sends: its commands with only the checks named
/// in `keep` (`None`: all of them), starting where the scene's robot
/// stands (the origin when the scene has none), stamped with when the
/// assessment was made (`assessed_ms`, ms since the epoch) so a robot can
/// tell how old the view behind them is. A name in `keep` that is not one
/// of the plan's checks is refused.
pub fn approval(
    whole: &Plan,
    scene: &SceneDescription,
    keep: Option<&[String]>,
    assessed_ms: i64,
) -> Result<Approval, UnknownCheck> {
    let plan = match keep {
        Some(keep) => whole.keeping_checks(keep)?,
        None => whole.clone(),
    };
    let checks_left = whole
        .checks()
        .filter(|a| !plan.checks().any(|k| k.id == a.id))
        .map(|a| a.id.0.clone())
        .collect();
    let start = scene
        .robot
        .map_or(FloorPoint::new(0.0, 0.0), |r| r.position_m);
    let commands = commands_from_plan(&plan, scene, start, assessed_ms as f64 / 1000.0);
    Ok(Approval {
        commands,
        checks_left,
    })
}

/// The commands of a plan, in its order. Motion to a goal is a straight
/// two-pose path from where the previous command left the robot; a guide
/// follows the plan's path when it has one.
pub fn commands_from_plan(
    plan: &Plan,
    scene: &SceneDescription,
    robot_start: FloorPoint,
    stamp_s: f64,
) -> Vec<Command> {
    let header = Header {
        frame_id: FLOOR_FRAME.into(),
        stamp_s,
    };
    let zones: Vec<ZoneMsg> = plan
        .zones
        .iter()
        .map(|z| ZoneMsg {
            header: header.clone(),
            id: z.id.clone(),
            kind: z.kind,
            polygon: z.polygon.0.iter().map(|p| [p.x_m, p.y_m]).collect(),
        })
        .collect();
    let mut at = robot_start;
    let mut out = Vec::with_capacity(plan.actions.len());
    for a in &plan.actions {
        let kind = match a.kind {
            ActionKind::Move => {
                let Some(g) = a.goal_m else { continue };
                let k = CommandKind::Navigate {
                    path: path(&header, &[at, g]),
                };
                at = g;
                k
            }
            ActionKind::Lift | ActionKind::Push | ActionKind::Fetch => {
                let Some(t) = target(scene, a) else { continue };
                if let Some(g) = a.goal_m {
                    at = g;
                }
                CommandKind::Manipulate {
                    action: a.kind,
                    target: t,
                    goal: a.goal_m.map(|g| pose(g, None)),
                }
            }
            ActionKind::Guide => {
                let points = match &plan.path {
                    Some(p) if plan.route.as_ref().is_some_and(|r| r.who == "user") => {
                        p.waypoints.clone()
                    }
                    _ => a.goal_m.map(|g| vec![at, g]).unwrap_or_default(),
                };
                if let Some(last) = points.last() {
                    at = *last;
                }
                CommandKind::Guide {
                    path: path(&header, &points),
                }
            }
            ActionKind::Alert => CommandKind::Speak {
                audience: a.audience.unwrap_or(Audience::User),
                text: a.message.clone().unwrap_or_else(|| a.reason.clone()),
            },
            ActionKind::Wait => CommandKind::Wait {
                seconds: a.wait_s.unwrap_or(0.0),
            },
            ActionKind::RequestHuman => CommandKind::RequestHuman {
                text: a.message.clone().unwrap_or_else(|| a.reason.clone()),
            },
            // A question on the page is for the caregiver, not a robot.
            ActionKind::AskCaregiver => continue,
        };
        let mut c = Command {
            protocol: PROTOCOL_VERSION,
            seq: out.len() as u32,
            action_id: a.id.to_string(),
            kind,
            zones: zones.clone(),
            max_speed_mps: a.constraints.speed_mps,
            force_limit_n: a.constraints.force_limit_n,
            requires_consent: a.constraints.requires_consent,
            reason: a.reason.clone(),
            answers: a.answers.iter().map(|r| r.to_string()).collect(),
        };
        if let Some(v) = &scene.viewpoint {
            in_map(&mut c, v);
        }
        out.push(c);
    }
    out
}

/// A command's poses and zones moved from the floor frame into the map
/// frame of the robot that filed the view: what its navigation reads.
fn in_map(c: &mut Command, v: &Viewpoint) {
    let pose = |p: &mut Pose2D| {
        let [x, y] = v.to_map(FloorPoint::new(p.x_m, p.y_m));
        *p = Pose2D {
            x_m: x,
            y_m: y,
            yaw_rad: v.yaw_to_map(p.yaw_rad),
        };
    };
    let header = |h: &mut Header| h.frame_id.clone_from(&v.frame_id);
    match &mut c.kind {
        CommandKind::Navigate { path } | CommandKind::Guide { path } => {
            header(&mut path.header);
            path.poses.iter_mut().for_each(pose);
        }
        CommandKind::Manipulate { target, goal, .. } => {
            target.position.as_mut().map(pose);
            goal.as_mut().map(pose);
        }
        _ => {}
    }
    for z in &mut c.zones {
        header(&mut z.header);
        for p in &mut z.polygon {
            *p = v.to_map(FloorPoint::new(p[0], p[1]));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Ablation, RobotProfile, UserProfile, analyze, parse_json};

    fn doorway() -> SceneDescription {
        parse_json(
            r#"{"floor": {"extent_m": {"min_x": -2, "min_y": 0, "max_x": 2, "max_y": 4},
                          "walls": [{"from": [-2, 2], "to": [-0.45, 2]}, {"from": [0.45, 2], "to": [2, 2]}]},
                "objects": [{"id": "chair", "category": "furniture", "label": "chair", "confidence": 0.9,
                             "box_px": [10, 10, 50, 60],
                             "footprint": {"centre_m": [0, 2], "width_m": 0.5, "depth_m": 0.5}, "mass_kg": 6}],
                "passages": [{"id": "door", "kind": "doorway", "centerline": {"from": [0, 1.8], "to": [0, 2.2]},
                              "nominal_width_m": 0.9, "width_m": 0.2, "obstacles": ["chair"]}],
                "user": {"position_m": [0, 0.8], "goal_m": [0, 3.5]},
                "robot": {"position_m": [-1.5, 0.5]}}"#,
        )
        .unwrap()
    }

    /// The plan the loop proposes for a wheelchair user in `scene`.
    fn wheelchair_plan(scene: &SceneDescription) -> Plan {
        analyze(
            scene,
            &UserProfile::preset("wheelchair").unwrap(),
            &RobotProfile::default(),
            Ablation::default(),
        )
        .proposed()
        .unwrap()
        .plan
        .clone()
    }

    #[test]
    fn a_plan_becomes_ordered_commands_with_ros_shaped_payloads() {
        let scene = doorway();
        let plan = &wheelchair_plan(&scene);
        let cmds = commands_from_plan(plan, &scene, FloorPoint::new(-1.5, 0.5), 1_700_000_000.0);
        assert_eq!(cmds.len(), plan.actions.len());
        assert!(
            cmds.iter()
                .enumerate()
                .all(|(i, c)| c.seq as usize == i && c.protocol == PROTOCOL_VERSION)
        );
        // Navigate then push the chair, then guide through the door along the plan's path.
        let nav = cmds
            .iter()
            .position(|c| matches!(c.kind, CommandKind::Navigate { .. }))
            .unwrap();
        let push = cmds
            .iter()
            .position(|c| matches!(&c.kind, CommandKind::Manipulate { action: ActionKind::Push, target, .. } if target.class_id == "chair"))
            .unwrap();
        let guide = cmds
            .iter()
            .position(|c| matches!(c.kind, CommandKind::Guide { .. }))
            .unwrap();
        assert!(nav < push && push < guide);
        let CommandKind::Navigate { path } = &cmds[nav].kind else {
            unreachable!()
        };
        assert_eq!(path.header.frame_id, FLOOR_FRAME);
        assert_eq!((path.poses[0].x_m, path.poses[0].y_m), (-1.5, 0.5));
        let CommandKind::Manipulate { target, .. } = &cmds[push].kind else {
            unreachable!()
        };
        assert_eq!(target.bbox_px, Some([10.0, 10.0, 50.0, 60.0]));
        let CommandKind::Guide { path } = &cmds[guide].kind else {
            unreachable!()
        };
        assert_eq!(
            path.poses.len(),
            plan.path.as_ref().unwrap().waypoints.len()
        );
        assert!(
            cmds.iter()
                .all(|c| !c.answers.is_empty() && !c.reason.is_empty())
        );
        // The JSON a robot client reads round-trips.
        let text = serde_json::to_string(&cmds).unwrap();
        let back: Vec<Command> = serde_json::from_str(&text).unwrap();
        assert_eq!(back, cmds);
        assert!(text.contains(r#""type":"navigate""#));
    }

    #[test]
    fn a_view_a_robot_filed_gives_commands_in_its_map_frame() {
        let mut scene = doorway();
        let plan = &wheelchair_plan(&scene);
        let start = FloorPoint::new(-1.5, 0.5);
        let floor = commands_from_plan(plan, &scene, start, 0.0);
        // The camera stood at (10, 20) in the map, facing the map's -x.
        let v = Viewpoint {
            frame_id: "map".into(),
            robot_id: 7,
            captured_ms: 0,
            origin_m: [10.0, 20.0],
            heading_rad: std::f64::consts::PI,
            camera_height_m: 1.0,
        };
        scene.viewpoint = Some(v.clone());
        let map = commands_from_plan(plan, &scene, start, 0.0);
        assert_eq!(map.len(), floor.len());
        let mut poses = 0;
        for (f, m) in floor.iter().zip(&map) {
            for (fz, mz) in f.zones.iter().zip(&m.zones) {
                assert_eq!(mz.header.frame_id, "map");
                for (fp, mp) in fz.polygon.iter().zip(&mz.polygon) {
                    // Facing -x: ahead (floor y) is -x, right (floor x) is +y.
                    assert!((mp[0] - (10.0 - fp[1])).abs() < 1e-9, "{fp:?} -> {mp:?}");
                    assert!((mp[1] - (20.0 + fp[0])).abs() < 1e-9, "{fp:?} -> {mp:?}");
                }
            }
            if let (
                CommandKind::Navigate { path: fp } | CommandKind::Guide { path: fp },
                CommandKind::Navigate { path: mp } | CommandKind::Guide { path: mp },
            ) = (&f.kind, &m.kind)
            {
                assert_eq!(
                    (fp.header.frame_id.as_str(), mp.header.frame_id.as_str()),
                    (FLOOR_FRAME, "map")
                );
                for (a, b) in fp.poses.iter().zip(&mp.poses) {
                    let back = v.to_floor([b.x_m, b.y_m]);
                    assert!(back.distance(FloorPoint::new(a.x_m, a.y_m)) < 1e-9);
                    // Headings turn with the frame: floor yaw + pi - pi/2.
                    let turned = crate::viewpoint::wrap(a.yaw_rad + std::f64::consts::FRAC_PI_2);
                    assert!((crate::viewpoint::wrap(b.yaw_rad - turned)).abs() < 1e-9);
                    poses += 1;
                }
            }
        }
        assert!(poses >= 2, "the plan moves the robot");
    }

    #[test]
    fn a_robot_reads_a_command_of_a_kind_it_does_not_know() {
        let wire = r#"{"protocol": 1, "seq": 4, "action_id": "a4",
            "kind": {"type": "open_window", "window": "w-1", "angle_deg": 30},
            "zones": [], "requires_consent": false, "reason": "air the room", "answers": []}"#;
        let c: Command = serde_json::from_str(wire).expect("an unknown kind still parses");
        assert_eq!(c.kind, CommandKind::Unknown);
        assert_eq!(c.seq, 4);
        assert_eq!(c.reason, "air the room");
    }

    #[test]
    fn poses_face_along_the_path() {
        let h = Header {
            frame_id: FLOOR_FRAME.into(),
            stamp_s: 0.0,
        };
        let p = path(
            &h,
            &[
                FloorPoint::new(0.0, 0.0),
                FloorPoint::new(1.0, 0.0),
                FloorPoint::new(1.0, 1.0),
            ],
        );
        assert_eq!(p.poses[0].yaw_rad, 0.0);
        assert!((p.poses[1].yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(
            (p.poses[2].yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12,
            "the last pose keeps the last heading"
        );
    }
}
