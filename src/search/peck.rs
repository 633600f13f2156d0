//! A search by pecks: lift, step, press, never sliding across the target.
//!
//! A sliding search drags a target that is not fixed (a part sitting on
//! another part's pin: the friction at the tip, over the height it acts
//! at, tips it within that pin's clearance, whatever the press force).
//! Pecks press only along the axis. Each peck finds the hole when the
//! offset is within `reach` of its point, so the pecks stand on a
//! hexagonal lattice of spacing `√3 · reach`, whose cells (hexagons of
//! circumradius `reach`) tile the plane: every offset is within reach of
//! its nearest lattice point, and of up to two more (the discs overlap).
//! All pecks cost about the same, so the order is greedy in the belief's
//! mass: each peck the lattice point that catches most of what the pecks
//! before it did not (the point the approach lands on, the origin, is
//! always the first). Each mass is exact on the samples it is planned on,
//! and the masses never grow along the order.

use nalgebra::Vector2;
use std::collections::HashMap;

/// The pecks of a search, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Pecks {
    /// Offsets in the target's plane (m), the origin first.
    pub points: Vec<Vector2<f64>>,
    /// The share of the samples each point catches first.
    pub masses: Vec<f64>,
    /// The radius each peck catches within (m).
    pub reach: f64,
}

impl Pecks {
    /// The pecks that catch at least `coverage` of the `samples` (offsets,
    /// m) within `reach` (m) of one of them: the origin, then the lattice
    /// points by the share of the samples they catch that no peck
    /// before them did. At most `max` pecks; none that catches nothing new,
    /// except the origin.
    pub fn plan(samples: &[Vector2<f64>], reach: f64, coverage: f64, max: usize) -> Pecks {
        let reach = reach.max(1e-9);
        let lattice = Lattice::new(reach);
        // Each sample's lattice points within reach (one to three: its
        // nearest and those of its nearest's neighbours that reach it).
        let mut index: HashMap<(i64, i64), usize> = HashMap::new();
        let mut cells: Vec<(i64, i64)> = Vec::new();
        let mut holders: Vec<Vec<usize>> = Vec::new();
        let mut within: Vec<Vec<usize>> = Vec::with_capacity(samples.len());
        let mut id =
            |cell: (i64, i64), cells: &mut Vec<(i64, i64)>, holders: &mut Vec<Vec<usize>>| {
                *index.entry(cell).or_insert_with(|| {
                    cells.push(cell);
                    holders.push(Vec::new());
                    cells.len() - 1
                })
            };
        let origin = id((0, 0), &mut cells, &mut holders);
        for (k, q) in samples.iter().enumerate() {
            let (i, j) = lattice.nearest(q);
            let mut mine = Vec::with_capacity(3);
            for (du, dv) in [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1), (1, -1), (-1, 1)] {
                let cell = (i + du, j + dv);
                if (du, dv) == (0, 0) || (lattice.point(cell) - q).norm() <= reach {
                    let c = id(cell, &mut cells, &mut holders);
                    holders[c].push(k);
                    mine.push(c);
                }
            }
            within.push(mine);
        }
        // Greedy: the origin (where the approach lands), then each time
        // the point that catches most of what is not yet caught.
        let n = samples.len().max(1) as f64;
        let mut left: Vec<usize> = holders.iter().map(Vec::len).collect();
        let mut caught = vec![false; samples.len()];
        let mut take = |c: usize, left: &mut Vec<usize>| {
            let mut new = 0;
            for &k in &holders[c] {
                if !caught[k] {
                    caught[k] = true;
                    new += 1;
                    for &other in &within[k] {
                        left[other] -= 1;
                    }
                }
            }
            new
        };
        let first = take(origin, &mut left);
        let mut points = vec![Vector2::zeros()];
        let mut masses = vec![first as f64 / n];
        let mut covered = first as f64 / n;
        while covered < coverage && points.len() < max.max(1) {
            // Most caught; ties nearest the origin, then by lattice index,
            // so that the order does not depend on the map's.
            let best = (0..cells.len()).filter(|&c| left[c] > 0).min_by(|&a, &b| {
                left[b]
                    .cmp(&left[a])
                    .then(
                        lattice
                            .point(cells[a])
                            .norm_squared()
                            .total_cmp(&lattice.point(cells[b]).norm_squared()),
                    )
                    .then(cells[a].cmp(&cells[b]))
            });
            let Some(best) = best else { break };
            let new = take(best, &mut left);
            points.push(lattice.point(cells[best]));
            masses.push(new as f64 / n);
            covered += new as f64 / n;
        }
        Pecks {
            points,
            masses,
            reach,
        }
    }

    /// The samples' share the pecks catch.
    pub fn covered_mass(&self) -> f64 {
        self.masses.iter().sum()
    }

    /// The expected number of pecks until the hole is caught, counting
    /// every peck for the mass none catches.
    pub fn expected_count(&self) -> f64 {
        let caught: f64 = self
            .masses
            .iter()
            .enumerate()
            .map(|(k, m)| (k + 1) as f64 * m)
            .sum();
        caught + (1.0 - self.covered_mass()).max(0.0) * self.points.len() as f64
    }

    /// The expected cost of the pecks after the first, `cost(step)` each
    /// for the lateral step (m) from the peck before: peck `k` is made when
    /// none of the `k` before it caught, so its cost counts with that
    /// chance, `1 − Σ_{j<k} masses[j]`. With a cost of 1 it is
    /// [`expected_count`](Pecks::expected_count) less the first.
    pub fn expected_cost(&self, cost: impl Fn(f64) -> f64) -> f64 {
        let mut missed = 1.0;
        let mut total = 0.0;
        for (k, pair) in self.points.windows(2).enumerate() {
            missed = (missed - self.masses[k]).max(0.0);
            total += missed * cost((pair[1] - pair[0]).norm());
        }
        total
    }
}

