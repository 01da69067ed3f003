//! Cost of the closed loop on a room with many objects.
//!
//! `cargo bench -p mars-core --bench analyze` measures, on a 10 x 10 m room
//! (a 200 x 200 grid at 5 cm) with N objects, the full analyze (risk +
//! plan/evaluate loop), risk assessment alone (what the browser re-runs while
//! a slider moves), and the grid, distance transform and A* that both use.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use mars_core::geometry::FloorPoint;
use mars_core::space::distance::DistanceField;
use mars_core::space::grid::DEFAULT_RESOLUTION_M;
use mars_core::space::path::plan_path;
use mars_core::space::scene_grid::{GridRequest, build_grid};
use mars_core::{Ablation, RobotProfile, SceneDescription, UserProfile, analyze, parse_json};
use serde_json::json;
use std::hint::black_box;

/// A deterministic pseudo-random room: `n` objects of mixed categories, two
/// passages, a user with a goal and a robot. Fixed seed, so every run measures
/// the same scene.
fn room(n: usize) -> SceneDescription {
    let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let cats = [
        "furniture",
        "obstacle",
        "clutter",
        "essential",
        "appliance",
        "furniture",
        "clutter",
        "liquid",
    ];
    let objects: Vec<_> = (0..n)
        .map(|i| {
            let c = cats[i % cats.len()];
            // Keep a free band along x = 0 so the room stays passable.
            let side = if next() < 0.5 { -1.0 } else { 1.0 };
            let x = side * (0.8 + next() * 4.0);
            let y = 0.3 + next() * 9.4;
            let w = 0.1 + next() * 0.6;
            let d = 0.1 + next() * 0.6;
            json!({
                "id": format!("o{i}"), "category": c, "label": c, "confidence": 0.4 + next() * 0.6,
                "footprint": {"centre_m": [x, y], "width_m": w, "depth_m": d},
                "elevation_m": if c == "essential" { 1.0 + next() } else { 0.0 },
                "attributes": {"belonging": next() < 0.3}
            })
        })
        .collect();
    let scene = json!({
        "floor": {"extent_m": {"min_x": -5.0, "min_y": 0.0, "max_x": 5.0, "max_y": 10.0}},
        "objects": objects,
        "passages": [
            {"id": "hall", "kind": "corridor", "centerline": {"from": [0.0, 0.5], "to": [0.0, 9.5]},
             "nominal_width_m": 1.2, "width_m": 0.9, "obstacles": ["o0", "o1"]},
            {"id": "door", "kind": "doorway", "centerline": {"from": [-1.0, 5.0], "to": [1.0, 5.0]},
             "nominal_width_m": 0.9, "width_m": 0.7, "obstacles": ["o2"]}
        ],
        "user": {"position_m": [0.0, 2.0], "posture": "sitting", "goal_m": [0.0, 9.0]},
        "robot": {"position_m": [0.0, 0.5]}
    });
    parse_json(&scene.to_string()).expect("benchmark scene is valid")
}

fn bench(c: &mut Criterion) {
    let profile = UserProfile::preset("wheelchair").expect("preset");
    let robot = RobotProfile::default();
    let mut g = c.benchmark_group("analyze");
    for n in [10usize, 100, 400] {
        let scene = room(n);
        g.bench_with_input(BenchmarkId::new("full_loop", n), &scene, |b, s| {
            b.iter(|| analyze(black_box(s), &profile, &robot, Ablation::default()))
        });
        g.bench_with_input(BenchmarkId::new("risk_only", n), &scene, |b, s| {
            b.iter(|| mars_core::risk::rules::assess(black_box(s), &profile, &robot))
        });
    }
    g.finish();

    let scene = room(100);
    let mut g = c.benchmark_group("grid_200x200");
    g.bench_function("build_grid", |b| {
        b.iter(|| {
            build_grid(
                black_box(&scene),
                &GridRequest::default(),
                DEFAULT_RESOLUTION_M,
            )
        })
    });
    let grid = build_grid(&scene, &GridRequest::default(), DEFAULT_RESOLUTION_M);
    assert_eq!((grid.spec().width, grid.spec().height), (200, 200));
    g.bench_function("distance_transform", |b| {
        b.iter(|| DistanceField::of(black_box(&grid)))
    });
    let field = DistanceField::of(&grid);
    g.bench_function("astar_across_room", |b| {
        b.iter(|| {
            plan_path(
                black_box(&field),
                FloorPoint::new(0.0, 0.5),
                FloorPoint::new(0.0, 9.5),
                0.3,
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
