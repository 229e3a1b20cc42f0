//! The static scene as parry3d shapes, and the agent queries the simulator and the policy critic need: does the
//! agent's cylinder overlap anything, how far can it move (shape cast), where does it end when it slides along
//! walls, batches of ray casts, clearance along candidate trajectories, and a top-down occupancy raster.
//!
//! parry3d is pinned to 0.25 on purpose: it is the last release built on nalgebra, and nalgebra 0.34 is what the
//! rest of this crate uses, so points and poses pass straight through without a conversion layer (0.26+ moved to
//! glam).
//!
//! Frame: Habitat's (y up, floor at y = 0). The agent is a vertical cylinder whose *base* sits at the position it
//! is given and whose body spans `y .. y + height`. The floor itself is implicit: do not add it as geometry (an
//! agent standing on it would always touch it), and lift `position.y` if obstacles on the floor should be
//! stepped over.
//!
//! Objects live in a bounding-volume hierarchy whose leaf index is the object id; ids are never reused, so a
//! stale id is always an error instead of silently naming another object.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
/// Re-exported so the bindings name the same types without depending on nalgebra themselves.
pub use nalgebra::{Point3, Vector3};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::partitioning::{Bvh, BvhBuildStrategy};
use parry3d::query::{self, Ray, ShapeCastOptions};
use parry3d::shape::{Cylinder, SharedShape, TriMesh};

use crate::error::Result;
use crate::invalid;

/// Identifier of an object in a [`CollisionWorld`]; stable for the object's life, never reused.
pub type ObjectId = u32;

/// How far `move_agent` stops before a contact (metres): keeps the end pose strictly outside the geometry even
/// after round-off in the shape cast.
pub const SKIN: f32 = 1e-3;
/// Sliding iterations after the first contact of `move_agent` (corners need two).
pub const MAX_SLIDES: usize = 2;
/// Radius used when an occupancy raster asks for no inflation: a cell is then blocked when its centre line is.
const MIN_PROBE_RADIUS: f32 = 1e-4;

/// The agent's body: a vertical cylinder standing on its base position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Agent {
    pub radius: f32,
    pub height: f32,
}

impl Agent {
    pub fn new(radius: f32, height: f32) -> Result<Self> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(invalid!("agent radius must be a finite number > 0, got {radius}"));
        }
        if !(height.is_finite() && height > 0.0) {
            return Err(invalid!("agent height must be a finite number > 0, got {height}"));
        }
        Ok(Self { radius, height })
    }

    fn shape(&self) -> Cylinder {
        Cylinder::new(0.5 * self.height, self.radius)
    }

    /// parry's cylinder is centred on its pose; ours stands on its base.
    fn pose(&self, base: &Point3<f32>) -> Isometry3<f32> {
        Isometry3::translation(base.x, base.y + 0.5 * self.height, base.z)
    }

    fn aabb(&self, base: &Point3<f32>) -> Aabb {
        Aabb::new(
            Point3::new(base.x - self.radius, base.y, base.z - self.radius),
            Point3::new(base.x + self.radius, base.y + self.height, base.z + self.radius),
        )
    }
}

/// First contact of a shape cast: `toi` in `[0, 1]` as a fraction of the motion, `normal` the obstacle's outward
/// unit normal at the contact (pointing at the agent), `object` the obstacle hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CastHit {
    pub toi: f32,
    pub normal: Vector3<f32>,
    pub object: ObjectId,
}

/// Result of [`CollisionWorld::check_trajectories`], one entry per trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct TrajectoryCheck {
    /// Minimum over waypoints of the distance from the agent's cylinder to the scene (0 when penetrating,
    /// infinity for an empty world).
    pub clearance: Vec<f32>,
    /// Index of the first waypoint whose cylinder overlaps the scene, -1 if none.
    pub first_hit: Vec<i64>,
}

/// A top-down raster, row-major, rows along z and columns along x.
#[derive(Clone, Debug, PartialEq)]
pub struct Raster {
    pub rows: usize,
    pub cols: usize,
    pub cells: Vec<u8>,
}

/// Axis-aligned region `xmin, zmin, xmax, zmax` on the floor plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloorRect {
    pub xmin: f32,
    pub zmin: f32,
    pub xmax: f32,
    pub zmax: f32,
}

struct Object {
    shape: SharedShape,
    pose: Isometry3<f32>,
}

impl Object {
    fn cuboid(center: [f32; 3], half_extents: [f32; 3], yaw: f32) -> Result<Self> {
        finite3("box center", &center)?;
        if !half_extents.iter().all(|h| h.is_finite() && *h > 0.0) {
            return Err(invalid!("box half extents must be 3 finite numbers > 0, got {half_extents:?}"));
        }
        if !yaw.is_finite() {
            return Err(invalid!("box yaw must be finite, got {yaw}"));
        }
        let pose = Isometry3::from_parts(
            Translation3::new(center[0], center[1], center[2]),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw),
        );
        Ok(Self { shape: SharedShape::cuboid(half_extents[0], half_extents[1], half_extents[2]), pose })
    }

    fn cylinder(center: [f32; 3], radius: f32, half_height: f32) -> Result<Self> {
        finite3("cylinder center", &center)?;
        positive("cylinder radius", radius)?;
        positive("cylinder half_height", half_height)?;
        let pose = Isometry3::translation(center[0], center[1], center[2]);
        Ok(Self { shape: SharedShape::cylinder(half_height, radius), pose })
    }
}

