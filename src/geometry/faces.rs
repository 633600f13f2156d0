//! A mesh's planar faces: its triangles grouped where they share an edge
//! and a plane, each face's outline (the edges it shares with no coplanar
//! neighbour: its border and the mouths of its bores), the point of a face
//! nearest a point, and the points of a face a probe can land on with room
//! to its outline. A CAD face split into many triangles is one face here;
//! a curved surface, tessellated, is as many faces as it has facets. The
//! faces' bounding boxes are kept in a BVH (parry's), so the face a point
//! lies over is found among the few faces, not the many triangles.

use super::mesh::{Mesh, to_p};
use nalgebra::{Point2, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy};
use parry3d_f64::query::PointQuery;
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
    /// The outline in the plane's coordinates along `axes` about `centre`.
    flat_outline: FlatOutline,
}

/// A face's outline in its plane, its edges binned by the band of the
/// second coordinate they span: the edges a line `v = q.y` crosses are
/// those of `q.y`'s band.
#[derive(Debug, Clone, PartialEq)]
struct FlatOutline {
    edges: Vec<[Point2<f64>; 2]>,
    /// The first band's least `v` and each band's height.
    v0: f64,
    height: f64,
    /// Per band, the edges whose span of `v` meets it.
    bands: Vec<Vec<u32>>,
}

impl FlatOutline {
    /// About four edges to a band.
    fn new(edges: Vec<[Point2<f64>; 2]>) -> FlatOutline {
        let (lo, hi) = edges
            .iter()
            .flatten()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.y), hi.max(p.y))
            });
        let count = (edges.len() / 4).clamp(1, 4096);
        let height = ((hi - lo) / count as f64).max(1e-300);
        let band = |v: f64| (((v - lo) / height) as usize).min(count - 1);
        let mut bands = vec![Vec::new(); count];
        if lo.is_finite() {
            for (i, [a, b]) in edges.iter().enumerate() {
                let (first, last) = (band(a.y.min(b.y)), band(a.y.max(b.y)));
                for edges in &mut bands[first..=last] {
                    edges.push(i as u32);
                }
            }
        }
        FlatOutline {
            edges,
            v0: lo,
            height,
            bands,
        }
    }

    /// Whether `q` is inside the outline: an odd count of its edges
    /// crossed by the ray from `q` along `+u`.
    fn contains(&self, q: &Point2<f64>) -> bool {
        let k = (q.y - self.v0) / self.height;
        if !(k >= 0.0 && k < self.bands.len() as f64 + 1.0) {
            return false;
        }
        let band = &self.bands[(k as usize).min(self.bands.len() - 1)];
        let mut inside = false;
        for &i in band {
            let [a, b] = self.edges[i as usize];
            if (a.y > q.y) != (b.y > q.y) && q.x < a.x + (q.y - a.y) / (b.y - a.y) * (b.x - a.x) {
                inside = !inside;
            }
        }
        inside
    }
}

/// The planar faces of a mesh, and which face each of its triangles is on.
#[derive(Debug, Clone)]
pub struct PlanarFaces {
    faces: Vec<PlanarFace>,
    of_triangle: Vec<usize>,
    /// The faces' bounding boxes (leaf `i` is face `i`).
    bvh: Bvh,
    /// The mesh's edges between two faces (its creases).
    creases: Vec<Crease>,
    /// The creases' bounding boxes (leaf `i` is crease `i`).
    crease_bvh: Bvh,
}

/// An edge of the mesh between two planar faces, with the pseudo-normals
/// that tell inside from outside where the surface's nearest point is on
/// it (Bærentzen and Aanæs, *Signed distance computation using the angle
/// weighted pseudonormal*, 2005): the sum of its two faces' normals along
/// it, each end's angle-weighted normal at that end.
#[derive(Debug, Clone, PartialEq)]
struct Crease {
    ends: [Vector3<f64>; 2],
    faces: [usize; 2],
    along: Vector3<f64>,
    at_ends: [Vector3<f64>; 2],
}

