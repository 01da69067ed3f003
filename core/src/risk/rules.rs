//! The risk agent's rule library: templates matched over the scene that
//! produce findings with their numbers, merged per subject, scored and ranked.

use crate::geometry::{FloorPoint, FloorRect, PixelBox, Polygon, Segment};
use crate::profile::{Mobility, UserProfile};
use crate::risk::{
    Finding, Level, LevelFloor, Location, Quantity, Risk, RiskCategory, RiskId, RiskReport, RuleId,
    rank, score,
};
use crate::robot::RobotProfile;
use crate::scene::{Category, Id, Passage, Posture, SceneDescription, SceneObject};
use crate::space::costmap::Costmap;
use crate::space::scene_grid::GridRequest;
use crate::units::Ratio;

/// Extra clearance beyond the body radius below which a route counts as tight, metres.
pub const TIGHT_MARGIN_M: f64 = 0.1;
/// A route longer than this many times the straight line counts as a detour.
pub const DETOUR_FACTOR: f64 = 2.0;
/// Objects at least this heavy count as heavy when unstable, kilograms.
pub const HEAVY_KG: f64 = 5.0;
/// Knee level, metres above the floor.
pub const KNEE_LEVEL_M: (f64, f64) = (0.2, 0.8);

/// Where a risk is, for the distance to the user.
#[derive(Debug, Clone)]
enum Region {
    Rect(FloorRect),
    Polygon(Polygon),
    Point(FloorPoint),
    Unknown,
}

impl Region {
    fn distance_to(&self, p: FloorPoint) -> f64 {
        match self {
            Region::Rect(r) => r.distance_to(p),
            Region::Point(q) => q.distance(p),
            Region::Polygon(poly) => {
                if poly.contains(p) {
                    return 0.0;
                }
                let n = poly.0.len();
                (0..n)
                    .map(|i| {
                        Segment {
                            from: poly.0[i],
                            to: poly.0[(i + 1) % n],
                        }
                        .distance_to(p)
                    })
                    .fold(f64::INFINITY, f64::min)
            }
            Region::Unknown => f64::NAN,
        }
    }

    fn centre(&self) -> Option<FloorPoint> {
        match self {
            Region::Rect(r) => Some(r.centre()),
            Region::Point(p) => Some(*p),
            Region::Polygon(p) => Some(p.bounds().centre()),
            Region::Unknown => None,
        }
    }
}

/// A match of one or more rules on one subject, before scoring.
#[derive(Debug, Clone)]
struct Candidate {
    category: RiskCategory,
    subject: String,
    findings: Vec<Finding>,
    severity: f64,
    severity_reason: &'static str,
    region: Region,
    location: Location,
    floor: Option<LevelFloor>,
    description: String,
    /// Candidates with the same key (rule and label) are one hazard with
    /// several members: "3 knives", not three risks.
    group: Option<(RuleId, String)>,
}

struct Ctx<'a> {
    scene: &'a SceneDescription,
    costmap: &'a Costmap<'a>,
    profile: &'a UserProfile,
    robot: &'a RobotProfile,
    user_at: Option<FloorPoint>,
    objects: Vec<&'a SceneObject>,
    notes: Vec<String>,
}

fn finding(
    rule: RuleId,
    measured: Quantity,
    comparison: &str,
    threshold: Option<Quantity>,
    text: String,
) -> Finding {
    Finding {
        rule,
        measured,
        comparison: comparison.into(),
        threshold,
        text,
        source: None,
    }
}

fn object_location(o: &SceneObject) -> Location {
    Location {
        floor_m: o.position(),
        image_px: o.box_px,
        passage: None,
        objects: vec![o.id.clone()],
    }
}

fn object_region(o: &SceneObject) -> Region {
    o.footprint
        .map_or(Region::Unknown, |f| Region::Rect(f.rect()))
}

fn name(o: &SceneObject) -> String {
    if o.label.is_empty() {
        format!("{} {}", o.category, o.id)
    } else {
        format!("the {}", o.label)
    }
}

/// Assesses a scene: every rule of the library, merged per subject, scored and ranked.
pub fn assess(scene: &SceneDescription, profile: &UserProfile, robot: &RobotProfile) -> RiskReport {
    assess_with(&Costmap::new(scene), profile, robot)
}

/// [`assess`] reusing the grids and paths of an analysis.
pub fn assess_with(
    costmap: &Costmap<'_>,
    profile: &UserProfile,
    robot: &RobotProfile,
) -> RiskReport {
    let scene = costmap.scene();
    let min_conf = profile.thresholds.min_confidence.get();
    let (objects, ignored): (Vec<&SceneObject>, Vec<&SceneObject>) = scene
        .objects
        .iter()
        .partition(|o| o.confidence.get() >= min_conf);
    let mut ctx = Ctx {
        scene,
        costmap,
        profile,
        robot,
        user_at: scene.user_position(),
        objects,
        notes: Vec::new(),
    };
    if ctx.user_at.is_none() {
        ctx.notes.push(format!(
            "the user's position is unknown: distances to risks are assumed to be {:.1} m (unknown_distance_m) and the activity region is the whole room",
            profile.thresholds.unknown_distance_m.get()
        ));
    }
    let mut cands = Vec::new();
    for p in &scene.passages {
        cands.extend(passage_rule(&mut ctx, p));
    }
    for o in &ctx.objects {
        cands.extend(reach_rule(&ctx, o));
        cands.extend(safety_rules(&ctx, o));
        cands.extend(unknown_rule(&ctx, o));
    }
    cands.extend(lying_rule(&ctx));
    cands.extend(unsure_people_rule(&ctx));
    cands.extend(collision_rules(&mut ctx));
    cands.extend(navigation_rules(&mut ctx));

    let mut risks = merge(group(cands, ctx.user_at))
        .into_iter()
        .map(|c| finish(&ctx, c))
        .collect::<Vec<_>>();
    rank(&mut risks);
    RiskReport {
        ignored_objects: ignored.iter().map(|o| o.id.clone()).collect(),
        coverage: crate::coverage::assess(scene, Some(&risks), profile),
        risks,
        notes: ctx.notes,
    }
}

/// Merges candidates on the same subject and category: findings add up, the
/// strongest severity wins.
fn merge(cands: Vec<Candidate>) -> Vec<Candidate> {
    let mut out: Vec<Candidate> = Vec::new();
    for c in cands {
        match out
            .iter_mut()
            .find(|o| o.category == c.category && o.subject == c.subject)
        {
            Some(o) => {
                if c.severity > o.severity {
                    o.severity = c.severity;
                    o.severity_reason = c.severity_reason;
                    o.description = c.description;
                    let mut f = c.findings;
                    f.append(&mut o.findings);
                    o.findings = f;
                } else {
                    o.findings.extend(c.findings);
                }
                if o.floor.is_none() {
                    o.floor = c.floor;
                }
            }
            None => out.push(c),
        }
    }
    out
}

/// s_sev of a person MARS could not judge: a question, not evidence.
pub const UNSURE_PERSON_SEVERITY: f64 = 0.5;

