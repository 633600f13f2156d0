//! The physical world of the simulated cell: the table, the parts built
//! from their declared geometry (a box or a mesh's hull, holes cut as
//! compounds of convex pieces, so the clearance is physical), and the robot's hand: a kinematic wrist, a
//! compliant joint to the hand (stiff or pressing along the tool's z), and
//! two pads on prismatic joints driven by force-limited velocity motors.
//!
//! Frames: the tool frame (TCP) sits between the pad centres; its z axis is
//! the approach direction (down for a top grasp) and its x axis the closing
//! direction of the jaws.

use super::convert;
use crate::cell::description::SimDescription;
use crate::cell::{FeatureGeometry, FeatureShape, MeshGeometry, PartGeometry};
use nalgebra::{Isometry3, Point2, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::prelude::*;
use std::collections::BTreeMap;

/// Pad half-extents (m): 3 mm thick along the closing axis, 20 mm square.
pub const PAD_HALF: [f64; 3] = [0.003, 0.01, 0.01];
/// Pad mass (kg): heavy enough for stiff contacts (SIMULATION.md).
const PAD_MASS: f64 = 0.1;
/// Hand mass (kg).
const HAND_MASS: f64 = 0.5;
/// From the pads to the palm (m).
const FINGER_LENGTH: f64 = 0.2;
/// The linkage that makes the left pad mirror the right one (N/m, N·s/m, N).
const MIRROR_STIFFNESS: f64 = 1e6;
const MIRROR_DAMPING: f64 = 400.0;
const MIRROR_MAX_FORCE: f64 = 1000.0;
/// The widest the pads open, inner face to inner face (m).
#[cfg(test)]
pub const MAX_OPENING: f64 = 0.085;
/// The z stiffness of the wrist in free motion and guarded moves (N/m).
const Z_STIFFNESS: f64 = 50_000.0;
/// Its damping (N·s/m).
const Z_DAMPING: f64 = 200.0;
/// The lateral damping of the compliant wrist (N·s/m): ζ ≈ 0.7 for the
/// hand alone, so a stop does not ring into the next contact motion.
const LATERAL_DAMPING: f64 = 120.0;
/// The pressing motor's target speed along the tool's z (m/s) and gain (N·s/m).
const PRESS_SPEED: f64 = 0.05;
const PRESS_FACTOR: f64 = 1e4;
/// Stroke of the compliant z axis (m): how far the hand may sink below the wrist.
pub const STROKE: f64 = 0.02;
/// Rounding of pin edges (m): a sharp rim on a polygonal hole edge catches.
const PIN_ROUNDING: f64 = 0.2e-3;
/// Pieces of a hole's wall.
const HOLE_SEGMENTS: usize = 32;

/// How the wrist's z axis behaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ZMode {
    /// A stiff spring holding the hand at the wrist.
    Stiff,
    /// Pressing along the tool's z with at most this force (N).
    Press(f64),
}

/// A part in the world.
pub struct SimPart {
    pub body: RigidBodyHandle,
}

/// The world and the handles into it.
pub struct SimWorld {
    pub physics: PhysicsWorld,
    pub parts: BTreeMap<String, SimPart>,
    /// The table, a fixed box whose top is the table's surface.
    pub table: RigidBodyHandle,
    pub wrist: RigidBodyHandle,
    pub hand: RigidBodyHandle,
    pub pads: [RigidBodyHandle; 2],
    pub compliance: ImpulseJointHandle,
    pub pad_joints: [ImpulseJointHandle; 2],
    pub weld: Option<(String, ImpulseJointHandle)>,
    /// The touch probe's tip, a ball on the hand, disabled when stowed.
    pub probe: Option<ColliderHandle>,
    pub z_mode: ZMode,
    pub time: f64,
    lateral_stiffness: f64,
    /// The left pad's last target (m).
    mirror_target: f64,
}

/// The collider friction of each kind of surface, combined by `Min`.
fn surface(builder: ColliderBuilder, friction: f64) -> ColliderBuilder {
    builder
        .friction(friction)
        .friction_combine_rule(CoefficientCombineRule::Min)
}

/// Half the table's thickness (m).
const TABLE_HALF_THICKNESS: f64 = 0.02;

