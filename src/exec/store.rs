//! The belief store: per part, the frame its belief is in and its
//! representation, with the automatic conversions between Gaussian and
//! particles recorded as they happen.

use crate::belief::{FitConfig, FitReport, Fitted, Particles, PoseGaussian};
use crate::estimate::camera::IntrinsicsShare;
use crate::estimate::surface::{Rest, TableDraw};
use nalgebra::{Isometry3, Vector4};
use rand::rngs::StdRng;
use schemars::JsonSchema;
use serde::Serialize;
use std::collections::BTreeMap;

/// The frame a belief is expressed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Frame {
    /// The robot base: `base_from_part`.
    Base,
    /// The gripper, for a held part: `gripper_from_part`.
    Gripper,
}

/// How a belief is represented.
#[derive(Debug, Clone, PartialEq)]
pub enum Representation {
    /// A Gaussian on SO(3) × R³.
    Gaussian(PoseGaussian),
    /// Weighted particles; `fit` caches the last fit of them.
    Particles(Particles),
}

/// How a belief shares a camera's pose error with the other beliefs that
/// camera produced: the hand-eye error is one error, common to every part
/// the camera located, so the parts' *relative* pose is known better than
/// either's pose in the base.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraLink {
    /// A located Gaussian: `base_from_part = base_from_camera ∘ camera_from_part`,
    /// conditioned on the table when it stands there.
    Located {
        /// The camera.
        camera: String,
        /// The camera's own estimate.
        camera_from_part: PoseGaussian,
        /// Its share of the camera's intrinsic error, when the camera
        /// reported a point cloud (its calibration is one error, common to
        /// every cloud it takes).
        intrinsics: Option<Box<IntrinsicsShare>>,
        /// The part resting on the table, which every draw through the
        /// camera is conditioned on.
        rest: Option<Box<Rest>>,
    },
    /// Particles drawn jointly with the camera's pose: particle `i` was
    /// drawn with the camera at `base_from_camera[i]`.
    Drawn {
        /// The camera.
        camera: String,
        /// The camera pose of each particle.
        base_from_camera: Vec<nalgebra::Isometry3<f64>>,
        /// The table's error each particle was drawn with, when it was
        /// drawn standing on the table (conditioned on it, one draw per
        /// particle): parts drawn with the same table draws share the
        /// height and tilts they take from the table, and a part held since
        /// keeps that share in the hand.
        tables: Option<Vec<TableDraw>>,
        /// The camera's intrinsic error each particle was drawn with (in
        /// its σ), when the estimate it was drawn from had a share of it.
        intrinsics: Option<Vec<Vector4<f64>>>,
    },
}

impl CameraLink {
    /// The link of particles resampled by index (`picks[k]` the particle
    /// the `k`-th new one comes from): a located link is unchanged, drawn
    /// ones keep each picked particle's draws.
    pub fn picked(&self, picks: &[usize]) -> CameraLink {
        match self {
            CameraLink::Located { .. } => self.clone(),
            CameraLink::Drawn {
                camera,
                base_from_camera,
                tables,
                intrinsics,
            } => CameraLink::Drawn {
                camera: camera.clone(),
                base_from_camera: picks.iter().map(|&i| base_from_camera[i]).collect(),
                tables: tables
                    .as_ref()
                    .map(|t| picks.iter().map(|&i| t[i]).collect()),
                intrinsics: intrinsics
                    .as_ref()
                    .map(|z| picks.iter().map(|&i| z[i]).collect()),
            },
        }
    }

    /// A drawn link's camera and its draws, as joint draws take them.
    pub fn drawn(&self) -> Option<(&str, Shared<'_>)> {
        match self {
            CameraLink::Located { .. } => None,
            CameraLink::Drawn {
                camera,
                base_from_camera,
                tables,
                intrinsics,
            } => Some((
                camera,
                Shared {
                    base_from_camera,
                    tables: tables.as_deref(),
                    intrinsics: intrinsics.as_deref(),
                },
            )),
        }
    }
}

/// The errors joint draws through one camera share, one of each per draw:
/// the camera's pose, the table's error (when drawn), the camera's
/// intrinsic error (when drawn).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shared<'a> {
    /// The camera's pose, one per draw.
    pub base_from_camera: &'a [Isometry3<f64>],
    /// The table's error, when drawn.
    pub tables: Option<&'a [TableDraw]>,
    /// The camera's intrinsic error (in its σ), when drawn.
    pub intrinsics: Option<&'a [Vector4<f64>]>,
}

