//! Random interleavings of the queue's requests give the same outcomes when
//! they are batched as when they run one at a time, on SQLite and on
//! PostgreSQL. Each case is a list of rounds; a round holds at most one
//! request per robot (leases, heartbeats, acks, cancels, retries and skips,
//! emergency stops and resumes, token rotations). The same case runs twice
//! on fresh robots of each store: once with each round's requests awaited
//! together, so the SQLite writer fuses them into one transaction and the
//! PostgreSQL batcher into one statement, and once awaited one after the
//! other in robot order. A robot sees only its own commands, so the order
//! within a round cannot change what any request answers: every answer,
//! and every command's and plan's status at the end, must be the same, and
//! the same on both backends.

use mars_storage::Actor;
use mars_storage::Store;
use mars_storage::queue::{Leased, Outcome, QueueError};
use mars_storage::robots::{Presented, RobotId, Token};
use mars_storage::testing::{doorway_report, draft_plan, rand_suffix, stores};
use proptest::prelude::*;

/// Robots per case.
const ROBOTS: usize = 3;
/// Approved plans per robot, queued in this order.
const PLANS: usize = 2;

/// One robot's request in a round.
#[derive(Debug, Clone)]
enum Op {
    /// Lease its next command.
    Lease,
    /// Heartbeat the command it holds (its last lease).
    Heartbeat,
    /// Heartbeat the command it holds with a lease token it never had.
    ForeignHeartbeat,
    /// Ack the command it holds.
    Ack(Ack),
    /// Repeat its last ack.
    AckAgain,
    /// A caregiver cancels its plan `k`.
    Cancel(usize),
    /// A caregiver retries (true) or skips the failed command of plan `k`.
    Resolve(usize, bool),
    /// An emergency stop of the robot.
    Stop,
    /// The stop lifted.
    Resume,
    /// An administrator rotates its token: it keeps presenting the old one.
    Rotate,
    /// It presents its current token again.
    SignIn,
}

/// An ack's outcome.
#[derive(Debug, Clone, Copy)]
enum Ack {
    Succeeded,
    Failed,
    Canceled,
}

impl Ack {
    fn outcome(self) -> Outcome {
        match self {
            Ack::Succeeded => Outcome::Succeeded,
            Ack::Failed => Outcome::Failed("blocked".into()),
            Ack::Canceled => Outcome::Canceled,
        }
    }
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        6 => Just(Op::Lease),
        2 => Just(Op::Heartbeat),
        1 => Just(Op::ForeignHeartbeat),
        3 => Just(Op::Ack(Ack::Succeeded)),
        1 => Just(Op::Ack(Ack::Failed)),
        1 => Just(Op::Ack(Ack::Canceled)),
        1 => Just(Op::AckAgain),
        1 => (0..PLANS).prop_map(Op::Cancel),
        1 => (0..PLANS, any::<bool>()).prop_map(|(k, r)| Op::Resolve(k, r)),
        1 => Just(Op::Stop),
        1 => Just(Op::Resume),
        1 => Just(Op::Rotate),
        1 => Just(Op::SignIn),
    ]
}

/// A case: rounds of at most one request per robot (`None`: it is quiet).
fn case() -> impl Strategy<Value = Vec<Vec<Option<Op>>>> {
    prop::collection::vec(
        prop::collection::vec(prop::option::weighted(0.8, op()), ROBOTS),
        1..14,
    )
}

/// What a robot holds between its requests.
struct Robot {
    id: RobotId,
    plans: Vec<String>,
    /// The token it presents (stale after a rotation until it signs in).
    presented: Presented,
    /// Its newest token.
    token: Token,
    leased: Option<Leased>,
    last_ack: Option<(i64, String, Ack)>,
}

/// An answer with what differs between runs left out (ids, tokens, times).
fn error(e: &QueueError) -> String {
    match e {
        QueueError::NotFound(_) => "not found".into(),
        QueueError::StaleLease(_) => "stale lease".into(),
        QueueError::Conflict { recorded, .. } => format!("conflict with {recorded}"),
        QueueError::Cancelled { .. } => "cancelled".into(),
        QueueError::Stopped { .. } => "stopped".into(),
        QueueError::AlreadyQueued(_) => "already queued".into(),
        QueueError::Unauthorized => "unauthorized".into(),
        QueueError::Store(e) => panic!("storage failed: {e}"),
    }
}

