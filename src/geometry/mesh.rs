//! A part's triangle mesh: welded vertices, its topology (is it closed,
//! is it oriented), its volume and centre, and the queries the checker and
//! the estimators ask of it (ray casts and point projections through
//! parry's BVH, the inside test, the section at a height).

use super::stl::Facet;
use nalgebra::{Point2, Vector2, Vector3};
use parry3d_f64::math::Vector as PVector;
use parry3d_f64::query::{PointQuery, Ray, RayCast};
use parry3d_f64::shape::{TriMesh, TriMeshFlags};
use std::collections::HashMap;

/// A closed, consistently oriented triangle mesh, in metres, in the part's
/// frame (the file's own frame, scaled).
#[derive(Clone)]
pub struct Mesh {
    vertices: Vec<Vector3<f64>>,
    triangles: Vec<[u32; 3]>,
    bvh: TriMesh,
}

impl std::fmt::Debug for Mesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mesh")
            .field("vertices", &self.vertices.len())
            .field("triangles", &self.triangles.len())
            .finish()
    }
}

impl PartialEq for Mesh {
    fn eq(&self, other: &Self) -> bool {
        self.vertices == other.vertices && self.triangles == other.triangles
    }
}

/// How a soup of facets fails to bound a solid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Topology {
    /// Triangles kept (degenerate ones dropped).
    pub triangles: usize,
    /// Facets dropped because two corners coincide.
    pub degenerate: usize,
    /// Edges with one triangle: holes in the surface.
    pub open_edges: usize,
    /// Edges with two triangles that run them the same way: a flipped face.
    pub flipped_edges: usize,
    /// Edges with more than two triangles.
    pub nonmanifold_edges: usize,
}

impl Topology {
    /// Closed, manifold and consistently oriented.
    pub fn is_solid(&self) -> bool {
        self.open_edges == 0 && self.flipped_edges == 0 && self.nonmanifold_edges == 0
    }
}

/// Why a soup of facets is not a mesh of a solid.
#[derive(Debug, Clone, PartialEq)]
pub enum MeshError {
    /// Open, flipped or non-manifold edges.
    NotSolid(Topology),
    /// Closed and oriented, but every face points inward (negative volume).
    InsideOut {
        /// The signed volume (m³).
        volume: f64,
    },
    /// No volume at all.
    Flat,
    /// A corner farther than a kilometre from the origin, once scaled.
    OutOfRange,
}

impl Mesh {
    /// Welds the facets' corners (exact equality in the file's numbers),
    /// scales them by `scale` (file unit → m) and proves the result bounds
    /// a solid.
    pub fn from_facets(facets: &[Facet], scale: f64) -> Result<Mesh, MeshError> {
        let (vertices, triangles, degenerate) = weld(facets, scale);
        if vertices
            .iter()
            .any(|v| v.iter().any(|c| !c.is_finite()) || v.amax() > 1e3)
        {
            return Err(MeshError::OutOfRange);
        }
        let mut topology = topology(&triangles);
        topology.degenerate = degenerate;
        if !topology.is_solid() {
            return Err(MeshError::NotSolid(topology));
        }
        let mesh_volume = signed_volume(&vertices, &triangles);
        let extent = bounds_of(&vertices).map_or(0.0, |(lo, hi)| (hi - lo).norm());
        if mesh_volume.abs() <= 1e-12 * extent.powi(3) || triangles.is_empty() {
            return Err(MeshError::Flat);
        }
        if mesh_volume < 0.0 {
            return Err(MeshError::InsideOut {
                volume: mesh_volume,
            });
        }
        // Oriented: parry computes the pseudo-normals that tell inside from
        // outside for a projection.
        let bvh = TriMesh::with_flags(
            vertices.iter().map(to_p).collect(),
            triangles.clone(),
            TriMeshFlags::ORIENTED,
        )
        .map_err(|_| MeshError::Flat)?;
        Ok(Mesh {
            vertices,
            triangles,
            bvh,
        })
    }

    /// The welded vertices (m).
    pub fn vertices(&self) -> &[Vector3<f64>] {
        &self.vertices
    }

    /// The triangles, counter-clockwise seen from outside.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The enclosed volume (m³).
    pub fn volume(&self) -> f64 {
        signed_volume(&self.vertices, &self.triangles)
    }

    /// The centre of the enclosed volume (uniform density).
    pub fn centroid(&self) -> Vector3<f64> {
        let mut moment = Vector3::zeros();
        let mut volume = 0.0;
        for t in &self.triangles {
            let [a, b, c] = self.corners(t);
            let v = a.dot(&b.cross(&c)) / 6.0;
            volume += v;
            moment += v * (a + b + c) / 4.0;
        }
        moment / volume
    }