/// The static scene: boxes, vertical cylinders and triangle meshes in one BVH.
#[derive(Default)]
pub struct CollisionWorld {
    objects: Vec<Option<Object>>,
    bvh: Bvh,
    live: usize,
}

fn finite3(name: &str, v: &[f32; 3]) -> Result<()> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(invalid!("{name} must be 3 finite numbers, got {v:?}"))
    }
}

fn positive(name: &str, v: f32) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid!("{name} must be a finite number > 0, got {v}"))
    }
}

/// Euclidean gap between two boxes (0 when they overlap): a lower bound of the distance between their contents.
fn aabb_gap(a: &Aabb, b: &Aabb) -> f32 {
    let lo = b.mins - a.maxs;
    let hi = a.mins - b.maxs;
    let gap = lo.sup(&hi).sup(&Vector3::zeros());
    gap.norm()
}

impl CollisionWorld {
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of live objects.
    pub fn len(&self) -> usize {
        self.live
    }

    pub fn is_empty(&self) -> bool {
        self.live == 0
    }

    fn insert(&mut self, object: Object) -> Result<ObjectId> {
        let id = u32::try_from(self.objects.len()).map_err(|_| invalid!("too many objects in the world"))?;
        self.bvh.insert(object.shape.compute_aabb(&object.pose), id);
        self.objects.push(Some(object));
        self.live += 1;
        Ok(id)
    }

    /// Inserts a validated batch and rebuilds the hierarchy once (a better tree than one insert at a time).
    fn insert_batch(&mut self, batch: Vec<Object>) -> Result<Vec<ObjectId>> {
        if self.objects.len() + batch.len() > u32::MAX as usize {
            return Err(invalid!("too many objects in the world"));
        }
        let first = self.objects.len() as u32;
        let n = batch.len() as u32;
        self.live += batch.len();
        self.objects.extend(batch.into_iter().map(Some));
        self.rebuild();
        Ok((first..first + n).collect())
    }

    /// A box centred at `center`, rotated by `yaw` radians about +y.
    pub fn add_box(&mut self, center: [f32; 3], half_extents: [f32; 3], yaw: f32) -> Result<ObjectId> {
        let object = Object::cuboid(center, half_extents, yaw)?;
        self.insert(object)
    }

    /// Boxes given as rows `[cx, cy, cz, hx, hy, hz, yaw]`; all rows are checked before any is added.
    pub fn add_boxes(&mut self, rows: &[[f32; 7]]) -> Result<Vec<ObjectId>> {
        let batch = rows
            .iter()
            .enumerate()
            .map(|(i, r)| Object::cuboid([r[0], r[1], r[2]], [r[3], r[4], r[5]], r[6]).map_err(|e| invalid!("box row {i}: {e}")))
            .collect::<Result<Vec<_>>>()?;
        self.insert_batch(batch)
    }

    /// A vertical cylinder (axis along y) centred at `center`.
    pub fn add_cylinder(&mut self, center: [f32; 3], radius: f32, half_height: f32) -> Result<ObjectId> {
        let object = Object::cylinder(center, radius, half_height)?;
        self.insert(object)
    }

    /// Vertical cylinders given as rows `[cx, cy, cz, radius, half_height]`; all checked before any is added.
    pub fn add_cylinders(&mut self, rows: &[[f32; 5]]) -> Result<Vec<ObjectId>> {
        let batch = rows
            .iter()
            .enumerate()
            .map(|(i, r)| Object::cylinder([r[0], r[1], r[2]], r[3], r[4]).map_err(|e| invalid!("cylinder row {i}: {e}")))
            .collect::<Result<Vec<_>>>()?;
        self.insert_batch(batch)
    }

    /// A triangle mesh in world coordinates. Meshes are surfaces: an agent entirely inside a closed mesh does
    /// not touch it.
    pub fn add_mesh(&mut self, vertices: &[[f32; 3]], triangles: &[[u32; 3]]) -> Result<ObjectId> {
        if vertices.is_empty() || triangles.is_empty() {
            return Err(invalid!(
                "a mesh needs at least one vertex and one triangle, got {} vertices and {} triangles",
                vertices.len(),
                triangles.len()
            ));
        }
        if let Some(v) = vertices.iter().find(|v| !v.iter().all(|x| x.is_finite())) {
            return Err(invalid!("mesh vertices must be finite, got {v:?}"));
        }
        if let Some(t) = triangles.iter().find(|t| t.iter().any(|&i| i as usize >= vertices.len())) {
            return Err(invalid!("mesh triangle {t:?} indexes past the {} vertices", vertices.len()));
        }
        let points = vertices.iter().map(|v| Point3::new(v[0], v[1], v[2])).collect();
        let mesh = TriMesh::new(points, triangles.to_vec()).map_err(|e| invalid!("mesh rejected by parry3d: {e:?}"))?;
        self.insert(Object { shape: SharedShape::new(mesh), pose: Isometry3::identity() })
    }

