//! Touch localization: a part's pose in six degrees of freedom from the
//! probe's contacts with its faces (Petrovskaya & Khatib 2011, as refined
//! by Nguyen & Pham 2017; `ALGORITHMS.md` §5).
//!
//! **Measurement model** (the proximity model). A touch reads the probe
//! tip's centre `c` when the contact force rose, and the contact normal `n`
//! from the direction of that force. Against face `f` of the part's box at
//! pose `X`, with `c`, `n` taken into the part frame, the reading's
//! distance is
//!
//! ```text
//! D_f(X)² = (|c − q_f(c)| − r)² / σ_p² + |n − m_f(c)|² / σ_n²
//! ```
//!
//! where `q_f(c)` is the point of the face (a rectangle) closest to `c`,
//! `r` the tip radius, and `m_f` the normal the contact would have: the
//! face's outward normal while `c` lies over the face, the direction from
//! the edge to `c` past it (a tip touching an edge sits `r` from the edge,
//! not from the face's plane); `|n − m| = 2 sin(θ/2) ≈ θ`. The reading's distance is the least
//! over the faces. A reading is an outlier with some probability: its
//! likelihood is `e^{−D²/2} + e^{−c²/2}` (`c` = [`ProximityModel::outlier_distance`]),
//! so a wrong contact costs a constant instead of dragging the pose. A
//! box's faces are computed in closed form. A mesh ([`TouchShape::Mesh`])
//! answers the same two questions: of any face, through its BVH (the
//! nearest point of its surface, whose outward gradient is the face's
//! normal on a face and the direction from the edge or corner past it);
//! of one planned face, a planar face of the mesh (its coplanar triangles
//! merged, `geometry::faces`), by the face's nearest point.
//!
//! A **miss** (the probe went its whole travel without a contact) is
//! evidence too: a pose at which the swept tip would have entered the
//! solid by `g` is penalised as a reading at `g / σ_p` (a mesh's `g` from
//! its signed distance sampled along the sweep).
//!
//! **Scaling Series.** The search runs in the prior's whitened tangent
//! space (`ξ = L z`, `L Lᵀ = Σ_prior`), where a neighbourhood is a ball:
//! translation and rotation get their own radii through the prior's scale.
//! From a ball of radius δ₀ (4σ), each stage zooms the radius by 2^(−1/6),
//! covers the surviving neighbourhoods evenly (each new sample is tested
//! against the neighbourhoods of the survivors before it), weighs the
//! samples by the likelihood annealed to `τ = (δ/δ*)²` (its σ tempered to
//! the neighbourhood's radius), and prunes by
//! resampling, duplicates dropped. `δ*` is the scale at which the probe's
//! noise is resolved, `σ_p` over the prior's largest translation σ, or
//! coarser ([`ScalingSeries::precision_m`]) when the polish can take over.
//!
//! **Polish.** The survivors locate the mode; the posterior is then made
//! exact: Gauss–Newton on the robust objective (prior and readings, each
//! reading weighted by its probability of being an inlier) from the best
//! survivor, its Laplace covariance, and importance sampling from an
//! inflated Gaussian at the optimum, weighted by the true posterior. The
//! returned particles are therefore weighted samples of the posterior, and
//! their spread is the belief's honest covariance.
//!
//! [`plan_touch`] chooses where to touch next from the current belief:
//! the candidate point on a face that maximises the expected information of
//! a point-on-plane reading, with margins of 3σ from edges, features and
//! the table (a box's faces on a 7 × 7 grid; a mesh's planar faces on a
//! 9 × 9 grid over each, their room to the outline in its nearest
//! direction, and the tip's way in clear of the mesh at the mean). [`update_plan_belief`] folds a reading into the planning
//! belief (a Kalman step on the point-on-plane residual), so each touch is
//! planned from what the earlier ones showed.

//!
//! Files: `model.rs` (the proximity model), `series.rs` (the Scaling Series
//! and the polish), `planner.rs` (touch planning and the planning belief),
//! `session.rs` ([`TouchSession`]).

mod model;
mod planner;
mod series;
mod session;

pub use model::*;
pub use planner::*;
pub use series::*;
pub use session::*;