    /// The axis-aligned bounds (min, max) in the part's frame.
    pub fn bounds(&self) -> (Vector3<f64>, Vector3<f64>) {
        bounds_of(&self.vertices).unwrap_or((Vector3::zeros(), Vector3::zeros()))
    }

    fn corners(&self, t: &[u32; 3]) -> [Vector3<f64>; 3] {
        [
            self.vertices[t[0] as usize],
            self.vertices[t[1] as usize],
            self.vertices[t[2] as usize],
        ]
    }

    /// The first surface point along a ray from `origin` in the unit
    /// direction `dir`, within `max` (m): its distance and the face's
    /// outward normal (whichever side the ray comes from).
    pub fn ray(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        max: f64,
    ) -> Option<(f64, Vector3<f64>)> {
        let ray = Ray::new(to_p(origin), to_p(dir));
        let hit = self.bvh.cast_local_ray_and_get_normal(&ray, max, false)?;
        let normal = self
            .triangles
            .get(hit.subshape as usize)
            .map(|t| {
                let [a, b, c] = self.corners(t);
                (b - a).cross(&(c - a)).normalize()
            })
            .unwrap_or_else(|| from_p(hit.normal));
        Some((hit.time_of_impact, normal))
    }

    /// The signed distance of `point` to the surface (negative inside) and
    /// the outward direction of that distance's gradient: the face's normal
    /// on a face, the direction from the nearest edge or corner beyond it.
    pub fn signed_distance(&self, point: &Vector3<f64>) -> (f64, Vector3<f64>) {
        let (distance, normal, _) = self.signed_distance_on(point);
        (distance, normal)
    }

    /// [`Mesh::signed_distance`] and the triangle the nearest point is on.
    pub fn signed_distance_on(&self, point: &Vector3<f64>) -> (f64, Vector3<f64>, usize) {
        let (projection, _) = self.bvh.project_local_point_and_get_feature(to_p(point));
        let triangle = projection.subshape as usize;
        let nearest = from_p(projection.point);
        let face = self
            .triangles
            .get(triangle)
            .map(|t| {
                let [a, b, c] = self.corners(t);
                (b - a).cross(&(c - a)).normalize()
            })
            .unwrap_or_else(Vector3::z);
        let sign = if projection.is_inside { -1.0 } else { 1.0 };
        let away = point - nearest;
        let distance = away.norm();
        if distance < 1e-12 {
            return (0.0, face, triangle);
        }
        let normal = away / distance * sign;
        // On a face the gradient is the face's normal; keep its exact value.
        if normal.dot(&face) > 1.0 - 1e-9 {
            (away.dot(&face), face, triangle)
        } else {
            (sign * distance, normal, triangle)
        }
    }

    /// The surface point nearest `point`.
    pub fn nearest(&self, point: &Vector3<f64>) -> Vector3<f64> {
        from_p(self.bvh.project_local_point(to_p(point), false).point)
    }

    /// Whether `point` is inside the solid: the parity of the surface's
    /// crossings along a fixed oblique ray.
    pub fn contains(&self, point: &Vector3<f64>) -> bool {
        let dir = Vector3::new(0.538_1, 0.318_7, 0.780_3).normalize();
        let mut origin = *point;
        let mut crossings = 0;
        let reach = {
            let (lo, hi) = self.bounds();
            (hi - lo).norm() + (point - (lo + hi) / 2.0).norm() + 1.0
        };
        // Each crossing moves the origin just past the surface.
        while let Some((t, _)) = self.ray(&origin, &dir, reach) {
            crossings += 1;
            origin += dir * (t + 1e-9);
            if crossings > 10_000 {
                break;
            }
        }
        crossings % 2 == 1
    }

    /// The convex hull of the mesh's section by the plane `z = height`
    /// (counter-clockwise), or `None` where the plane misses it.
    pub fn section_hull(&self, height: f64) -> Option<Vec<Point2<f64>>> {
        let mut points = Vec::new();
        for t in &self.triangles {
            let c = self.corners(t);
            for (a, b) in [(c[0], c[1]), (c[1], c[2]), (c[2], c[0])] {
                let (da, db) = (a.z - height, b.z - height);
                if da == 0.0 {
                    points.push(Point2::new(a.x, a.y));
                }
                if (da < 0.0 && db > 0.0) || (da > 0.0 && db < 0.0) {
                    let s = da / (da - db);
                    let p = a + (b - a) * s;
                    points.push(Point2::new(p.x, p.y));
                }
            }
        }
        let hull = convex_hull(points);
        (hull.len() >= 3).then_some(hull)
    }
}