impl SimWorld {
    /// An empty cell: the table (top at z = 0) and the hand parked at
    /// `tool` with its pads open to `max_opening` (m), the gripper's stroke.
    pub fn new(settings: &SimDescription, tool: &Isometry3<f64>, max_opening: f64) -> SimWorld {
        let mut physics = PhysicsWorld::new();
        physics.narrow_phase = NarrowPhase::with_query_dispatcher(super::contacts::FreshContacts);
        physics.gravity = Vector::new(0.0, 0.0, -9.81);
        let p = &mut physics.integration_parameters;
        p.dt = settings.dt_s;
        p.num_solver_iterations = settings.substeps;
        p.length_unit = 0.01;
        p.contact_recycling = false;
        p.contact_softness = SpringCoefficients::new(settings.contact_hz, 1.0);
        p.static_contact_softness = SpringCoefficients::new(settings.contact_hz, 1.0);
        // At length_unit 0.01 the default cap on corrective velocity is
        // 3 cm/s, which lets a 50 N grip sink the pads into the box.
        p.normalized_max_corrective_velocity = 1.0 / p.length_unit;
        p.friction_in_bias_pass = false;

        let table = physics
            .bodies
            .insert(RigidBodyBuilder::fixed().translation(Vector::new(
                0.5,
                0.0,
                -TABLE_HALF_THICKNESS,
            )));
        physics.colliders.insert_with_parent(
            surface(
                ColliderBuilder::cuboid(0.6, 0.6, TABLE_HALF_THICKNESS),
                settings.table_friction,
            )
            .build(),
            table,
            &mut physics.bodies,
        );

        let tool_pose = convert::pose(tool);
        let wrist = physics.bodies.insert(
            RigidBodyBuilder::kinematic_position_based()
                .pose(tool_pose)
                .can_sleep(false),
        );
        // The hand's mass sits at the TCP, where the compliant joint acts: a
        // lever between the two couples the lateral springs to the rotation
        // lock and the simulation goes unstable.
        let hand = physics.bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(tool_pose)
                .gravity_scale(0.0)
                .can_sleep(false)
                .additional_mass_properties(MassProperties::new(
                    Vector::ZERO,
                    HAND_MASS,
                    Vector::splat(HAND_MASS * 0.01),
                ))
                .angular_damping(5.0),
        );
        // The palm sits at the end of 200 mm fingers (tool −z), above any
        // part the pads can reach; only the pads touch the world.
        physics.colliders.insert_with_parent(
            surface(ColliderBuilder::cuboid(0.05, 0.015, 0.015), 0.5)
                .translation(Vector::new(
                    0.0,
                    0.0,
                    -(PAD_HALF[2] + FINGER_LENGTH + 0.015),
                ))
                .density(0.0)
                .build(),
            hand,
            &mut physics.bodies,
        );
        let mut pads = [hand; 2];
        let mut pad_joints = Vec::new();
        for (i, side) in [-1.0f64, 1.0].into_iter().enumerate() {
            let offset = side * (max_opening / 2.0 + PAD_HALF[0]);
            let start = tool_pose * Pose::from_translation(Vector::new(offset, 0.0, 0.0));
            let pad = physics.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(start)
                    .gravity_scale(0.0)
                    .can_sleep(false),
            );
            physics.colliders.insert_with_parent(
                surface(
                    ColliderBuilder::cuboid(PAD_HALF[0], PAD_HALF[1], PAD_HALF[2]),
                    settings.pad_friction,
                )
                .mass(PAD_MASS)
                .build(),
                pad,
                &mut physics.bodies,
            );
            // The pad slides along the tool's x; the joint coordinate is the
            // pad centre's distance from the TCP, side-signed.
            let joint = PrismaticJointBuilder::new(Vector::X * side)
                .local_anchor1(Vector::ZERO)
                .local_anchor2(Vector::new(0.0, 0.0, 0.0))
                .limits([PAD_HALF[0], max_opening / 2.0 + PAD_HALF[0]])
                .contacts_enabled(false)
                .build();
            let mut joint: GenericJoint = joint.into();
            joint.set_local_anchor2(Vector::ZERO);
            joint.set_local_anchor1(Vector::ZERO);
            let handle = physics.impulse_joints.insert(hand, pad, joint, true);
            pads[i] = pad;
            pad_joints.push(handle);
        }
        let compliance = physics.impulse_joints.insert(
            wrist,
            hand,
            compliant_joint(settings.wrist_lateral_stiffness_n_m, ZMode::Stiff),
            true,
        );
        let mut world = SimWorld {
            physics,
            parts: BTreeMap::new(),
            table,
            wrist,
            hand,
            pads,
            compliance,
            pad_joints: [pad_joints[0], pad_joints[1]],
            weld: None,
            probe: None,
            z_mode: ZMode::Stiff,
            time: 0.0,
            lateral_stiffness: settings.wrist_lateral_stiffness_n_m,
            mirror_target: f64::INFINITY,
        };
        // Held open until told otherwise.
        world.drive_pads(-0.05, 40.0);
        world
    }

    /// Deploys the touch probe: a ball of `radius` at `offset` along the
    /// tool's z, with `friction` (built on first use). Stowed, it collides
    /// with nothing.
    pub fn set_probe(&mut self, deployed: bool, radius: f64, offset: f64, friction: f64) {
        let handle = match self.probe {
            Some(handle) => handle,
            None => {
                let collider = surface(ColliderBuilder::ball(radius), friction)
                    .translation(Vector::new(0.0, 0.0, offset))
                    .density(0.0)
                    .build();
                let handle = self.physics.colliders.insert_with_parent(
                    collider,
                    self.hand,
                    &mut self.physics.bodies,
                );
                self.probe = Some(handle);
                handle
            }
        };
        if let Some(collider) = self.physics.colliders.get_mut(handle) {
            collider.set_enabled(deployed);
        }
    }

    /// Adds a part with its frame at `pose`; an error says why its shape
    /// cannot be built.
    pub fn add_part(
        &mut self,
        geometry: &PartGeometry,
        pose: &Isometry3<f64>,
        settings: &SimDescription,
    ) -> Result<(), String> {
        let colliders = part_colliders(geometry)?;
        let builder = if geometry.fixed {
            RigidBodyBuilder::fixed()
        } else {
            RigidBodyBuilder::dynamic().can_sleep(false)
        };
        let body = self
            .physics
            .bodies
            .insert(builder.pose(convert::pose(pose)));
        let density = settings.part_density_kg_m3;
        for collider in colliders {
            self.physics.colliders.insert_with_parent(
                surface(collider, settings.part_friction)
                    .density(density)
                    .build(),
                body,
                &mut self.physics.bodies,
            );
        }
        self.parts.insert(geometry.name.clone(), SimPart { body });
        Ok(())
    }

    /// Moves the table rigidly by `moved` from its nominal place (level,
    /// top at z = 0); before any part is added.
    pub fn set_table(&mut self, moved: &Isometry3<f64>) {
        let body = moved * Isometry3::translation(0.5, 0.0, -TABLE_HALF_THICKNESS);
        if let Some(table) = self.physics.bodies.get_mut(self.table) {
            table.set_position(convert::pose(&body), true);
        }
    }

    /// Advances the world by one step. The left pad follows the mirror of
    /// the right pad, like the linkage of a parallel gripper, so a squeeze
    /// centres the part between them.
    ///
    /// It follows where the right pad was at the start of the step, one
    /// step behind, and the grasp model's figures are measured with that.
    /// Led to where the right pad will be (its motion over the last step
    /// ahead) whenever that pad moves outwards, the left one leaves the box
    /// of `tasks/single_pin.task` turned in the hand by a fifth of today's
    /// error ((error / σ)² of its angle about the vertical 1.04 → 0.05, of
    /// its tilt 0.53 → 0.12, over seeds 0–99) and off centre across the
    /// jaws (0.98 → 1.70); led both ways, 7.7 across the jaws and 3 runs in
    /// 100 failed; led only while the gripper opens, neither the grasp nor
    /// the release changed.
    pub fn step(&mut self) {
        let coordinate = self.pad_offsets()[1];
        if (coordinate - self.mirror_target).abs() > 1e-7 {
            self.mirror_target = coordinate;
            if let Some(joint) = self
                .physics
                .impulse_joints
                .get_mut(self.pad_joints[0], false)
            {
                joint
                    .data
                    .set_motor_model(JointAxis::LinX, MotorModel::ForceBased)
                    .set_motor_position(
                        JointAxis::LinX,
                        coordinate,
                        MIRROR_STIFFNESS,
                        MIRROR_DAMPING,
                    )
                    .set_motor_max_force(JointAxis::LinX, MIRROR_MAX_FORCE);
            }
        }
        self.physics.step();
        self.time += self.physics.integration_parameters.dt;
    }

    /// Each pad centre's distance from the TCP along the closing axis (m).
    fn pad_offsets(&self) -> [f64; 2] {
        let hand = self.physics.bodies[self.hand].position();
        let local = |pad: RigidBodyHandle| {
            hand.inverse_transform_point(self.physics.bodies[pad].position().translation)
                .x
        };
        [-local(self.pads[0]), local(self.pads[1])]
    }

    /// The wrist (commanded tool) pose.
    pub fn wrist_pose(&self) -> Isometry3<f64> {
        convert::from_pose(self.physics.bodies[self.wrist].position())
    }

    /// The hand (actual tool) pose.
    pub fn hand_pose(&self) -> Isometry3<f64> {
        convert::from_pose(self.physics.bodies[self.hand].position())
    }

    /// Sets where the wrist will be after the next step.
    pub fn set_wrist_target(&mut self, target: &Isometry3<f64>) {
        self.physics.bodies[self.wrist].set_next_kinematic_position(convert::pose(target));
    }

    /// A part's pose.
    pub fn part_pose(&self, name: &str) -> Option<Isometry3<f64>> {
        self.parts
            .get(name)
            .map(|p| convert::from_pose(self.physics.bodies[p.body].position()))
    }

    /// Switches the wrist's z axis between stiff and pressing.
    pub fn set_z_mode(&mut self, mode: ZMode) {
        if self.z_mode == mode {
            return;
        }
        self.z_mode = mode;
        if let Some(joint) = self.physics.impulse_joints.get_mut(self.compliance, true) {
            joint.data = compliant_joint(self.lateral_stiffness, mode);
        }
    }

    /// Drives the gripper at `speed` (m/s per pad, positive closes) with at
    /// most `force` (N): the right pad's velocity motor sets the force, the
    /// left pad mirrors it.
    pub fn drive_pads(&mut self, speed: f64, force: f64) {
        if let Some(joint) = self
            .physics
            .impulse_joints
            .get_mut(self.pad_joints[1], true)
        {
            // The joint coordinate grows as the pad opens.
            joint
                .data
                .set_motor_velocity(JointAxis::LinX, -speed, 1e6)
                .set_motor_max_force(JointAxis::LinX, force);
        }
    }

    /// The distance between the pads' inner faces (m).
    pub fn finger_width(&self) -> f64 {
        let [left, right] = self.pad_offsets();
        left + right - 2.0 * PAD_HALF[0]
    }

    /// The force the hand exerts on the wrist through the compliant joint,
    /// in the tool frame (N): what a wrist force sensor reads. Rapier's joint
    /// impulses leave out the motors, so the force is the motors' own law
    /// applied to the hand's displacement and velocity relative to the wrist
    /// (springs `k Δ + c Δv` laterally; on z the spring, or the pressing
    /// motor's saturated velocity law).
    pub fn wrist_force(&self) -> Vector3<f64> {
        let wrist = &self.physics.bodies[self.wrist];
        let hand = &self.physics.bodies[self.hand];
        let to_tool = convert::from_rotation(wrist.rotation().inverse());
        let delta = to_tool
            * (convert::from_vector(hand.translation())
                - convert::from_vector(wrist.translation()));
        let velocity =
            to_tool * (convert::from_vector(hand.linvel()) - convert::from_vector(wrist.linvel()));
        let (k, c) = (self.lateral_stiffness, LATERAL_DAMPING);
        let fx = k * delta.x + c * velocity.x;
        let fy = k * delta.y + c * velocity.y;
        let fz = match self.z_mode {
            ZMode::Stiff => Z_STIFFNESS * delta.z + Z_DAMPING * velocity.z,
            ZMode::Press(max) => {
                // The motor pushes the hand along +z; the hand pushes back on
                // the wrist with the same force.
                -(PRESS_FACTOR * (PRESS_SPEED - velocity.z)).clamp(-max, max)
            }
        };
        Vector3::new(fx, fy, fz)
    }

    /// The torque the hand exerts on the wrist about the TCP, in the tool
    /// frame (N·m): the impulses of the compliant joint's locked rotations,
    /// which hold the last substep (× substeps / dt). Rapier constrains a
    /// locked rotation through the vector part of its quaternion, whose rate
    /// is half the angular velocity, so the impulse is twice the torque
    /// (measured: exactly 2 for three levers, two time steps).
    pub fn wrist_torque(&self) -> Vector3<f64> {
        let Some(joint) = self.physics.impulse_joints.get(self.compliance) else {
            return Vector3::zeros();
        };
        let p = &self.physics.integration_parameters;
        let scale = p.num_solver_iterations as f64 / p.dt;
        Vector3::new(joint.impulses[3], joint.impulses[4], joint.impulses[5]) * scale / 2.0
    }

    /// Welds `part` to the hand where it is (the grasp holds without slip).
    pub fn weld(&mut self, part: &str) {
        let Some(body) = self.parts.get(part).map(|p| p.body) else {
            return;
        };
        let hand = *self.physics.bodies[self.hand].position();
        let part_pose = *self.physics.bodies[body].position();
        let relative = hand.inverse() * part_pose;
        let joint = FixedJointBuilder::new()
            .local_frame1(relative)
            .local_frame2(Pose::IDENTITY)
            .contacts_enabled(false)
            .build();
        let handle = self
            .physics
            .impulse_joints
            .insert(self.hand, body, joint, true);
        self.weld = Some((part.to_string(), handle));
    }

    /// The first surface a ray from `origin` along the unit `direction`
    /// meets within `max` (m), and the part it belongs to (`None` for the
    /// table or the robot).
    pub fn cast_ray(
        &self,
        origin: &Vector3<f64>,
        direction: &Vector3<f64>,
        max: f64,
    ) -> Option<(f64, Option<&str>)> {
        let ray = Ray::new(convert::vector(origin), convert::vector(direction));
        let mut best: Option<(f64, Option<RigidBodyHandle>)> = None;
        for (_, collider) in self.physics.colliders.iter() {
            let limit = best.map_or(max, |b| b.0);
            if let Some(distance) =
                collider
                    .shape()
                    .cast_ray(collider.position(), &ray, limit, true)
                && best.is_none_or(|b| distance < b.0)
            {
                best = Some((distance, collider.parent()));
            }
        }
        let (distance, body) = best?;
        let part = body.and_then(|handle| {
            self.parts
                .iter()
                .find(|(_, p)| p.body == handle)
                .map(|(name, _)| name.as_str())
        });
        Some((distance, part))
    }

    /// Removes the weld, if any.
    pub fn unweld(&mut self) {
        if let Some((_, handle)) = self.weld.take() {
            self.physics.impulse_joints.remove(handle, true);
        }
    }
}

