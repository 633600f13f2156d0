//! The safety layer a server puts in front of the cell it serves: it
//! refuses what the cell's limits forbid before the cell sees it, whatever
//! the client checked. A hook on [`intercept`](super::intercept), so it
//! guards any [`Cell`] the same way.
//!
//! It refuses rather than clamps: a motion at a speed or a force other than
//! the one the planner chose is a different motion, and its outcome would
//! be misread. What it refuses:
//! - every call but `prepare` until a `prepare` succeeded in this session
//!   (a session lost mid-motion leaves the cell stopped and unprepared);
//! - a speed that is not positive or exceeds `limits.max_speed_m_s`;
//! - a press force, or a force threshold of a stop condition, above
//!   `limits.max_force_n`; a grip force above the gripper's;
//! - a guarded move's travel that is not positive, a gripper opening beyond
//!   the gripper's.

use super::description::CellDescription;
use super::intercept::{Intercept, Reply};
use super::*;

/// The hook: the limits, and whether the cell was prepared.
#[derive(Debug, Clone)]
pub struct Safety {
    max_force: f64,
    max_speed: f64,
    max_grip_force: f64,
    max_opening: f64,
    prepared: bool,
}

impl Safety {
    /// The limits of `cell`; nothing is prepared yet.
    pub fn new(cell: &CellDescription) -> Safety {
        Safety {
            max_force: cell.limits.max_force_n,
            max_speed: cell.limits.max_speed_m_s,
            max_grip_force: cell.gripper.max_force_n,
            max_opening: cell.gripper.max_opening_m,
            prepared: false,
        }
    }

    /// Whether a `prepare` succeeded.
    pub fn prepared(&self) -> bool {
        self.prepared
    }

    fn speed(&self, commanded: f64) -> Result<(), CellError> {
        if commanded > 0.0 && commanded <= self.max_speed {
            Ok(())
        } else {
            Err(CellError::SpeedLimit {
                commanded,
                limit: self.max_speed,
            })
        }
    }

    fn force(&self, commanded: f64, limit: f64) -> Result<(), CellError> {
        if commanded.is_finite() && commanded <= limit {
            Ok(())
        } else {
            Err(CellError::ForceLimit {
                measured: commanded,
                limit,
            })
        }
    }

    fn stop(&self, stop: &StopCondition) -> Result<(), CellError> {
        match stop {
            StopCondition::ForceAbove { newtons } => self.force(*newtons, self.max_force),
            StopCondition::ForceBand { max, .. } => self.force(*max, self.max_force),
            StopCondition::DepthDrop { .. } | StopCondition::Timeout { .. } => Ok(()),
            StopCondition::Any(all) => all.iter().try_for_each(|s| self.stop(s)),
        }
    }
}

fn refused(message: &str) -> CellError {
    CellError::Device {
        message: format!("refused by the server's safety layer: {message}"),
    }
}

impl Intercept for Safety {
    fn before(&mut self, call: &Call<'_>) -> Result<(), CellError> {
        if !matches!(call, Call::Prepare { .. }) && !self.prepared {
            return Err(refused(
                "the cell is not prepared in this session (`prepare` first)",
            ));
        }
        match call {
            Call::MoveTo { speed, .. } => self.speed(*speed),
            Call::GuardedMove { motion } => {
                self.speed(motion.speed)?;
                if motion.travel.is_nan() || motion.travel <= 0.0 {
                    return Err(refused("a guarded move's travel must be positive"));
                }
                self.stop(&motion.stop)
            }
            Call::FollowCompliant { path, stop } => {
                self.speed(path.speed)?;
                self.force(path.press_force, self.max_force)?;
                self.stop(stop)
            }
            Call::CloseGripper { speed, force } => {
                if speed.is_nan() || *speed <= 0.0 {
                    return Err(refused("the gripper's speed must be positive"));
                }
                self.force(*force, self.max_grip_force)
            }
            Call::OpenGripper { width } if !(*width >= 0.0 && *width <= self.max_opening) => {
                Err(refused(&format!(
                    "an opening of {width} m (the gripper opens to {} m)",
                    self.max_opening
                )))
            }
            _ => Ok(()),
        }
    }

    fn after(&mut self, call: &Call<'_>, _now: f64, reply: Reply<'_>) {
        if matches!(call, Call::Prepare { .. }) {
            self.prepared = reply.is_ok();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cell::intercept::Intercepted;
    use crate::cell::scripted::ScriptedCell;

    fn guarded() -> Intercepted<ScriptedCell, Safety> {
        Intercepted::with_hook(
            ScriptedCell::new(),
            Safety::new(&CellDescription::builtin()),
        )
    }

    #[test]
    fn nothing_moves_before_prepare() {
        let mut cell = guarded();
        let cancel = CancelToken::new();
        let error = cell
            .move_to(&Isometry3::identity(), 0.1, &cancel)
            .unwrap_err();
        assert!(error.to_string().contains("not prepared"), "{error}");
        cell.prepare(&[]).unwrap();
        assert!(cell.hook().prepared());
    }

    #[test]
    fn speeds_and_forces_beyond_the_limits_are_refused_with_their_numbers() {
        let mut cell = guarded();
        cell.prepare(&[]).unwrap();
        let cancel = CancelToken::new();
        let limits = CellDescription::builtin().limits;
        assert_eq!(
            cell.move_to(&Isometry3::identity(), 1.0, &cancel),
            Err(CellError::SpeedLimit {
                commanded: 1.0,
                limit: limits.max_speed_m_s
            })
        );
        let path = CompliantPath {
            waypoints_in_base: vec![Point3::origin()],
            speed: 0.01,
            press_force: 100.0,
            press_axis: -Vector3::z_axis(),
        };
        let stop = StopCondition::Timeout { seconds: 1.0 };
        assert_eq!(
            cell.follow_compliant(&path, &stop, &cancel),
            Err(CellError::ForceLimit {
                measured: 100.0,
                limit: limits.max_force_n
            })
        );
        let motion = GuardedMove {
            direction: -Vector3::z_axis(),
            travel: 0.01,
            speed: 0.01,
            stop: StopCondition::Any(vec![StopCondition::ForceAbove { newtons: 1e3 }]),
        };
        assert!(matches!(
            cell.guarded_move(&motion, &cancel),
            Err(CellError::ForceLimit { .. })
        ));
    }
}
