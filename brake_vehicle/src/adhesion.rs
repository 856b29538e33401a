//! Wheel-rail adhesion: the tangential force the rail can put on a braked wheel.
//!
//! ```text
//! slip      s     = (v - omega r) / max(|v|, v_ref)             > 0 while braking
//! level     mu_max = (dry_base + dry_speed_term / (|v| + dry_speed_offset)) k_rail f_track(x)
//! creep     mu_a  = mu_max g(|s| / s_peak) sgn(s)
//!           g(u)  = 2u - u^2                                     u <= 1 (creep, peak at 1)
//!                 = r + (1 - r) / (1 + ((u - 1) / u_d)^2)        u > 1  (slide, falls to r)
//! ```
//! g is C1 at the peak. Past it the force falls with slip, which is what makes a wheel that
//! is braked harder than the adhesion allows run away into a slide.

use crate::params::{AdhesionParams, RailCondition};
use brake_plant_sim::rng::SplitMix64;

/// The adhesion law with its seeded variation along the track.
#[derive(Debug, Clone)]
pub struct Adhesion {
    p: AdhesionParams,
    rail: f64,
    /// Variation factors at 0, L, 2L, ... [1]; grown on demand as the vehicle travels.
    track: Vec<f64>,
    rng: SplitMix64,
}

impl Adhesion {
    pub fn new(p: AdhesionParams, rail: RailCondition) -> Self {
        let rail = p.condition_factor(rail);
        let rng = SplitMix64::new(p.seed);
        let mut a = Self {
            p,
            rail,
            track: Vec::new(),
            rng,
        };
        a.extend_to(0.0);
        a
    }

    /// Makes sure the variation is sampled up to `distance` [m] (plus one cell).
    pub fn extend_to(&mut self, distance: f64) {
        let need = (distance.abs() / self.p.variation_length).ceil() as usize + 2;
        // A bounded track: 1e6 cells is 20 000 km at the default cell length.
        let need = need.min(1_000_000);
        while self.track.len() < need {
            let n = self.rng.next_standard_normal().clamp(-3.0, 3.0);
            self.track.push((1.0 + self.p.variation * n).max(0.1));
        }
    }

    /// Track variation factor at `distance` [m] [1].
    pub fn track_factor(&self, distance: f64) -> f64 {
        let u = distance.abs() / self.p.variation_length;
        let i = (u.floor() as usize).min(self.track.len().saturating_sub(2));
        let f = (u - i as f64).clamp(0.0, 1.0);
        self.track[i] * (1.0 - f) + self.track[i + 1] * f
    }

    /// Adhesion level mu_max at speed `v` [m/s] and `distance` [m] [1].
    #[inline]
    pub fn level(&self, v: f64, distance: f64) -> f64 {
        let p = &self.p;
        (p.dry_base + p.dry_speed_term / (v.abs() + p.dry_speed_offset))
            * self.rail
            * self.track_factor(distance)
    }

    /// Slip of a wheel turning at `omega` [rad/s] of radius `r` [m] at vehicle speed `v`.
    #[inline]
    pub fn slip(&self, v: f64, omega: f64, r: f64) -> f64 {
        (v - omega * r) / v.abs().max(self.p.slip_reference_speed)
    }

    /// Share of the level the creep curve gives at slip `s` [1], signed like `s`.
    #[inline]
    pub fn creep_curve(&self, s: f64) -> f64 {
        let p = &self.p;
        let u = s.abs() / p.peak_slip;
        let g = if u <= 1.0 {
            u * (2.0 - u)
        } else {
            let d = (u - 1.0) * p.peak_slip / p.slide_decay_slip;
            p.sliding_ratio + (1.0 - p.sliding_ratio) / (1.0 + d * d)
        };
        g.copysign(s)
    }

    /// Adhesion coefficient mu_a [1]: tangential force over wheel load.
    #[inline]
    pub fn coefficient(&self, v: f64, omega: f64, r: f64, distance: f64) -> f64 {
        self.level(v, distance) * self.creep_curve(self.slip(v, omega, r))
    }

    pub fn params(&self) -> &AdhesionParams {
        &self.p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn creep_curve_peaks_at_the_peak_slip_and_falls_to_the_sliding_level() {
        let a = Adhesion::new(AdhesionParams::default(), RailCondition::Dry);
        let s_p = a.params().peak_slip;
        let peak = a.creep_curve(s_p);
        assert!((peak - 1.0).abs() < 1e-12);
        for k in 1..200 {
            let s = k as f64 * 0.005;
            assert!(
                a.creep_curve(s) <= peak + 1e-12,
                "above the peak at slip {s}"
            );
        }
        assert!((a.creep_curve(1.0) - 0.6).abs() < 0.05);
        assert!((a.creep_curve(-s_p) + 1.0).abs() < 1e-12, "odd in slip");
    }

    #[test]
    fn rail_condition_and_speed_order_the_levels() {
        let p = AdhesionParams::default();
        let dry = Adhesion::new(p.clone(), RailCondition::Dry);
        let wet = Adhesion::new(p.clone(), RailCondition::Wet);
        let leaves = Adhesion::new(p, RailCondition::Leaves);
        for v in [0.0, 10.0, 30.0] {
            assert!(dry.level(v, 0.0) > wet.level(v, 0.0));
            assert!(wet.level(v, 0.0) > leaves.level(v, 0.0));
        }
        assert!(dry.level(0.0, 0.0) > dry.level(30.0, 0.0));
    }

    #[test]
    fn the_track_variation_is_seeded_and_continuous() {
        let p = AdhesionParams {
            variation: 0.2,
            ..AdhesionParams::default()
        };
        let mut a = Adhesion::new(p.clone(), RailCondition::Wet);
        let mut b = Adhesion::new(p, RailCondition::Wet);
        a.extend_to(1000.0);
        b.extend_to(1000.0);
        let mut last = a.track_factor(0.0);
        let mut spread = (f64::MAX, f64::MIN);
        for k in 0..10_000 {
            let x = k as f64 * 0.1;
            let f = a.track_factor(x);
            assert_eq!(f.to_bits(), b.track_factor(x).to_bits());
            // Linear between 20 m samples: 0.1 m moves it by at most 6 sigma / 200.
            assert!(
                (f - last).abs() <= 6.0 * 0.2 / 200.0 + 1e-12,
                "jump at {x} m"
            );
            last = f;
            spread = (spread.0.min(f), spread.1.max(f));
        }
        assert!(spread.1 - spread.0 > 0.2, "no variation: {spread:?}");
    }
}