/// The joint between the kinematic wrist and the hand: rotations locked,
/// lateral translations as force-based springs (a remote-centre-compliance
/// device at the tip), z stiff or pressing.
fn compliant_joint(lateral_stiffness: f64, mode: ZMode) -> GenericJoint {
    let mut joint = GenericJointBuilder::new(JointAxesMask::ANG_AXES)
        .limits(JointAxis::LinX, [-0.005, 0.005])
        .limits(JointAxis::LinY, [-0.005, 0.005])
        .limits(JointAxis::LinZ, [-0.005, STROKE])
        .contacts_enabled(false)
        .build();
    for axis in [JointAxis::LinX, JointAxis::LinY] {
        joint
            .set_motor_model(axis, MotorModel::ForceBased)
            .set_motor_position(axis, 0.0, lateral_stiffness, LATERAL_DAMPING)
            .set_motor_max_force(axis, 200.0);
    }
    match mode {
        ZMode::Stiff => {
            joint
                .set_motor_model(JointAxis::LinZ, MotorModel::ForceBased)
                .set_motor_position(JointAxis::LinZ, 0.0, Z_STIFFNESS, Z_DAMPING)
                .set_motor_max_force(JointAxis::LinZ, 200.0);
        }
        ZMode::Press(force) => {
            joint
                .set_motor_model(JointAxis::LinZ, MotorModel::ForceBased)
                .set_motor_velocity(JointAxis::LinZ, PRESS_SPEED, PRESS_FACTOR)
                .set_motor_max_force(JointAxis::LinZ, force);
        }
    }
    joint
}

