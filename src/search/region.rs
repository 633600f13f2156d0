//! Search regions: ellipses in the insertion plane, from a Gaussian's kσ
//! level set or, for a belief held as samples, the minimum-area ellipse
//! enclosing the samples that carry the coverage mass, solved with clarabel
//! as a conic program.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{Matrix2, SymmetricEigen, Vector2};
use serde::Serialize;

/// An ellipse `{ c + R diag(a, b) u : |u| ≤ 1 }`, `a ≥ b`, `R` the rotation
/// by `angle` (the major axis's direction).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ellipse {
    /// The centre (m).
    pub centre: Vector2<f64>,
    /// The major axis's direction (rad).
    pub angle: f64,
    /// The semi-major axis (m).
    pub major: f64,
    /// The semi-minor axis (m).
    pub minor: f64,
}

/// Why a region could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegionError {
    /// Fewer than three distinct points.
    #[error("an enclosing ellipse needs at least 3 points, got {0}")]
    TooFewPoints(usize),
    /// The conic solver did not reach a solution.
    #[error("the enclosing-ellipse program did not solve: {0}")]
    Solver(String),
}

impl Ellipse {
    /// The kσ level set of a planar Gaussian `N(centre, cov)`.
    ///
    /// ```
    /// use nalgebra::{Matrix2, Vector2};
    /// use sigmatask::search::Ellipse;
    /// let e = Ellipse::sigma(Vector2::zeros(), &Matrix2::new(4e-6, 0.0, 0.0, 1e-6), 3.0);
    /// assert!((e.major - 6e-3).abs() < 1e-12 && (e.minor - 3e-3).abs() < 1e-12);
    /// ```
    pub fn sigma(centre: Vector2<f64>, cov: &Matrix2<f64>, k: f64) -> Ellipse {
        let eigen = SymmetricEigen::new(*cov);
        let (i, j) = if eigen.eigenvalues[0] >= eigen.eigenvalues[1] {
            (0, 1)
        } else {
            (1, 0)
        };
        let axis = eigen.eigenvectors.column(i);
        Ellipse {
            centre,
            angle: axis[1].atan2(axis[0]),
            major: k * eigen.eigenvalues[i].max(0.0).sqrt(),
            minor: k * eigen.eigenvalues[j].max(0.0).sqrt(),
        }
    }

    /// The unit vector of the major axis.
    pub fn major_axis(&self) -> Vector2<f64> {
        Vector2::new(self.angle.cos(), self.angle.sin())
    }

    /// A point in the ellipse's own axes (major, minor) → the plane.
    pub fn to_plane(&self, u: Vector2<f64>) -> Vector2<f64> {
        let (c, s) = (self.angle.cos(), self.angle.sin());
        self.centre + Vector2::new(c * u.x - s * u.y, s * u.x + c * u.y)
    }

    /// A point of the plane → the ellipse's own axes.
    pub fn to_local(&self, p: Vector2<f64>) -> Vector2<f64> {
        let d = p - self.centre;
        let (c, s) = (self.angle.cos(), self.angle.sin());
        Vector2::new(c * d.x + s * d.y, -s * d.x + c * d.y)
    }

    /// Whether a point lies inside (or on) the ellipse.
    ///
    /// ```
    /// use nalgebra::Vector2;
    /// use sigmatask::search::Ellipse;
    /// let e = Ellipse { centre: Vector2::zeros(), angle: 0.0, major: 2.0, minor: 1.0 };
    /// assert!(e.contains(Vector2::new(1.9, 0.0)) && !e.contains(Vector2::new(0.0, 1.1)));
    /// ```
    pub fn contains(&self, p: Vector2<f64>) -> bool {
        let u = self.to_local(p);
        (u.x / self.major.max(1e-300)).powi(2) + (u.y / self.minor.max(1e-300)).powi(2)
            <= 1.0 + 1e-12
    }

    /// The area `π a b`.
    pub fn area(&self) -> f64 {
        std::f64::consts::PI * self.major * self.minor
    }