    /// Removes an object; its id becomes invalid for good.
    pub fn remove(&mut self, id: ObjectId) -> Result<()> {
        match self.objects.get_mut(id as usize).and_then(Option::take) {
            Some(_) => {
                self.bvh.remove(id);
                self.live -= 1;
                Ok(())
            }
            None => Err(invalid!("unknown object id {id} (never added or already removed)")),
        }
    }

    /// Rebuilds the hierarchy from scratch: incremental inserts give a slightly worse tree, so bulk loaders call
    /// this once at the end.
    pub fn rebuild(&mut self) {
        let leaves = self
            .objects
            .iter()
            .enumerate()
            .filter_map(|(id, o)| o.as_ref().map(|o| (id, o.shape.compute_aabb(&o.pose))));
        self.bvh = Bvh::from_iter(BvhBuildStrategy::default(), leaves);
    }

    /// Bounding box of every object, `None` when the world is empty.
    pub fn bounds(&self) -> Option<(Point3<f32>, Point3<f32>)> {
        (!self.is_empty()).then(|| {
            let aabb = self.bvh.root_aabb();
            (aabb.mins, aabb.maxs)
        })
    }

    fn object(&self, id: u32) -> &Object {
        // Leaves of the BVH are exactly the live objects.
        self.objects[id as usize].as_ref().expect("BVH leaf of a removed object")
    }

    fn overlaps(&self, pose: &Isometry3<f32>, shape: &Cylinder, aabb: &Aabb) -> bool {
        self.bvh.intersect_aabb(aabb).any(|id| {
            let o = self.object(id);
            query::intersection_test(pose, shape, &o.pose, &*o.shape).unwrap_or(false)
        })
    }

    /// Whether the agent standing at `base` overlaps any object (touching counts).
    pub fn agent_collides(&self, agent: &Agent, base: &Point3<f32>) -> bool {
        self.overlaps(&agent.pose(base), &agent.shape(), &agent.aabb(base))
    }

    /// Distance from the agent's cylinder at `base` to the nearest object (0 when overlapping, infinity when the
    /// world is empty). Closed form for boxes and cylinders (all vertical prisms), GJK for meshes.
    pub fn agent_clearance(&self, agent: &Agent, base: &Point3<f32>) -> f32 {
        let (pose, shape, aabb) = (agent.pose(base), agent.shape(), agent.aabb(base));
        self.bvh
            .find_best(
                f32::INFINITY,
                |node, _| aabb_gap(&node.aabb(), &aabb),
                |id, _| {
                    let o = self.object(id);
                    match Footprint::of(o) {
                        Some(f) => Some(f.distance_to_agent(&o.pose, agent, base)),
                        None => query::distance(&pose, &shape, &o.pose, &*o.shape).ok().map(|d| d.max(0.0)),
                    }
                },
            )
            .map_or(f32::INFINITY, |(_, d)| d)
    }

    /// First contact of the agent swept from `base` along `motion`, `None` if the whole motion is free. An agent
    /// that already overlaps something reports `toi = 0`.
    pub fn cast_agent(&self, agent: &Agent, base: &Point3<f32>, motion: &Vector3<f32>) -> Option<CastHit> {
        let (pose, shape, start) = (agent.pose(base), agent.shape(), agent.aabb(base));
        let swept = start.merged(&Aabb::new(start.mins + motion, start.maxs + motion));
        let options = ShapeCastOptions {
            max_time_of_impact: 1.0,
            target_distance: 0.0,
            stop_at_penetration: true,
            compute_impact_geometry_on_penetration: true,
        };
        let still = Vector3::zeros();
        let mut best: Option<CastHit> = None;
        for id in self.bvh.intersect_aabb(&swept) {
            let o = self.object(id);
            let Ok(Some(hit)) = query::cast_shapes(&pose, motion, &shape, &o.pose, &still, &*o.shape, options) else {
                continue;
            };
            if best.is_none_or(|b| hit.time_of_impact < b.toi) {
                best = Some(CastHit {
                    toi: hit.time_of_impact.clamp(0.0, 1.0),
                    normal: (o.pose * hit.normal2).into_inner(),
                    object: id,
                });
            }
        }
        best
    }