/// Runs one robot's request; its answer.
async fn run(s: &Store, r: &mut Robot, op: &Op) -> String {
    const LEASE_MS: i64 = 600_000;
    let k_of = |plans: &[String], id: &str| plans.iter().position(|p| p == id);
    match op {
        Op::Lease => match s.queue().lease_as(&r.presented, LEASE_MS, i64::MAX).await {
            Ok(Some(l)) => {
                let answer = format!(
                    "leased plan {:?} seq {} attempt {}",
                    k_of(&r.plans, &l.plan_id),
                    l.seq,
                    l.attempt
                );
                r.leased = Some(l);
                answer
            }
            Ok(None) => "nothing".into(),
            Err(e) => error(&e),
        },
        Op::Heartbeat | Op::ForeignHeartbeat => {
            let Some(l) = &r.leased else {
                return "holds nothing".into();
            };
            let token = match op {
                Op::Heartbeat => l.lease_token.clone(),
                _ => "0".repeat(32),
            };
            match s
                .queue()
                .heartbeat_as(&r.presented, l.id, &token, LEASE_MS, None)
                .await
            {
                Ok(_) => "extended".into(),
                Err(e) => error(&e),
            }
        }
        Op::Ack(a) => {
            let Some(l) = &r.leased else {
                return "holds nothing".into();
            };
            let answer = match s
                .queue()
                .ack_as(&r.presented, l.id, &l.lease_token, &a.outcome())
                .await
            {
                Ok(done) => format!("{done:?}"),
                Err(e) => error(&e),
            };
            r.last_ack = Some((l.id, l.lease_token.clone(), *a));
            answer
        }
        Op::AckAgain => {
            let Some((id, token, a)) = &r.last_ack else {
                return "acked nothing".into();
            };
            match s
                .queue()
                .ack_as(&r.presented, *id, token, &a.outcome())
                .await
            {
                Ok(done) => format!("{done:?}"),
                Err(e) => error(&e),
            }
        }
        Op::Cancel(k) => match s
            .plans()
            .cancel_plan(&r.plans[*k], &Actor::from("caregiver:1"))
            .await
        {
            Ok(p) => format!("cancelled: {:?}", p.status),
            Err(e) => format!("refused: {}", plan_error(&e, &r.plans[*k])),
        },
        Op::Resolve(k, retry) => {
            match s
                .plans()
                .resolve_failed(&r.plans[*k], *retry, &Actor::from("caregiver:1"))
                .await
            {
                Ok(p) => format!("resolved: {:?}", p.status),
                Err(e) => format!("refused: {}", plan_error(&e, &r.plans[*k])),
            }
        }
        Op::Stop => format!(
            "stopped {:?}",
            s.robots()
                .emergency_stop(r.id, &Actor::from("caregiver:1"))
                .await
                .expect("stop")
        ),
        Op::Resume => format!(
            "resumed {:?}",
            s.robots()
                .resume_robot(r.id, &Actor::from("caregiver:1"))
                .await
                .expect("resume")
        ),
        Op::Rotate => {
            let (_, token) = s
                .robots()
                .rotate_robot_token(r.id, &Actor::from("admin:1"))
                .await
                .expect("rotate")
                .expect("the robot");
            r.token = token;
            "rotated".into()
        }
        Op::SignIn => match s
            .robots()
            .present_robot_token(&r.token)
            .await
            .expect("present")
        {
            Some(p) => {
                r.presented = p;
                "signed in".into()
            }
            None => "refused".into(),
        },
    }
}

/// A refused caregiver request, with the plan's id (which differs between
/// runs) left out.
fn plan_error(e: &mars_storage::plans::PlanError, id: &str) -> String {
    if let mars_storage::plans::PlanError::Store(e) = e {
        panic!("storage failed: {e}");
    }
    e.to_string().replace(id, "P")
}