    /// The minimum-area ellipse enclosing `points` (Löwner–John), as a conic
    /// program: maximise `t` subject to `t ≤ log s` (exponential cone),
    /// `det A ≥ s²` (a second-order cone of size 4 on the symmetric 2×2 `A`)
    /// and `‖A pᵢ + b‖ ≤ 1` (one second-order cone of size 3 per point); the
    /// ellipse is `{x : ‖A x + b‖ ≤ 1}`.
    ///
    /// ```
    /// use nalgebra::Vector2;
    /// use sigmatask::search::Ellipse;
    /// let square = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)];
    /// let points: Vec<_> = square.iter().map(|&(x, y)| Vector2::new(x, y)).collect();
    /// let e = Ellipse::enclosing(&points).unwrap();
    /// // The circle through the corners: radius √2.
    /// assert!((e.major - 2f64.sqrt()).abs() < 1e-4 && (e.minor - 2f64.sqrt()).abs() < 1e-4);
    /// ```
    pub fn enclosing(points: &[Vector2<f64>]) -> Result<Ellipse, RegionError> {
        if points.len() < 3 {
            return Err(RegionError::TooFewPoints(points.len()));
        }
        // Scale to unit size for the solver's tolerances.
        let centre: Vector2<f64> = points.iter().sum::<Vector2<f64>>() / points.len() as f64;
        let scale = points
            .iter()
            .map(|p| (p - centre).amax())
            .fold(0.0, f64::max)
            .max(1e-300);
        let local: Vec<Vector2<f64>> = points.iter().map(|p| (p - centre) / scale).collect();
        // Variables x = [a11, a12, a22, b1, b2, s, t].
        let n = 7;
        let mut rows: Vec<Vec<(usize, f64)>> = Vec::new();
        let mut rhs = Vec::new();
        // SOC(4): (a11 + a22, a11 − a22, 2 a12, 2 s).
        rows.push(vec![(0, -1.0), (2, -1.0)]);
        rows.push(vec![(0, -1.0), (2, 1.0)]);
        rows.push(vec![(1, -2.0)]);
        rows.push(vec![(5, -2.0)]);
        rhs.extend([0.0; 4]);
        // Exponential cone: (t, 1, s).
        rows.push(vec![(6, -1.0)]);
        rows.push(vec![]);
        rows.push(vec![(5, -1.0)]);
        rhs.extend([0.0, 1.0, 0.0]);
        // SOC(3) per point: (1, a11 x + a12 y + b1, a12 x + a22 y + b2).
        for p in &local {
            rows.push(vec![]);
            rows.push(vec![(0, -p.x), (1, -p.y), (3, -1.0)]);
            rows.push(vec![(1, -p.x), (2, -p.y), (4, -1.0)]);
            rhs.extend([1.0, 0.0, 0.0]);
        }
        let mut cones = vec![
            SupportedConeT::SecondOrderConeT(4),
            SupportedConeT::ExponentialConeT(),
        ];
        cones.extend(std::iter::repeat_n(
            SupportedConeT::SecondOrderConeT(3),
            local.len(),
        ));
        let a = csc(rows.len(), n, &rows);
        let p = CscMatrix::zeros((n, n));
        let mut q = vec![0.0; n];
        q[6] = -1.0;
        let settings = DefaultSettings {
            verbose: false,
            ..DefaultSettings::default()
        };
        let mut solver = DefaultSolver::new(&p, &q, &a, &rhs, &cones, settings)
            .map_err(|e| RegionError::Solver(format!("{e:?}")))?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            status => return Err(RegionError::Solver(format!("{status:?}"))),
        }
        let x = &solver.solution.x;
        let shape = Matrix2::new(x[0], x[1], x[1], x[2]);
        let offset = Vector2::new(x[3], x[4]);
        let inverse = shape.try_inverse().ok_or_else(|| {
            RegionError::Solver("a degenerate ellipse (the points are collinear)".to_string())
        })?;
        let local_centre = -(inverse * offset);
        // {x : ‖A (x − c)‖ ≤ 1}: semi-axes 1/λ(A), A symmetric positive definite.
        let eigen = SymmetricEigen::new(shape);
        let (i, j) = if eigen.eigenvalues[0] <= eigen.eigenvalues[1] {
            (0, 1)
        } else {
            (1, 0)
        };
        let axis = eigen.eigenvectors.column(i);
        Ok(Ellipse {
            centre: centre + local_centre * scale,
            angle: axis[1].atan2(axis[0]),
            major: scale / eigen.eigenvalues[i].max(1e-300),
            minor: scale / eigen.eigenvalues[j].max(1e-300),
        })
    }
}

/// A CSC matrix from sparse rows.
fn csc(m: usize, n: usize, rows: &[Vec<(usize, f64)>]) -> CscMatrix<f64> {
    let mut colptr = vec![0usize; n + 1];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for column in 0..n {
        for (r, row) in rows.iter().enumerate() {
            for &(c, v) in row {
                if c == column && v != 0.0 {
                    rowval.push(r);
                    nzval.push(v);
                }
            }
        }
        colptr[column + 1] = rowval.len();
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

/// The samples carrying the `k`σ mass of their fitted Gaussian — those
/// within Mahalanobis distance k — and the ellipse enclosing them. The mass
/// of a 2-D Gaussian within kσ is `1 − exp(−k²/2)`.
///
/// ```
/// use nalgebra::Vector2;
/// use sigmatask::search::region::coverage_region;
/// let points: Vec<_> = (0..40).map(|i| { let a = i as f64 * 0.157; Vector2::new(2.0 * a.cos(), a.sin()) }).collect();
/// let e = coverage_region(&points, 10.0).unwrap();
/// assert!((e.major - 2.0).abs() < 0.01 && (e.minor - 1.0).abs() < 0.01);
/// ```
pub fn coverage_region(samples: &[Vector2<f64>], k: f64) -> Result<Ellipse, RegionError> {
    if samples.len() < 3 {
        return Err(RegionError::TooFewPoints(samples.len()));
    }
    let (mean, cov) = crate::belief::moments::mean_cov(samples);
    let inverse = cov
        .try_inverse()
        .ok_or_else(|| RegionError::Solver("the samples lie on a line".to_string()))?;
    let inside: Vec<Vector2<f64>> = samples
        .iter()
        .filter(|s| ((*s - mean).transpose() * inverse * (*s - mean))[0] <= k * k)
        .copied()
        .collect();
    // The hull's points suffice, and keep the conic program small.
    let hull: Vec<Vector2<f64>> =
        crate::geometry::mesh::convex_hull(inside.iter().map(|p| (*p).into()).collect())
            .into_iter()
            .map(|p| p.coords)
            .collect();
    Ellipse::enclosing(&hull)
}
