//! Criterion benches of the collision queries and grid geodesics: 4,096 rays against a 200-box scene, agent
//! shape casts and sliding moves, 16 x 24 trajectory checks against the scene and against a 10,000-point cloud,
//! and a 400 x 400 geodesic distance field. `cargo bench -p smg_core --bench collision`.
//! The baselines (pybullet, scikit-image) live in `mgnav bench core`, which measures both in one process.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use smg_core::spatial::collision::{check_trajectories_points, Agent, CollisionWorld, Point3, PointObstacles, Vector3};
use smg_core::spatial::grid::NavGrid;

const AGENT: Agent = Agent { radius: 0.18, height: 0.88 };

/// A small deterministic generator (xorshift): uniform in [lo, hi).
struct Rng(u64);

impl Rng {
    fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        lo + (hi - lo) * ((self.0 >> 40) as f32 / (1u64 << 24) as f32)
    }
}

/// 200 yawed boxes of furniture size in a 20 m x 20 m room.
fn scene(rng: &mut Rng) -> CollisionWorld {
    let rows: Vec<[f32; 7]> = (0..200)
        .map(|_| {
            let h = [rng.uniform(0.1, 0.6), rng.uniform(0.1, 0.6), rng.uniform(0.1, 0.6)];
            [rng.uniform(-10.0, 10.0), rng.uniform(0.2, 1.5), rng.uniform(-10.0, 10.0), h[0], h[1], h[2], rng.uniform(-3.0, 3.0)]
        })
        .collect();
    let mut w = CollisionWorld::new();
    w.add_boxes(&rows).unwrap();
    w
}

/// 16 fanned-out trajectories of 24 waypoints starting at `start`.
fn trajectories(start: [f32; 3]) -> Vec<[f32; 3]> {
    (0..16)
        .flat_map(|k| {
            let spread = k as f32 / 15.0 * 2.0 - 1.0;
            (0..24).map(move |i| {
                let t = i as f32 / 23.0;
                [start[0] + spread * t, start[1], start[2] + 2.0 * t]
            })
        })
        .collect()
}

fn collision(c: &mut Criterion) {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let world = scene(&mut rng);
    let origins: Vec<[f32; 3]> = (0..4096).map(|_| [rng.uniform(-10.0, 10.0), 0.5, rng.uniform(-10.0, 10.0)]).collect();
    let dirs: Vec<[f32; 3]> = (0..4096).map(|_| [rng.uniform(-1.0, 1.0), rng.uniform(-0.3, 0.3), rng.uniform(-1.0, 1.0)]).collect();
    let (mut dist, mut ids) = (vec![0.0; 4096], vec![0; 4096]);
    c.bench_function("raycast 4096 rays, 200 boxes", |b| {
        b.iter(|| world.raycast_batch(black_box(&origins), &dirs, 10.0, &mut dist, &mut ids).unwrap())
    });

    let mut free = Point3::new(0.0, 0.0, 0.0);
    while world.agent_collides(&AGENT, &free) {
        free = Point3::new(rng.uniform(-10.0, 10.0), 0.0, rng.uniform(-10.0, 10.0));
    }
    let step = Vector3::new(0.0, 0.0, -2.0);
    c.bench_function("cast_agent 2 m step, 200 boxes", |b| b.iter(|| world.cast_agent(&AGENT, black_box(&free), &step)));
    c.bench_function("move_agent 2 m step, 200 boxes", |b| b.iter(|| world.move_agent(&AGENT, black_box(&free), &step, true)));

    let waypoints = trajectories([free.x, 0.0, free.z]);
    c.bench_function("check_trajectories 16x24, 200 boxes", |b| {
        b.iter(|| world.check_trajectories(&AGENT, black_box(&waypoints), 16, 24).unwrap())
    });

    let cloud: Vec<[f32; 3]> = (0..10_000).map(|_| [rng.uniform(-3.0, 3.0), rng.uniform(0.0, 1.5), rng.uniform(0.0, 6.0)]).collect();
    let body = PointObstacles { radius: 0.18, height: 0.88, floor_clearance: 0.05 };
    let near = trajectories([0.0, 0.0, 0.0]);
    c.bench_function("check_trajectories_points 16x24, 10k points", |b| {
        b.iter(|| check_trajectories_points(black_box(&cloud), &near, 16, 24, body).unwrap())
    });
}

fn grid(c: &mut Criterion) {
    // 20 m x 20 m at 5 cm with two crossing walls, the size the simulator uses.
    let (rows, cols) = (400, 400);
    let mut occupied = vec![false; rows * cols];
    for i in 100..300 {
        occupied[i * cols + 200] = true;
    }
    for j in 50..350 {
        occupied[200 * cols + j] = true;
    }
    let grid = NavGrid::new(rows, cols, occupied, [0.0, 0.0], 0.05).unwrap();
    c.bench_function("distance_field 400x400", |b| b.iter(|| grid.distance_field(black_box(&[[1.0, 1.0]])).unwrap()));
    c.bench_function("geodesic 400x400 across the walls", |b| {
        b.iter(|| grid.geodesic(black_box([15.0, 15.0]), &[[1.0, 1.0]]).unwrap())
    });
    c.bench_function("shortest_path 400x400", |b| b.iter(|| grid.shortest_path(black_box([15.0, 15.0]), [1.0, 1.0]).unwrap()));
    c.bench_function("clearance (EDT) 400x400", |b| b.iter(|| grid.clearance()));
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).warm_up_time(Duration::from_millis(300)).measurement_time(Duration::from_secs(2));
    targets = collision, grid
}
criterion_main!(benches);
