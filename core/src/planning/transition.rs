//! The planner's state model s_{i+1} = delta(s_i, a_i): where the robot,
//! the person and every object are after each action. It rejects orders that
//! cannot happen (pushing what the robot cannot reach, guiding through a
//! passage that is still blocked) and yields each action's distance d_i.

use crate::geometry::{FloorPoint, Polygon, Segment};
use crate::planning::action::{Action, ActionKind};
use crate::robot::RobotProfile;
use crate::scene::{Id, SceneDescription};
use crate::space::costmap::Costmap;
use crate::space::scene_grid::GridRequest;
use std::collections::BTreeMap;

/// What does not change while a plan runs.
#[derive(Debug, Clone, Copy)]
pub struct World<'a> {
    /// The scene as perceived.
    pub scene: &'a SceneDescription,
    /// The robot.
    pub robot: &'a RobotProfile,
    /// Half the person's width: their route is inflated by it, metres.
    pub user_radius_m: f64,
    /// Keep-out zones of the plan.
    pub keep_out: &'a [Polygon],
    /// Grids and paths of this analysis.
    pub costmap: &'a Costmap<'a>,
}

/// Slack on reach checks, metres.
const REACH_SLACK_M: f64 = 0.1;

/// Where everything is between two actions.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// The robot, metres.
    pub robot_at: FloorPoint,
    /// The person, metres, when known.
    pub user_at: Option<FloorPoint>,
    /// Objects whose position changed, metres.
    pub moved: BTreeMap<Id, FloorPoint>,
}

/// An action that cannot follow the state before it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransitionError {
    /// The target is not an object of the scene.
    #[error("action {action} targets {target:?}, which is not in the scene")]
    UnknownObject {
        /// The action.
        action: String,
        /// Its target.
        target: String,
    },
    /// An action that needs a target or goal lacks it.
    #[error("action {action} ({kind}) needs a {missing}")]
    Missing {
        /// The action.
        action: String,
        /// Its kind.
        kind: ActionKind,
        /// What is missing.
        missing: &'static str,
    },
    /// The robot is too far from the object to handle it.
    #[error(
        "action {action}: the robot is {distance_m:.2} m from {target}, beyond its reach of {reach_m:.2} m; move there first"
    )]
    OutOfReach {
        /// The action.
        action: String,
        /// Its target.
        target: String,
        /// Robot to object centre, metres.
        distance_m: f64,
        /// Reach, metres.
        reach_m: f64,
    },
    /// Guiding along a route that does not exist in this state.
    #[error("action {action} guides the user, but {reason}")]
    NoRoute {
        /// The action.
        action: String,
        /// Why there is no route.
        reason: String,
    },
    /// Guiding through a passage that still has obstacles in it.
    #[error(
        "action {action} guides through passage {passage}, which {obstacles:?} still block; clear it first"
    )]
    PassageBlocked {
        /// The action.
        action: String,
        /// The passage.
        passage: String,
        /// What is still in it.
        obstacles: Vec<String>,
    },
}

impl State {
    /// The state before the first action.
    pub fn initial(scene: &SceneDescription, robot_at: FloorPoint) -> Self {
        State {
            robot_at,
            user_at: scene.user_position(),
            moved: BTreeMap::new(),
        }
    }

    /// Where an object is now.
    pub fn position_of(&self, scene: &SceneDescription, id: &Id) -> Option<FloorPoint> {
        self.moved
            .get(id)
            .copied()
            .or_else(|| scene.object(id)?.position())
    }
}