impl<'a> Shared<'a> {
    /// The camera draws alone.
    pub fn cameras(base_from_camera: &'a [Isometry3<f64>]) -> Shared<'a> {
        Shared {
            base_from_camera,
            tables: None,
            intrinsics: None,
        }
    }

    /// The draws with the table's error and the intrinsic error dropped
    /// where there is not one per draw.
    pub fn checked(self) -> Shared<'a> {
        let n = self.base_from_camera.len();
        Shared {
            base_from_camera: self.base_from_camera,
            tables: self.tables.filter(|t| t.len() == n),
            intrinsics: self.intrinsics.filter(|z| z.len() == n),
        }
    }
}

/// `n` draws of a camera's intrinsic error, in its σ.
pub fn intrinsics_draws(n: usize, rng: &mut StdRng) -> Vec<Vector4<f64>> {
    use rand::RngExt;
    let mut normal = || rng.sample::<f64, _>(rand_distr::StandardNormal);
    (0..n)
        .map(|_| Vector4::new(normal(), normal(), normal(), normal()))
        .collect()
}

/// One part's belief.
#[derive(Debug, Clone, PartialEq)]
pub struct PartBelief {
    /// The frame it is in.
    pub frame: Frame,
    /// How it is held.
    pub representation: Representation,
    /// The camera whose pose error it shares, if any.
    pub link: Option<CameraLink>,
    /// For particles of a held part: the robot's positioning error each
    /// was drawn with at the grasp ([`RobotError`]), one per particle. The
    /// error is one error of the arm, shared by every pose it takes while
    /// it holds the part, so later steps draw the tool with the same error.
    /// A part `place` set down keeps the error it was set down with, which
    /// its regrasp at the same pose uses again.
    pub robot: Option<Vec<RobotError>>,
}

/// One draw of the robot's positioning error, the arm's absolute-accuracy
/// error: the tool truly stands at the commanded (or read) pose with this
/// error applied, its translation added and its rotation left-multiplied
/// (the perturbation of [`PoseGaussian`]). It is the same error at every
/// pose the arm takes in a run (an arm is repeatable, its kinematic model
/// is not exact), so where a chain of steps goes through the arm twice
/// (grasp, then insert or release) the error cancels as far as the two
/// poses' orientations agree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotError(pub Isometry3<f64>);

impl RobotError {
    /// `n` draws for an arm with these σ (rad, m), independent per axis.
    pub fn draw(n: usize, sigma_rot: f64, sigma_trans: f64, rng: &mut StdRng) -> Vec<RobotError> {
        let spread = PoseGaussian::new(
            Isometry3::identity(),
            nalgebra::Matrix3::identity() * sigma_rot.powi(2),
            nalgebra::Matrix3::identity() * sigma_trans.powi(2),
        )
        .unwrap_or_else(|_| PoseGaussian::exact(Isometry3::identity()));
        spread
            .sample(n, rng)
            .poses()
            .iter()
            .map(|&e| RobotError(e))
            .collect()
    }

    /// Where the tool truly is when the arm stands at `tool`.
    pub fn apply(&self, tool: &Isometry3<f64>) -> Isometry3<f64> {
        Isometry3::from_parts(
            nalgebra::Translation3::from(tool.translation.vector + self.0.translation.vector),
            self.0.rotation * tool.rotation,
        )
    }
}

/// Draws of a belief with the shared errors each was drawn with.
#[derive(Debug, Clone, PartialEq)]
pub struct Draws {
    /// The poses.
    pub poses: Vec<Isometry3<f64>>,
    /// The camera pose of each, when the belief keeps them.
    pub cameras: Option<CameraDraws>,
    /// The robot's error of each, when the belief keeps them.
    pub robot: Option<Vec<RobotError>>,
}

impl PartBelief {
    /// A belief that shares no error with another.
    pub fn new(frame: Frame, representation: Representation) -> PartBelief {
        PartBelief {
            frame,
            representation,
            link: None,
            robot: None,
        }
    }