/// The colliders of a part, in its frame: the box (with holes cut as
/// convex pieces) and its pins.
pub fn part_colliders(geometry: &PartGeometry) -> Result<Vec<ColliderBuilder>, String> {
    let half = geometry.size / 2.0;
    let mut colliders = Vec::new();
    let holes: Vec<_> = geometry
        .features
        .iter()
        .filter(|f| f.shape == FeatureShape::Hole)
        .collect();
    if let Some(mesh) = &geometry.mesh {
        colliders.push(mesh_pieces(mesh, &holes)?);
    } else if holes.is_empty() {
        colliders.push(ColliderBuilder::cuboid(half.x, half.y, half.z));
    } else {
        // Holes open on the top or bottom face; all of one face's holes
        // share one layer as deep as the deepest.
        let mut pieces: Vec<(Pose, SharedShape)> = Vec::new();
        let (mut low, mut high) = (-half.z, half.z);
        for face in [-1.0f64, 1.0] {
            let on_face: Vec<_> = holes
                .iter()
                .filter(|h| (h.position.z * face) > 0.0)
                .collect();
            if on_face.is_empty() {
                continue;
            }
            let depth = on_face
                .iter()
                .map(|h| h.length)
                .fold(0.0, f64::max)
                .min(geometry.size.z);
            let (z0, z1) = if face > 0.0 {
                (half.z - depth, half.z)
            } else {
                (-half.z, -half.z + depth)
            };
            if face > 0.0 {
                high = z0;
            } else {
                low = z1;
            }
            let circles: Vec<(f64, f64, f64)> = on_face
                .iter()
                .map(|h| (h.position.x, h.position.y, h.radius))
                .collect();
            pieces.extend(holed_layer(half.x, half.y, z0, z1, &circles));
        }
        if high > low {
            let centre = Vector::new(0.0, 0.0, 0.5 * (low + high));
            pieces.push((
                Pose::from_translation(centre),
                SharedShape::cuboid(half.x, half.y, 0.5 * (high - low)),
            ));
        }
        colliders.push(ColliderBuilder::compound(pieces));
    }
    for pin in geometry
        .features
        .iter()
        .filter(|f| f.shape == FeatureShape::Pin)
    {
        let direction = if pin.position.z >= 0.0 { 1.0 } else { -1.0 };
        let centre = pin.position + Vector3::z() * direction * pin.length / 2.0;
        // Cylinders are y-aligned: turn them to the part's z.
        let turn = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        let pose = Isometry3::from_parts(Translation3::from(centre), turn);
        let rounding = PIN_ROUNDING.min(pin.radius / 4.0);
        colliders.push(
            ColliderBuilder::round_cylinder(
                pin.length / 2.0 - rounding,
                pin.radius - rounding,
                rounding,
            )
            .position(convert::pose(&pose)),
        );
    }
    Ok(colliders)
}