    /// Habitat-like motion: go to just before the first contact, then slide what is left of the motion along the
    /// contact plane (walls count as vertical planes, the slide stays on the floor plane), up to [`MAX_SLIDES`]
    /// times. Every accepted pose is checked free, so an agent that starts outside the geometry never ends inside
    /// it. An agent that starts inside may only leave by a move whose end is free.
    /// Without `slide` (habitat-sim's `allow_sliding: false`) the agent stops just before the first contact.
    /// Returns the end base position and whether any contact happened.
    pub fn move_agent(&self, agent: &Agent, base: &Point3<f32>, motion: &Vector3<f32>, slide: bool) -> (Point3<f32>, bool) {
        if self.agent_collides(agent, base) {
            let end = base + motion;
            return (if self.agent_collides(agent, &end) { *base } else { end }, true);
        }
        let mut pos = *base;
        let mut rest = *motion;
        let mut collided = false;
        for _ in 0..=(if slide { MAX_SLIDES } else { 0 }) {
            let len = rest.norm();
            if len < 1e-6 {
                break;
            }
            let Some(hit) = self.cast_agent(agent, &pos, &rest) else {
                let end = pos + rest;
                if !self.agent_collides(agent, &end) {
                    pos = end;
                }
                break;
            };
            collided = true;
            let horizontal = Vector3::new(hit.normal.x, 0.0, hit.normal.z);
            let plane = if horizontal.norm() > 1e-3 { horizontal.normalize() } else { hit.normal };
            // Back off from the contact along the normal (keeps a gap even for grazing motion: backing off along
            // a grazing motion leaves the agent touching, and every later cast from there hits at once), else
            // along the motion; if neither is free, stay where we are (known free).
            let contact = pos + rest * hit.toi;
            let candidates = [contact + plane * SKIN, pos + rest * ((hit.toi * len - SKIN).max(0.0) / len)];
            if let Some(free) = candidates.iter().find(|c| !self.agent_collides(agent, c)) {
                pos = *free;
            }
            let left = rest * (1.0 - hit.toi);
            let mut slide = left - plane * left.dot(&plane);
            slide.y = 0.0;
            rest = slide;
        }
        (pos, collided)
    }

    /// Distance along the unit `direction` from `origin` to the first object, within `max_dist`. Objects are
    /// solid: an origin inside one hits it at distance 0.
    pub fn raycast(&self, origin: &Point3<f32>, direction: &Vector3<f32>, max_dist: f32) -> Option<(ObjectId, f32)> {
        let ray = Ray::new(*origin, *direction);
        self.bvh.cast_ray(&ray, max_dist, |id, best| {
            let o = self.object(id);
            o.shape.cast_ray(&o.pose, &ray, best, true)
        })
    }

    /// A batch of rays; directions need not be unit (they are normalised), but must be non-zero and finite.
    /// Writes `max_dist` and -1 where a ray hits nothing.
    pub fn raycast_batch(
        &self,
        origins: &[[f32; 3]],
        directions: &[[f32; 3]],
        max_dist: f32,
        distances: &mut [f32],
        ids: &mut [i64],
    ) -> Result<()> {
        let n = origins.len();
        if directions.len() != n || distances.len() != n || ids.len() != n {
            return Err(invalid!("raycast needs as many directions as origins, got {} and {}", n, directions.len()));
        }
        positive("max_dist", max_dist)?;
        for (i, (o, d)) in origins.iter().zip(directions).enumerate() {
            let dir = Vector3::new(d[0], d[1], d[2]);
            let norm = dir.norm();
            let valid = norm.is_finite() && norm > 1e-12 && o.iter().all(|x| x.is_finite());
            if !valid {
                return Err(invalid!("ray {i}: origin must be finite and direction finite and non-zero, got {o:?} {d:?}"));
            }
            let hit = self.raycast(&Point3::new(o[0], o[1], o[2]), &(dir / norm), max_dist);
            (distances[i], ids[i]) = hit.map_or((max_dist, -1), |(id, t)| (t, id as i64));
        }
        Ok(())
    }

    /// Agent cylinders at every waypoint of `k` trajectories of `w` base positions each (row-major `k * w`).
    pub fn check_trajectories(&self, agent: &Agent, waypoints: &[[f32; 3]], k: usize, w: usize) -> Result<TrajectoryCheck> {
        if waypoints.len() != k * w {
            return Err(invalid!("expected {k} x {w} waypoints, got {}", waypoints.len()));
        }
        if let Some(p) = waypoints.iter().find(|p| !p.iter().all(|x| x.is_finite())) {
            return Err(invalid!("waypoints must be finite, got {p:?}"));
        }
        let mut check = TrajectoryCheck { clearance: vec![f32::INFINITY; k], first_hit: vec![-1; k] };
        for (t, traj) in waypoints.chunks(w.max(1)).enumerate().take(k) {
            for (i, p) in traj.iter().enumerate() {
                let d = self.agent_clearance(agent, &Point3::new(p[0], p[1], p[2]));
                check.clearance[t] = check.clearance[t].min(d);
                if d <= 0.0 && check.first_hit[t] < 0 {
                    check.first_hit[t] = i as i64;
                }
            }
        }
        Ok(check)
    }