    /// The representation's name for traces.
    pub fn kind(&self) -> &'static str {
        match self.representation {
            Representation::Gaussian(_) => "gaussian",
            Representation::Particles(_) => "particles",
        }
    }

    /// `n` draws of the belief's poses, with the camera pose and the robot
    /// error each was drawn with when the belief keeps them (particles
    /// drawn through a camera, or held).
    pub fn draws(&self, n: usize, rng: &mut StdRng) -> Draws {
        match &self.representation {
            Representation::Gaussian(g) => Draws {
                poses: g.sample(n, rng).poses().to_vec(),
                cameras: None,
                robot: None,
            },
            Representation::Particles(p) => {
                let picks = p.weights().systematic_indices(n, rng);
                let poses = picks.iter().map(|&i| p.poses()[i]).collect();
                let cameras = match &self.link {
                    Some(CameraLink::Drawn {
                        camera,
                        base_from_camera,
                        tables,
                        intrinsics,
                    }) if base_from_camera.len() == p.len() => Some(CameraDraws {
                        camera: camera.clone(),
                        base_from_camera: picks.iter().map(|&i| base_from_camera[i]).collect(),
                        tables: tables
                            .as_ref()
                            .filter(|t| t.len() == p.len())
                            .map(|t| picks.iter().map(|&i| t[i]).collect()),
                        intrinsics: intrinsics
                            .as_ref()
                            .filter(|z| z.len() == p.len())
                            .map(|z| picks.iter().map(|&i| z[i]).collect()),
                    }),
                    _ => None,
                };
                let robot = match &self.robot {
                    Some(errors) if errors.len() == p.len() => {
                        Some(picks.iter().map(|&i| errors[i]).collect())
                    }
                    _ => None,
                };
                Draws {
                    poses,
                    cameras,
                    robot,
                }
            }
        }
    }
}

/// Draws of a camera's pose in the base, with the camera's name.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraDraws {
    /// The camera.
    pub camera: String,
    /// One pose per draw.
    pub base_from_camera: Vec<Isometry3<f64>>,
    /// The table's error of each, when the belief keeps it.
    pub tables: Option<Vec<TableDraw>>,
    /// The camera's intrinsic error of each, when the belief keeps it.
    pub intrinsics: Option<Vec<Vector4<f64>>>,
}

impl CameraDraws {
    /// The draws, as joint draws take them.
    pub fn shared(&self) -> Shared<'_> {
        Shared {
            base_from_camera: &self.base_from_camera,
            tables: self.tables.as_deref(),
            intrinsics: self.intrinsics.as_deref(),
        }
    }
}

/// One draw of the table's error, as the cell states the table.
pub fn table_draw(
    table: &crate::cell::description::TableDescription,
    rng: &mut StdRng,
) -> TableDraw {
    let centre = nalgebra::Vector3::new(table.centre_xy_m[0], table.centre_xy_m[1], table.height_m);
    TableDraw::sample(centre, table.sigma_height_m, table.sigma_tilt_rad, rng)
}

/// `n` draws of the table's error, when the cell states the table: one
/// per joint draw of the parts that stand on it, or stood on it when they
/// were grasped.
pub fn table_draws(
    table: Option<&crate::cell::description::TableDescription>,
    n: usize,
    rng: &mut StdRng,
) -> Option<Vec<TableDraw>> {
    let table = table?;
    Some((0..n).map(|_| table_draw(table, rng)).collect())
}

/// The one way to draw a part jointly with others through a shared camera:
/// with each given draw of the camera's pose, a draw of the camera's own
/// estimate of the part, composed (`base_from_camera ∘ camera_from_part`),
/// then conditioned on the table when the part rests on it (`rest`), each
/// draw with the given draw of the table's error (`tables`, one per camera
/// draw) or, without them, a fresh one: of the whole table when the cell
/// states it (`table`), else of the plane under the part alone. Parts
/// drawn with the same camera draws share the camera's pose error; with
/// the same table draws, the table's as well. An estimate with a share of
/// the camera's intrinsic error (`intrinsics`) is drawn as its share of
/// each given draw of that error (fresh ones without them) and its own
/// error: parts drawn with the same ones share the camera's calibration.
/// Returns the draws and, when they were conditioned on draws of the whole
/// table, those, and the intrinsic errors drawn with, when they were.
pub fn through_camera(
    shared: Shared<'_>,
    table: Option<&crate::cell::description::TableDescription>,
    camera_from_part: &PoseGaussian,
    intrinsics: Option<&IntrinsicsShare>,
    rest: Option<&Rest>,
    rng: &mut StdRng,
) -> Through {
    let shared = shared.checked();
    let (base_from_camera, tables) = (shared.base_from_camera, shared.tables);
    let n = base_from_camera.len();
    let (seen, errors) = match intrinsics {
        None => (camera_from_part.sample(n, rng).poses().to_vec(), None),
        Some(share) => {
            let errors = shared
                .intrinsics
                .map_or_else(|| intrinsics_draws(n, rng), <[_]>::to_vec);
            let own = share.own.sample(n, rng);
            let seen = own
                .poses()
                .iter()
                .zip(&errors)
                .map(|(p, z)| {
                    let xi = share.jacobian * z;
                    crate::belief::left_perturbed(
                        p,
                        &nalgebra::Vector3::new(xi[0], xi[1], xi[2]),
                        &nalgebra::Vector3::new(xi[3], xi[4], xi[5]),
                    )
                })
                .collect();
            (seen, Some(errors))
        }
    };
    let keeps = rest.is_some() && (tables.is_some() || table.is_some());
    let mut used = Vec::with_capacity(if keeps { base_from_camera.len() } else { 0 });
    let poses = base_from_camera
        .iter()
        .zip(&seen)
        .enumerate()
        .map(|(k, (c, p))| {
            let drawn = c * p;
            let Some(rest) = rest else {
                return drawn;
            };
            // A fresh draw of the table takes the same three normals, in
            // the same order, as a fresh draw of the plane under the part.
            let draw = match (tables.and_then(|t| t.get(k)), table) {
                (Some(given), _) => *given,
                (None, Some(table)) => table_draw(table, rng),
                (None, None) => return rest.condition_draw(&drawn, rng),
            };
            used.push(draw);
            rest.condition_on_table(&drawn, &draw)
        })
        .collect();
    Through {
        poses,
        tables: (keeps && used.len() == n).then_some(used),
        intrinsics: errors,
    }
}

