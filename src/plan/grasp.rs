//! The grasp's plan: where the gripper closes on a part, from its belief's
//! mean and its geometry.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Where the gripper closes on a standing box: over the belief's mean,
/// closing along the part's shorter horizontal side, z down, the pads in
/// the lower third of the box (a tall box pushed higher tips).
pub fn grasp_pose(mean: &Isometry3<f64>, size: &Vector3<f64>, pad_width: f64) -> Isometry3<f64> {
    let part_x = mean.rotation * Vector3::x();
    let mut yaw = part_x.y.atan2(part_x.x);
    if size.x > size.y {
        yaw += std::f64::consts::FRAC_PI_2;
    }
    let height = pad_height(size.z, pad_width);
    let bottom = mean.translation.z - size.z / 2.0;
    Isometry3::from_parts(
        Translation3::new(mean.translation.x, mean.translation.y, bottom + height),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// The height above a part's bottom the pads close at: a third of its
/// height, the pads clear of the bottom and at most 40 mm up; half its
/// height for a part not much taller than the pads.
pub fn pad_height(height: f64, pad_width: f64) -> f64 {
    let pad_half = pad_width / 2.0;
    if height > 2.0 * pad_half + 0.006 {
        (height / 3.0).clamp(pad_half + 0.003, 0.04)
    } else {
        height / 2.0
    }
}

/// Where the gripper closes on a part standing upright, given in its own
/// frame: `centre`, the point between the pads (the footprint's centre at
/// the pads' height), and `closing`, the horizontal direction the pads
/// close along. Over the belief's mean, z down.
pub fn grasp_pose_at(
    mean: &Isometry3<f64>,
    centre: &Vector3<f64>,
    closing: &nalgebra::Vector2<f64>,
) -> Isometry3<f64> {
    let along = mean.rotation * Vector3::new(closing.x, closing.y, 0.0);
    let at = mean * nalgebra::Point3::from(*centre);
    Isometry3::from_parts(
        Translation3::from(at.coords),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), along.y.atan2(along.x))
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

#[cfg(test)]
mod tests {
    use super::grasp_pose;
    use nalgebra::{Isometry3, Vector3};

    #[test]
    fn the_pads_close_across_the_shorter_side_in_the_lower_third() {
        // A 20 × 50 × 110 mm box standing at (0.5, 0.08), turned 0.1 rad.
        let mean = Isometry3::new(Vector3::new(0.5, 0.08, 0.055), Vector3::z() * 0.1);
        let size = Vector3::new(0.02, 0.05, 0.11);
        let tool = grasp_pose(&mean, &size, 0.02);
        // Closing (tool x) along the box's x, the shorter side.
        let closing = tool.rotation * Vector3::x();
        assert!(closing.dot(&(mean.rotation * Vector3::x())) > 0.9999);
        // z down, at a third of the height (36.7 mm) above the bottom.
        assert!((tool.rotation * Vector3::z()).z < -0.9999);
        assert!((tool.translation.z - 0.11 / 3.0).abs() < 1e-12);
        // A box longer along x closes across y instead.
        let wide = grasp_pose(&mean, &Vector3::new(0.05, 0.02, 0.11), 0.02);
        let across = wide.rotation * Vector3::x();
        assert!(across.dot(&(mean.rotation * Vector3::y())).abs() > 0.9999);
        // A flat part is gripped at half its height.
        let flat = grasp_pose(&mean, &Vector3::new(0.02, 0.05, 0.02), 0.02);
        assert!((flat.translation.z - 0.055).abs() < 1e-12);
    }
}