/// The narrowest width of a convex polygon (counter-clockwise): the least,
/// over its edges, of its extent along the edge's normal.
pub fn narrowest_width(hull: &[Point2<f64>]) -> f64 {
    narrowest(hull).map_or(f64::INFINITY, |(width, _)| width)
}

/// The narrowest width of a convex polygon and the unit direction it is
/// measured along (an edge's inward normal); `None` for fewer than two
/// distinct corners.
pub fn narrowest(hull: &[Point2<f64>]) -> Option<(f64, Vector2<f64>)> {
    let n = hull.len();
    (0..n)
        .filter_map(|i| {
            let e = hull[(i + 1) % n] - hull[i];
            (e.norm() > 0.0).then(|| {
                let normal = Vector2::new(-e.y, e.x).normalize();
                let width = hull
                    .iter()
                    .map(|p| (p - hull[i]).dot(&normal).abs())
                    .fold(0.0, f64::max);
                (width, normal)
            })
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
}

/// Andrew's monotone chain: the convex hull, counter-clockwise, without
/// collinear points. Points closer than 1 pm are one point, and a turn of
/// less than 10⁻¹⁸ m² (rounding on collinear points) is no turn, so that
/// computed sections give no sliver edges.
pub fn convex_hull(mut points: Vec<Point2<f64>>) -> Vec<Point2<f64>> {
    points.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    points.dedup_by(|a, b| (*a - *b).norm() < 1e-12);
    if points.len() < 3 {
        return points;
    }
    let cross = |o: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>| (a - o).perp(&(b - o));
    let mut hull: Vec<Point2<f64>> = Vec::with_capacity(points.len() * 2);
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Point2<f64>>> = if pass == 0 {
            Box::new(points.iter())
        } else {
            Box::new(points.iter().rev())
        };
        for p in iter {
            while hull.len() >= start + 2
                && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 1e-18
            {
                hull.pop();
            }
            hull.push(*p);
        }
        hull.pop();
    }
    hull
}

/// A nalgebra vector as parry's.
pub(super) fn to_p(v: &Vector3<f64>) -> PVector {
    PVector::new(v.x, v.y, v.z)
}

fn from_p(v: PVector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

type Welded = (Vec<Vector3<f64>>, Vec<[u32; 3]>, usize);

fn weld(facets: &[Facet], scale: f64) -> Welded {
    let mut index: HashMap<[u64; 3], u32> = HashMap::new();
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    let mut degenerate = 0;
    for facet in facets {
        let mut t = [0u32; 3];
        for (k, corner) in facet.iter().enumerate() {
            // +0.0 and −0.0 are the same corner.
            let key = [0, 1, 2].map(|i| (corner[i] + 0.0).to_bits());
            t[k] = *index.entry(key).or_insert_with(|| {
                vertices.push(corner * scale);
                (vertices.len() - 1) as u32
            });
        }
        let [a, b, c] = t.map(|i| vertices[i as usize]);
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] || (b - a).cross(&(c - a)).norm() == 0.0 {
            degenerate += 1;
            continue;
        }
        triangles.push(t);
    }
    (vertices, triangles, degenerate)
}

fn topology(triangles: &[[u32; 3]]) -> Topology {
    let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
    for t in triangles {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            *directed.entry((a, b)).or_default() += 1;
        }
    }
    let mut topology = Topology {
        triangles: triangles.len(),
        ..Topology::default()
    };
    for (&(a, b), &forward) in &directed {
        if a > b && directed.contains_key(&(b, a)) {
            continue; // counted from the other direction
        }
        let backward = directed.get(&(b, a)).copied().unwrap_or(0);
        match forward + backward {
            1 => topology.open_edges += 1,
            2 if forward == 1 => {}
            2 => topology.flipped_edges += 1,
            _ => topology.nonmanifold_edges += 1,
        }
    }
    topology
}

fn signed_volume(vertices: &[Vector3<f64>], triangles: &[[u32; 3]]) -> f64 {
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum()
}

fn bounds_of(vertices: &[Vector3<f64>]) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let first = *vertices.first()?;
    Some(
        vertices
            .iter()
            .fold((first, first), |(lo, hi), v| (lo.inf(v), hi.sup(v))),
    )
}