/// Draws through a camera ([`through_camera`]) and the shared errors they
/// were drawn with that were not given.
#[derive(Debug, Clone, PartialEq)]
pub struct Through {
    /// The poses.
    pub poses: Vec<Isometry3<f64>>,
    /// The table's error of each, when conditioned on the whole table.
    pub tables: Option<Vec<TableDraw>>,
    /// The camera's intrinsic error of each, when the estimate had a share.
    pub intrinsics: Option<Vec<Vector4<f64>>>,
}

/// Where a part sits on another after an insertion: its face on the
/// other's, which a release conditions its belief on (the paper's known
/// surface, a part's face instead of the table).
#[derive(Debug, Clone, PartialEq)]
pub struct Seat {
    /// The part it sits on.
    pub target: String,
    /// A point of the target's face it sits on (target frame, m).
    pub face_point: nalgebra::Vector3<f64>,
    /// The face's outward normal (target frame, unit).
    pub face_normal: nalgebra::Vector3<f64>,
    /// The seated part's face on it (its own frame).
    pub face: crate::estimate::surface::Face,
    /// Draws of the target made jointly with the seated part's particles,
    /// one per particle (an insertion's fusion leaves them): the release
    /// seats each particle on its own draw, and keeps them. Replacing the
    /// seated part's belief ([`BeliefStore::set`]) drops them: they were
    /// aligned with the particles replaced.
    pub target_draws: Option<Vec<Isometry3<f64>>>,
    /// When a pin holds the seated part (an insertion) rather than friction
    /// alone (`place onto`).
    pub pinned: Option<Pinned>,
}

/// A seated part held on the target's feature axis (through the seat's
/// `face_point`, along its `face_normal`) to a clearance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinned {
    /// The seated part's feature point on the axis (its own frame, m).
    pub point: nalgebra::Vector3<f64>,
    /// The radial clearance about the axis (m).
    pub clearance: f64,
}