    /// Top-down occupancy: cell `(i, j)` (centre `(xmin + (j + 0.5) res, zmin + (i + 0.5) res)`) is 1 when an
    /// agent of radius `inflate` whose body spans `y_min ..= y_max` overlaps an object there.
    pub fn occupancy(&self, rect: FloorRect, resolution: f32, y_min: f32, y_max: f32, inflate: f32) -> Result<Raster> {
        positive("resolution", resolution)?;
        let FloorRect { xmin, zmin, xmax, zmax } = rect;
        if ![xmin, zmin, xmax, zmax].iter().all(|v| v.is_finite()) || xmax <= xmin || zmax <= zmin {
            return Err(invalid!("bounds must be finite (xmin, zmin, xmax, zmax) with xmax > xmin and zmax > zmin, got {rect:?}"));
        }
        if !(y_min.is_finite() && y_max.is_finite() && y_max > y_min) {
            return Err(invalid!("need finite y_min < y_max, got {y_min} and {y_max}"));
        }
        if !(inflate.is_finite() && inflate >= 0.0) {
            return Err(invalid!("inflate must be a finite number >= 0, got {inflate}"));
        }
        let cols = ((xmax - xmin) / resolution).ceil() as usize;
        let rows = ((zmax - zmin) / resolution).ceil() as usize;
        if rows.saturating_mul(cols) > 100_000_000 {
            return Err(invalid!("occupancy of {rows} x {cols} cells is too large; use a coarser resolution"));
        }
        let mut cells = vec![0u8; rows * cols];
        let radius = inflate.max(MIN_PROBE_RADIUS);
        let probe = Cylinder::new(0.5 * (y_max - y_min), radius);
        let y_mid = 0.5 * (y_min + y_max);
        let cell_range = |lo: f32, hi: f32, origin: f32, n: usize| {
            let first = ((lo - radius - origin) / resolution - 0.5).floor().max(0.0) as usize;
            let last = (((hi + radius - origin) / resolution - 0.5).ceil().max(0.0) as usize).min(n.saturating_sub(1));
            first..=last
        };
        for (id, o) in self.objects.iter().enumerate() {
            let Some(o) = o else { continue };
            let aabb = self.bvh.leaf_node(id as u32).map_or_else(|| o.shape.compute_aabb(&o.pose), |n| n.aabb());
            if aabb.maxs.y < y_min || aabb.mins.y > y_max || aabb.maxs.x + radius < xmin || aabb.mins.x - radius > xmax
                || aabb.maxs.z + radius < zmin || aabb.mins.z - radius > zmax
            {
                continue;
            }
            let footprint = Footprint::of(o);
            for i in cell_range(aabb.mins.z, aabb.maxs.z, zmin, rows) {
                for j in cell_range(aabb.mins.x, aabb.maxs.x, xmin, cols) {
                    let cell = &mut cells[i * cols + j];
                    if *cell != 0 {
                        continue;
                    }
                    let centre = Point3::new(xmin + (j as f32 + 0.5) * resolution, y_mid, zmin + (i as f32 + 0.5) * resolution);
                    let blocked = match footprint {
                        Some(f) => f.within(&o.pose, &centre, radius),
                        None => query::intersection_test(&Isometry3::from(centre.coords), &probe, &o.pose, &*o.shape)
                            .unwrap_or(false),
                    };
                    *cell = blocked as u8;
                }
            }
        }
        Ok(Raster { rows, cols, cells })
    }
}

/// The floor-plan shape of a vertical prism (a box yawed about y, a vertical cylinder). A vertical cylinder meets
/// such a prism exactly when their height ranges overlap (checked by the caller on the AABB) and their
/// footprints meet, so the raster needs a 2-D distance per cell instead of a GJK run.
#[derive(Clone, Copy)]
enum Footprint {
    Rectangle { hx: f32, hz: f32, half_height: f32 },
    Disk { radius: f32, half_height: f32 },
}

impl Footprint {
    fn of(o: &Object) -> Option<Self> {
        if let Some(c) = o.shape.as_cuboid() {
            let h = c.half_extents;
            Some(Self::Rectangle { hx: h.x, hz: h.z, half_height: h.y })
        } else {
            o.shape.as_cylinder().map(|c| Self::Disk { radius: c.radius, half_height: c.half_height })
        }
    }

    /// Floor-plan distance from the point to the footprint (0 inside).
    fn plan_distance(self, pose: &Isometry3<f32>, p: &Point3<f32>) -> f32 {
        let local = pose.inverse_transform_point(&Point3::new(p.x, pose.translation.vector.y, p.z));
        match self {
            Self::Rectangle { hx, hz, .. } => (local.x.abs() - hx).max(0.0).hypot((local.z.abs() - hz).max(0.0)),
            Self::Disk { radius, .. } => (local.x.hypot(local.z) - radius).max(0.0),
        }
    }

    /// Whether the point's floor-plan distance to the footprint is at most `radius` (touching counts, as in
    /// `intersection_test`).
    fn within(self, pose: &Isometry3<f32>, p: &Point3<f32>, radius: f32) -> bool {
        self.plan_distance(pose, p) <= radius
    }

    /// Exact distance from the agent standing at `base` to the prism: both are products of a floor-plan shape
    /// and a height interval, so the squared distance is the sum of the two parts' squared distances.
    fn distance_to_agent(self, pose: &Isometry3<f32>, agent: &Agent, base: &Point3<f32>) -> f32 {
        let half_height = match self {
            Self::Rectangle { half_height, .. } | Self::Disk { half_height, .. } => half_height,
        };
        let y = pose.translation.vector.y;
        let plan = (self.plan_distance(pose, base) - agent.radius).max(0.0);
        let vertical = ((y - half_height) - (base.y + agent.height)).max(base.y - (y + half_height)).max(0.0);
        plan.hypot(vertical)
    }
}

