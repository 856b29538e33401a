//! Wheel-slide protection of the unit's wheel: dump, hold, reapply on measured slip.
//!
//! What a vehicle's protection does with its dump valves, reduced to the pilot: above
//! `release_slip` the demand is vented (share 0), between the thresholds the share is held,
//! below `reapply_slip` it comes back at `reapply_rate` per second. Below `min_speed` the
//! protection stands aside, as real ones do when speed sensors can no longer tell slip.

use crate::params::WheelSlideProtectionParams;
use serde::{Deserialize, Serialize};

/// The protection's state: the share of the demand it lets through.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WheelSlideProtection {
    /// Share of the demand passed to the valve [1], 0..=1.
    pub share: f64,
    /// Times it vented the demand.
    pub releases: u32,
    venting: bool,
}

impl Default for WheelSlideProtection {
    fn default() -> Self {
        Self {
            share: 1.0,
            releases: 0,
            venting: false,
        }
    }
}

impl WheelSlideProtection {
    /// Updates the share from the slip [1] at vehicle speed `v` [m/s] over `dt` [s].
    pub fn update(&mut self, p: &WheelSlideProtectionParams, slip: f64, v: f64, dt: f64) -> f64 {
        if !p.enabled || v.abs() < p.min_speed {
            self.venting = false;
            self.share = 1.0;
            return self.share;
        }
        if slip > p.release_slip {
            if !self.venting {
                self.releases += 1;
            }
            self.venting = true;
            self.share = 0.0;
        } else if slip <= p.reapply_slip {
            self.venting = false;
            self.share = (self.share + p.reapply_rate * dt).min(1.0);
        }
        self.share
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dumps_above_release_holds_between_and_reapplies_below() {
        let p = WheelSlideProtectionParams::default();
        let mut w = WheelSlideProtection::default();
        assert_eq!(w.update(&p, 0.01, 20.0, 0.01), 1.0);
        assert_eq!(w.update(&p, 0.2, 20.0, 0.01), 0.0);
        assert_eq!(w.releases, 1);
        assert_eq!(
            w.update(&p, 0.05, 20.0, 0.01),
            0.0,
            "held between thresholds"
        );
        let s = w.update(&p, 0.01, 20.0, 0.1);
        assert!((s - 0.2).abs() < 1e-12, "reapplied at 2/s: {s}");
        assert_eq!(
            w.update(&p, 0.5, 0.5, 0.01),
            1.0,
            "stands aside below min_speed"
        );
    }
}