/// Particles drawn through a camera (`own[k]` the camera pose particle `k`
/// was drawn with), drawn again under other draws of that camera: the
/// particles' dependence on the camera's error, linear in the tangent
/// space (`ξ_T = ξ̄_T + A (ξ_C − ξ̄_C) + ε`, `A` by least squares over the
/// particles), is kept and the residuals `ε` are resampled. A step that
/// moved the part by other means (a squeeze resets the part across the
/// jaws, whatever the camera said) leaves a partial dependence, which `A`
/// measures; re-anchoring the whole pose would count the camera twice on
/// those axes. With the table's error each particle was drawn with
/// (`own_tables`) and new draws of it (`tables`), the regression is on the
/// camera's and the table's errors together (`ξ_C` then holds the table's
/// height and two tilts too), and likewise with the camera's intrinsic
/// error (four more).
fn reanchored(
    p: &Particles,
    own: Shared<'_>,
    new: Shared<'_>,
    rng: &mut StdRng,
) -> Vec<Isometry3<f64>> {
    use crate::belief::{left_perturbation, left_perturbed};
    use nalgebra::{DMatrix, DVector, Vector6};
    let base_from_camera = new.base_from_camera;
    let tables = own.tables.zip(new.tables);
    let intrinsics = own.intrinsics.zip(new.intrinsics);
    let (part_ref, camera_ref) = (p.poses()[0], own.base_from_camera[0]);
    let tangent = |from: &Isometry3<f64>, to: &Isometry3<f64>| {
        let (r, t) = left_perturbation(from, to);
        Vector6::new(r.x, r.y, r.z, t.x, t.y, t.z)
    };
    let source = |camera: &Isometry3<f64>, table: Option<&TableDraw>, z: Option<&Vector4<f64>>| {
        let c = tangent(&camera_ref, camera);
        let table = table.map(|t| [t.height, t.tilt.x, t.tilt.y]);
        let values: Vec<f64> = c
            .iter()
            .copied()
            .chain(table.into_iter().flatten())
            .chain(z.into_iter().flat_map(|z| z.iter().copied()))
            .collect();
        DVector::from_vec(values)
    };
    let w = p.weights().normalized();
    let xs: Vec<Vector6<f64>> = p.poses().iter().map(|x| tangent(&part_ref, x)).collect();
    let cs: Vec<DVector<f64>> = own
        .base_from_camera
        .iter()
        .enumerate()
        .map(|(k, c)| {
            source(
                c,
                tables.map(|(t, _)| &t[k]),
                intrinsics.map(|(z, _)| &z[k]),
            )
        })
        .collect();
    let dim = cs[0].len();
    let x_bar = xs.iter().zip(&w).map(|(x, w)| x * *w).sum::<Vector6<f64>>();
    let c_bar = cs
        .iter()
        .zip(&w)
        .fold(DVector::zeros(dim), |acc, (c, w)| acc + c * *w);
    let (mut cxc, mut ccc) = (DMatrix::zeros(6, dim), DMatrix::zeros(dim, dim));
    for ((x, c), w) in xs.iter().zip(&cs).zip(&w) {
        let dc = c - &c_bar;
        cxc += DMatrix::from_column_slice(6, 1, (x - x_bar).as_slice()) * dc.transpose() * *w;
        ccc += &dc * dc.transpose() * *w;
    }
    // A source axis that does not vary (an exactly known axis) regresses on
    // nothing: a pseudo-inverse.
    let a = ccc
        .pseudo_inverse(1e-18)
        .map(|inv| &cxc * inv)
        .unwrap_or_else(|_| DMatrix::zeros(6, dim));
    let picks = p.weights().systematic_indices(base_from_camera.len(), rng);
    base_from_camera
        .iter()
        .zip(picks)
        .enumerate()
        .map(|(j, (camera, k))| {
            let new = source(
                camera,
                tables.map(|(_, t)| &t[j]),
                intrinsics.map(|(_, z)| &z[j]),
            );
            let shift = &a * (new - &cs[k]);
            let xi = xs[k] + Vector6::from_column_slice(shift.as_slice());
            left_perturbed(
                &part_ref,
                &nalgebra::Vector3::new(xi[0], xi[1], xi[2]),
                &nalgebra::Vector3::new(xi[3], xi[4], xi[5]),
            )
        })
        .collect()
}

/// Draws of `target` made jointly with draws of the camera's pose (one per
/// draw, `base_from_camera`), when `target` shares that camera's error:
/// a located Gaussian is drawn through each camera draw
/// ([`through_camera`]) and, standing on the table, conditioned on it with
/// the table draw of the same index when `tables` are given (fresh ones
/// without them); particles drawn through the camera are re-anchored on
/// them ([`reanchored`]); with the camera's intrinsic errors as well when
/// both have them (`shared.intrinsics`). `None` when the target shares
/// nothing with the camera.
pub fn jointly_with_camera(
    target: &PartBelief,
    camera: &str,
    shared: Shared<'_>,
    rng: &mut StdRng,
) -> Option<Vec<Isometry3<f64>>> {
    let shared = shared.checked();
    match (&target.representation, &target.link) {
        (
            Representation::Gaussian(_),
            Some(CameraLink::Located {
                camera: located_by,
                camera_from_part,
                intrinsics,
                rest,
            }),
        ) if located_by == camera => Some(
            through_camera(
                shared,
                None,
                camera_from_part,
                intrinsics.as_deref(),
                rest.as_deref(),
                rng,
            )
            .poses,
        ),
        (Representation::Particles(p), Some(link)) => match link.drawn() {
            Some((drawn_by, own))
                if drawn_by == camera && own.base_from_camera.len() == p.len() =>
            {
                Some(reanchored(p, own.checked(), shared, rng))
            }
            _ => None,
        },
        _ => None,
    }
}

/// Every part's belief, by part name.
#[derive(Debug, Clone, Default)]
pub struct BeliefStore {
    beliefs: BTreeMap<String, PartBelief>,
    seats: BTreeMap<String, Seat>,
}

