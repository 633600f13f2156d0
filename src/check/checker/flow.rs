//! The belief typestate: what the checker knows of each part's belief
//! between steps, and which part the gripper holds. Steps change it only
//! through its transitions, so the rules (a held part cannot be located,
//! one part at a time in the gripper, a release frees it) live here.

use crate::check::task::PartId;
use crate::syntax::Span;

/// What the checker knows of a part's belief between steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Belief {
    /// Never located.
    None,
    /// A belief in the robot base.
    InBase,
    /// Held by the gripper; the belief is in the gripper frame.
    Held,
}

/// Every part's [`Belief`] and the gripper's part.
#[derive(Debug, Clone, Default)]
pub(super) struct Flow {
    beliefs: Vec<Belief>,
    /// The held part and the span of the step that took it.
    holding: Option<(PartId, Span)>,
}

impl Flow {
    /// Nothing known of `parts` parts, nothing held.
    pub(super) fn new(parts: usize) -> Flow {
        Flow {
            beliefs: vec![Belief::None; parts],
            holding: None,
        }
    }

    /// What is known of part `id`.
    pub(super) fn of(&self, id: PartId) -> Belief {
        self.beliefs.get(id).copied().unwrap_or(Belief::None)
    }

    /// Every part's belief now, for the expectations.
    pub(super) fn snapshot(&self) -> Vec<Belief> {
        self.beliefs.clone()
    }

    /// The held part, with the step that took it.
    pub(super) fn holding(&self) -> Option<(PartId, Span)> {
        self.holding
    }

    /// A measurement in the base (`locate`, `touch localize`): the part's
    /// belief is in the base, unless it is held (the step is then an error
    /// the caller reports, and the belief stays in the hand).
    pub(super) fn measured_in_base(&mut self, id: PartId) {
        if self.of(id) != Belief::Held {
            self.set(id, Belief::InBase);
        }
    }

    /// `grasp`: the part is in the hand; the gripper keeps the first part
    /// it took when another is grasped (an error the caller reports).
    pub(super) fn grasped(&mut self, id: PartId, span: Span) {
        self.set(id, Belief::Held);
        if self.holding.is_none() {
            self.holding = Some((id, span));
        }
    }

    /// `release` of the held part: back in the base, the gripper free.
    /// False (and nothing changes) when `id` is not the held part.
    pub(super) fn released(&mut self, id: PartId) -> bool {
        match self.holding {
            Some((held, _)) if held == id => {
                self.holding = None;
                self.set(id, Belief::InBase);
                true
            }
            _ => false,
        }
    }

    fn set(&mut self, id: PartId, belief: Belief) {
        if let Some(slot) = self.beliefs.get_mut(id) {
            *slot = belief;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Belief, Flow};
    use crate::syntax::Span;

    #[test]
    fn the_transitions_follow_the_gripper() {
        let mut flow = Flow::new(2);
        assert_eq!(flow.of(0), Belief::None);
        flow.measured_in_base(0);
        assert_eq!(flow.of(0), Belief::InBase);
        flow.grasped(0, Span::new(3, 8));
        assert_eq!(flow.holding(), Some((0, Span::new(3, 8))));
        // A held part located again stays held.
        flow.measured_in_base(0);
        assert_eq!(flow.of(0), Belief::Held);
        // A second grasp does not take the gripper from the first part.
        flow.grasped(1, Span::new(9, 12));
        assert_eq!(flow.holding().map(|(id, _)| id), Some(0));
        // Only the held part is released.
        assert!(!flow.released(1));
        assert!(flow.released(0));
        assert_eq!((flow.of(0), flow.holding()), (Belief::InBase, None));
    }
}