/// A layer `z0..z1` of a part cut for its holes, and the holes' circles
/// `(x, y, radius)`.
type Cut = (f64, f64, Vec<(f64, f64, f64)>);

/// A mesh part's solid as convex pieces, every contact convex on convex:
/// its convex hull, with the layer that holds each face's declared holes
/// cut out of it and rebuilt as the hull's section around the holes, its
/// walls 32 wedges tangent to each bore (as a box's holes are). Exact for a
/// convex part with bores; for a concave part, its hull (what the grasp and
/// rest models assume). Rapier's contacts between a cuboid and a triangle
/// mesh turn a squeezed part by a degree and jam a pin at a polygonal mouth,
/// so the triangle mesh itself is not used.
fn mesh_pieces(mesh: &MeshGeometry, holes: &[&FeatureGeometry]) -> Result<ColliderBuilder, String> {
    let (lo, hi) = mesh.bounds();
    let mut cuts: Vec<Cut> = Vec::new();
    for face in [-1.0f64, 1.0] {
        let on_face: Vec<_> = holes.iter().filter(|h| h.position.z * face > 0.0).collect();
        if on_face.is_empty() {
            continue;
        }
        let mouth = if face > 0.0 {
            on_face
                .iter()
                .map(|h| h.position.z)
                .fold(f64::NEG_INFINITY, f64::max)
        } else {
            on_face
                .iter()
                .map(|h| h.position.z)
                .fold(f64::INFINITY, f64::min)
        };
        let depth = on_face.iter().map(|h| h.length).fold(0.0, f64::max);
        let (z0, z1) = if face > 0.0 {
            ((mouth - depth).max(lo.z), hi.z)
        } else {
            (lo.z, (mouth + depth).min(hi.z))
        };
        let circles = on_face
            .iter()
            .map(|h| (h.position.x, h.position.y, h.radius))
            .collect();
        cuts.push((z0, z1, circles));
    }
    let mut pieces: Vec<(Pose, SharedShape)> = Vec::new();
    // The hull between the cut layers.
    let (mut bottom, mut top) = (lo.z, hi.z);
    for (z0, z1, _) in &cuts {
        if *z0 <= lo.z + 1e-12 {
            bottom = bottom.max(*z1);
        }
        if *z1 >= hi.z - 1e-12 {
            top = top.min(*z0);
        }
    }
    if top > bottom {
        let points = slab_points(mesh, bottom, top);
        let hull = SharedShape::convex_hull(&points)
            .ok_or_else(|| "its mesh has no convex hull (its corners are flat)".to_string())?;
        pieces.push((Pose::IDENTITY, hull));
    }
    for (z0, z1, circles) in &cuts {
        let section: Vec<Point2<f64>> = slab_points(mesh, *z0, *z1)
            .iter()
            .map(|p| Point2::new(p.x, p.y))
            .collect();
        let outline = crate::geometry::mesh::convex_hull(section);
        if outline.len() < 3 {
            return Err("its section at a hole has no area".to_string());
        }
        pieces.extend(holed_section(&outline, *z0, *z1, circles));
    }
    if pieces.is_empty() {
        return Err("its mesh has no volume".to_string());
    }
    Ok(ColliderBuilder::compound(pieces))
}