fn finish(ctx: &Ctx<'_>, c: Candidate) -> Risk {
    let distance = ctx
        .user_at
        .map(|u| c.region.distance_to(u))
        .filter(|d| d.is_finite());
    let people = people_affected(ctx, &c.region);
    let scope = c.category.scope();
    let s = score(
        ctx.profile,
        c.severity,
        distance,
        scope,
        people,
        c.floor.as_ref().map(|f| f.level),
    );
    // A question is Medium at most, whatever the distance (behaviour.md §5): High
    // needs evidence (a posture measured on the floor, a caregiver's word, time).
    let question = c.findings.iter().all(|f| f.rule.is_question());
    let beta = match scope {
        crate::risk::Scope::Passage => ctx.profile.beta.passage.get(),
        crate::risk::Scope::Local => ctx.profile.beta.local.get(),
    };
    let (level, priority) = if question && s.level > Level::Medium {
        let level = Level::Medium;
        (
            level,
            f64::from(level.quantised()) * beta * f64::from(people),
        )
    } else {
        (s.level, s.priority)
    };
    let mut location = c.location;
    if location.floor_m.is_none() {
        location.floor_m = c.region.centre();
    }
    let id = RiskId::new(c.category, &c.subject);
    Risk {
        id,
        category: c.category,
        scope,
        findings: c.findings,
        severity: Ratio::new(c.severity).unwrap_or(Ratio::of(1.0)),
        severity_reason: c.severity_reason.into(),
        distance_to_user_m: distance,
        assumed_distance_m: s.assumed_distance_m,
        urgency: s.urgency,
        score: s.score,
        level,
        level_floor: c.floor.filter(|f| f.level > Level::of_score(s.score)),
        people_affected: people,
        beta,
        priority,
        location,
        description: c.description,
    }
}

/// N_k: the user plus other people within the people radius of the risk.
fn people_affected(ctx: &Ctx<'_>, region: &Region) -> u32 {
    let r = ctx.profile.thresholds.people_radius_m.get();
    let others = ctx
        .scene
        .other_people()
        .filter(|p| p.confidence.get() >= ctx.profile.thresholds.min_confidence.get())
        .filter(|p| p.position().is_some_and(|at| region.distance_to(at) <= r))
        .count();
    1 + others as u32
}

/// Share of the passage covered by its obstacles: metric when every obstacle
/// has a footprint, else from image boxes when the passage has an image region.
fn obstruction_ratio(ctx: &Ctx<'_>, p: &Passage) -> Option<(f64, &'static str)> {
    let obs: Vec<&SceneObject> = p
        .obstacles
        .iter()
        .filter_map(|id| ctx.scene.object(id))
        .collect();
    if obs.is_empty() {
        return Some((0.0, "floor"));
    }
    let corridor = p.centerline.corridor(p.nominal_width_m.get());
    let area = corridor.area();
    if area > 0.0 && obs.iter().all(|o| o.footprint.is_some()) {
        let covered: f64 = obs
            .iter()
            .filter_map(|o| o.footprint)
            .map(|f| f.rect().polygon().convex_intersection_area(&corridor))
            .sum();
        return Some(((covered / area).min(1.0), "floor"));
    }
    let region = p.region_px?;
    if region.area() <= 0.0 || !obs.iter().all(|o| o.box_px.is_some()) {
        return None;
    }
    let covered: f64 = obs
        .iter()
        .filter_map(|o| o.box_px)
        .map(|b| b.intersection_area(&region))
        .sum();
    Some(((covered / region.area()).min(1.0), "image"))
}

fn passage_rule(ctx: &mut Ctx<'_>, p: &Passage) -> Option<Candidate> {
    let t = &ctx.profile.thresholds;
    let width = p.width_m.get();
    let tau_w = t.passage_width_m.get();
    let tau_r = t.obstruction_ratio.get();
    let body = ctx.profile.footprint.width_m.get();
    let narrow = width < tau_w;
    let impassable = width < body;
    let ratio = obstruction_ratio(ctx, p);
    let blocked = ratio.is_some_and(|(r, _)| r > tau_r);
    let intruders: Vec<&SceneObject> = p
        .obstacles
        .iter()
        .filter_map(|id| ctx.scene.object(id))
        .collect();
    if !narrow && !blocked && intruders.is_empty() {
        return None;
    }
    let mut findings = Vec::new();
    let kind = format!("{:?}", p.kind).to_lowercase();
    if impassable {
        findings.push(finding(
            RuleId::ImpassablePassage,
            Quantity::new("width_c", width, "m"),
            "<",
            Some(Quantity::new("user width", body, "m")),
            format!(
                "free width {} is less than the user's width {body:.2} m",
                p.width_m
            ),
        ));
    }
    if narrow {
        findings.push(finding(
            RuleId::NarrowPassage,
            Quantity::new("width_c", width, "m"),
            "<",
            Some(Quantity::new("tau_w", tau_w, "m")),
            format!("free width {} < tau_w {tau_w:.2} m", p.width_m),
        ));
    }
    if let Some((r, basis)) = ratio
        && blocked
    {
        findings.push(finding(
            RuleId::BlockedPassage,
            Quantity::new("r_obs", r, ""),
            ">",
            Some(Quantity::new("tau_r", tau_r, "")),
            format!(
                "obstacles cover {:.0}% of it ({basis} areas): r_obs {r:.2} > tau_r {tau_r:.2}",
                r * 100.0
            ),
        ));
    }
    if ratio.is_none() && !p.obstacles.is_empty() {
        ctx.notes.push(format!(
            "blocked-passage rule skipped for {}: its obstacles have neither floor footprints nor image boxes inside a passage region",
            p.id
        ));
    }
    if findings.is_empty() {
        findings.push(finding(
            RuleId::PassageEncroached,
            Quantity::new("intruding objects", intruders.len() as f64, ""),
            ">",
            Some(Quantity::new("none", 0.0, "")),
            format!(
                "{} object(s) intrude but the free width {} is at least tau_w {tau_w:.2} m",
                intruders.len(),
                p.width_m
            ),
        ));
    }
    let (severity, reason) = if (impassable || (narrow && blocked)) && !p.alternative_route {
        (
            0.9,
            "High: object fully blocks the passage; no alternative path",
        )
    } else if narrow || blocked || impassable {
        (
            0.6,
            "Medium: object narrows the passage; an alternative route exists or it is still passable",
        )
    } else {
        (
            0.3,
            "Low: object slightly encroaches the walkway; the user still passes",
        )
    };
    let (who, s) = match intruders.as_slice() {
        [] => ("nothing movable".to_string(), "s"),
        [one] => (name(one), "s"),
        many => (format!("{} objects", many.len()), ""),
    };
    let description = if intruders.is_empty() {
        format!(
            "{kind} {} is {width:.2} m wide; the user needs {tau_w:.2} m",
            p.id
        )
    } else if impassable || (narrow && blocked) {
        format!(
            "{who} block{s} {kind} {}: {:.2} m free of {:.2} m, the user needs {tau_w:.2} m{}",
            p.id,
            width,
            p.nominal_width_m.get(),
            if p.alternative_route {
                "; another route exists"
            } else {
                "; there is no other route"
            }
        )
    } else if narrow {
        format!(
            "{who} narrow{s} {kind} {} to {width:.2} m (the user needs {tau_w:.2} m)",
            p.id
        )
    } else if blocked {
        format!("{who} cover{s} much of {kind} {}", p.id)
    } else {
        format!(
            "{who} encroach{} on {kind} {}; {width:.2} m remain free",
            if s.is_empty() { "" } else { "es" },
            p.id
        )
    };
    let description = capitalise(&description);
    Some(Candidate {
        category: RiskCategory::Obstruction,
        subject: p.id.to_string(),
        findings,
        severity,
        severity_reason: reason,
        region: Region::Polygon(p.centerline.corridor(p.nominal_width_m.get())),
        location: Location {
            floor_m: Some(p.centerline.from.lerp(p.centerline.to, 0.5)),
            image_px: p.region_px,
            passage: Some(p.id.clone()),
            objects: p.obstacles.clone(),
        },
        floor: None,
        description,
        group: None,
    })
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    match c.next() {
        Some(f) => f.to_uppercase().collect::<String>() + c.as_str(),
        None => String::new(),
    }
}

