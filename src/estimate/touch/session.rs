//! A touch session: the readings so far, the plan of the next touch, and
//! re-touches of a contact far off the plan.

use super::*;
use crate::belief::CorrelatedPose;
use nalgebra::Matrix6;

/// The sequence of touches of one localization: plans each touch from
/// what the earlier ones showed (the readings so far solved together with
/// the prior), and when a contact lands more than 4σ from where the
/// planning belief expected it, touches the same line again, so that a
/// wrong contact is outvoted by two that agree; a miss earns one more
/// touch elsewhere. At most two such extra touches per session.
#[derive(Debug, Clone)]
pub struct TouchSession {
    setting: TouchSetting,
    prior: CorrelatedPose,
    belief: CorrelatedPose,
    judge: Matrix6<f64>,
    wanted: usize,
    extra: usize,
    gate: f64,
    repeat: Option<TouchPlan>,
    plans: Vec<TouchPlan>,
    readings: Vec<TouchReading>,
    innovations: Vec<Option<f64>>,
}

impl TouchSession {
    /// A session of `touches` touches from `prior`.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix6, Vector3};
    /// use sigmatask::belief::CorrelatedPose;
    /// use sigmatask::estimate::touch::{ProximityModel, TouchSession, TouchSetting, TouchShape};
    /// let model = ProximityModel { shape: TouchShape::Box(Vector3::new(0.03, 0.02, 0.015)), tip_radius: 0.002,
    ///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
    /// let setting = TouchSetting { model: model.clone(), keepouts: vec![], table_z: 0.0, reach: 0.05, clearance: 0.003, stand_out: 0.0 };
    /// let prior = CorrelatedPose::new(Isometry3::translation(0.5, 0.0, 0.015), Matrix6::identity() * 1e-6).unwrap();
    /// let mut session = TouchSession::new(prior, setting, 6);
    /// assert!(session.next_plan().is_some());
    /// ```
    pub fn new(prior: CorrelatedPose, setting: TouchSetting, touches: usize) -> TouchSession {
        TouchSession {
            setting,
            judge: *prior.cov(),
            belief: prior.clone(),
            prior,
            wanted: touches,
            extra: 2,
            gate: 4.0,
            repeat: None,
            plans: Vec::new(),
            readings: Vec::new(),
            innovations: Vec::new(),
        }
    }

    /// The next touch, or `None` when the session is done (or no safe
    /// touch is left).
    pub fn next_plan(&mut self) -> Option<TouchPlan> {
        if let Some(plan) = self.repeat.take() {
            return Some(plan);
        }
        if self.plans.len() >= self.wanted {
            return None;
        }
        plan_judged(&self.belief, &self.judge, &self.setting, &self.plans)
    }

    /// Records what a planned touch read (a contact at the start of its
    /// travel as [`TouchReading::AtStart`]: [`TouchReading::judged`]).
    pub fn record(&mut self, plan: TouchPlan, reading: TouchReading) {
        let reading = reading.judged(&plan.start, self.setting.model.tip_radius);
        let innovation = innovation(&self.belief, &self.setting.model, &plan, &reading);
        let repeated = self.plans.last() == Some(&plan);
        let gated = innovation.is_some_and(|i| i.abs() > self.gate);
        // A miss the belief did not expect is checked the same way, and so
        // is a touch that was against the part before it moved.
        let missed = matches!(
            reading,
            TouchReading::Miss { .. } | TouchReading::AtStart { .. }
        );
        if (gated || missed) && self.extra > 0 && !repeated {
            self.extra -= 1;
            self.wanted += 1;
            if gated {
                self.repeat = Some(plan);
            }
        }
        if innovation.is_some() && !gated {
            self.judge = judged_update(&self.judge, self.belief.mean(), &self.setting.model, &plan);
        }
        self.plans.push(plan);
        self.readings.push(reading);
        self.innovations.push(innovation);
        // The planning belief: the readings so far solved together with
        // the prior (Gauss–Newton, robust), not a chain of linear updates,
        // which a 5° prior and a 10 µm reading make overconfident.
        let white = Whitening::new(&self.prior);
        // Each contact on the face it was planned for (a planning belief
        // with few readings must not explain one by turning the part until
        // another face is nearer); contacts the gate turned away do not
        // count. (Weighing them robustly instead, as the final estimate
        // does, was tried: with one reading per direction nothing outvotes
        // anything, and over 200 sim seeds it lost the top face's touch in
        // one run of six.)
        let faces: Vec<usize> = self.plans.iter().map(|p| p.face).collect();
        let weights: Vec<f64> = self
            .innovations
            .iter()
            .map(|i| {
                if i.is_some_and(|i| i.abs() > self.gate) {
                    0.0
                } else {
                    1.0
                }
            })
            .collect();
        let (mean, hessian) = polish(
            &white,
            &self.setting.model,
            &self.readings,
            *self.belief.mean(),
            (Some(&weights), Some(&faces)),
            1.0,
        );
        if let Some(cov) = hessian.try_inverse() {
            if let Ok(belief) =
                CorrelatedPose::new(mean, crate::belief::covariance::symmetrized(&cov))
            {
                self.belief = belief;
            }
        }
    }

    /// What the session plans with: the model, keep-outs and limits.
    pub fn setting(&self) -> &TouchSetting {
        &self.setting
    }

    /// The planning belief: the readings so far with the prior.
    pub fn belief(&self) -> &CorrelatedPose {
        &self.belief
    }

    /// The touches so far.
    pub fn plans(&self) -> &[TouchPlan] {
        &self.plans
    }

    /// What they read.
    pub fn readings(&self) -> &[TouchReading] {
        &self.readings
    }

    /// Each contact's distance from where it was expected (σ of the
    /// planning belief); `None` for a miss.
    pub fn innovations(&self) -> &[Option<f64>] {
        &self.innovations
    }
}