/// Fresh robots on `s`, each with `PLANS` approved plans of the doorway
/// fixture (several commands each), queued in order.
async fn fleet(s: &Store, tag: &str) -> Vec<Robot> {
    let report = doorway_report();
    let mut out = Vec::new();
    for i in 0..ROBOTS {
        let (id, token) = s
            .robots()
            .register_robot(&format!("{tag}-{i}"))
            .await
            .expect("robot");
        let mut plans = Vec::new();
        for _ in 0..PLANS {
            let plan = draft_plan(s, &report, None).await;
            mars_storage::testing::approve(s, &plan, id, None, &Actor::from("caregiver:1"), 2)
                .await
                .expect("approve");
            plans.push(plan);
        }
        let presented = s
            .robots()
            .present_robot_token(&token)
            .await
            .expect("present")
            .expect("its robot");
        out.push(Robot {
            id,
            plans,
            presented,
            token,
            leased: None,
            last_ack: None,
        });
    }
    out
}

/// Every answer in order, then each plan's status and its commands'.
async fn outcomes(s: &Store, rounds: &[Vec<Option<Op>>], batched: bool) -> Vec<String> {
    let mut robots = fleet(s, &format!("{}-{}", batched, rand_suffix())).await;
    let mut log = Vec::new();
    for (n, round) in rounds.iter().enumerate() {
        let answers: Vec<Option<String>> = if batched {
            let requests = robots.iter_mut().zip(round).map(|(r, op)| async move {
                match op {
                    Some(op) => Some(run(s, r, op).await),
                    None => None,
                }
            });
            // Awaited together: each submits its request before any is
            // answered, so the queue's writer or batcher sees them all.
            futures_util::future::join_all(requests).await
        } else {
            let mut out = Vec::new();
            for (r, op) in robots.iter_mut().zip(round) {
                out.push(match op {
                    Some(op) => Some(run(s, r, op).await),
                    None => None,
                });
            }
            out
        };
        for (i, (a, op)) in answers.into_iter().zip(round).enumerate() {
            if let (Some(a), Some(op)) = (a, op) {
                log.push(format!("round {n} robot {i} {op:?}: {a}"));
            }
        }
    }
    for (i, r) in robots.iter().enumerate() {
        for (k, plan) in r.plans.iter().enumerate() {
            let p = s.plans().plan(plan).await.expect("plan");
            let commands: Vec<String> = s
                .queue()
                .plan_status(plan)
                .await
                .expect("status")
                .into_iter()
                .map(|(_, status, _)| format!("{status:?}"))
                .collect();
            log.push(format!(
                "robot {i} plan {k}: {:?}, commands {commands:?}",
                p.status
            ));
        }
    }
    log
}

#[test]
fn batched_and_one_at_a_time_give_the_same_outcomes_on_both_backends() {
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let stores = rt.block_on(stores());
    let before: Vec<(u64, u64)> = stores
        .iter()
        .map(|(_, s)| s.queue_batching().expect("batching counts"))
        .collect();
    let config = ProptestConfig {
        cases: 24,
        failure_persistence: None,
        ..ProptestConfig::default()
    };
    proptest!(config, |(rounds in case())| {
        let mut first: Option<(String, Vec<String>)> = None;
        for (name, s) in &stores {
            let (batched, serial) = rt.block_on(async {
                (outcomes(s, &rounds, true).await, outcomes(s, &rounds, false).await)
            });
            prop_assert_eq!(&batched, &serial, "{}: batched against one at a time", name);
            match &first {
                None => first = Some((name.clone(), serial)),
                Some((other, log)) => {
                    prop_assert_eq!(log, &serial, "{} against {}", other, name);
                }
            }
        }
    });
    // The batched runs were batched: some transaction (SQLite) or statement
    // (PostgreSQL) held more than one request.
    for ((name, s), (t0, r0)) in stores.iter().zip(before) {
        let (t, r) = s.queue_batching().expect("batching counts");
        assert!(
            r - r0 > t - t0,
            "{name}: {} requests in {} batches, none shared",
            r - r0,
            t - t0
        );
    }
}
