//! Property tests of the collision queries and grid geodesics.

use proptest::prelude::*;
use smg_core::spatial::collision::{check_trajectories_points, SKIN, Agent, CollisionWorld, FloorRect, Point3, PointObstacles, Vector3};
use smg_core::spatial::grid::NavGrid;

const AGENT: Agent = Agent { radius: 0.18, height: 0.88 };

/// Up to 8 boxes `[cx, cy, cz, hx, hy, hz, yaw]` in a 6 m square room, some low enough to pass over.
fn boxes() -> impl Strategy<Value = Vec<[f32; 7]>> {
    prop::collection::vec(
        (-3.0f32..3.0, 0.0f32..1.2, -3.0f32..3.0, 0.05f32..0.8, 0.05f32..0.8, 0.05f32..0.8, -3.2f32..3.2)
            .prop_map(|(x, y, z, hx, hy, hz, yaw)| [x, y, z, hx, hy, hz, yaw]),
        1..8,
    )
}

fn world(rows: &[[f32; 7]]) -> CollisionWorld {
    let mut w = CollisionWorld::new();
    w.add_boxes(rows).unwrap();
    w
}

fn planar_motion() -> impl Strategy<Value = Vector3<f32>> {
    (0.0f32..std::f32::consts::TAU, 0.05f32..3.0).prop_map(|(a, len)| Vector3::new(a.cos() * len, 0.0, a.sin() * len))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn move_agent_never_ends_inside(rows in boxes(), x in -3.0f32..3.0, z in -3.0f32..3.0,
                                    motions in prop::collection::vec(planar_motion(), 1..6)) {
        let w = world(&rows);
        let mut pos = Point3::new(x, 0.0, z);
        prop_assume!(!w.agent_collides(&AGENT, &pos));
        for m in motions {
            let (end, _) = w.move_agent(&AGENT, &pos, &m, true);
            let (stopped, _) = w.move_agent(&AGENT, &pos, &m, false);
            prop_assert!(!w.agent_collides(&AGENT, &stopped), "stopped inside at {stopped:?} moving {m:?} from {pos:?}");
            // Without sliding the agent moves along the motion (off it by at most the contact skin, where a
            // grazing contact leaves no free point on it), and never past it.
            let along = (stopped - pos).dot(&m) / m.norm_squared();
            prop_assert!((stopped - (pos + m * along)).norm() <= SKIN + 1e-4 && along <= 1.0 + 1e-5);
            prop_assert!(!w.agent_collides(&AGENT, &end), "ended inside at {end:?} moving {m:?} from {pos:?}");
            // Sliding never takes the agent further than the motion asked for.
            prop_assert!((end - pos).norm() <= m.norm() + 1e-4);
            pos = end;
        }
    }

    #[test]
    fn cast_toi_agrees_with_overlap_tests(rows in boxes(), x in -3.0f32..3.0, z in -3.0f32..3.0, m in planar_motion()) {
        let w = world(&rows);
        let start = Point3::new(x, 0.0, z);
        prop_assume!(!w.agent_collides(&AGENT, &start));
        let eps = 2e-3 / m.norm();
        match w.cast_agent(&AGENT, &start, &m) {
            None => {
                for k in 0..=20 {
                    let p = start + m * (k as f32 / 20.0);
                    prop_assert!(!w.agent_collides(&AGENT, &p), "free cast but overlap at {k}/20");
                }
            }
            Some(hit) => {
                prop_assert!((0.0..=1.0).contains(&hit.toi));
                if hit.toi > eps {
                    prop_assert!(!w.agent_collides(&AGENT, &(start + m * (hit.toi - eps))), "overlap before toi");
                }
                prop_assert!(w.agent_clearance(&AGENT, &(start + m * hit.toi)) < 2e-3, "no contact at toi");
                // Unless the contact is grazing, the agent is inside just after it. Checked with the closed-form
                // clearance (exact for boxes): GJK's intersection test can miss a penetration of about a millimetre
                // between the cylinder's side and a parallel box face.
                let head_on = hit.normal.dot(&m.normalize()) < -0.2;
                if head_on && hit.toi + eps <= 1.0 {
                    let after = start + m * (hit.toi + eps);
                    prop_assert!(w.agent_clearance(&AGENT, &after) == 0.0, "no overlap after toi");
                }
            }
        }
    }

    #[test]
    fn ray_distance_matches_the_analytic_box(c in prop::array::uniform3(-2.0f32..2.0), h in prop::array::uniform3(0.1f32..1.0),
                                             yaw in -3.2f32..3.2, o in prop::array::uniform3(-6.0f32..6.0),
                                             d in prop::array::uniform3(-1.0f32..1.0)) {
        let dir = Vector3::from(d);
        prop_assume!(dir.norm() > 0.1);
        let dir = dir.normalize();
        let mut w = CollisionWorld::new();
        w.add_box(c, h, yaw).unwrap();
        // Slab test in the box frame: rotate by -yaw about y.
        let (s, co) = yaw.sin_cos();
        let local = |v: Vector3<f32>| Vector3::new(co * v.x - s * v.z, v.y, s * v.x + co * v.z);
        let lo = local(Point3::from(o) - Point3::from(c));
        let ld = local(dir);
        let (mut t0, mut t1) = (0.0f32, 100.0f32);
        for k in 0..3 {
            if ld[k].abs() < 1e-9 {
                if lo[k].abs() > h[k] { t0 = f32::INFINITY; }
                continue;
            }
            let (a, b) = ((-h[k] - lo[k]) / ld[k], (h[k] - lo[k]) / ld[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        let analytic = (t0 <= t1).then_some(t0);
        let got = w.raycast(&Point3::from(o), &dir, 100.0).map(|(_, t)| t);
        match (analytic, got) {
            (Some(a), Some(g)) => prop_assert!((a - g).abs() < 1e-3 * (1.0 + a), "{a} vs {g}"),
            (None, None) => {}
            // Rays that only graze an edge may go either way.
            (a, g) => prop_assert!(a.or(g).is_some() && (t1 - t0).abs() < 1e-3, "{a:?} vs {g:?}"),
        }
    }

    #[test]
    fn distance_field_is_never_below_euclidean(seed_cells in prop::collection::vec(any::<bool>(), 400),
                                               gx in 0.0f32..2.0, gz in 0.0f32..2.0) {
        // A 20 x 20 grid with ~1/4 of the cells blocked.
        let occupied: Vec<bool> = seed_cells.chunks(2).flat_map(|p| [p[0] && p[1], false]).collect();
        let grid = NavGrid::new(20, 20, occupied, [0.0, 0.0], 0.1).unwrap();
        let field = grid.distance_field(&[[gx, gz]]).unwrap();
        for (c, &d) in field.iter().enumerate() {
            let [x, z] = grid.to_world((c / 20) as i64, (c % 20) as i64);
            let euclid = (x - gx).hypot(z - gz);
            prop_assert!(d >= euclid - 1e-5, "cell {c}: {d} < {euclid}");
        }
    }
    #[test]
    fn point_cloud_check_matches_brute_force(
        points in prop::collection::vec(prop::array::uniform3(-4.0f32..4.0), 0..300),
        waypoints in prop::collection::vec(prop::array::uniform3(-6.0f32..6.0), 12),
    ) {
        // Heights of points in [-4, 4] and of waypoints in [-6, 6]: many points fall outside each span.
        let body = PointObstacles { radius: 0.3, height: 1.5, floor_clearance: 0.1 };
        let got = check_trajectories_points(&points, &waypoints, 3, 4, body).unwrap();
        for t in 0..3 {
            let (mut clearance, mut first) = (f32::INFINITY, -1i64);
            for (i, w) in waypoints[t * 4..t * 4 + 4].iter().enumerate() {
                let nearest = points
                    .iter()
                    .filter(|p| p[1] >= w[1] + body.floor_clearance && p[1] <= w[1] + body.height)
                    .map(|p| (p[0] - w[0]).hypot(p[2] - w[2]))
                    .fold(f32::INFINITY, f32::min);
                let gap = nearest - body.radius;
                clearance = clearance.min(gap.max(0.0));
                if gap <= 0.0 && first < 0 {
                    first = i as i64;
                }
            }
            prop_assert!((got.clearance[t] - clearance).abs() < 1e-5 || got.clearance[t] == clearance, "{} vs {clearance}", got.clearance[t]);
            prop_assert_eq!(got.first_hit[t], first);
        }
    }

    #[test]
    fn shortest_path_is_free_and_not_shorter_than_euclidean(seed_cells in prop::collection::vec(any::<bool>(), 400),
                                                             s in prop::array::uniform2(0.0f32..2.0), g in prop::array::uniform2(0.0f32..2.0)) {
        let occupied: Vec<bool> = seed_cells.chunks(2).flat_map(|p| [p[0] && p[1], false]).collect();
        let grid = NavGrid::new(20, 20, occupied, [0.0, 0.0], 0.1).unwrap();
        prop_assume!(grid.is_free(s) && grid.is_free(g));
        let geodesic = grid.geodesic(s, &[g]).unwrap();
        match grid.shortest_path(s, g) {
            Ok(path) => {
                let length: f64 = path.windows(2).map(|w| ((w[1][0] - w[0][0]) as f64).hypot((w[1][1] - w[0][1]) as f64)).sum();
                let euclid = ((g[0] - s[0]) as f64).hypot((g[1] - s[1]) as f64);
                prop_assert!(length >= euclid - 1e-5 && length <= geodesic + 1e-5, "{length} vs {euclid}, {geodesic}");
                for w in path.windows(2) {
                    prop_assert!(grid.line_of_sight(w[0], w[1]), "leg {w:?} crosses an occupied cell");
                }
            }
            Err(_) => prop_assert!(geodesic.is_infinite()),
        }
    }
    #[test]
    fn closed_form_clearance_matches_gjk(rows in boxes(), pillar in prop::array::uniform3(-2.0f32..2.0),
                                          base in prop::array::uniform3(-3.5f32..3.5)) {
        use parry3d::na::{Isometry3, UnitQuaternion, Vector3 as V};
        use parry3d::query::distance;
        use parry3d::shape::{Cuboid, Cylinder};
        let mut w = world(&rows);
        w.add_cylinder(pillar, 0.3, 0.5).unwrap();
        let base = Point3::from(base);
        let agent_pose = Isometry3::translation(base.x, base.y + 0.5 * AGENT.height, base.z);
        let agent_shape = Cylinder::new(0.5 * AGENT.height, AGENT.radius);
        let mut gjk = rows.iter().map(|r| {
            let pose = Isometry3::from_parts(V::new(r[0], r[1], r[2]).into(), UnitQuaternion::from_axis_angle(&V::y_axis(), r[6]));
            distance(&agent_pose, &agent_shape, &pose, &Cuboid::new(V::new(r[3], r[4], r[5]))).unwrap()
        }).fold(f32::INFINITY, f32::min);
        let pillar_pose = Isometry3::translation(pillar[0], pillar[1], pillar[2]);
        gjk = gjk.min(distance(&agent_pose, &agent_shape, &pillar_pose, &Cylinder::new(0.5, 0.3)).unwrap()).max(0.0);
        let ours = w.agent_clearance(&AGENT, &base);
        // GJK's estimates are upper bounds of the true distance and stop within a tolerance that reaches several
        // millimetres near a cylinder's rim (checked by hand on such cases); the closed form is exact there.
        prop_assert!(ours <= gjk + 1e-4 && gjk - ours < 1e-2, "closed form {ours} vs GJK {gjk}");
    }
}

proptest! {
    // Each case checks 1,600 cells against a GJK overlap test: fewer cases keep the debug run short.
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    #[test]
    fn occupancy_agrees_with_agent_overlap(rows in boxes(), pillar in prop::array::uniform3(-2.0f32..2.0),
                                           inflate in 0.05f32..0.4, y_min in 0.0f32..0.5) {
        let mut w = world(&rows);
        w.add_cylinder(pillar, 0.3, 0.5).unwrap();
        let (res, y_max) = (0.2f32, y_min + 0.8);
        let rect = FloorRect { xmin: -4.0, zmin: -4.0, xmax: 4.0, zmax: 4.0 };
        let raster = w.occupancy(rect, res, y_min, y_max, inflate).unwrap();
        let probe = Agent::new(inflate, y_max - y_min).unwrap();
        for (c, &cell) in raster.cells.iter().enumerate() {
            let (i, j) = (c / raster.cols, c % raster.cols);
            let base = Point3::new(-4.0 + (j as f32 + 0.5) * res, y_min, -4.0 + (i as f32 + 0.5) * res);
            if (cell == 1) != w.agent_collides(&probe, &base) {
                // Only a cell whose probe just touches the geometry may go either way.
                prop_assert!(w.agent_clearance(&probe, &base) < 1e-3, "cell ({i}, {j}) = {cell} disagrees");
            }
        }
    }
}

#[test]
fn open_ground_geodesic_overshoots_euclidean_by_under_three_percent() {
    let grid = NavGrid::new(200, 200, vec![false; 40_000], [0.0, 0.0], 0.05).unwrap();
    let field = grid.distance_field(&[[5.025, 5.025]]).unwrap();
    let mut worst = 0.0f32;
    for (c, &d) in field.iter().enumerate() {
        let [x, z] = grid.to_world((c / 200) as i64, (c % 200) as i64);
        let e = (x - 5.025).hypot(z - 5.025);
        if e > 1.0 {
            worst = worst.max(d / e - 1.0);
        }
    }
    assert!(worst < 0.03, "worst relative overshoot {worst}");
}