fn in_activity_region(ctx: &Ctx<'_>, o: &SceneObject) -> bool {
    match (ctx.user_at, o.position()) {
        (Some(u), Some(p)) => u.distance(p) <= ctx.profile.thresholds.activity_radius_m.get(),
        _ => true,
    }
}

fn reach_rule(ctx: &Ctx<'_>, o: &SceneObject) -> Option<Candidate> {
    if !(o.attributes.needed || o.category == Category::Essential) {
        return None;
    }
    let elevation = o.elevation_m?;
    if !in_activity_region(ctx, o) {
        return None;
    }
    let t = &ctx.profile.thresholds;
    let half = o.height_m.map_or(0.0, |h| h.get() / 2.0);
    let h = elevation.get() + half;
    let tau_h = t.reach_height_m.get();
    let floor = t.reach_floor_m.get();
    let stretch = tau_h - t.stretch_margin_m.get();
    let measured = Quantity::new("h_i", h, "m");
    let how = format!(
        "grasp height {h:.2} m (base {} + half its height)",
        elevation
    );
    let (rule, cmp, thr, severity, reason, desc) = if h > tau_h {
        (
            RuleId::OverHeight,
            ">",
            Quantity::new("tau_h", tau_h, "m"),
            0.8,
            "High: the user cannot reach a needed object",
            format!(
                "{} is at {h:.2} m, above the {tau_h:.2} m the user can reach",
                name(o)
            ),
        )
    } else if h > stretch {
        (
            RuleId::Stretch,
            ">",
            Quantity::new("tau_h - stretch margin", stretch, "m"),
            0.3,
            "Low: target reachable with minor stretching",
            format!("{} at {h:.2} m needs stretching to reach", name(o)),
        )
    } else if h < floor {
        (
            RuleId::BelowReach,
            "<",
            Quantity::new("lowest comfortable reach", floor, "m"),
            0.5,
            "Medium: target hard to reach; assistance needed",
            format!("{} at {h:.2} m is too low for the user to pick up", name(o)),
        )
    } else {
        return None;
    };
    Some(Candidate {
        category: RiskCategory::Accessibility,
        subject: o.id.to_string(),
        findings: vec![finding(
            rule,
            measured,
            cmp,
            Some(thr.clone()),
            format!("{how} {cmp} {thr}"),
        )],
        severity,
        severity_reason: reason,
        region: object_region(o),
        location: object_location(o),
        floor: None,
        description: capitalise(&desc),
        group: None,
    })
}

/// A user-safety finding on one object, before it becomes a candidate risk.
struct Hazard {
    rule: RuleId,
    measured: Quantity,
    cmp: &'static str,
    threshold: Option<Quantity>,
    text: String,
    severity: f64,
    reason: &'static str,
    floor: Option<LevelFloor>,
    description: String,
}

impl Hazard {
    fn candidate(self, o: &SceneObject) -> Candidate {
        Candidate {
            category: RiskCategory::UserSafety,
            subject: o.id.to_string(),
            findings: vec![finding(
                self.rule,
                self.measured,
                self.cmp,
                self.threshold,
                match &o.evidence {
                    Some(e) => format!("{}; {}", self.text, e.text()),
                    None => self.text,
                },
            )],
            severity: self.severity,
            severity_reason: self.reason,
            region: object_region(o),
            location: object_location(o),
            floor: self.floor,
            description: capitalise(&self.description),
            group: Some((self.rule, o.label.to_ascii_lowercase())),
        }
    }
}

/// The user-safety rules of one object, one function per hazard family, in
/// a fixed order: what the object is (fire, liquid, sharp, clutter), then
/// how it stands (unstable, open at knee level).
fn safety_rules(ctx: &Ctx<'_>, o: &SceneObject) -> Vec<Candidate> {
    [
        fire_rule(ctx, o),
        wet_floor_rule(ctx, o),
        sharp_rule(ctx, o),
        clutter_rule(ctx, o),
        stairs_rule(ctx, o),
        trip_rule(ctx, o),
    ]
    .into_iter()
    .chain(
        HOUSEHOLD_RULES
            .iter()
            .map(|row| household_rule(ctx, row, o)),
    )
    .chain([unstable_rule(o), open_at_knee_level_rule(o)])
    .flatten()
    .map(|h| h.candidate(o))
    .collect()
}

/// The threshold a detection's confidence was held against.
fn min_confidence(ctx: &Ctx<'_>) -> Quantity {
    Quantity::new(
        "min_confidence",
        ctx.profile.thresholds.min_confidence.get(),
        "",
    )
}

/// A detection that counts because it is sure enough.
fn confident(ctx: &Ctx<'_>, o: &SceneObject) -> (Quantity, &'static str, Option<Quantity>) {
    (
        Quantity::new("confidence", o.confidence.get(), ""),
        ">=",
        Some(min_confidence(ctx)),
    )
}

/// Fire or smoke: always High.
fn fire_rule(ctx: &Ctx<'_>, o: &SceneObject) -> Option<Hazard> {
    if o.category != Category::Fire {
        return None;
    }
    let (measured, cmp, threshold) = confident(ctx, o);
    Some(Hazard {
        rule: RuleId::Fire,
        measured,
        cmp,
        threshold,
        text: format!(
            "fire or smoke detected with confidence {:.2}",
            o.confidence.get()
        ),
        severity: 1.0,
        reason: "High: immediate harm likely (fire)",
        floor: Some(LevelFloor {
            level: Level::High,
            reason: "fire is always High".into(),
        }),
        description: "Fire or smoke in the room".into(),
    })
}

/// Liquid on the floor: High within the safety buffer of a route, else Medium.
fn wet_floor_rule(ctx: &Ctx<'_>, o: &SceneObject) -> Option<Hazard> {
    if o.category != Category::Liquid {
        return None;
    }
    let d = o.footprint.and_then(|f| {
        routes(ctx)
            .iter()
            .map(|r| f.rect().distance_to_segment(r))
            .reduce(f64::min)
    });
    let buffer = ctx.profile.thresholds.safety_buffer_m.get();
    Some(match d {
        Some(d) if d <= buffer => Hazard {
            rule: RuleId::WetFloorOnRoute,
            measured: Quantity::new("distance to route", d, "m"),
            cmp: "<=",
            threshold: Some(Quantity::new("safety buffer", buffer, "m")),
            text: format!("liquid {d:.2} m from the route, within the {buffer:.2} m buffer"),
            severity: 0.9,
            reason: "High: immediate harm likely (wet floor on the route)",
            floor: None,
            description: format!("Wet floor ({}) on the route", o.label),
        },
        _ => {
            let (measured, cmp, threshold) = confident(ctx, o);
            Hazard {
                rule: RuleId::WetFloor,
                measured,
                cmp,
                threshold,
                text: "liquid on the floor, off the route".into(),
                severity: 0.5,
                reason: "Medium: potentially harmful element nearby",
                floor: None,
                description: format!("Wet floor ({}) in the room", o.label),
            }
        }
    })
}

