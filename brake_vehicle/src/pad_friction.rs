//! Pad friction coefficient over speed and disc temperature (docs/model.md, "Vehicle").
//!
//! Railway pads rub with a coefficient that rises towards standstill and fades once the
//! disc runs hot. The hydromechanical controller exists for exactly this: its F_S feedback
//! holds the torque while mu wanders, where a pressure-controlled brake follows mu.

use crate::params::PadFrictionParams;

/// mu [1] of pads whose high-speed, cold coefficient is `mu_ref`, at vehicle speed `v`
/// [m/s] and disc temperature `temperature` [K].
#[inline]
pub fn coefficient(p: &PadFrictionParams, mu_ref: f64, v: f64, temperature: f64) -> f64 {
    let speed = 1.0 + p.low_speed_rise * (-v.abs() / p.rise_speed).exp();
    let fade =
        (1.0 - p.fade_rate * (temperature - p.fade_temperature).max(0.0)).max(p.min_fade_factor);
    mu_ref * speed * fade
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mu_rises_towards_standstill_and_fades_when_hot() {
        let p = PadFrictionParams::default();
        let cold = 293.15;
        let fast = coefficient(&p, 0.38, 40.0, cold);
        let slow = coefficient(&p, 0.38, 0.0, cold);
        assert!((slow / 0.38 - 1.15).abs() < 1e-12);
        assert!(fast < slow && fast > 0.38);
        let hot = coefficient(&p, 0.38, 40.0, p.fade_temperature + 100.0);
        assert!((hot / fast - 0.9).abs() < 1e-12);
        let very_hot = coefficient(&p, 0.38, 40.0, 5000.0);
        assert!((very_hot / fast - p.min_fade_factor).abs() < 1e-12);
    }
}
