//! A mesh's planar faces: its triangles grouped where they share an edge
//! and a plane, each face's outline (the edges it shares with no coplanar
//! neighbour: its border and the mouths of its bores), the point of a face
//! nearest a point, and the points of a face a probe can land on with room
//! to its outline. A CAD face split into many triangles is one face here;
//! a curved surface, tessellated, is as many faces as it has facets.

use super::mesh::Mesh;
use nalgebra::{Point2, Vector3};
use std::collections::HashMap;

/// Two triangles are coplanar when their normals differ by less than this
/// (rad) and each lies within [`PLANE_TOLERANCE_M`] of the other's plane.
const ANGLE_TOLERANCE_RAD: f64 = 1e-6;
/// See [`ANGLE_TOLERANCE_RAD`] (m).
const PLANE_TOLERANCE_M: f64 = 1e-9;

/// One planar face of a mesh (part frame, m).
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarFace {
    /// The outward unit normal.
    pub normal: Vector3<f64>,
    /// `normal · x` for every point `x` of the face.
    pub offset: f64,
    /// Its triangles' corners, counter-clockwise seen from outside.
    pub triangles: Vec<[Vector3<f64>; 3]>,
    /// The edges of its outline (each once).
    pub outline: Vec<[Vector3<f64>; 2]>,
    /// Its area (m²).
    pub area: f64,
    /// The centre of its area.
    pub centre: Vector3<f64>,
    /// Two in-plane unit axes, `u × v = normal`.
    pub axes: [Vector3<f64>; 2],
    /// Its extent along `axes` around `centre`: (least, greatest) of each.
    pub extent: [(f64, f64); 2],
}

/// The planar faces of a mesh, and which face each of its triangles is on.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarFaces {
    faces: Vec<PlanarFace>,
    of_triangle: Vec<usize>,
}

impl PlanarFaces {
    /// Groups `mesh`'s triangles into planar faces.
    pub fn of(mesh: &Mesh) -> PlanarFaces {
        let vertices = mesh.vertices();
        let triangles = mesh.triangles();
        let corners = |t: &[u32; 3]| t.map(|i| vertices[i as usize]);
        let normals: Vec<Vector3<f64>> = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = corners(t);
                (b - a).cross(&(c - a)).normalize()
            })
            .collect();
        // Union–find over edges shared by coplanar triangles.
        let mut parent: Vec<usize> = (0..triangles.len()).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        let mut by_edge: HashMap<(u32, u32), usize> = HashMap::new();
        for (i, t) in triangles.iter().enumerate() {
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                by_edge.insert((a, b), i);
            }
        }
        let coplanar = |i: usize, j: usize| {
            let (ni, nj) = (normals[i], normals[j]);
            ni.dot(&nj) > (ANGLE_TOLERANCE_RAD).cos()
                && corners(&triangles[j]).iter().all(|p| {
                    (p - vertices[triangles[i][0] as usize]).dot(&ni).abs() < PLANE_TOLERANCE_M
                })
        };
        for (i, t) in triangles.iter().enumerate() {
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                if let Some(&j) = by_edge.get(&(b, a)) {
                    if coplanar(i, j) {
                        let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                        parent[ri] = rj;
                    }
                }
            }
        }
        let mut index: HashMap<usize, usize> = HashMap::new();
        let mut members: Vec<Vec<usize>> = Vec::new();
        let mut of_triangle = vec![0; triangles.len()];
        for (i, slot) in of_triangle.iter_mut().enumerate() {
            let r = root(&mut parent, i);
            let face = *index.entry(r).or_insert_with(|| {
                members.push(Vec::new());
                members.len() - 1
            });
            members[face].push(i);
            *slot = face;
        }
        let faces = members
            .iter()
            .map(|group| {
                let mut area = 0.0;
                let mut moment = Vector3::zeros();
                let mut normal = Vector3::zeros();
                for &i in group {
                    let [a, b, c] = corners(&triangles[i]);
                    let doubled = (b - a).cross(&(c - a));
                    area += doubled.norm() / 2.0;
                    moment += doubled.norm() / 2.0 * (a + b + c) / 3.0;
                    normal += doubled;
                }
                let normal = normal.normalize();
                let centre = moment / area;
                // The outline: edges whose twin is on another face.
                let outline = group
                    .iter()
                    .flat_map(|&i| {
                        let t = triangles[i];
                        [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])]
                    })
                    .filter(|&(a, b)| {
                        by_edge
                            .get(&(b, a))
                            .is_none_or(|&j| of_triangle[j] != of_triangle[group[0]])
                    })
                    .map(|(a, b)| [vertices[a as usize], vertices[b as usize]])
                    .collect();
                let seed = if normal.x.abs() < 0.9 {
                    Vector3::x()
                } else {
                    Vector3::y()
                };
                let u = (seed - normal * normal.dot(&seed)).normalize();
                let v = normal.cross(&u);
                let mut extent = [(f64::INFINITY, f64::NEG_INFINITY); 2];
                for &i in group {
                    for p in corners(&triangles[i]) {
                        for (k, axis) in [u, v].iter().enumerate() {
                            let s = (p - centre).dot(axis);
                            extent[k] = (extent[k].0.min(s), extent[k].1.max(s));
                        }
                    }
                }
                PlanarFace {
                    normal,
                    offset: normal.dot(&centre),
                    triangles: group.iter().map(|&i| corners(&triangles[i])).collect(),
                    outline,
                    area,
                    centre,
                    axes: [u, v],
                    extent,
                }
            })
            .collect();
        PlanarFaces { faces, of_triangle }
    }

    /// The faces.
    pub fn faces(&self) -> &[PlanarFace] {
        &self.faces
    }

    /// The face triangle `t` of the mesh lies on.
    pub fn face_of_triangle(&self, t: usize) -> Option<usize> {
        self.of_triangle.get(t).copied()
    }
}

