//! Learning-rate and radius schedules: the decay rule under Table 1 and eq. (decay).
//!
//! The paper prints `X <- X_d (X_f - X) + X`. With `X_d = 0.99` that jumps to the final value in
//! one step, and `beta_d = 1.0` would make beta jump straight to `beta_f`, contradicting "beta is
//! a constant". The reading that fits Table 1 is a relaxation towards the final value,
//! `X <- X_f + X_d (X - X_f)`: `X_d = 1` keeps X constant, `X_d < 1` decays it geometrically.
//! Both readings are selectable; the relaxation is the default.

use serde::{Deserialize, Serialize};

use crate::error::{invalid_config, Result};

/// Which reading of eq. (decay) to apply.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DecayRule {
    /// `X <- X_f + X_d (X - X_f)`: geometric relaxation towards `X_f` (fits Table 1).
    #[default]
    Relaxation,
    /// `X <- X_d (X_f - X) + X`, literally as printed.
    AsPrinted,
}

/// How often the decay is applied.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DecayEvery {
    /// Once per training step (one frame, or one sequence in the SOM layer), as the paper says.
    #[default]
    Step,
    /// Once per epoch.
    Epoch,
}

/// Initial, decay and final value of one parameter (Table 1's `X_i, X_d, X_f`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    pub initial: f32,
    pub decay: f32,
    #[serde(rename = "final")]
    pub final_value: f32,
}

impl Schedule {
    pub const fn new(initial: f32, decay: f32, final_value: f32) -> Self {
        Schedule { initial, decay, final_value }
    }

    /// The value after one application of eq. (decay).
    pub fn next(&self, current: f32, rule: DecayRule) -> f32 {
        match rule {
            DecayRule::Relaxation => self.final_value + self.decay * (current - self.final_value),
            DecayRule::AsPrinted => self.decay * (self.final_value - current) + current,
        }
    }

    pub(crate) fn validate(&self, field: &str, max_initial: Option<f32>) -> Result<()> {
        let finite = self.initial.is_finite() && self.decay.is_finite() && self.final_value.is_finite();
        if !finite {
            return Err(invalid_config(field, "initial, decay and final must be finite"));
        }
        if self.initial <= 0.0 || self.final_value < 0.0 {
            return Err(invalid_config(field, "initial must be positive and final non-negative"));
        }
        if let Some(max) = max_initial {
            if self.initial > max || self.final_value > max {
                return Err(invalid_config(field, format!("initial and final must be at most {max}")));
            }
        }
        if !(0.0..=1.0).contains(&self.decay) {
            return Err(invalid_config(field, format!("decay {} must be within [0, 1]", self.decay)));
        }
        Ok(())
    }
}

/// The current value of a scheduled parameter during training.
#[derive(Clone, Copy, Debug)]
pub struct Decaying {
    schedule: Schedule,
    rule: DecayRule,
    value: f32,
}

impl Decaying {
    pub fn new(schedule: Schedule, rule: DecayRule) -> Self {
        Decaying { schedule, rule, value: schedule.initial }
    }

    pub fn value(&self) -> f32 {
        self.value
    }

    pub fn advance(&mut self) {
        self.value = self.schedule.next(self.value, self.rule);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relaxation_decays_geometrically_to_the_final_value() {
        let s = Schedule::new(0.1, 0.99, 0.01);
        // One step: 0.01 + 0.99 * 0.09 = 0.0991.
        assert!((s.next(0.1, DecayRule::Relaxation) - 0.0991).abs() < 1e-7);
        let mut d = Decaying::new(s, DecayRule::Relaxation);
        for _ in 0..2000 {
            d.advance();
        }
        assert!((d.value() - 0.01).abs() < 1e-6);
    }

    #[test]
    fn relaxation_with_unit_decay_is_constant() {
        // beta: 0.35, 1.0, 0.01 stays at 0.35 ("beta is a constant").
        let s = Schedule::new(0.35, 1.0, 0.01);
        assert_eq!(s.next(0.35, DecayRule::Relaxation), 0.35);
    }

    #[test]
    fn as_printed_jumps_almost_to_the_final_value() {
        // 0.99 * (0.01 - 0.1) + 0.1 = 0.0109.
        let s = Schedule::new(0.1, 0.99, 0.01);
        assert!((s.next(0.1, DecayRule::AsPrinted) - 0.0109).abs() < 1e-7);
        // With decay 1.0 the printed rule jumps straight to the final value.
        let beta = Schedule::new(0.35, 1.0, 0.01);
        assert!((beta.next(0.35, DecayRule::AsPrinted) - 0.01).abs() < 1e-7);
    }

    #[test]
    fn validation_rejects_out_of_range_values() {
        assert!(Schedule::new(0.1, 1.5, 0.01).validate("alpha", Some(1.0)).is_err());
        assert!(Schedule::new(2.0, 0.9, 0.01).validate("alpha", Some(1.0)).is_err());
        assert!(Schedule::new(f32::NAN, 0.9, 0.01).validate("alpha", None).is_err());
        assert!(Schedule::new(30.0, 0.999, 1.0).validate("rho", None).is_ok());
    }
}
