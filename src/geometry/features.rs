//! Declared pins and holes proved against a mesh, geometrically: a hole's
//! mouth lies on a face, its axis is clear to the declared depth, its wall
//! stands at the declared radius all the way down; a pin's base disc lies
//! on a face. The results carry what was measured, for the diagnostics.

use super::mesh::Mesh;
use nalgebra::Vector3;

/// How far a surface may be from where a declaration puts it (m).
pub const SURFACE_TOLERANCE: f64 = 5e-5;

/// The tolerance on a declared radius (m): 1 %, and at least 20 µm.
pub fn radius_tolerance(radius: f64) -> f64 {
    (0.01 * radius).max(2e-5)
}

/// The tolerance on a declared depth (m): 1 %, and at least 50 µm.
pub fn depth_tolerance(depth: f64) -> f64 {
    (0.01 * depth).max(5e-5)
}

/// What casting around a declared hole found.
#[derive(Debug, Clone, PartialEq)]
pub enum HoleFinding {
    /// The bore is there as declared.
    Found {
        /// The outward direction of its mouth along the part's z (±1).
        outward: f64,
        /// The wall's least and greatest distance from the axis (m).
        radius: (f64, f64),
        /// The depth to its bottom, or through the part (m).
        depth: f64,
    },
    /// The mouth is not on a face with material around it along z.
    NoFace,
    /// The axis runs into material before the declared depth (m from the
    /// mouth; 0 where there is no bore at all).
    Blocked {
        /// Clear depth along the axis (m).
        clear: f64,
        /// The outward direction (±1).
        outward: f64,
    },
    /// The bore's wall is not at the declared radius.
    Radius {
        /// Least and greatest distance of the wall from the axis (m).
        measured: (f64, f64),
        /// The outward direction (±1).
        outward: f64,
    },
    /// The bore's depth differs from the declared one.
    Depth {
        /// The measured depth (m).
        measured: f64,
        /// The outward direction (±1).
        outward: f64,
    },
}

/// What probing a declared pin's base found.
#[derive(Debug, Clone, PartialEq)]
pub enum PinFinding {
    /// The base disc lies on a face; the pin stands out along `outward`.
    OnFace {
        /// The outward direction along the part's z (±1).
        outward: f64,
    },
    /// The base is not on a face normal to z: the surface is this far.
    OffSurface {
        /// Distance from the declared base to the nearest surface (m).
        distance: f64,
    },
}

/// Directions around the axis the wall and the face are probed in.
const RAYS: usize = 16;

fn around(k: usize) -> Vector3<f64> {
    let a = std::f64::consts::TAU * (k as f64 + 0.5) / RAYS as f64;
    Vector3::new(a.cos(), a.sin(), 0.0)
}

/// The side of a face normal to z at `q`: +1 when material is below and
/// air above, −1 for the reverse, `None` when `q` is not on such a face.
fn face_side(mesh: &Mesh, q: &Vector3<f64>) -> Option<f64> {
    let step = 4.0 * SURFACE_TOLERANCE;
    let up = Vector3::z() * step;
    match (mesh.contains(&(q - up)), mesh.contains(&(q + up))) {
        (true, false) => Some(1.0),
        (false, true) => Some(-1.0),
        _ => None,
    }
}

/// Whether the surface along z through `q` is within the tolerance of `q`.
fn on_plane(mesh: &Mesh, q: &Vector3<f64>, outward: f64) -> bool {
    let lift = 10.0 * SURFACE_TOLERANCE;
    let start = q + Vector3::z() * outward * lift;
    mesh.ray(&start, &(-Vector3::z() * outward), 2.0 * lift)
        .is_some_and(|(t, _)| (t - lift).abs() <= SURFACE_TOLERANCE)
}

/// Proves a hole whose mouth is centred at `mouth` (part frame), along z,
/// of `radius` and `depth`.
pub fn find_hole(mesh: &Mesh, mouth: &Vector3<f64>, radius: f64, depth: f64) -> HoleFinding {
    // The face around the mouth: just outside the rim, the material must be
    // on one side along z, and every probe must agree and lie on the plane.
    let rim = radius + (0.2 * radius).max(5e-4);
    let mut outward = None;
    for k in 0..RAYS {
        let q = mouth + around(k) * rim;
        match (face_side(mesh, &q), outward) {
            (Some(side), None) if on_plane(mesh, &q, side) => outward = Some(side),
            (Some(side), Some(o)) if side == o && on_plane(mesh, &q, side) => {}
            _ => return HoleFinding::NoFace,
        }
    }
    let Some(outward) = outward else {
        return HoleFinding::NoFace;
    };
    let into = -Vector3::z() * outward;
    let (lo, hi) = mesh.bounds();
    let reach = (hi - lo).norm() + 1.0;
    // The axis, from just outside the mouth.
    let lead = 10.0 * SURFACE_TOLERANCE;
    let axis_hit = mesh
        .ray(&(mouth - into * lead), &into, reach)
        .map(|(t, _)| t - lead);
    let clear = axis_hit.unwrap_or(f64::INFINITY);
    if clear < depth - depth_tolerance(depth) {
        return HoleFinding::Blocked {
            clear: clear.max(0.0),
            outward,
        };
    }
    // The wall, at depths through the declared one.
    let mut measured = (f64::INFINITY, 0.0_f64);
    for fraction in [0.1, 0.5, 0.9] {
        let centre = mouth + into * (depth * fraction);
        for k in 0..RAYS {
            let r = mesh
                .ray(&centre, &around(k), rim + 0.05)
                .map_or(f64::INFINITY, |(t, _)| t);
            measured = (measured.0.min(r), measured.1.max(r));
        }
    }
    let tolerance = radius_tolerance(radius);
    if (measured.0 - radius).abs() > tolerance || (measured.1 - radius).abs() > tolerance {
        return HoleFinding::Radius { measured, outward };
    }
    // The bottom, or the far side of a through hole: the material's extent
    // along the axis just outside the wall.
    let found_depth = match axis_hit {
        Some(bottom) => bottom,
        None => {
            let q = mouth + around(0) * rim + into * lead;
            mesh.ray(&q, &into, reach)
                .map_or(f64::INFINITY, |(t, _)| t + lead)
        }
    };
    if (found_depth - depth).abs() > depth_tolerance(depth) {
        return HoleFinding::Depth {
            measured: found_depth,
            outward,
        };
    }
    HoleFinding::Found {
        outward,
        radius: measured,
        depth: found_depth,
    }
}

/// Proves a pin whose base is centred at `base` (part frame), of `radius`:
/// its base disc lies on a face normal to z.
pub fn find_pin_seat(mesh: &Mesh, base: &Vector3<f64>, radius: f64) -> PinFinding {
    let distance = (mesh.nearest(base) - base).norm();
    let Some(outward) = face_side(mesh, base) else {
        return PinFinding::OffSurface { distance };
    };
    let seated = std::iter::once(*base)
        .chain((0..RAYS).map(|k| base + around(k) * radius))
        .all(|q| face_side(mesh, &q) == Some(outward) && on_plane(mesh, &q, outward));
    if seated {
        PinFinding::OnFace { outward }
    } else {
        PinFinding::OffSurface { distance }
    }
}