/// delta: applies one action. Returns the new state and d_i in metres.
pub fn step(w: &World<'_>, s: &State, a: &Action) -> Result<(State, f64), TransitionError> {
    let (scene, robot) = (w.scene, w.robot);
    let mut next = s.clone();
    let need_goal = || {
        a.goal_m.ok_or(TransitionError::Missing {
            action: a.id.to_string(),
            kind: a.kind,
            missing: "goal position",
        })
    };
    let target = || -> Result<(Id, FloorPoint, f64), TransitionError> {
        let id = a.target.clone().ok_or(TransitionError::Missing {
            action: a.id.to_string(),
            kind: a.kind,
            missing: "target object",
        })?;
        let o = scene
            .object(&id)
            .ok_or_else(|| TransitionError::UnknownObject {
                action: a.id.to_string(),
                target: id.to_string(),
            })?;
        let at = s.position_of(scene, &id).ok_or(TransitionError::Missing {
            action: a.id.to_string(),
            kind: a.kind,
            missing: "target with a floor position",
        })?;
        let half = o
            .footprint
            .map_or(0.0, |f| f.width_m.get().hypot(f.depth_m.get()) / 2.0);
        Ok((id, at, half))
    };
    let reach = |at: FloorPoint, half: f64, id: &Id| -> Result<(), TransitionError> {
        let d = s.robot_at.distance(at);
        let r = robot.radius_m.get() + robot.arm_reach_m.get() + half + REACH_SLACK_M;
        if d > r {
            return Err(TransitionError::OutOfReach {
                action: a.id.to_string(),
                target: id.to_string(),
                distance_m: d,
                reach_m: r,
            });
        }
        Ok(())
    };
    let d = match a.kind {
        ActionKind::Move => {
            let g = need_goal()?;
            next.robot_at = g;
            s.robot_at.distance(g)
        }
        ActionKind::Push | ActionKind::Lift => {
            let (id, at, half) = target()?;
            let g = need_goal()?;
            reach(at, half, &id)?;
            next.moved.insert(id, g);
            next.robot_at = g;
            s.robot_at.distance(at) + at.distance(g)
        }
        ActionKind::Fetch => {
            let (id, at, half) = target()?;
            reach(at, half, &id)?;
            let g = a.goal_m.or(s.user_at).ok_or(TransitionError::Missing {
                action: a.id.to_string(),
                kind: a.kind,
                missing: "goal or a known user position",
            })?;
            next.moved.insert(id, g);
            next.robot_at = g;
            s.robot_at.distance(at) + at.distance(g)
        }
        ActionKind::Guide => {
            let g = need_goal()?;
            let from = s.user_at.unwrap_or(s.robot_at);
            let walk = Segment { from, to: g };
            // The route must exist with objects where they are now.
            let exclude = scene.user_and_aids();
            let moved: Vec<(Id, FloorPoint)> =
                s.moved.iter().map(|(k, v)| (k.clone(), *v)).collect();
            let cover = [from, g];
            let req = GridRequest {
                exclude: &exclude,
                moved: &moved,
                keep_out: w.keep_out,
                cover: &cover,
            };
            if let Err(e) = w.costmap.path(&req, from, g, w.user_radius_m) {
                // Name the passage when one on the way still holds its obstacles.
                for p in &scene.passages {
                    let corridor = p.centerline.corridor(p.nominal_width_m.get());
                    let untouched: Vec<String> = p
                        .obstacles
                        .iter()
                        .filter(|id| !s.moved.contains_key(*id))
                        .map(|i| i.to_string())
                        .collect();
                    if corridor.intersects_segment(&walk) && !untouched.is_empty() {
                        return Err(TransitionError::PassageBlocked {
                            action: a.id.to_string(),
                            passage: p.id.to_string(),
                            obstacles: untouched,
                        });
                    }
                }
                return Err(TransitionError::NoRoute {
                    action: a.id.to_string(),
                    reason: e.to_string(),
                });
            }
            next.user_at = Some(g);
            next.robot_at = g;
            s.robot_at.distance(from) + from.distance(g)
        }
        ActionKind::Alert
        | ActionKind::Wait
        | ActionKind::RequestHuman
        | ActionKind::AskCaregiver => 0.0,
    };
    Ok((next, d))
}

/// Runs a whole sequence, returning every state (the first is `start`) and each d_i.
pub fn simulate(
    world: &World<'_>,
    start: State,
    actions: &[Action],
) -> Result<(Vec<State>, Vec<f64>), TransitionError> {
    let mut states = Vec::with_capacity(actions.len() + 1);
    let mut dists = Vec::with_capacity(actions.len());
    let mut cur = start;
    for a in actions {
        let (next, d) = step(world, &cur, a)?;
        states.push(std::mem::replace(&mut cur, next));
        dists.push(d);
    }
    states.push(cur);
    Ok((states, dists))
}