impl PlanarFace {
    /// The point of the face nearest `p`.
    pub fn nearest(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.triangles
            .iter()
            .map(|[a, b, c]| nearest_on_triangle(p, a, b, c))
            .min_by(|x, y| (x - p).norm_squared().total_cmp(&(y - p).norm_squared()))
            .unwrap_or(self.centre)
    }

    /// Whether `p`'s projection onto the face's plane falls on the face.
    pub fn covers(&self, p: &Vector3<f64>) -> bool {
        let q = p - self.normal * (self.normal.dot(p) - self.offset);
        let flat = |x: &Vector3<f64>| {
            let d = x - self.centre;
            Point2::new(d.dot(&self.axes[0]), d.dot(&self.axes[1]))
        };
        let q2 = flat(&q);
        self.triangles.iter().any(|[a, b, c]| {
            let (a, b, c) = (flat(a), flat(b), flat(c));
            let side = |o: &Point2<f64>, e: &Point2<f64>| (e - o).perp(&(q2 - o));
            side(&a, &b) >= -1e-15 && side(&b, &c) >= -1e-15 && side(&c, &a) >= -1e-15
        })
    }

    /// The distance (m) from `p`, a point of the face's plane, to its
    /// outline, and the unit direction to the outline's nearest point: how
    /// far, and which way, a landing point may stray before it leaves the
    /// face.
    pub fn room(&self, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
        self.outline
            .iter()
            .map(|[a, b]| nearest_on_segment(p, a, b) - p)
            .map(|d| (d.norm(), d))
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .map_or((f64::INFINITY, self.axes[0]), |(room, d)| {
                (room, if room > 0.0 { d / room } else { self.axes[0] })
            })
    }

    /// Half the face's lesser extent (m).
    pub fn half_size(&self) -> f64 {
        let [(u0, u1), (v0, v1)] = self.extent;
        0.5 * (u1 - u0).min(v1 - v0)
    }

    /// The points of an `n × n` grid over the face's extent (from 5 % to
    /// 95 % of it along each axis) that fall on it, each with its room to
    /// the outline ([`PlanarFace::room`]), those with less than `margin`
    /// dropped.
    pub fn grid(&self, n: usize, margin: f64) -> Vec<Landing> {
        let n = n.max(2);
        let at = |k: usize, i: usize| {
            let (lo, hi) = self.extent[k];
            lo + (hi - lo) * (0.05 + 0.9 * i as f64 / (n - 1) as f64)
        };
        let mut out = Vec::new();
        for a in 0..n {
            for b in 0..n {
                let point = self.centre + self.axes[0] * at(0, a) + self.axes[1] * at(1, b);
                if !self.covers(&point) {
                    continue;
                }
                let (room, towards) = self.room(&point);
                if room >= margin {
                    out.push(Landing {
                        point,
                        room,
                        towards,
                    });
                }
            }
        }
        out
    }
}