impl PartialEq for PlanarFaces {
    fn eq(&self, other: &Self) -> bool {
        self.faces == other.faces && self.of_triangle == other.of_triangle
    }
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
                let outline: Vec<[Vector3<f64>; 2]> = group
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
                let flat = |x: &Vector3<f64>| {
                    let d = x - centre;
                    Point2::new(d.dot(&u), d.dot(&v))
                };
                let flat_outline =
                    FlatOutline::new(outline.iter().map(|[a, b]| [flat(a), flat(b)]).collect());
                PlanarFace {
                    normal,
                    offset: normal.dot(&centre),
                    triangles: group.iter().map(|&i| corners(&triangles[i])).collect(),
                    outline,
                    area,
                    centre,
                    axes: [u, v],
                    extent,
                    flat_outline,
                }
            })
            .collect::<Vec<PlanarFace>>();
        let boxes: Vec<Aabb> = faces
            .iter()
            .map(|face| {
                let (mut lo, mut hi) = (
                    Vector3::repeat(f64::INFINITY),
                    Vector3::repeat(f64::NEG_INFINITY),
                );
                for p in face.triangles.iter().flatten() {
                    lo = lo.inf(p);
                    hi = hi.sup(p);
                }
                Aabb::new(to_p(&lo), to_p(&hi))
            })
            .collect();
        let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &boxes);
        // Each vertex's angle-weighted normal.
        let mut at_vertex = vec![Vector3::zeros(); vertices.len()];
        for (t, n) in triangles.iter().zip(&normals) {
            let c = corners(t);
            for k in 0..3 {
                let (e1, e2) = (c[(k + 1) % 3] - c[k], c[(k + 2) % 3] - c[k]);
                at_vertex[t[k] as usize] += n * e1.angle(&e2);
            }
        }
        // The edges between faces, as (corner, corner, face, face) …
        let mut pieces: Vec<(u32, u32, usize, usize)> = Vec::new();
        for (i, t) in triangles.iter().enumerate() {
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                let twin = by_edge.get(&(b, a)).copied();
                if twin.is_some_and(|j| of_triangle[j] == of_triangle[i] || a > b) {
                    continue;
                }
                let j = twin.unwrap_or(i);
                pieces.push((a, b, of_triangle[i], of_triangle[j]));
            }
        }
        // … joined where a face split into many triangles splits a straight
        // edge: a corner with only two pieces, in line. Its angle-weighted
        // normal is then along the sum of the two faces' normals, as every
        // point of the joined edge's is.
        let mut at: HashMap<u32, Vec<usize>> = HashMap::new();
        for (k, &(a, b, _, _)) in pieces.iter().enumerate() {
            at.entry(a).or_default().push(k);
            at.entry(b).or_default().push(k);
        }
        let in_line = |x: u32, y: u32, z: u32| {
            let (u, w) = (
                vertices[y as usize] - vertices[x as usize],
                vertices[z as usize] - vertices[y as usize],
            );
            u.dot(&w) > 0.0 && u.cross(&w).norm() <= 1e-9 * u.norm() * w.norm()
        };
        let mut used = vec![false; pieces.len()];
        let mut creases = Vec::new();
        for k in 0..pieces.len() {
            if used[k] {
                continue;
            }
            used[k] = true;
            let (mut a, mut b, fa, fb) = pieces[k];
            // Extend past `end`, away from `from`, while the corner joins.
            let extend = |from: u32, end: u32, used: &mut Vec<bool>| -> u32 {
                let (mut from, mut end) = (from, end);
                loop {
                    let Some(next) = at.get(&end).filter(|v| v.len() == 2).and_then(|v| {
                        v.iter().copied().find(|&n| {
                            let (_, _, ga, gb) = pieces[n];
                            !used[n] && ((ga, gb) == (fa, fb) || (gb, ga) == (fa, fb))
                        })
                    }) else {
                        return end;
                    };
                    let (x, y, _, _) = pieces[next];
                    let far = if x == end { y } else { x };
                    if !in_line(from, end, far) {
                        return end;
                    }
                    used[next] = true;
                    (from, end) = (end, far);
                }
            };
            b = extend(a, b, &mut used);
            a = extend(b, a, &mut used);
            let n = |f: usize| normals[members[f][0]];
            creases.push(Crease {
                ends: [vertices[a as usize], vertices[b as usize]],
                faces: [fa, fb],
                along: n(fa) + if fa == fb { Vector3::zeros() } else { n(fb) },
                at_ends: [at_vertex[a as usize], at_vertex[b as usize]],
            });
        }
        let crease_boxes: Vec<Aabb> = creases
            .iter()
            .map(|c| {
                let [a, b] = c.ends;
                Aabb::new(to_p(&a.inf(&b)), to_p(&a.sup(&b)))
            })
            .collect();
        let crease_bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &crease_boxes);
        PlanarFaces {
            faces,
            of_triangle,
            bvh,
            creases,
            crease_bvh,
        }
    }

    /// The signed distance of `p` to the mesh (negative inside), the
    /// outward direction of its gradient (a face's normal on a face, the
    /// direction from the nearest crease or corner beyond it) and the face
    /// its nearest point is on (of a crease's two, the one `p` is more
    /// over): the same as [`Mesh::signed_distance_on`], found among the
    /// faces and the creases between them rather than every triangle, so a
    /// face split into many triangles costs no more than one. `None` when
    /// `p` is not finite.
    pub fn signed_distance(&self, p: &Vector3<f64>) -> Option<(f64, Vector3<f64>, usize)> {
        self.signed_distance_within(p, f64::MAX)
    }

    /// [`PlanarFaces::signed_distance`] where the surface is less than
    /// `limit` (m) from `p`; `None` where it is not (inside the solid or
    /// out: it does not say) or `p` is not finite.
    /// The search skips every face and crease at least `limit` away, so a
    /// caller to whom a farther surface is as good as none (a likelihood
    /// saturated at its outlier distance) pays only for the near ones.
    pub fn signed_distance_within(
        &self,
        p: &Vector3<f64>,
        limit: f64,
    ) -> Option<(f64, Vector3<f64>, usize)> {
        let point = to_p(p);
        let aabb = |node: &parry3d_f64::partitioning::BvhNode, _| {
            node.aabb().distance_to_local_point(point, true)
        };
        let height = |f: usize| self.faces[f].normal.dot(p) - self.faces[f].offset;
        // The faces, those whose nearest point is on their outline weighed
        // by a lower bound: if a face's inside wins, every other face is at
        // least as far and the answer is exact.
        let (first, (_, inside)) = self.bvh.find_best(limit, aabb, |leaf, best| {
            self.faces.get(leaf as usize)?.distance_within(p, best)
        })?;
        if inside {
            let f = first as usize;
            return Some((height(f), self.faces[f].normal, f));
        }
        // Else the nearest crease, unless a face's inside is nearer still.
        let crease = self.crease_bvh.find_best(limit, aabb, |leaf, _| {
            let [a, b] = self.creases.get(leaf as usize)?.ends;
            let t = segment_parameter(p, &a, &b);
            Some(((p - (a + (b - a) * t)).norm(), t))
        });
        let bound = crease.map_or(limit, |(_, (d, _))| d);
        let over = self.bvh.find_best(bound, aabb, |leaf, best| {
            match self.faces.get(leaf as usize)?.distance_within(p, best)? {
                (d, true) => Some(d),
                (_, false) => None,
            }
        });
        if let Some((f, _)) = over {
            let f = f as usize;
            return Some((height(f), self.faces[f].normal, f));
        }
        if let Some((i, (distance, t))) = crease {
            let c = &self.creases[i as usize];
            let [a, b] = c.ends;
            let away = p - (a + (b - a) * t);
            let pseudo = if t <= 0.0 {
                c.at_ends[0]
            } else if t >= 1.0 {
                c.at_ends[1]
            } else {
                c.along
            };
            let sign = if away.dot(&pseudo) <= 0.0 { -1.0 } else { 1.0 };
            let [fa, fb] = c.faces;
            let face = if away.dot(&self.faces[fa].normal) >= away.dot(&self.faces[fb].normal) {
                fa
            } else {
                fb
            };
            if distance < 1e-12 {
                return Some((0.0, self.faces[face].normal, face));
            }
            return Some((sign * distance, away / distance * sign, face));
        }
        None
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
    /// How far `p` is from the face if that is less than `best`: the
    /// exact distance where the face's nearest point is `p`'s projection
    /// onto its plane (inside its outline, counted by crossings of the
    /// outline, which holds the mouths of its bores too), flagged `true`;
    /// else a lower bound of it (through the face's extent), flagged
    /// `false`. `None` when the plane alone is at least `best` away.
    fn distance_within(&self, p: &Vector3<f64>, best: f64) -> Option<(f64, bool)> {
        let h = self.normal.dot(p) - self.offset;
        if h.abs() >= best {
            return None;
        }
        let d = p - self.centre;
        let q = Point2::new(d.dot(&self.axes[0]), d.dot(&self.axes[1]));
        let [(u0, u1), (v0, v1)] = self.extent;
        let du = (u0 - q.x).max(q.x - u1).max(0.0);
        let dv = (v0 - q.y).max(q.y - v1).max(0.0);
        if du == 0.0 && dv == 0.0 && self.flat_outline.contains(&q) {
            return Some((h.abs(), true));
        }
        Some(((h * h + du * du + dv * dv).sqrt(), false))
    }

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
    a + (b - a) * segment_parameter(p, a, b)
}