/// Which points of a cloud count as obstacles for an agent standing at a waypoint: those whose height lies in
/// `wy + floor_clearance ..= wy + height` (the floor and anything the agent walks under are ignored).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointObstacles {
    pub radius: f32,
    pub height: f32,
    pub floor_clearance: f32,
}

/// Points bucketed in a uniform grid over the floor plane (counting sort, so building it is linear): the index
/// behind the point-cloud trajectory check, rebuilt on every call because depth clouds change every frame.
struct FloorHash {
    xz: Vec<[f32; 2]>,
    y: Vec<f32>,
    start: Vec<u32>,
    origin: [f32; 2],
    cell: f32,
    cols: usize,
    rows: usize,
}

impl FloorHash {
    /// Aim for a few points per cell; cap the table so a sparse, wide cloud stays cheap.
    const POINTS_PER_CELL: f32 = 2.0;
    const MAX_SIDE: usize = 512;

    /// Buckets the points whose height lies in `y_lo ..= y_hi`. Random clouds make the height test an
    /// unpredictable branch, so the filter is branch-free and runs once; later passes see only kept points.
    fn new(points: &[[f32; 3]], y_lo: f32, y_hi: f32) -> Self {
        let mut kept = vec![[0.0f32; 3]; points.len()];
        let mut n = 0usize;
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for p in points {
            kept[n] = *p;
            let keep = p[1] >= y_lo && p[1] <= y_hi;
            n += keep as usize;
        }
        kept.truncate(n);
        for p in &kept {
            lo = [lo[0].min(p[0]), lo[1].min(p[2])];
            hi = [hi[0].max(p[0]), hi[1].max(p[2])];
        }
        if n == 0 {
            return Self { xz: vec![], y: vec![], start: vec![0, 0], origin: [0.0; 2], cell: 1.0, cols: 1, rows: 1 };
        }
        let extent = [(hi[0] - lo[0]).max(1e-3), (hi[1] - lo[1]).max(1e-3)];
        let mut cell = (extent[0] * extent[1] * Self::POINTS_PER_CELL / n as f32).sqrt().max(1e-3);
        cell = cell.max(extent[0].max(extent[1]) / Self::MAX_SIDE as f32);
        let cols = ((extent[0] / cell) as usize + 1).min(Self::MAX_SIDE + 1);
        let rows = ((extent[1] / cell) as usize + 1).min(Self::MAX_SIDE + 1);
        let inv = 1.0 / cell;
        let keys: Vec<u32> = kept
            .iter()
            .map(|p| {
                let j = (((p[0] - lo[0]) * inv) as usize).min(cols - 1);
                let i = (((p[2] - lo[1]) * inv) as usize).min(rows - 1);
                (i * cols + j) as u32
            })
            .collect();
        let mut start = vec![0u32; rows * cols + 1];
        for &k in &keys {
            start[k as usize + 1] += 1;
        }
        for c in 0..rows * cols {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let (mut xz, mut y) = (vec![[0.0f32; 2]; n], vec![0.0f32; n]);
        for (p, &k) in kept.iter().zip(&keys) {
            let slot = &mut fill[k as usize];
            xz[*slot as usize] = [p[0], p[2]];
            y[*slot as usize] = p[1];
            *slot += 1;
        }
        Self { xz, y, start, origin: lo, cell, cols, rows }
    }

    /// Planar distance from `q` to the nearest point whose height is in `y_lo ..= y_hi` (infinity if none).
    /// Rings of cells are visited outwards until the ring's lower bound `(r - 1) * cell` passes the best.
    fn nearest(&self, q: [f32; 2], y_lo: f32, y_hi: f32) -> f32 {
        let cj = (((q[0] - self.origin[0]) / self.cell).floor().max(0.0) as usize).min(self.cols - 1) as isize;
        let ci = (((q[1] - self.origin[1]) / self.cell).floor().max(0.0) as usize).min(self.rows - 1) as isize;
        let max_ring = self.rows.max(self.cols) as isize;
        let mut best2 = f32::INFINITY;
        for r in 0..=max_ring {
            let bound = (r - 1).max(0) as f32 * self.cell;
            if bound * bound >= best2 {
                break;
            }
            for i in (ci - r).max(0)..=(ci + r).min(self.rows as isize - 1) {
                // Full edge rows of the ring; only its two side cells on the rows in between.
                let full = i == ci - r || i == ci + r;
                let step = if full || r == 0 { 1 } else { 2 * r };
                for j in (cj - r..=cj + r).step_by(step as usize) {
                    if j < 0 || j >= self.cols as isize {
                        continue;
                    }
                    let c = i as usize * self.cols + j as usize;
                    for k in self.start[c] as usize..self.start[c + 1] as usize {
                        let y = self.y[k];
                        if y < y_lo || y > y_hi {
                            continue;
                        }
                        let (dx, dz) = (self.xz[k][0] - q[0], self.xz[k][1] - q[1]);
                        best2 = best2.min(dx * dx + dz * dz);
                    }
                }
            }
        }
        best2.sqrt()
    }
}

/// Trajectory check against a point cloud (e.g. back-projected depth) instead of the scene: the agent at each
/// waypoint is a vertical cylinder, and a point is an obstacle when its height is inside the agent's span (see
/// [`PointObstacles`]); distance is then measured in the floor plane from the cylinder's axis. Clearance is that
/// distance minus the radius (0 when a point is inside the cylinder), minimised over each trajectory.
pub fn check_trajectories_points(
    points: &[[f32; 3]],
    waypoints: &[[f32; 3]],
    k: usize,
    w: usize,
    body: PointObstacles,
) -> Result<TrajectoryCheck> {
    positive("radius", body.radius)?;
    positive("height", body.height)?;
    if !(body.floor_clearance.is_finite() && body.floor_clearance >= 0.0 && body.floor_clearance < body.height) {
        return Err(invalid!("floor_clearance must be finite, >= 0 and below the height, got {}", body.floor_clearance));
    }
    if waypoints.len() != k * w {
        return Err(invalid!("expected {k} x {w} waypoints, got {}", waypoints.len()));
    }
    if let Some(p) = waypoints.iter().find(|p| !p.iter().all(|x| x.is_finite())) {
        return Err(invalid!("waypoints must be finite, got {p:?}"));
    }
    if let Some(p) = points.iter().find(|p| !p.iter().all(|x| x.is_finite())) {
        return Err(invalid!("points must be finite (drop invalid depth before back-projecting), got {p:?}"));
    }
    // Only points some waypoint could touch go into the hash.
    let (wy_lo, wy_hi) = waypoints.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| (a.min(p[1]), b.max(p[1])));
    let (y_lo, y_hi) = (wy_lo + body.floor_clearance, wy_hi + body.height);
    let hash = FloorHash::new(points, y_lo, y_hi);
    let mut check = TrajectoryCheck { clearance: vec![f32::INFINITY; k], first_hit: vec![-1; k] };
    for (t, traj) in waypoints.chunks(w.max(1)).enumerate().take(k) {
        for (i, p) in traj.iter().enumerate() {
            let gap = hash.nearest([p[0], p[2]], p[1] + body.floor_clearance, p[1] + body.height) - body.radius;
            check.clearance[t] = check.clearance[t].min(gap.max(0.0));
            if gap <= 0.0 && check.first_hit[t] < 0 {
                check.first_hit[t] = i as i64;
            }
        }
    }
    Ok(check)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn agent() -> Agent {
        Agent::new(0.2, 1.0).unwrap()
    }