/// The hexagonal lattice whose Voronoi cells have circumradius `reach`.
struct Lattice {
    a: Vector2<f64>,
    b: Vector2<f64>,
}

impl Lattice {
    fn new(reach: f64) -> Lattice {
        let d = 3f64.sqrt() * reach;
        Lattice {
            a: Vector2::new(d, 0.0),
            b: Vector2::new(d / 2.0, d * 3f64.sqrt() / 2.0),
        }
    }

    fn point(&self, (i, j): (i64, i64)) -> Vector2<f64> {
        self.a * i as f64 + self.b * j as f64
    }

    /// The lattice point nearest `q`: one of the corners of the rhombus
    /// holding it (the basis is reduced, at 60°).
    fn nearest(&self, q: &Vector2<f64>) -> (i64, i64) {
        // q = u a + v b: b.y = d √3/2, a.y = 0.
        let v = q.y / self.b.y;
        let u = (q.x - v * self.b.x) / self.a.x;
        let (u0, v0) = (u.floor() as i64, v.floor() as i64);
        let mut best = (u0, v0);
        let mut best_d = f64::INFINITY;
        for (du, dv) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let cell = (u0 + du, v0 + dv);
            let d = (self.point(cell) - q).norm_squared();
            if d < best_d {
                best = cell;
                best_d = d;
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;
    use rand_distr::{Distribution, StandardNormal};

    fn gaussian(n: usize, sx: f64, sy: f64, seed: u64) -> Vec<Vector2<f64>> {
        let mut rng = StdRng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let (a, b): (f64, f64) = (
                    StandardNormal.sample(&mut rng),
                    StandardNormal.sample(&mut rng),
                );
                Vector2::new(sx * a, sy * b)
            })
            .collect()
    }