impl BeliefStore {
    /// An empty store: nothing is known.
    pub fn new() -> BeliefStore {
        BeliefStore::default()
    }

    /// The belief about a part, if any.
    pub fn get(&self, part: &str) -> Option<&PartBelief> {
        self.beliefs.get(part)
    }

    /// The belief about a part as a Gaussian, with the frame it is in, the
    /// store unchanged: particles are fitted, and the fit is written to
    /// `log` when one is given.
    pub fn gaussian(
        &self,
        part: &str,
        fit: &FitConfig,
        log: Option<&mut StepLog>,
    ) -> Option<(Frame, PoseGaussian)> {
        let belief = self.beliefs.get(part)?;
        match &belief.representation {
            Representation::Gaussian(g) => Some((belief.frame, g.clone())),
            Representation::Particles(p) => {
                let report = p.fit(fit).ok()?;
                if let Some(log) = log {
                    log.conversions
                        .push(format!("{part}: {} particles -> Gaussian", p.len()));
                    note_fit(part, &report, log);
                }
                Some((belief.frame, report.single))
            }
        }
    }

    /// Replaces the belief about a part. Its seat's target draws, aligned
    /// with the particles replaced, are dropped.
    pub fn set(&mut self, part: &str, belief: PartBelief) {
        self.beliefs.insert(part.to_string(), belief);
        if let Some(seat) = self.seats.get_mut(part) {
            seat.target_draws = None;
        }
    }

    /// Records that `part` sits on another ([`Seat`]), or that it no longer
    /// does (`None`).
    pub fn seat(&mut self, part: &str, seat: Option<Seat>) {
        match seat {
            Some(seat) => self.seats.insert(part.to_string(), seat),
            None => self.seats.remove(part),
        };
    }

    /// Where `part` sits, if on another part.
    pub fn seat_of(&self, part: &str) -> Option<&Seat> {
        self.seats.get(part)
    }

    /// Every part with a belief, by name.
    pub fn iter(&self) -> impl Iterator<Item = (&String, &PartBelief)> {
        self.beliefs.iter()
    }

    /// The belief as a Gaussian, converting particles by a fit when needed;
    /// the conversion and what it could not represent are recorded.
    pub fn as_gaussian(
        &mut self,
        part: &str,
        fit: &FitConfig,
        log: &mut StepLog,
    ) -> Option<(Frame, PoseGaussian)> {
        let (frame, gaussian) = self.gaussian(part, fit, Some(log))?;
        let belief = self.beliefs.get_mut(part)?;
        if matches!(belief.representation, Representation::Particles(_)) {
            belief.representation = Representation::Gaussian(gaussian.clone());
            // Per-particle draws mean nothing for the fit.
            belief.link = None;
            belief.robot = None;
        }
        Some((frame, gaussian))
    }

    /// The belief as `n` particles, sampling a Gaussian when needed.
    pub fn as_particles(
        &mut self,
        part: &str,
        n: usize,
        rng: &mut StdRng,
        log: &mut StepLog,
    ) -> Option<(Frame, Particles)> {
        let belief = self.beliefs.get_mut(part)?;
        match &belief.representation {
            Representation::Particles(p) => Some((belief.frame, p.clone())),
            Representation::Gaussian(g) => {
                let particles = g.sample(n, rng);
                log.conversions
                    .push(format!("{part}: Gaussian -> {n} particles"));
                belief.representation = Representation::Particles(particles.clone());
                belief.link = None;
                belief.robot = None;
                Some((belief.frame, particles))
            }
        }
    }
}

/// Records what a fit could not represent.
pub(crate) fn note_fit(part: &str, report: &FitReport, log: &mut StepLog) {
    let d = &report.diagnostics;
    if d.spread_beyond_half_pi {
        log.approximations.push(format!(
            "{part}: particles spread {:.0}° from their mean (beyond 90°): one Gaussian does not represent them",
            d.max_geodesic_distance.to_degrees()
        ));
    }
    match &report.fitted {
        Fitted::Mixture(components) => log.approximations.push(format!(
            "{part}: particles are multimodal ({}-component mixture by BIC, weights {}); reduced to one Gaussian",
            components.len(),
            components
                .iter()
                .map(|c| format!("{:.2}", c.weight))
                .collect::<Vec<_>>()
                .join("/")
        )),
        Fitted::Gaussian(_) if d.bic.len() > 1 => log.approximations.push(format!(
            "{part}: particles -> Gaussian (mixtures of 2–{} components rejected by BIC)",
            d.bic.len()
        )),
        Fitted::Gaussian(_) => {}
    }
}