/// A sharp object: High within `near_m` of the user; for a child s_sev 1.0
/// anywhere (a child reaches what adults leave out), else Medium.
fn sharp_rule(ctx: &Ctx<'_>, o: &SceneObject) -> Option<Hazard> {
    if o.category != Category::Sharp {
        return None;
    }
    let near = ctx.profile.thresholds.near_m.get();
    let to_user = ctx
        .user_at
        .and_then(|u| o.footprint.map(|f| f.rect().distance_to(u)));
    Some(match to_user {
        Some(d) if d <= near => Hazard {
            rule: RuleId::SharpNearUser,
            measured: Quantity::new("distance to user", d, "m"),
            cmp: "<=",
            threshold: Some(Quantity::new("near", near, "m")),
            text: format!("sharp object {d:.2} m from the user"),
            severity: 0.8,
            reason: "High: immediate harm likely (sharp edge near the user)",
            floor: None,
            description: format!("Sharp object within reach of the user: {}", name(o)),
        },
        _ if is_child(ctx) => {
            let (measured, cmp, threshold) = confident(ctx, o);
            Hazard {
                rule: RuleId::Sharp,
                measured,
                cmp,
                threshold,
                text: format!(
                    "sharp object in the room of a child{}",
                    child_seen_note(ctx)
                ),
                severity: 1.0,
                reason: "High: immediate harm likely (a child can reach a sharp edge)",
                floor: None,
                description: format!("Sharp object where a child can reach it: {}", name(o)),
            }
        }
        _ => {
            let (measured, cmp, threshold) = confident(ctx, o);
            Hazard {
                rule: RuleId::Sharp,
                measured,
                cmp,
                threshold,
                text: "sharp object in the room".into(),
                severity: 0.5,
                reason: "Medium: potentially harmful element nearby",
                floor: None,
                description: format!("Sharp object in the room: {}", name(o)),
            }
        }
    })
}

/// Clutter, only where it is known to lie on the floor: Low.
fn clutter_rule(ctx: &Ctx<'_>, o: &SceneObject) -> Option<Hazard> {
    if o.category != Category::Clutter || !o.elevation_m.is_some_and(|e| e.get() < 0.05) {
        return None;
    }
    let (measured, cmp, threshold) = confident(ctx, o);
    Some(Hazard {
        rule: RuleId::Clutter,
        measured,
        cmp,
        threshold,
        text: "a small item lies on the floor".into(),
        severity: 0.2,
        reason: "Low: minor clutter",
        floor: None,
        description: format!("Small item on the floor: {}", name(o)),
    })
}

/// An unstable object: High when heavy, else Medium.
fn unstable_rule(o: &SceneObject) -> Option<Hazard> {
    if !o.attributes.unstable {
        return None;
    }
    let (mass, assumed) = o.mass();
    let heavy = mass >= HEAVY_KG;
    Some(Hazard {
        rule: RuleId::Unstable,
        measured: Quantity::new("mass", mass, "kg"),
        cmp: if heavy { ">=" } else { "<" },
        threshold: Some(Quantity::new("heavy", HEAVY_KG, "kg")),
        text: format!(
            "unstable object of {mass:.1} kg{}",
            if assumed {
                " (typical for its class)"
            } else {
                ""
            }
        ),
        severity: if heavy { 0.8 } else { 0.5 },
        reason: if heavy {
            "High: immediate harm likely (unstable heavy object)"
        } else {
            "Medium: potentially harmful element nearby"
        },
        floor: None,
        description: format!("Unstable, may tip over: {}", name(o)),
    })
}

/// Something open (a drawer, a door) whose height overlaps knee level: Medium.
fn open_at_knee_level_rule(o: &SceneObject) -> Option<Hazard> {
    if !o.attributes.open {
        return None;
    }
    let base = o.elevation_m.map_or(0.0, |e| e.get());
    let top = base + o.height_m.map_or(0.0, |h| h.get());
    let (lo, hi) = KNEE_LEVEL_M;
    (base <= hi && top >= lo).then(|| Hazard {
        rule: RuleId::OpenAtKneeLevel,
        measured: Quantity::new("height above floor", base, "m"),
        cmp: "in",
        threshold: Some(Quantity::new("knee level", lo, "m")),
        text: format!("open at {base:.2}-{top:.2} m, which overlaps knee level {lo:.1}-{hi:.1} m"),
        severity: 0.5,
        reason: "Medium: potentially harmful element nearby (open drawer at knee level)",
        floor: None,
        description: format!("Open at knee level: {}", name(o)),
    })
}

/// Whether the child rules apply: the profile's person is a child, or a
/// child is in the photo (a person seen at `min_confidence_person` or more
/// and seen as, or said to be, a child).
fn is_child(ctx: &Ctx<'_>) -> bool {
    ctx.profile.mobility == Mobility::Child || seen_child(ctx).is_some()
}

/// The child in the photo that makes the child rules apply when the
/// profile is not a child's: `" (person-2 is a child)"`, else empty.
fn child_seen_note(ctx: &Ctx<'_>) -> String {
    match seen_child(ctx) {
        Some(id) if ctx.profile.mobility != Mobility::Child => format!(" ({id} is a child)"),
        _ => String::new(),
    }
}

fn seen_child<'a>(ctx: &Ctx<'a>) -> Option<&'a Id> {
    ctx.scene
        .seen_child(ctx.profile.thresholds.min_confidence_person.get())
}

/// Stairs: High for a wheelchair or walker user or a child (s_sev 1.0),
/// Medium for someone who walks without an aid (0.6).
fn stairs_rule(ctx: &Ctx<'_>, o: &SceneObject) -> Option<Hazard> {
    if o.category != Category::Stairs {
        return None;
    }
    let (measured, cmp, threshold) = confident(ctx, o);
    let mobility = ctx.profile.mobility;
    let high = mobility != Mobility::Standing;
    Some(Hazard {
        rule: RuleId::Stairs,
        measured,
        cmp,
        threshold,
        text: format!(
            "{} in the room, and the person's mobility is {}",
            o.label,
            serde_json::to_value(mobility)
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_default()
        ),
        severity: if high { 1.0 } else { 0.6 },
        reason: if high {
            "High: immediate harm likely (a fall on the stairs; no route without help)"
        } else {
            "Medium: potentially harmful element nearby (stairs)"
        },
        floor: None,
        description: format!("Stairs in the room: {}", name(o)),
    })
}

/// A cable or loose rug on the floor: 0.8 within the safety buffer of a route, else 0.5.
fn trip_rule(ctx: &Ctx<'_>, o: &SceneObject) -> Option<Hazard> {
    if o.category != Category::Trip {
        return None;
    }
    let d = o.footprint.and_then(|f| {
        routes(ctx)
            .iter()
            .map(|r| f.rect().distance_to_segment(r))
            .reduce(f64::min)
    });
    let buffer = ctx.profile.thresholds.safety_buffer_m.get();
    Some(match d {
        Some(d) if d <= buffer => Hazard {
            rule: RuleId::TripHazard,
            measured: Quantity::new("distance to route", d, "m"),
            cmp: "<=",
            threshold: Some(Quantity::new("safety buffer", buffer, "m")),
            text: format!(
                "{} {d:.2} m from the route, within the {buffer:.2} m buffer",
                o.label
            ),
            severity: 0.8,
            reason: "High: immediate harm likely (a trip hazard on the route)",
            floor: None,
            description: format!("Trip hazard on the route: {}", name(o)),
        },
        _ => {
            let (measured, cmp, threshold) = confident(ctx, o);
            Hazard {
                rule: RuleId::TripHazard,
                measured,
                cmp,
                threshold,
                text: format!("{} on the floor, not on a known route", o.label),
                severity: 0.5,
                reason: "Medium: potentially harmful element nearby (trip hazard)",
                floor: None,
                description: format!("Trip hazard on the floor: {}", name(o)),
            }
        }
    })
}