/// The corners of `mesh` with `z0 ≤ z ≤ z1` and where its edges cross those
/// two planes.
fn slab_points(mesh: &MeshGeometry, z0: f64, z1: f64) -> Vec<Vector> {
    let mut points: Vec<Vector> = mesh
        .vertices
        .iter()
        .filter(|v| v.z >= z0 - 1e-12 && v.z <= z1 + 1e-12)
        .map(convert::vector)
        .collect();
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (
                mesh.vertices[t[k] as usize],
                mesh.vertices[t[(k + 1) % 3] as usize],
            );
            for z in [z0, z1] {
                if (a.z - z) * (b.z - z) < 0.0 {
                    let s = (z - a.z) / (b.z - a.z);
                    points.push(convert::vector(&(a + (b - a) * s)));
                }
            }
        }
    }
    points
}

/// A convex polygon clipped to the half-plane left of the line `a → b`.
fn clip(polygon: &[Point2<f64>], a: Point2<f64>, b: Point2<f64>) -> Vec<Point2<f64>> {
    let side = |p: &Point2<f64>| (b - a).perp(&(p - a));
    let mut out = Vec::new();
    for i in 0..polygon.len() {
        let (p, q) = (polygon[i], polygon[(i + 1) % polygon.len()]);
        let (sp, sq) = (side(&p), side(&q));
        if sp >= 0.0 {
            out.push(p);
        }
        if (sp >= 0.0) != (sq >= 0.0) {
            out.push(p + (q - p) * (sp / (sp - sq)));
        }
    }
    out
}