/// A point of a face and its room to the face's outline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Landing {
    /// The point (part frame, m).
    pub point: Vector3<f64>,
    /// Its distance to the outline (m).
    pub room: f64,
    /// The unit direction to the outline's nearest point.
    pub towards: Vector3<f64>,
}

/// The point of segment `ab` nearest `p`.
fn nearest_on_segment(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    let e = b - a;
    let t = ((p - a).dot(&e) / e.norm_squared().max(1e-300)).clamp(0.0, 1.0);
    a + e * t
}

/// The point of triangle `abc` nearest `p` (Ericson, *Real-Time Collision
/// Detection*, §5.1.5: by the Voronoi region `p` falls in).
fn nearest_on_triangle(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    c: &Vector3<f64>,
) -> Vector3<f64> {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return *a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return *b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return *c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube_split(times: usize) -> Mesh {
        // A 20 mm cube, each facet split in four `times` times.
        let cube = super::super::stl::box_facets(&Vector3::repeat(0.01));
        Mesh::from_facets(&super::super::stl::subdivided(&cube, times), 1.0).expect("a cube")
    }

    #[test]
    fn a_split_cube_has_six_square_faces_with_their_border_as_outline() {
        let faces = PlanarFaces::of(&cube_split(2));
        assert_eq!(faces.faces().len(), 6);
        for f in faces.faces() {
            assert!((f.area - 4e-4).abs() < 1e-12, "area {}", f.area);
            // The border of a face split 4×4 twice over: 4 sides of 4 edges.
            assert_eq!(f.outline.len(), 16);
            assert!((f.half_size() - 0.01).abs() < 1e-12);
            assert!((f.centre - f.normal * 0.01).norm() < 1e-12);
        }
    }

    #[test]
    fn the_nearest_point_and_the_room_match_the_square_in_closed_form() {
        let faces = PlanarFaces::of(&cube_split(1));
        let top = faces
            .faces()
            .iter()
            .find(|f| f.normal.z > 0.99)
            .expect("a top face");
        // Above the face: straight down onto it.
        let p = Vector3::new(0.003, -0.004, 0.02);
        assert!((top.nearest(&p) - Vector3::new(0.003, -0.004, 0.01)).norm() < 1e-15);
        assert!(top.covers(&p));
        // Past its edge: onto the edge.
        let q = Vector3::new(0.015, 0.002, 0.012);
        assert!((top.nearest(&q) - Vector3::new(0.01, 0.002, 0.01)).norm() < 1e-15);
        assert!(!top.covers(&q));
        // The room of a point on it is its distance to the nearer side.
        let on = Vector3::new(0.003, -0.008, 0.01);
        let (room, towards) = top.room(&on);
        assert!((room - 0.002).abs() < 1e-15);
        assert!((towards + Vector3::y()).norm() < 1e-12);
        let grid = top.grid(7, 0.0);
        assert_eq!(grid.len(), 49);
        for landing in grid {
            let p = landing.point;
            let exact = (0.01 - p.x.abs()).min(0.01 - p.y.abs());
            assert!((landing.room - exact).abs() < 1e-15);
        }
    }

    #[test]
    fn the_nearest_point_on_a_triangle_is_in_each_voronoi_region_exact() {
        let (a, b, c) = (Vector3::zeros(), Vector3::x(), Vector3::y());
        let cases = [
            (Vector3::new(-1.0, -1.0, 0.5), a),
            (Vector3::new(2.0, -0.5, 0.0), b),
            (Vector3::new(-0.1, 3.0, 0.0), c),
            (Vector3::new(0.5, -1.0, 0.0), Vector3::new(0.5, 0.0, 0.0)),
            (Vector3::new(-1.0, 0.5, 1.0), Vector3::new(0.0, 0.5, 0.0)),
            (Vector3::new(1.0, 1.0, 0.0), Vector3::new(0.5, 0.5, 0.0)),
            (Vector3::new(0.2, 0.3, -2.0), Vector3::new(0.2, 0.3, 0.0)),
        ];
        for (p, want) in cases {
            assert!(
                (nearest_on_triangle(&p, &a, &b, &c) - want).norm() < 1e-15,
                "{p:?}"
            );
        }
    }
}