/// What a step converted and approximated.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct StepLog {
    /// Representation changes (`obj2: Gaussian -> 5000 particles`).
    pub conversions: Vec<String>,
    /// Approximations made (linearisation, dropped correlations, mixtures reduced).
    pub approximations: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Matrix3};
    use rand::SeedableRng;

    #[test]
    fn conversions_happen_when_needed_and_are_recorded() {
        let gaussian = PoseGaussian::new(
            Isometry3::identity(),
            Matrix3::identity() * 1e-4,
            Matrix3::identity() * 1e-6,
        )
        .expect("valid");
        let mut store = BeliefStore::new();
        store.set(
            "obj",
            PartBelief::new(Frame::Base, Representation::Gaussian(gaussian)),
        );
        let mut log = StepLog::default();
        let mut rng = StdRng::seed_from_u64(4);
        // Already a Gaussian: nothing to convert.
        assert!(
            store
                .as_gaussian("obj", &FitConfig::default(), &mut log)
                .is_some()
        );
        assert!(log.conversions.is_empty());
        let (_, particles) = store
            .as_particles("obj", 3000, &mut rng, &mut log)
            .expect("belief");
        assert_eq!(particles.len(), 3000);
        assert_eq!(log.conversions, vec!["obj: Gaussian -> 3000 particles"]);
        assert_eq!(store.get("obj").map(PartBelief::kind), Some("particles"));
        let (_, back) = store
            .as_gaussian("obj", &FitConfig::default(), &mut log)
            .expect("belief");
        assert_eq!(log.conversions[1], "obj: 3000 particles -> Gaussian");
        assert!(
            log.approximations[0].contains("rejected by BIC"),
            "{:?}",
            log.approximations
        );
        assert!((back.cov_trans()[(0, 0)] / 1e-6 - 1.0).abs() < 0.1);
    }

    /// Two boxes 0.2 m apart on one table, located through one camera. The
    /// first is drawn into particles through the camera and a fresh draw
    /// of the whole table each, and keeps both (as a grasp does); drawn
    /// again later with new camera and table draws, jointly with the
    /// second, their relative height must vary as it did when both were
    /// drawn together (the tilts' lever across them, σ_t · 0.2 m = 60 µm),
    /// to 10 % over 4 000 draws, not as two independent tables would make
    /// it (√2 × 100 µm and more). The fresh table draws give the first box
    /// the height σ its own plane states, to 5 %.
    #[test]
    fn a_part_drawn_off_the_table_keeps_its_share_of_it() {
        use crate::cell::description::TableDescription;
        use crate::estimate::surface::{Face, Plane};
        let table = TableDescription {
            height_m: 0.0,
            centre_xy_m: [0.5, 0.0],
            sigma_height_m: 1e-4,
            sigma_tilt_rad: 3e-4,
        };
        let n = 4000;
        let mut rng = StdRng::seed_from_u64(11);
        let camera = PoseGaussian::new(
            Isometry3::identity(),
            Matrix3::identity() * 1e-6,
            Matrix3::identity() * 1e-6,
        )
        .expect("valid");
        let seen_at = |y: f64| {
            PoseGaussian::new(
                Isometry3::translation(0.5, y, 0.03),
                Matrix3::identity() * 2.5e-5,
                Matrix3::identity() * 2.5e-6,
            )
            .expect("valid")
        };
        let rest_at = |seen: &PoseGaussian| {
            let at = seen.mean().translation.vector;
            let (height, sigma_height) = table.height_at([at.x, at.y]);
            let plane = Plane {
                point: nalgebra::Vector3::new(at.x, at.y, height),
                normal: nalgebra::Vector3::z(),
                sigma_height,
                sigma_tilt: table.sigma_tilt_rad,
            };
            let half = nalgebra::Vector3::new(0.01, 0.025, 0.03);
            let (face, _) = Face::lowest(seen.mean(), &half, &plane.normal);
            (Rest::new(seen, face, plane), sigma_height)
        };
        let (seen_a, seen_b) = (seen_at(0.1), seen_at(-0.1));
        let ((rest_a, sigma_a), (rest_b, _)) = (rest_at(&seen_a), rest_at(&seen_b));
        let z_sd = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
        };
        let relative = |a: &[Isometry3<f64>], b: &[Isometry3<f64>]| {
            let dz: Vec<f64> = a
                .iter()
                .zip(b)
                .map(|(a, b)| a.translation.z - b.translation.z)
                .collect();
            z_sd(&dz)
        };
        // Drawn together: the truth the later draws must keep.
        let cameras = camera.sample(n, &mut rng).poses().to_vec();
        let drawn = through_camera(
            Shared::cameras(&cameras),
            Some(&table),
            &seen_a,
            None,
            Some(&rest_a),
            &mut rng,
        );
        let (a, tables) = (drawn.poses, drawn.tables);
        let tables = tables.expect("drawn on the whole table");
        assert_eq!(tables.len(), n);
        let heights: Vec<f64> = a.iter().map(|p| p.translation.z).collect();
        assert!(
            (z_sd(&heights) / sigma_a - 1.0).abs() < 0.05,
            "{} against {sigma_a}",
            z_sd(&heights)
        );
        let b = through_camera(
            Shared {
                tables: Some(&tables),
                ..Shared::cameras(&cameras)
            },
            None,
            &seen_b,
            None,
            Some(&rest_b),
            &mut rng,
        )
        .poses;
        let together = relative(&a, &b);
        assert!((together / 60e-6 - 1.0).abs() < 0.1, "{together}");
        let held = |tables: Option<Vec<TableDraw>>| PartBelief {
            link: Some(CameraLink::Drawn {
                camera: "camera".into(),
                base_from_camera: cameras.clone(),
                tables,
                intrinsics: None,
            }),
            ..PartBelief::new(
                Frame::Base,
                Representation::Particles(Particles::uniform(a.clone())),
            )
        };
        // Later, with new draws of the camera and the table.
        let again = camera.sample(n, &mut rng).poses().to_vec();
        let new_tables = table_draws(Some(&table), n, &mut rng).expect("stated");
        let again_shared = Shared {
            tables: Some(&new_tables),
            ..Shared::cameras(&again)
        };
        let b2 = through_camera(again_shared, None, &seen_b, None, Some(&rest_b), &mut rng).poses;
        let kept = jointly_with_camera(
            &held(Some(tables.clone())),
            "camera",
            again_shared,
            &mut rng,
        )
        .expect("drawn through the camera");
        let kept_sd = relative(&kept, &b2);
        assert!(
            (kept_sd / together - 1.0).abs() < 0.1,
            "{kept_sd} against {together}"
        );
        // Without the table draws the share is lost.
        let lost = jointly_with_camera(&held(None), "camera", again_shared, &mut rng)
            .expect("drawn through the camera");
        let lost_sd = relative(&lost, &b2);
        assert!(lost_sd > 2.0 * together, "{lost_sd} against {together}");
    }

    /// A seat's draws are aligned with the seated part's particles: a new
    /// belief drops them, the seat itself (and its pin) stays.
    #[test]
    fn a_new_belief_drops_the_seat_draws_aligned_with_the_old_one() {
        let belief = || {
            let g = PoseGaussian::new(
                Isometry3::identity(),
                Matrix3::identity() * 1e-6,
                Matrix3::identity() * 1e-8,
            )
            .expect("valid");
            let p = g.sample(10, &mut StdRng::seed_from_u64(1));
            PartBelief::new(Frame::Base, Representation::Particles(p))
        };
        let mut store = BeliefStore::new();
        store.set("mid", belief());
        let pinned = Pinned {
            point: nalgebra::Vector3::new(0.0, 0.0, -0.03),
            clearance: 5e-4,
        };
        store.seat(
            "mid",
            Some(Seat {
                target: "base".into(),
                face_point: nalgebra::Vector3::new(0.0, 0.0, 0.03),
                face_normal: nalgebra::Vector3::z(),
                face: crate::estimate::surface::Face {
                    axis: -nalgebra::Vector3::z(),
                    half: 0.03,
                    name: "-z",
                },
                target_draws: Some(vec![Isometry3::identity(); 10]),
                pinned: Some(pinned),
            }),
        );
        assert_eq!(
            store
                .seat_of("mid")
                .and_then(|s| s.target_draws.as_ref())
                .map(Vec::len),
            Some(10)
        );
        store.set("mid", belief());
        let seat = store.seat_of("mid").expect("still seated");
        assert!(seat.target_draws.is_none());
        assert_eq!(seat.pinned, Some(pinned));
        // Another part's belief leaves it alone.
        store.seat(
            "mid",
            Some(Seat {
                target_draws: Some(vec![Isometry3::identity(); 10]),
                ..seat.clone()
            }),
        );
        store.set("base", belief());
        assert!(
            store
                .seat_of("mid")
                .is_some_and(|s| s.target_draws.is_some())
        );
    }
}