/// A household hazard judged by who could be hurt: a child (the profile's,
/// or one seen in the photo) or anyone else. One row per hazard, applied by
/// [`household_rule`].
struct HouseholdRule {
    rule: RuleId,
    /// Whether an object is this hazard.
    is: fn(&SceneObject) -> bool,
    /// What the finding says after the object's label.
    seen: &'static str,
    /// s_sev for a child, then for anyone else.
    severity: (f64, f64),
    /// Why the level, for a child, then for anyone else.
    reason: (&'static str, &'static str),
    /// The risk's description, before the object's name.
    description: &'static str,
}

/// Medication or chemicals (1.0 for a child, who can swallow them, else
/// 0.4), a stove, heater, iron or candle (1.0 for a child, else 0.5), a
/// socket or power strip (1.0 for a child, else 0.3).
const HOUSEHOLD_RULES: [HouseholdRule; 3] = [
    HouseholdRule {
        rule: RuleId::Chemical,
        is: |o| o.category == Category::Chemical,
        seen: "in the room",
        severity: (1.0, 0.4),
        reason: (
            "High: immediate harm likely (a child can swallow it)",
            "Medium: potentially harmful element nearby (medication or chemicals)",
        ),
        description: "Medication or chemicals within reach",
    },
    HouseholdRule {
        rule: RuleId::HotSurface,
        is: |o| o.category == Category::Appliance && crate::hazard::is_hot(&o.label),
        seen: "can be hot",
        severity: (1.0, 0.5),
        reason: (
            "High: immediate harm likely (a child can touch a hot surface)",
            "Medium: potentially harmful element nearby (hot surface)",
        ),
        description: "Hot surface",
    },
    HouseholdRule {
        rule: RuleId::Electrical,
        is: |o| o.category == Category::Electrical,
        seen: "in the room",
        severity: (1.0, 0.3),
        reason: (
            "High: immediate harm likely (a child can reach live parts)",
            "Low: minor hazard (socket or power strip)",
        ),
        description: "Electrical hazard",
    },
];

/// One row of [`HOUSEHOLD_RULES`] on one object.
fn household_rule(ctx: &Ctx<'_>, row: &HouseholdRule, o: &SceneObject) -> Option<Hazard> {
    if !(row.is)(o) {
        return None;
    }
    let (measured, cmp, threshold) = confident(ctx, o);
    let child = is_child(ctx);
    Some(Hazard {
        rule: row.rule,
        measured,
        cmp,
        threshold,
        text: format!("{} {}{}", o.label, row.seen, child_seen_note(ctx)),
        severity: if child {
            row.severity.0
        } else {
            row.severity.1
        },
        reason: if child { row.reason.0 } else { row.reason.1 },
        floor: None,
        description: format!("{}: {}", row.description, name(o)),
    })
}

/// People MARS could not judge (behaviour.md §5): a person detected below
/// `min_confidence_person`, or whose posture is not determined, is one
/// Others finding that asks a person to look; never dropped silently.
fn unsure_people_rule(ctx: &Ctx<'_>) -> Option<Candidate> {
    let min = ctx.profile.thresholds.min_confidence_person.get();
    let user_obj = ctx.scene.user.as_ref().and_then(|u| u.object.clone());
    let posture_of = |o: &SceneObject| {
        if Some(&o.id) == user_obj.as_ref() {
            ctx.scene.user_posture()
        } else {
            o.attributes.posture.unwrap_or(Posture::Unknown)
        }
    };
    // In a scene described by hand (no sensing) an unstated posture is the
    // author's to state; in a perceived one it is what perception could not tell.
    let perceived = ctx.scene.sensing.is_some();
    // Upright on a seat or the floor is no fall for a child; anyone else
    // upright may be sitting on the floor after one: still a question.
    let upright_adult = |o: &SceneObject| {
        posture_of(o) == Posture::Upright
            && ctx.profile.mobility != Mobility::Child
            && !o.attributes.child
    };
    let unsure: Vec<&SceneObject> = ctx
        .scene
        .objects
        .iter()
        .filter(|o| o.category == Category::Person)
        .filter(|o| {
            (o.confidence.get() < min && o.caregiver.is_none())
                || (perceived && posture_of(o) == Posture::Unknown)
                || upright_adult(o)
        })
        .collect();
    // A user given without a person object and without a posture is unsure too.
    let bare_user = perceived
        && ctx
            .scene
            .user
            .as_ref()
            .is_some_and(|u| u.object.is_none() && u.posture == Posture::Unknown);
    if unsure.is_empty() && !bare_user {
        return None;
    }
    let lowest = unsure
        .iter()
        .map(|o| o.confidence.get())
        .fold(f64::INFINITY, f64::min);
    let n = unsure.len() + usize::from(bare_user);
    let (measured, cmp, threshold) = if lowest.is_finite() && lowest < min {
        (
            Quantity::new("confidence", lowest, ""),
            "<",
            Some(Quantity::new("min_confidence_person", min, "")),
        )
    } else {
        (Quantity::new("posture determined", 0.0, ""), "=", None)
    };
    let text = unsure
        .iter()
        .map(|o| {
            let why = if o.confidence.get() < min {
                format!("seen with confidence {:.2} < {min:.2}", o.confidence.get())
            } else if upright_adult(o) {
                "upright (sitting, kneeling or crouching): on a seat or the floor, not determined"
                    .into()
            } else {
                "posture not determined".into()
            };
            format!("{}: {why}", o.id)
        })
        .chain(bare_user.then(|| "the user: posture not determined".to_owned()))
        .collect::<Vec<_>>()
        .join("; ");
    let region = match unsure.as_slice() {
        [one] => object_region(one),
        _ => ctx.user_at.map_or(Region::Unknown, Region::Point),
    };
    let boxes: Vec<PixelBox> = unsure.iter().filter_map(|o| o.box_px).collect();
    Some(Candidate {
        category: RiskCategory::Others,
        subject: "unsure-people".into(),
        findings: vec![finding(
            RuleId::UnsurePerson,
            measured,
            cmp,
            threshold,
            text,
        )],
        severity: UNSURE_PERSON_SEVERITY,
        severity_reason: "Medium: a question, not evidence; a person must look",
        region,
        location: Location {
            floor_m: None,
            image_px: union_box(&boxes),
            passage: None,
            objects: unsure.iter().map(|o| o.id.clone()).collect(),
        },
        floor: Some(LevelFloor {
            level: Level::Medium,
            reason: "a person MARS could not judge is a question for a person".into(),
        }),
        description: if n == 1 {
            "Look at the person in the photo: MARS could not tell whether they are on the floor"
                .into()
        } else {
            format!(
                "Look at the {n} people in the photo: MARS could not tell whether they are on the floor"
            )
        },
        group: None,
    })
}

/// The smallest box around all the boxes, pixels.
fn union_box(boxes: &[PixelBox]) -> Option<PixelBox> {
    let first = boxes.first()?;
    let (mut x0, mut y0, mut x1, mut y1) = (first.xmin(), first.ymin(), first.xmax(), first.ymax());
    for b in &boxes[1..] {
        x0 = x0.min(b.xmin());
        y0 = y0.min(b.ymin());
        x1 = x1.max(b.xmax());
        y1 = y1.max(b.ymax());
    }
    PixelBox::new(x0, y0, x1, y1).ok()
}