    #[test]
    fn every_sample_is_within_reach_of_its_nearest_lattice_point() {
        let lattice = Lattice::new(4.5e-4);
        for q in gaussian(20_000, 2e-3, 1e-3, 1) {
            let p = lattice.point(lattice.nearest(&q));
            assert!((p - q).norm() <= 4.5e-4 * (1.0 + 1e-9), "{q:?} → {p:?}");
            // And nearest indeed: no neighbour of it is closer.
            for (du, dv) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, -1), (-1, 1)] {
                let (i, j) = lattice.nearest(&q);
                let other = lattice.point((i + du, j + dv));
                assert!((other - q).norm() >= (p - q).norm() - 1e-12);
            }
        }
    }

    #[test]
    fn the_pecks_catch_what_they_claim_of_fresh_draws() {
        // Planned on one set of draws, judged on another (Monte Carlo):
        // the mass caught within reach agrees to 1.5 % (20 000 draws: the
        // binomial σ is 0.1 %, the rest is the cells' own sampling).
        let (reach, coverage) = (4.5e-4, 0.98);
        let pecks = Pecks::plan(&gaussian(20_000, 1.5e-3, 5e-4, 2), reach, coverage, 1000);
        assert!(pecks.covered_mass() >= coverage);
        assert_eq!(pecks.points[0], Vector2::zeros());
        let fresh = gaussian(20_000, 1.5e-3, 5e-4, 3);
        let caught = fresh
            .iter()
            .filter(|q| pecks.points.iter().any(|p| (p - *q).norm() <= reach))
            .count() as f64
            / fresh.len() as f64;
        assert!(
            (caught - pecks.covered_mass()).abs() < 0.015,
            "caught {caught}, planned {}",
            pecks.covered_mass()
        );
        // After the origin, the masses never grow (greedy on a shrinking
        // set).
        assert!(pecks.masses[1..].windows(2).all(|m| m[0] >= m[1]));
    }

    #[test]
    fn the_expected_count_is_the_mean_of_the_peck_that_catches() {
        let reach = 4.5e-4;
        let pecks = Pecks::plan(&gaussian(20_000, 1e-3, 1e-3, 4), reach, 0.99, 1000);
        let fresh = gaussian(20_000, 1e-3, 1e-3, 5);
        let n = pecks.points.len();
        let mean = fresh
            .iter()
            .map(|q| {
                pecks
                    .points
                    .iter()
                    .position(|p| (p - q).norm() <= reach)
                    .map_or(n, |k| k + 1) as f64
            })
            .sum::<f64>()
            / fresh.len() as f64;
        let predicted = pecks.expected_count();
        assert!(
            (mean - predicted).abs() < 0.05 * predicted,
            "Monte Carlo {mean:.2}, predicted {predicted:.2}"
        );
        assert!((pecks.expected_cost(|_| 1.0) - (predicted - 1.0)).abs() < 1e-9);
    }

    #[test]
    fn the_expected_cost_is_the_mean_of_the_steps_taken() {
        // Each fresh draw pays for every step up to the peck that catches
        // it (all of them when none does); a cost that grows with the step
        // tells a step-by-step expectation from a mean step's.
        let reach = 4.5e-4;
        let pecks = Pecks::plan(&gaussian(20_000, 2e-3, 6e-4, 8), reach, 0.99, 1000);
        let cost = |step: f64| 0.1 + step * 1e3;
        let steps: Vec<f64> = pecks
            .points
            .windows(2)
            .map(|p| cost((p[1] - p[0]).norm()))
            .collect();
        let fresh = gaussian(20_000, 2e-3, 6e-4, 9);
        let mean = fresh
            .iter()
            .map(|q| {
                let taken = pecks
                    .points
                    .iter()
                    .position(|p| (p - q).norm() <= reach)
                    .unwrap_or(pecks.points.len() - 1);
                steps[..taken].iter().sum::<f64>()
            })
            .sum::<f64>()
            / fresh.len() as f64;
        let predicted = pecks.expected_cost(cost);
        assert!(
            (mean - predicted).abs() < 0.05 * predicted,
            "Monte Carlo {mean:.3}, predicted {predicted:.3}"
        );
    }

    #[test]
    fn a_belief_inside_one_cell_takes_one_peck_and_max_bounds_the_count() {
        let tight = Pecks::plan(&gaussian(1000, 1e-5, 1e-5, 6), 4.5e-4, 0.99, 100);
        assert_eq!(tight.points.len(), 1);
        assert!((tight.covered_mass() - 1.0).abs() < 1e-12);
        assert!((tight.expected_count() - 1.0).abs() < 1e-12);
        let capped = Pecks::plan(&gaussian(1000, 5e-3, 5e-3, 7), 4.5e-4, 0.99, 5);
        assert_eq!(capped.points.len(), 5);
        assert!(capped.expected_count() > 4.0);
        assert!(Pecks::plan(&[], 4.5e-4, 0.99, 5).points.len() == 1);
    }
}