/// `polygon` ∩ `window` (both convex, counter-clockwise).
fn intersect(polygon: &[Point2<f64>], window: &[Point2<f64>]) -> Vec<Point2<f64>> {
    let mut out = polygon.to_vec();
    for i in 0..window.len() {
        if out.len() < 3 {
            break;
        }
        out = clip(&out, window[i], window[(i + 1) % window.len()]);
    }
    out
}

/// The prism `z0..z1` over a convex polygon, as a convex piece.
fn prism(polygon: &[Point2<f64>], z0: f64, z1: f64) -> Option<(Pose, SharedShape)> {
    if polygon.len() < 3 {
        return None;
    }
    let area: f64 = (0..polygon.len())
        .map(|i| {
            polygon[i]
                .coords
                .perp(&polygon[(i + 1) % polygon.len()].coords)
        })
        .sum::<f64>()
        / 2.0;
    if area < 1e-12 {
        return None;
    }
    let points: Vec<Vector> = polygon
        .iter()
        .flat_map(|p| [Vector::new(p.x, p.y, z0), Vector::new(p.x, p.y, z1)])
        .collect();
    SharedShape::convex_hull(&points).map(|s| (Pose::IDENTITY, s))
}

/// A layer `z0..z1` of the convex `outline` with round holes cut out: the
/// wedges of [`holed_layer`] around each hole and the outline's cells on
/// the grid of the squares' edges, each clipped to the outline.
fn holed_section(
    outline: &[Point2<f64>],
    z0: f64,
    z1: f64,
    circles: &[(f64, f64, f64)],
) -> Vec<(Pose, SharedShape)> {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in outline {
        (x0, x1, y0, y1) = (x0.min(p.x), x1.max(p.x), y0.min(p.y), y1.max(p.y));
    }
    let squares: Vec<(f64, f64, f64, f64)> = circles
        .iter()
        .map(|&(cx, cy, r)| {
            let reach = r + 0.004;
            (cx - reach, cx + reach, cy - reach, cy + reach)
        })
        .collect();
    let mut xs = vec![x0, x1];
    let mut ys = vec![y0, y1];
    for &(a, b, c, d) in &squares {
        xs.extend([a.clamp(x0, x1), b.clamp(x0, x1)]);
        ys.extend([c.clamp(y0, y1), d.clamp(y0, y1)]);
    }
    xs.sort_by(f64::total_cmp);
    ys.sort_by(f64::total_cmp);
    xs.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    ys.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    let rect = |a: f64, b: f64, c: f64, d: f64| {
        vec![
            Point2::new(a, c),
            Point2::new(b, c),
            Point2::new(b, d),
            Point2::new(a, d),
        ]
    };
    let mut pieces = Vec::new();
    for wx in xs.windows(2) {
        for wy in ys.windows(2) {
            let (mx, my) = (0.5 * (wx[0] + wx[1]), 0.5 * (wy[0] + wy[1]));
            let inside = squares
                .iter()
                .any(|&(a, b, c, d)| mx > a && mx < b && my > c && my < d);
            if inside {
                continue;
            }
            pieces.extend(prism(
                &intersect(outline, &rect(wx[0], wx[1], wy[0], wy[1])),
                z0,
                z1,
            ));
        }
    }
    for (&(cx, cy, r), &(a, b, c, d)) in circles.iter().zip(&squares) {
        let step = std::f64::consts::TAU / HOLE_SEGMENTS as f64;
        let square = rect(a, b, c, d);
        for k in 0..HOLE_SEGMENTS {
            let (a0, a1) = (k as f64 * step, (k + 1) as f64 * step);
            let corner = r / (0.5 * step).cos();
            let far = 1.0;
            // The wedge: the tangent chord and the two rays out of the square.
            let wedge = vec![
                Point2::new(cx + corner * a0.cos(), cy + corner * a0.sin()),
                Point2::new(cx + far * a0.cos(), cy + far * a0.sin()),
                Point2::new(cx + far * a1.cos(), cy + far * a1.sin()),
                Point2::new(cx + corner * a1.cos(), cy + corner * a1.sin()),
            ];
            let piece = intersect(&intersect(&wedge, &square), outline);
            pieces.extend(prism(&piece, z0, z1));
        }
    }
    pieces
}