/// One hazard per kind (what MARS could not see, behaviour.md §5): candidates with the same
/// group key (the rule and the object's label) become one candidate that
/// lists every member; its place is the member nearest the user.
fn group(cands: Vec<Candidate>, user_at: Option<FloorPoint>) -> Vec<Candidate> {
    let mut out: Vec<Candidate> = Vec::new();
    let mut groups: Vec<(usize, Vec<Candidate>)> = Vec::new();
    for c in cands {
        match c.group.as_ref().and_then(|k| {
            groups
                .iter()
                .position(|(i, _)| out[*i].group.as_ref() == Some(k))
        }) {
            Some(g) => groups[g].1.push(c),
            None => {
                if c.group.is_some() {
                    groups.push((out.len(), Vec::new()));
                }
                out.push(c);
            }
        }
    }
    for (i, rest) in groups {
        if rest.is_empty() {
            continue;
        }
        let first = &mut out[i];
        let label = first
            .group
            .as_ref()
            .map(|(_, l)| l.clone())
            .unwrap_or_default();
        let n = rest.len() + 1;
        let mut boxes: Vec<PixelBox> = first.location.image_px.into_iter().collect();
        for c in rest {
            boxes.extend(c.location.image_px);
            first.location.objects.extend(c.location.objects);
            if c.severity > first.severity {
                first.severity = c.severity;
                first.severity_reason = c.severity_reason;
                first.findings = c.findings;
            }
            let nearer =
                user_at.is_some_and(|u| c.region.distance_to(u) < first.region.distance_to(u));
            if nearer || matches!(first.region, Region::Unknown) {
                first.region = c.region;
            }
        }
        first.subject = label
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
            .collect();
        first.location.image_px = union_box(&boxes);
        first.location.floor_m = None;
        if let Some(f) = first.findings.first_mut() {
            f.text = format!(
                "{} ({n} detections of {label}: {})",
                f.text,
                first
                    .location
                    .objects
                    .iter()
                    .map(Id::as_str)
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        first.description = format!("{} ({n} of them)", first.description);
    }
    out
}

/// What a person's posture rests on, for a finding: ` (BlazePose full,
/// pose score 1.00: torso ...)`, or nothing when the scene does not say.
fn basis(o: Option<&SceneObject>) -> String {
    o.and_then(|o| o.attributes.posture_basis.as_deref())
        .map_or(String::new(), |b| format!(" ({b})"))
}

/// What a posture on the floor means for the rules: the rule, the
/// posture in words and why it is High.
struct Down {
    rule: RuleId,
    words: &'static str,
    severity_reason: &'static str,
    floor_reason: &'static str,
}

/// A person down on the floor: lying (always High), or on the floor but not
/// lying (sitting or crouching there), High unless a child is on the floor
/// (the profile's person is a child, or this person was seen as one):
/// children sit and play there, while an adult there may have fallen and be
/// unable to get up. `None` for any other posture.
fn down(ctx: &Ctx<'_>, posture: Posture, o: Option<&SceneObject>) -> Option<Down> {
    match posture {
        Posture::Lying => Some(Down {
            rule: RuleId::PersonLying,
            words: "lying on the floor",
            severity_reason: "High: immediate harm likely (person lying on the floor)",
            floor_reason: "a person lying on the floor is always High",
        }),
        Posture::OnFloor
            if ctx.profile.mobility != Mobility::Child
                && !o.is_some_and(|o| o.attributes.child) =>
        {
            Some(Down {
                rule: RuleId::PersonOnFloor,
                words: "down on the floor (sitting or crouching there)",
                severity_reason: "High: immediate harm likely (an adult on the floor may have fallen and be unable to get up)",
                floor_reason: "an adult down on the floor is always High",
            })
        }
        _ => None,
    }
}

fn lying_rule(ctx: &Ctx<'_>) -> Vec<Candidate> {
    let mut out = Vec::new();
    let floor = |d: &Down| {
        Some(LevelFloor {
            level: Level::High,
            reason: d.floor_reason.into(),
        })
    };
    let user_obj = ctx
        .scene
        .user
        .as_ref()
        .and_then(|u| u.object.as_ref())
        .and_then(|id| ctx.scene.object(id));
    if let Some(d) = down(ctx, ctx.scene.user_posture(), user_obj) {
        out.push(Candidate {
            category: RiskCategory::UserSafety,
            subject: "user".into(),
            findings: vec![finding(
                d.rule,
                Quantity::new(
                    if d.rule == RuleId::PersonLying {
                        "posture lying"
                    } else {
                        "posture on the floor"
                    },
                    1.0,
                    "",
                ),
                "=",
                None,
                format!("the user's posture is {}{}", d.words, basis(user_obj)),
            )],
            severity: 1.0,
            severity_reason: d.severity_reason,
            region: ctx.user_at.map_or(Region::Unknown, Region::Point),
            location: Location {
                floor_m: ctx.user_at,
                image_px: user_obj.and_then(|o| o.box_px),
                passage: None,
                objects: user_obj.map(|o| vec![o.id.clone()]).unwrap_or_default(),
            },
            floor: floor(&d),
            description: format!("The user is {} and may have fallen", d.words),
            group: None,
        });
    }
    for p in ctx.scene.other_people() {
        let Some(d) = down(ctx, p.attributes.posture.unwrap_or_default(), Some(p)) else {
            continue;
        };
        if p.confidence.get() >= ctx.profile.thresholds.min_confidence.get() {
            out.push(Candidate {
                category: RiskCategory::UserSafety,
                subject: p.id.to_string(),
                findings: vec![finding(
                    d.rule,
                    Quantity::new("confidence", p.confidence.get(), ""),
                    ">=",
                    Some(Quantity::new(
                        "min_confidence",
                        ctx.profile.thresholds.min_confidence.get(),
                        "",
                    )),
                    format!("a person is {}{}", d.words, basis(Some(p))),
                )],
                severity: 1.0,
                severity_reason: d.severity_reason,
                region: object_region(p),
                location: object_location(p),
                floor: floor(&d),
                description: format!("A person is {} and may have fallen", d.words),
                group: None,
            });
        }
    }
    out
}

fn unknown_rule(ctx: &Ctx<'_>, o: &SceneObject) -> Option<Candidate> {
    if o.category != Category::Unknown || !in_activity_region(ctx, o) {
        return None;
    }
    Some(Candidate {
        category: RiskCategory::Others,
        subject: o.id.to_string(),
        findings: vec![finding(
            RuleId::UnknownObject,
            Quantity::new("confidence", o.confidence.get(), ""),
            ">=",
            Some(Quantity::new(
                "min_confidence",
                ctx.profile.thresholds.min_confidence.get(),
                "",
            )),
            format!("an object ({}) outside the known categories", o.label),
        )],
        severity: 0.7,
        severity_reason: "High: outside the known scope; request human intervention",
        region: object_region(o),
        location: object_location(o),
        floor: Some(LevelFloor {
            level: Level::High,
            reason: "anything outside the known scope goes to a person".into(),
        }),
        description: capitalise(&format!(
            "{} is not something MARS knows how to judge; a person should look",
            name(o)
        )),
        group: None,
    })
}

/// The straight approach of the robot to the user, when both positions are known.
fn nominal_route(ctx: &Ctx<'_>) -> Option<Segment> {
    let from = ctx.scene.robot.map(|r| r.position_m)?;
    let to = ctx.user_at?;
    Some(Segment { from, to })
}

/// The robot's approach and the user's route to their goal, where known.
fn routes(ctx: &Ctx<'_>) -> Vec<Segment> {
    let mut out: Vec<Segment> = nominal_route(ctx).into_iter().collect();
    if let (Some(u), Some(g)) = (ctx.user_at, ctx.scene.user.as_ref().and_then(|u| u.goal_m)) {
        out.push(Segment { from: u, to: g });
    }
    out
}

fn collision_rules(ctx: &mut Ctx<'_>) -> Vec<Candidate> {
    let Some(route) = nominal_route(ctx) else {
        ctx.notes.push(
            "collision rules skipped: the robot's or the user's position is unknown, so there is no trajectory"
                .into(),
        );
        return Vec::new();
    };
    let t = ctx.profile.thresholds;
    let buffer = t.safety_buffer_m.get();
    let near = buffer + t.near_m.get();
    let user_obj = ctx.scene.user.as_ref().and_then(|u| u.object.clone());
    let mut out = Vec::new();
    for o in &ctx.objects {
        let moving = o.attributes.moving || o.category.moves_by_itself();
        if Some(&o.id) == user_obj.as_ref()
            || !(o.category.blocks_floor() || moving)
            || o.category == Category::Fire
            || !o.on_floor()
        {
            continue;
        }
        // The user's own mobility aid at the goal is not an obstacle to approach.
        if o.category == Category::MobilityAid
            && ctx
                .user_at
                .is_some_and(|u| o.footprint.is_some_and(|f| f.rect().distance_to(u) < 0.5))
        {
            continue;
        }
        let Some(f) = o.footprint else { continue };
        let d = f.rect().distance_to_segment(&route);
        let q = Quantity::new("distance to trajectory", d, "m");
        let (rule, cmp, thr, severity, reason, desc) = if d <= buffer {
            (
                RuleId::OnTrajectory,
                "<=",
                Quantity::new("safety buffer", buffer, "m"),
                0.8,
                "High: object or person directly on the trajectory or inside the safety buffer",
                format!(
                    "{} is on the robot's way to the user ({d:.2} m from its path)",
                    name(o)
                ),
            )
        } else if moving && d <= near {
            (
                RuleId::MovingNearTrajectory,
                "<=",
                Quantity::new("buffer + near", near, "m"),
                0.5,
                "Medium: moving obstacle close to the planned path",
                format!("{} moves {d:.2} m from the robot's path", name(o)),
            )
        } else if d <= near {
            (
                RuleId::NearTrajectory,
                "<=",
                Quantity::new("buffer + near", near, "m"),
                0.2,
                "Low: static object near but outside the trajectory",
                format!("{} stands {d:.2} m from the robot's path", name(o)),
            )
        } else {
            continue;
        };
        out.push(Candidate {
            category: RiskCategory::Collision,
            subject: o.id.to_string(),
            findings: vec![finding(
                rule,
                q,
                cmp,
                Some(thr.clone()),
                format!("{d:.2} m from the straight route robot -> user {cmp} {thr}"),
            )],
            severity,
            severity_reason: reason,
            region: Region::Rect(f.rect()),
            location: object_location(o),
            floor: None,
            description: capitalise(&desc),
            group: None,
        });
    }
    out
}

/// A route whose feasibility to check: who moves, from where to where, how wide.
struct Route {
    who: &'static str,
    from: FloorPoint,
    to: FloorPoint,
    radius_m: f64,
    exclude: Vec<Id>,
}

fn navigation_rules(ctx: &mut Ctx<'_>) -> Vec<Candidate> {
    let mut routes = Vec::new();
    let exclude = ctx.scene.user_and_aids();
    if let (Some(u), Some(goal)) = (ctx.user_at, ctx.scene.user.as_ref().and_then(|u| u.goal_m)) {
        routes.push(Route {
            who: "user",
            from: u,
            to: goal,
            radius_m: ctx.profile.footprint.radius_m(),
            exclude: exclude.clone(),
        });
    }
    if let (Some(r), Some(u)) = (ctx.scene.robot, ctx.user_at) {
        routes.push(Route {
            who: "robot",
            from: r.position_m,
            to: u,
            radius_m: ctx.robot.radius_m.get(),
            exclude,
        });
    }
    if routes.is_empty() {
        ctx.notes.push(
            "navigation rules skipped: no route is known (needs the user's position with a goal, or the robot's position)"
                .into(),
        );
        return Vec::new();
    }
    let mut out = Vec::new();
    for r in routes {
        out.extend(check_route(ctx, &r));
    }
    out
}

fn check_route(ctx: &Ctx<'_>, r: &Route) -> Option<Candidate> {
    let cover = [r.from, r.to];
    let req = GridRequest {
        exclude: &r.exclude,
        cover: &cover,
        ..GridRequest::default()
    };
    let straight = r.from.distance(r.to);
    let seg = Segment {
        from: r.from,
        to: r.to,
    };
    let subject = format!("route-{}", r.who);
    let location = Location {
        floor_m: Some(r.from.lerp(r.to, 0.5)),
        ..Location::default()
    };
    let region = Region::Polygon(seg.corridor(2.0 * r.radius_m));
    let radius_q = Quantity::new("body radius", r.radius_m, "m");
    match ctx.costmap.path(&req, r.from, r.to, r.radius_m) {
        Ok(p) => {
            let tight = r.radius_m + TIGHT_MARGIN_M;
            let detour = straight > 0.0 && p.length_m > DETOUR_FACTOR * straight;
            if p.min_clearance_m >= tight && !detour {
                return None;
            }
            let f = if detour {
                finding(
                    RuleId::ComplexRoute,
                    Quantity::new("route length", p.length_m, "m"),
                    ">",
                    Some(Quantity::new(
                        "2 x straight line",
                        DETOUR_FACTOR * straight,
                        "m",
                    )),
                    format!(
                        "the {}'s route is {:.1} m against {:.1} m in a straight line",
                        r.who, p.length_m, straight
                    ),
                )
            } else {
                finding(
                    RuleId::ComplexRoute,
                    Quantity::new("min clearance", p.min_clearance_m, "m"),
                    "<",
                    Some(Quantity::new("body radius + margin", tight, "m")),
                    format!(
                        "the {}'s route leaves {:.2} m to the nearest obstacle at ({:.1}, {:.1}) m",
                        r.who, p.min_clearance_m, p.narrowest_at.x_m, p.narrowest_at.y_m
                    ),
                )
            };
            Some(Candidate {
                category: RiskCategory::NavigationFeasibility,
                subject,
                findings: vec![f],
                severity: 0.5,
                severity_reason: "Medium: complex but feasible manoeuvres",
                region,
                location,
                floor: None,
                description: format!("The {}'s route is tight or long but feasible", r.who),
                group: None,
            })
        }
        Err(e) => {
            // Would it be feasible once movable objects are out of the way?
            let movable: Vec<Id> = ctx
                .scene
                .objects
                .iter()
                .filter(|o| {
                    matches!(
                        o.category,
                        Category::Furniture | Category::Obstacle | Category::Clutter
                    )
                })
                .map(|o| o.id.clone())
                .chain(r.exclude.iter().cloned())
                .collect();
            let cleared = GridRequest {
                exclude: &movable,
                cover: &cover,
                ..GridRequest::default()
            };
            let feasible_after = ctx.costmap.path(&cleared, r.from, r.to, r.radius_m).is_ok();
            let (rule, severity, reason, desc) = if feasible_after {
                (
                    RuleId::RouteNeedsClearing,
                    0.5,
                    "Medium: complex but feasible manoeuvres (the route must be cleared first)",
                    format!("The {}'s route is blocked by movable objects", r.who),
                )
            } else {
                (
                    RuleId::NoRoute,
                    0.9,
                    "High: no feasible route without intervention",
                    format!(
                        "There is no route for the {} without a person's help",
                        r.who
                    ),
                )
            };
            Some(Candidate {
                category: RiskCategory::NavigationFeasibility,
                subject,
                findings: vec![finding(
                    rule,
                    radius_q,
                    "does not fit",
                    None,
                    format!(
                        "{e}{}",
                        if feasible_after {
                            "; it would once movable objects are cleared"
                        } else {
                            ""
                        }
                    ),
                )],
                severity,
                severity_reason: reason,
                region,
                location,
                floor: None,
                description: desc,
                group: None,
            })
        }
    }
}

/// A hazard a language model reported, already checked against the scene
/// (see [`crate::semantic`]).
#[derive(Debug, Clone, PartialEq)]
pub struct JudgedHazard {
    /// Its row of the risk table.
    pub category: RiskCategory,
    /// The objects (or one passage) it concerns; the first names the risk.
    pub subjects: Vec<Id>,
    /// s_sev as the model judged it, in [0, 1].
    pub severity: f64,
    /// In plain language.
    pub description: String,
    /// Where in the image, pixels, when the model said.
    pub box_px: Option<crate::geometry::PixelBox>,
}

/// Scores hazards judged by a model like the rules' own findings: distance
/// to the user from the subject's footprint, N_k, S_k, L_k and P_k. `source`
/// is written on each finding (`mllm:MODEL`).
pub fn judged_risks(
    costmap: &Costmap<'_>,
    profile: &UserProfile,
    robot: &RobotProfile,
    hazards: &[JudgedHazard],
    source: &str,
) -> Vec<Risk> {
    let scene = costmap.scene();
    let ctx = Ctx {
        scene,
        costmap,
        profile,
        robot,
        user_at: scene.user_position(),
        objects: scene.objects.iter().collect(),
        notes: Vec::new(),
    };
    let cands = hazards.iter().filter_map(|h| {
        let first = h.subjects.first()?;
        let (region, mut location) = match (
            scene.object(first),
            scene.passages.iter().find(|p| &p.id == first),
        ) {
            (Some(o), _) => (object_region(o), object_location(o)),
            (None, Some(p)) => (
                Region::Polygon(p.centerline.corridor(p.nominal_width_m.get())),
                Location {
                    floor_m: Some(p.centerline.from.lerp(p.centerline.to, 0.5)),
                    image_px: p.region_px,
                    passage: Some(p.id.clone()),
                    objects: p.obstacles.clone(),
                },
            ),
            (None, None) => return None,
        };
        if h.box_px.is_some() {
            location.image_px = h.box_px;
        }
        for s in &h.subjects[1..] {
            if !location.objects.contains(s) {
                location.objects.push(s.clone());
            }
        }
        let mut f = finding(
            RuleId::ModelJudgement,
            Quantity::new("s_sev (judged)", h.severity, ""),
            "judged",
            None,
            format!("{source} judged: {}", h.description),
        );
        f.source = Some(source.to_owned());
        Some(Candidate {
            category: h.category,
            subject: first.to_string(),
            findings: vec![f],
            severity: h.severity.clamp(0.0, 1.0),
            severity_reason: "judged by a language model",
            region,
            location,
            floor: None,
            description: h.description.clone(),
            group: None,
        })
    });
    merge(cands.collect())
        .into_iter()
        .map(|c| finish(&ctx, c))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ctx<'a>(
        scene: &'a SceneDescription,
        costmap: &'a Costmap<'a>,
        profile: &'a UserProfile,
        robot: &'a RobotProfile,
    ) -> Ctx<'a> {
        Ctx {
            scene,
            costmap,
            profile,
            robot,
            user_at: scene.user_position(),
            objects: scene.objects.iter().collect(),
            notes: Vec::new(),
        }
    }

    /// A room with one object of `category` and `label` 1 m from the
    /// person, and, with `child_seen`, a child standing at the far wall.
    fn room(category: &str, label: &str, child_seen: bool) -> SceneDescription {
        let child = if child_seen {
            r#", {"id": "person-2", "category": "person", "label": "person", "confidence": 0.9,
                "footprint": {"centre_m": [2.0, 1.0], "width_m": 0.3, "depth_m": 0.3},
                "attributes": {"child": true}}"#
        } else {
            ""
        };
        crate::parse_json(&format!(
            r#"{{"floor": {{"extent_m": {{"min_x": -2.5, "min_y": 0.0, "max_x": 2.5, "max_y": 6.0}}}},
                "objects": [{{"id": "thing-1", "category": "{category}", "label": "{label}",
                    "confidence": 0.8,
                    "footprint": {{"centre_m": [1.0, 4.0], "width_m": 0.2, "depth_m": 0.2}}}}{child}],
                "user": {{"position_m": [0.0, 4.0]}}}}"#
        ))
        .expect("scene")
    }

    /// Each row fires on its object with its own numbers: confidence 0.8
    /// held against min_confidence 0.35, s_sev by who could be hurt, and the
    /// text and description the row gives; and on nothing else.
    #[test]
    fn each_household_row_fires_with_its_severity_for_a_child_and_for_anyone_else() {
        let rows = [
            ("chemical", "medication", 0.4, "medication in the room"),
            ("appliance", "stove", 0.5, "stove can be hot"),
            ("electrical", "power strip", 0.3, "power strip in the room"),
        ];
        assert_eq!(rows.len(), HOUSEHOLD_RULES.len());
        let adult = UserProfile::default();
        let child = UserProfile {
            mobility: Mobility::Child,
            ..UserProfile::default()
        };
        let robot = RobotProfile::default();
        for (row, (category, label, anyone, text)) in HOUSEHOLD_RULES.iter().zip(rows) {
            for (profile, seen, severity, note) in [
                (&adult, false, anyone, ""),
                (&child, false, 1.0, ""),
                (&adult, true, 1.0, " (person-2 is a child)"),
            ] {
                let scene = room(category, label, seen);
                let costmap = Costmap::new(&scene);
                let ctx = ctx(&scene, &costmap, profile, &robot);
                let o = &scene.objects[0];
                let h = household_rule(&ctx, row, o)
                    .unwrap_or_else(|| panic!("{:?} did not fire on {label}", row.rule));
                assert_eq!(h.rule, row.rule);
                assert_eq!(h.severity, severity, "{label}, child seen {seen}");
                assert_eq!(h.text, format!("{text}{note}"));
                assert_eq!(
                    h.reason,
                    if severity == 1.0 {
                        row.reason.0
                    } else {
                        row.reason.1
                    }
                );
                assert_eq!(h.description, format!("{}: {}", row.description, name(o)));
                assert_eq!(
                    (h.measured.value, h.threshold.map(|t| t.value)),
                    (0.8, Some(0.35))
                );
                assert_eq!(h.cmp, ">=");
            }
            // No other row's object makes this row fire.
            for (other, (category, label, ..)) in HOUSEHOLD_RULES.iter().zip(rows) {
                if other.rule != row.rule {
                    let scene = room(category, label, false);
                    let costmap = Costmap::new(&scene);
                    let ctx = ctx(&scene, &costmap, &adult, &robot);
                    assert!(
                        household_rule(&ctx, row, &scene.objects[0]).is_none(),
                        "{label}"
                    );
                }
            }
        }
    }
}