    fn wall_world() -> CollisionWorld {
        // A wall whose face is the plane x = 1.
        let mut w = CollisionWorld::new();
        w.add_box([1.5, 1.0, 0.0], [0.5, 1.0, 5.0], 0.0).unwrap();
        w
    }

    #[test]
    fn collides_only_when_overlapping() {
        let w = wall_world();
        assert!(!w.agent_collides(&agent(), &Point3::new(0.0, 0.0, 0.0)));
        assert!(w.agent_collides(&agent(), &Point3::new(0.9, 0.0, 0.0)));
        // Above the wall's top (y = 2) the agent is free.
        assert!(!w.agent_collides(&agent(), &Point3::new(1.5, 2.01, 0.0)));
    }

    #[test]
    fn cast_stops_at_the_wall() {
        let w = wall_world();
        let hit = w.cast_agent(&agent(), &Point3::new(0.0, 0.0, 0.0), &Vector3::new(2.0, 0.0, 0.0)).unwrap();
        // The cylinder's side (x + 0.2) meets x = 1 after 0.8 m of 2 m.
        assert!((hit.toi - 0.4).abs() < 1e-3, "toi {}", hit.toi);
        assert!((hit.normal - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-3, "normal {:?}", hit.normal);
        assert!(w.cast_agent(&agent(), &Point3::new(0.0, 0.0, 0.0), &Vector3::new(-2.0, 0.0, 0.0)).is_none());
    }

    #[test]
    fn cast_normal_is_in_the_world_frame() {
        // A box yawed by 45 degrees is a diamond seen from above; an agent coming diagonally from -x, -z meets
        // the face whose outward normal is (-1, 0, -1) / sqrt(2), which a local-frame normal would miss.
        let mut w = CollisionWorld::new();
        w.add_box([2.0, 1.0, 2.0], [0.5, 1.0, 0.5], std::f32::consts::FRAC_PI_4).unwrap();
        let hit = w.cast_agent(&agent(), &Point3::new(0.3, 0.0, 0.0), &Vector3::new(2.0, 0.0, 2.0)).unwrap();
        let expected = Vector3::new(-1.0, 0.0, -1.0).normalize();
        assert!((hit.normal - expected).norm() < 1e-2, "normal {:?}", hit.normal);
    }

    #[test]
    fn move_slides_along_the_wall() {
        let w = wall_world();
        let (end, collided) = w.move_agent(&agent(), &Point3::new(0.0, 0.0, 0.0), &Vector3::new(2.0, 0.0, 1.0), true);
        assert!(collided);
        assert!(!w.agent_collides(&agent(), &end));
        assert!(end.x < 0.8 && end.x > 0.79, "end {end:?}");
        assert!((end.z - 1.0).abs() < 1e-2, "the z part of the motion survives the slide: {end:?}");
    }

    #[test]
    fn move_without_sliding_stops_at_the_wall() {
        let w = wall_world();
        let (end, collided) = w.move_agent(&agent(), &Point3::new(0.0, 0.0, 0.0), &Vector3::new(2.0, 0.0, 1.0), false);
        assert!(collided && !w.agent_collides(&agent(), &end));
        // On the line of the motion, just short of the contact: nothing of it is turned along the wall.
        assert!(end.x < 0.8 && end.x > 0.78 && (end.z - end.x / 2.0).abs() < 1e-3, "end {end:?}");
        // Stopped by a grazing contact, it keeps a gap: a step away from the wall goes the whole way.
        let (end, collided) = w.move_agent(&agent(), &Point3::new(0.0, 0.0, 0.0), &Vector3::new(1.0, 0.0, 5.0), false);
        assert!(collided);
        let (away, collided) = w.move_agent(&agent(), &end, &Vector3::new(-0.25, 0.0, 0.0), false);
        assert!(!collided && ((away - end).norm() - 0.25).abs() < 1e-5, "stuck at {end:?}: {away:?}");
    }

    #[test]
    fn ray_hits_box_face_and_reports_its_id() {
        let mut w = wall_world();
        let pillar = w.add_cylinder([-3.0, 1.0, 0.0], 0.5, 1.0).unwrap();
        let hit = w.raycast(&Point3::new(0.0, 0.5, 0.0), &Vector3::new(1.0, 0.0, 0.0), 10.0).unwrap();
        assert_eq!(hit.0, 0);
        assert!((hit.1 - 1.0).abs() < 1e-5);
        let hit = w.raycast(&Point3::new(0.0, 0.5, 0.0), &Vector3::new(-1.0, 0.0, 0.0), 10.0).unwrap();
        assert_eq!(hit.0, pillar);
        assert!((hit.1 - 2.5).abs() < 1e-5);
        assert!(w.raycast(&Point3::new(0.0, 0.5, 0.0), &Vector3::new(0.0, 0.0, 1.0), 10.0).is_none());
    }

    #[test]
    fn removed_ids_are_gone_for_good() {
        let mut w = wall_world();
        w.remove(0).unwrap();
        assert!(w.is_empty());
        assert!(w.remove(0).is_err());
        assert!(w.raycast(&Point3::new(0.0, 0.5, 0.0), &Vector3::new(1.0, 0.0, 0.0), 10.0).is_none());
        assert_eq!(w.add_box([0.0; 3], [1.0; 3], 0.0).unwrap(), 1);
    }

    #[test]
    fn clearance_is_distance_to_the_wall() {
        let w = wall_world();
        let c = w.check_trajectories(&agent(), &[[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.9, 0.0, 0.0]], 1, 3).unwrap();
        assert_eq!(c.first_hit, vec![2]);
        assert_eq!(c.clearance, vec![0.0]);
        let c = w.check_trajectories(&agent(), &[[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]], 1, 2).unwrap();
        assert!((c.clearance[0] - 0.3).abs() < 1e-4, "{:?}", c.clearance);
        // Rim of the agent's base to a box's top edge, diagonally above a corner.
        let mut w = CollisionWorld::new();
        w.add_box([0.0, 0.5, 0.0], [0.5, 0.5, 0.5], 0.0).unwrap();
        let d = w.agent_clearance(&agent(), &Point3::new(1.0, 1.3, 1.0));
        let expected = (0.5f32.hypot(0.5) - 0.2).hypot(0.3);
        assert!((d - expected).abs() < 1e-5, "{d} vs {expected}");
    }

    #[test]
    fn occupancy_marks_the_inflated_footprint() {
        let mut w = CollisionWorld::new();
        w.add_box([0.0, 0.5, 0.0], [0.5, 0.5, 0.5], 0.0).unwrap();
        let rect = FloorRect { xmin: -2.0, zmin: -2.0, xmax: 2.0, zmax: 2.0 };
        let r = w.occupancy(rect, 0.1, 0.1, 1.0, 0.2).unwrap();
        assert_eq!((r.rows, r.cols), (40, 40));
        let at = |x: f32, z: f32| r.cells[(((z + 2.0) / 0.1) as usize) * 40 + ((x + 2.0) / 0.1) as usize];
        assert_eq!(at(0.0, 0.0), 1);
        assert_eq!(at(0.65, 0.0), 1);
        assert_eq!(at(0.75, 0.0), 0);
        // Corner is rounded by the inflation radius.
        assert_eq!(at(0.65, 0.65), 0);
        // Above the box nothing is blocked.
        assert!(w.occupancy(rect, 0.1, 1.1, 2.0, 0.2).unwrap().cells.iter().all(|&c| c == 0));
    }
}