/// Where along segment `ab` (0 at `a`, 1 at `b`) its point nearest `p` is.
fn segment_parameter(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let e = b - a;
    ((p - a).dot(&e) / e.norm_squared().max(1e-300)).clamp(0.0, 1.0)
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
        // Its twelve edges, each split in four, joined again.
        assert_eq!(faces.creases.len(), 12);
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
    fn the_faces_and_their_creases_give_the_meshs_own_signed_distance() {
        // The example prism (its bore's facets as faces) split in four,
        // and a split cube: points of their bounds 5 mm wider, inside and
        // out, on a fixed low-discrepancy sequence, against the
        // triangles' own answer.
        let prism = {
            let stl = include_bytes!("../../tasks/parts/hex_bore.stl");
            let facets = super::super::stl::parse(stl).expect("STL");
            Mesh::from_facets(&super::super::stl::subdivided(&facets, 1), 1e-3).expect("solid")
        };
        for mesh in [prism, cube_split(2)] {
            let faces = PlanarFaces::of(&mesh);
            let (lo, hi) = mesh.bounds();
            let (mut over, mut off, mut inside) = (0, 0, 0);
            for i in 1..=4000u32 {
                // An additive recurrence on the plastic number's powers.
                let g = [
                    0.819_172_513_396_164_4,
                    0.671_043_606_703_789_2,
                    0.549_700_477_901_970_4,
                ];
                let t = Vector3::from_fn(|k, _| (0.5 + g[k] * f64::from(i)).fract());
                let p = lo - Vector3::repeat(0.005)
                    + (hi - lo + Vector3::repeat(0.01)).component_mul(&t);
                let (want, gradient, triangle) = mesh.signed_distance_on(&p);
                let (distance, normal, face) = faces.signed_distance(&p).expect("finite");
                assert!(
                    (distance - want).abs() < 1e-12,
                    "{p:?}: {distance} against {want}"
                );
                // (parry's triangle projection rounds a point within
                // 0.1 µm of a crease onto a face: its gradient differs by
                // that over the distance)
                assert!(
                    (normal - gradient).norm() < 1e-4,
                    "{p:?}: {normal:?} against {gradient:?}"
                );
                // Bounded, the same answer where the surface is nearer
                // than the limit, none where it is not.
                for limit in [0.5e-3, 3e-3, 10e-3] {
                    match faces.signed_distance_within(&p, limit) {
                        Some(near) => {
                            assert!(want.abs() < limit, "{p:?}: {want} found past {limit}");
                            assert_eq!(near, (distance, normal, face), "{p:?} within {limit}");
                        }
                        None => assert!(want.abs() >= limit, "{p:?}: {want} missed within {limit}"),
                    }
                }
                let on = faces.face_of_triangle(triangle).expect("a face");
                inside += usize::from(distance < 0.0);
                if (faces.faces()[face].normal - gradient).norm() < 1e-9 {
                    over += 1;
                    assert_eq!(face, on, "{p:?}");
                } else {
                    off += 1;
                    // Off a crease: the face is one of the crease's two.
                    assert!(faces.faces()[face].normal.dot(&gradient) > -1e-9, "{p:?}");
                }
            }
            // Both ways are taken, inside the solid and out.
            assert!(
                over > 400 && off > 400 && inside > 400,
                "over a face {over}, off a crease {off}, inside {inside}"
            );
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
