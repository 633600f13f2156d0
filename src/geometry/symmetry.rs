//! A part's rigid symmetries: the turns that map its solid onto itself. A
//! camera cannot tell a hexagonal prism from itself turned by 60°, nor can
//! any later step; a pose belief of such a part is a belief up to these
//! turns, and its truth is the nearest of the equivalent poses.

use super::mesh::Mesh;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// The most sides a turn about the z axis is tried with.
const MOST_SIDES: usize = 12;

/// The turns (identity first) of the part's frame under which the mesh
/// maps onto itself: about the vertical axis through its centre of volume
/// by 360°/n (n up to 12), and with them the half turns about a horizontal
/// axis through it (axes 7.5° apart tried). A turn is kept when
/// every corner it moves lands within `tolerance` (m) of the surface and
/// the volume's centre stays (the inverse map is then onto as well, for a
/// closed mesh of the same volume).
pub fn symmetries(mesh: &Mesh, tolerance: f64) -> Vec<Isometry3<f64>> {
    let centre = mesh.centroid();
    let about = |rotation: UnitQuaternion<f64>| {
        Translation3::from(centre) * rotation * Translation3::from(-centre)
    };
    let mut found = vec![Isometry3::identity()];
    let fits = |s: &Isometry3<f64>| {
        mesh.vertices().iter().all(|v| {
            mesh.signed_distance(&(s * nalgebra::Point3::from(*v)).coords)
                .0
                .abs()
                <= tolerance
        })
    };
    // The largest n whose turn fits generates the turns about z.
    let turn = (2..=MOST_SIDES).rev().find_map(|n| {
        let s = about(UnitQuaternion::from_axis_angle(
            &Vector3::z_axis(),
            std::f64::consts::TAU / n as f64,
        ));
        fits(&s).then_some((n, s))
    });
    if let Some((n, s)) = turn {
        let mut power = s;
        for _ in 1..n {
            found.push(power);
            power = s * power;
        }
    }
    // A flip about a horizontal axis: with the turns about z it makes the
    // dihedral group, so one that fits is enough to try.
    let flips: Vec<Isometry3<f64>> = (0..2 * MOST_SIDES)
        .map(|k| {
            let angle = std::f64::consts::PI * k as f64 / (2 * MOST_SIDES) as f64;
            let axis = nalgebra::Unit::new_normalize(Vector3::new(angle.cos(), angle.sin(), 0.0));
            about(UnitQuaternion::from_axis_angle(&axis, std::f64::consts::PI))
        })
        .collect();
    if let Some(flip) = flips.into_iter().find(|f| fits(f)) {
        let upright = found.clone();
        found.extend(upright.iter().map(|s| s * flip));
    }
    found
}

/// Of `pose` turned by each symmetry (`pose · s`, in the part's frame),
/// the one `score` finds lowest.
pub fn nearest_equivalent(
    pose: &Isometry3<f64>,
    symmetries: &[Isometry3<f64>],
    score: impl Fn(&Isometry3<f64>) -> f64,
) -> Isometry3<f64> {
    symmetries
        .iter()
        .map(|s| pose * s)
        .min_by(|a, b| score(a).total_cmp(&score(b)))
        .unwrap_or(*pose)
}