/// A layer `z0..z1` of the rectangle `±hx × ±hy` with round holes cut out:
/// around each hole a square of convex wedge pieces whose inner faces are
/// tangent to the circle, and the rest of the rectangle as cuboids.
fn holed_layer(
    hx: f64,
    hy: f64,
    z0: f64,
    z1: f64,
    circles: &[(f64, f64, f64)],
) -> Vec<(Pose, SharedShape)> {
    let mut pieces = Vec::new();
    // The square around each hole: the wall, at least 1 mm, within the box.
    let squares: Vec<(f64, f64, f64, f64)> = circles
        .iter()
        .map(|&(cx, cy, r)| {
            let reach = (r + 0.004)
                .min(hx - cx.abs())
                .min(hy - cy.abs())
                .max(r + 1e-3);
            (cx - reach, cx + reach, cy - reach, cy + reach)
        })
        .collect();
    // Rectangle minus squares: cuboids on the grid of all square edges.
    let mut xs = vec![-hx, hx];
    let mut ys = vec![-hy, hy];
    for &(x0, x1, y0, y1) in &squares {
        xs.extend([x0.max(-hx), x1.min(hx)]);
        ys.extend([y0.max(-hy), y1.min(hy)]);
    }
    xs.sort_by(f64::total_cmp);
    ys.sort_by(f64::total_cmp);
    xs.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    ys.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    let hz = 0.5 * (z1 - z0);
    let zc = 0.5 * (z0 + z1);
    for wx in xs.windows(2) {
        for wy in ys.windows(2) {
            let (mx, my) = (0.5 * (wx[0] + wx[1]), 0.5 * (wy[0] + wy[1]));
            let inside = squares
                .iter()
                .any(|&(x0, x1, y0, y1)| mx > x0 && mx < x1 && my > y0 && my < y1);
            if inside || wx[1] - wx[0] < 1e-9 || wy[1] - wy[0] < 1e-9 {
                continue;
            }
            pieces.push((
                Pose::from_translation(Vector::new(mx, my, zc)),
                SharedShape::cuboid(0.5 * (wx[1] - wx[0]), 0.5 * (wy[1] - wy[0]), hz),
            ));
        }
    }
    // The wall around each hole: wedges of the square beyond the tangent.
    for (&(cx, cy, r), &(x0, x1, y0, y1)) in circles.iter().zip(&squares) {
        let step = std::f64::consts::TAU / HOLE_SEGMENTS as f64;
        for k in 0..HOLE_SEGMENTS {
            let (a0, a1) = (k as f64 * step, (k + 1) as f64 * step);
            let mut outline: Vec<(f64, f64)> = Vec::new();
            // The inner chord: the segment of the tangent at the wedge's
            // middle angle between the wedge's two rays.
            let corner = r / (0.5 * step).cos();
            outline.push((cx + corner * a0.cos(), cy + corner * a0.sin()));
            outline.push((cx + corner * a1.cos(), cy + corner * a1.sin()));
            // Where the rays leave the square, and the square corners between.
            for a in [a0, a1] {
                outline.push(ray_exit(cx, cy, a, (x0, x1, y0, y1)));
            }
            for (qx, qy) in [(x0, y0), (x1, y0), (x1, y1), (x0, y1)] {
                let angle = (qy - cy).atan2(qx - cx).rem_euclid(std::f64::consts::TAU);
                if angle > a0 && angle < a1 {
                    outline.push((qx, qy));
                }
            }
            let points: Vec<Vector> = outline
                .iter()
                .flat_map(|&(x, y)| [Vector::new(x, y, z0), Vector::new(x, y, z1)])
                .collect();
            if let Some(shape) = SharedShape::convex_hull(&points) {
                pieces.push((Pose::IDENTITY, shape));
            }
        }
    }
    pieces
}

/// Where the ray from `(cx, cy)` at `angle` leaves the rectangle.
fn ray_exit(cx: f64, cy: f64, angle: f64, (x0, x1, y0, y1): (f64, f64, f64, f64)) -> (f64, f64) {
    let (dx, dy) = (angle.cos(), angle.sin());
    let mut t = f64::INFINITY;
    if dx > 1e-12 {
        t = t.min((x1 - cx) / dx);
    }
    if dx < -1e-12 {
        t = t.min((x0 - cx) / dx);
    }
    if dy > 1e-12 {
        t = t.min((y1 - cy) / dy);
    }
    if dy < -1e-12 {
        t = t.min((y0 - cy) / dy);
    }
    (cx + t * dx, cy + t * dy)
}

#[cfg(test)]
mod tests;
