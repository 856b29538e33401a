//! Admission check of a controller parameter set: a set is accepted only if the loop it
//! makes stays stable and inside its physical limits. Run by the node for `-p`,
//! `--params-file` and every `ros2 param set` (docs/model.md, "Admission of parameters").
//!
//! 1. **RK4 stability of the spool**: the spool ODE m_v y'' + d y' + c y = 0 is integrated
//!    with the controller's RK4 step h; both eigenvalues lambda need |R(h lambda)| <= 1
//!    ([`rk4_amplification`]). Otherwise the spool state grows without bound within a few
//!    steps, whatever the feedback. (The end stops are rigid, applied after each step, so
//!    they add no stiffness to integrate.)
//! 2. **Output range**: the rigid stops keep the spool within +-`spool.stroke`, which
//!    validation keeps within what the plant accepts as a `valve_command`
//!    ([`MAX_VALVE_COMMAND`]).
//! 3. **Pilot limit**: the largest demand cannot exceed the largest F_S the nominal plant
//!    can produce at all (mu = 1, full supply pressure on the piston): a higher limit only
//!    passes demands no brake can meet.
//! 4. **Closed loop** (hydromechanical mode; the open-loop baseline does not feed F_S
//!    back): with the nominal plant at demands of 10, 50 and 90 % of the largest
//!    controllable demand at nominal mu, the full linearisation must be stable and its
//!    delay margin at least `min_delay_margin`.
//!
//! Pure: no I/O, no clock.

use crate::closed_loop::{BrakeLoop, LoopInputs};
use crate::envelope::demand_limit;
use crate::linear::{margins, operating_point, FullLinearisation};
use crate::valve::{ControlLaw, ControlMode, ControllerParams, OpenLoopCalibration};
use brake_plant_sim::integrator::rk4_amplification;
use brake_plant_sim::params::{ParamError, PlantParams, MAX_VALVE_COMMAND};
use nalgebra::Complex;

/// What a parameter set is admitted against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdmissionSettings {
    /// RK4 step the spool is integrated with, `integration.step / integration.substeps` [s].
    pub rk4_step: f64,
    /// Friction coefficient of the nominal plant the loop is checked with [1].
    pub nominal_friction_coefficient: f64,
    /// Smallest delay margin the loop must keep at every checked demand [s].
    pub min_delay_margin: f64,
}

/// Demands the closed loop is checked at, as shares of its largest controllable demand at
/// nominal mu: low, middle and near the supply limit, where the poles move most (fig. 10).
pub const CHECK_DEMAND_SHARES: [f64; 3] = [0.1, 0.5, 0.9];

/// The loop at one checked demand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointCheck {
    /// Demand F_S,set [N].
    pub demand: f64,
    /// Delay margin of the full linearisation [s] (infinite without a gain crossover).
    pub delay_margin: f64,
    /// Phase margin [deg].
    pub phase_margin_deg: f64,
    /// Gain crossover [Hz].
    pub crossover_hz: f64,
    /// Smallest damping ratio -Re(s)/|s| of the closed-loop poles [1].
    pub min_damping_ratio: f64,
}

/// The figures of an admitted set.
#[derive(Debug, Clone, PartialEq)]
pub struct Admission {
    /// Largest |R(h lambda)| over the spool's eigenvalues (<= 1) [1].
    pub rk4_amplification: f64,
    /// How many times longer the RK4 step could be before the stiffer spool mode leaves
    /// RK4's stability region [1].
    pub rk4_step_headroom: f64,
    /// Static spool positions at zero and at the largest set force, no feedback [m].
    pub command_range: (f64, f64),
    /// Largest F_S the nominal plant can produce (mu = 1, full supply) [N].
    pub physical_force_limit: f64,
    /// Closed-loop checks (empty in open-loop mode).
    pub points: Vec<PointCheck>,
}

/// Eigenvalues of m y'' + d y' + k y = 0 [1/s], without overflow for extreme values
/// (m = 1e-300 kg): the large root is -(q + s), the small one c / (q + s).
pub fn spring_mass_eigenvalues(m: f64, d: f64, k: f64) -> [Complex<f64>; 2] {
    let q = 0.5 * d / m;
    let c = k / m;
    let qq = q * q;
    if qq >= c {
        // Real roots; sqrt(q^2 - c) written as q sqrt(1 - c/q^2) so q^2 may overflow.
        let s = q * (1.0 - c / qq).max(0.0).sqrt();
        let big = q + s;
        let small = if big > 0.0 { c / big } else { 0.0 };
        [Complex::new(-big, 0.0), Complex::new(-small, 0.0)]
    } else {
        let w = (c - qq).sqrt();
        [Complex::new(-q, w), Complex::new(-q, -w)]
    }
}

/// Largest factor t such that |R(t z)| <= 1 (bisection from t = 0 along the ray of z).
fn rk4_headroom(z: Complex<f64>) -> f64 {
    if rk4_amplification(z) > 1.0 || !z.norm().is_finite() || z.norm() == 0.0 {
        return if z.norm() == 0.0 { f64::INFINITY } else { 0.0 };
    }
    let (mut lo, mut hi) = (1.0, 2.0);
    while rk4_amplification(z * hi) <= 1.0 && hi < 1e12 {
        lo = hi;
        hi *= 2.0;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if rk4_amplification(z * mid) <= 1.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// `x <= max`, false if either is NaN (every check here refuses what it cannot compare).
fn at_most(x: f64, max: f64) -> bool {
    x <= max
}

/// A parameter value as written in a message: plain within 1e-3..1e7, else exponent form.
fn num(v: f64) -> String {
    if v == 0.0 || (1e-3..1e7).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:.4e}")
    }
}

fn fmt_c(z: Complex<f64>) -> String {
    if z.im == 0.0 {
        format!("{:.4e}", z.re)
    } else {
        format!("{:.4e}{:+.4e}i", z.re, z.im)
    }
}

/// Checks `params` against `s`; the error names the parameters and the reason with numbers.
pub fn admit(params: &ControllerParams, s: &AdmissionSettings) -> Result<Admission, ParamError> {
    params.validate()?;
    let sp = &params.spool;
    let h = s.rk4_step;
    // 1. RK4 stability of the spool's own ODE.
    let cases = [(
        "spring alone",
        "spool.moving_mass, spool.spring_stiffness, spool.damping",
        sp.spring_stiffness,
        sp.damping,
    )];
    let mut worst_r: f64 = 0.0;
    let mut headroom = f64::INFINITY;
    for (what, fields, k, d) in cases {
        for lambda in spring_mass_eigenvalues(sp.moving_mass, d, k) {
            let z = lambda * h;
            let r = rk4_amplification(z);
            // `at_most` is false for NaN: an eigenvalue that overflowed is refused too.
            if !at_most(r, 1.0) {
                return Err(ParamError::Inconsistent {
                    field: fields.into(),
                    message: format!(
                        "spool.moving_mass = {} kg, stiffness {} N/m, damping {} N s/m ({what}): \
                         spool eigenvalue {} 1/s times the RK4 step integration.step / \
                         integration.substeps = {h:e} s is {}, outside RK4's stability region \
                         (|R(h lambda)| = {} > 1; the region ends at -2.785 on the real axis \
                         and at +-2.828i on the imaginary axis); raise integration.substeps or \
                         bring the spool values back",
                        num(sp.moving_mass),
                        num(k),
                        num(d),
                        fmt_c(lambda),
                        fmt_c(z),
                        if r.is_finite() {
                            format!("{r:.3e}")
                        } else {
                            "overflow".into()
                        },
                    ),
                });
            }
            worst_r = worst_r.max(r);
            headroom = headroom.min(rk4_headroom(z));
        }
    }
    // 2. Output range of the spool command.
    let law = ControlLaw::new(params.clone())?;
    let max_set = sp.max_set_pressure * sp.set_area();
    let y_max = law.static_position(max_set, 0.0);
    let y_min = law.static_position(0.0, 0.0);
    // The rigid stops keep every command within +-spool.stroke, which validation keeps
    // within the MAX_VALVE_COMMAND the plant accepts: nothing to refuse here any more.
    debug_assert!(y_max.abs() <= MAX_VALVE_COMMAND && y_min.abs() <= MAX_VALVE_COMMAND);
    // 3. The pilot cannot ask for more than any brake of the nominal plant can give.
    let nominal = PlantParams::default();
    let hyd = &nominal.hydraulics;
    let physical_force_limit = OpenLoopCalibration::from_plant(&nominal, 1.0)
        .demand_for(hyd.supply_pressure - hyd.tank_pressure);
    let max_demand = params.max_demand();
    if !at_most(max_demand, physical_force_limit) {
        return Err(ParamError::Inconsistent {
            field: "spool.max_set_pressure".into(),
            message: format!(
                "spool.max_set_pressure = {} Pa lets the pilot set demands up to {max_demand:.1} N, \
                 above the {physical_force_limit:.1} N the nominal plant can produce at all \
                 (friction coefficient 1, full supply pressure {} Pa on the piston)",
                num(sp.max_set_pressure),
                num(hyd.supply_pressure)
            ),
        });
    }
    let mut admission = Admission {
        rk4_amplification: worst_r,
        rk4_step_headroom: headroom,
        command_range: (y_min, y_max),
        physical_force_limit,
        points: Vec::new(),
    };
    if params.mode == ControlMode::OpenLoop {
        return Ok(admission);
    }
    // 4. The closed loop with the nominal plant.
    let loop_fields = "spool.moving_mass, spool.spring_stiffness, spool.damping";
    let mu = s.nominal_friction_coefficient;
    let mut lp = BrakeLoop::new(nominal, params.clone()).map_err(|e| ParamError::Inconsistent {
        field: loop_fields.into(),
        message: format!("cannot build the loop with the nominal plant: {e}"),
    })?;
    let limit = demand_limit(&mut lp, mu, 0.0, 0.0)
        .map_err(|e| ParamError::Inconsistent {
            field: loop_fields.into(),
            message: format!("no demand limit with the nominal plant: {e}"),
        })?
        .max_demand();
    if !at_most(1.0, limit) {
        return Err(ParamError::Inconsistent {
            field: loop_fields.into(),
            message: format!(
                "with the nominal plant at mu = {mu} the loop holds no demand (largest \
                 controllable demand {limit:.3} N): spool.spring_stiffness = {} N/m leaves too \
                 little loop gain",
                num(sp.spring_stiffness)
            ),
        });
    }
    for share in CHECK_DEMAND_SHARES {
        let demand = share * limit;
        let at = |what: &str| {
            format!(
                "with the nominal plant at mu = {mu}, demand {demand:.1} N ({:.0} % of the \
                 {limit:.1} N the loop controls): {what}",
                share * 100.0
            )
        };
        let op = operating_point(&mut lp, &LoopInputs::constant(demand, mu)).map_err(|e| {
            ParamError::Inconsistent {
                field: loop_fields.into(),
                message: at(&format!("no operating point: {e}")),
            }
        })?;
        let full = FullLinearisation::at(&lp, &op);
        let poles = full.poles();
        let zeta = poles
            .iter()
            .map(|p| -p.re / p.norm())
            .fold(f64::INFINITY, f64::min);
        if let Some(p) = poles.iter().find(|p| !at_most(p.re, -f64::MIN_POSITIVE)) {
            // The spool's viscous friction is the loop's phase lead: in the reduced model
            // a2 a1 - a3 a0 = d (m_v K_P^2 + d K_P C_H + c_f C_H^2) - m_v C_H K_Q k_b, so a
            // spool with too little damping d is an oscillator the F_S feedback excites.
            return Err(ParamError::Inconsistent {
                field: loop_fields.into(),
                message: at(&format!(
                    "the closed loop is unstable: pole {} 1/s (damping ratio {zeta:.3}); the \
                     spool's viscous friction spool.damping = {} N s/m is the loop's phase lead \
                     and must outweigh m_v C_H K_Q k_b (spool.moving_mass = {} kg)",
                    fmt_c(*p),
                    num(sp.damping),
                    num(sp.moving_mass)
                )),
            });
        }
        let m = margins(|f| full.loop_gain(f), 0.01, 20_000.0);
        if !at_most(s.min_delay_margin, m.delay_margin) {
            return Err(ParamError::Inconsistent {
                field: loop_fields.into(),
                message: at(&format!(
                    "delay margin {:.3} ms (phase margin {:.1} deg at {:.1} Hz, damping ratio \
                     {zeta:.3}) is below the {:.3} ms the exchange of F_S over the network needs",
                    m.delay_margin * 1e3,
                    m.phase_margin_deg,
                    m.crossover_hz,
                    s.min_delay_margin * 1e3
                )),
            });
        }
        admission.points.push(PointCheck {
            demand,
            delay_margin: m.delay_margin,
            phase_margin_deg: m.phase_margin_deg,
            crossover_hz: m.crossover_hz,
            min_damping_ratio: zeta,
        });
    }
    Ok(admission)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> AdmissionSettings {
        AdmissionSettings {
            rk4_step: 50e-6,
            nominal_friction_coefficient: 0.38,
            min_delay_margin: 75e-6,
        }
    }

    fn with(f: impl FnOnce(&mut ControllerParams)) -> Result<Admission, ParamError> {
        let mut p = ControllerParams::default();
        f(&mut p);
        admit(&p, &settings())
    }

    fn refused(f: impl FnOnce(&mut ControllerParams), field: &str, reason: &str) {
        let e = with(f).expect_err("must be refused").to_string();
        assert!(e.contains(field), "{e}");
        assert!(e.contains(reason), "{e}");
    }

    #[test]
    fn eigenvalues_survive_extreme_values() {
        // A stiff spring-mass (the default spool on a 2e7 N/m contact): complex, -4932 +- 5580i.
        let [a, b] = spring_mass_eigenvalues(0.37, 3650.0, 520e3 + 2e7);
        assert!((a.re + 3650.0 / 0.74).abs() < 1e-6 && a.im > 5500.0 && b.im == -a.im);
        let [a, b] = spring_mass_eigenvalues(1e-300, 1650.0, 520e3);
        assert!((a.re + 1.65e303).abs() < 1e290, "{a}");
        assert!((b.re + 520e3 / 1650.0).abs() < 1e-9, "{b}");
        let [a, _] = spring_mass_eigenvalues(0.37, 0.0, 520e3);
        assert!(a.re == 0.0 && (a.im - (520e3f64 / 0.37).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn defaults_are_admitted_with_margins() {
        let a = with(|_| {}).unwrap();
        assert!(
            a.rk4_amplification < 1.0 && a.rk4_step_headroom > 5.0,
            "{a:?}"
        );
        assert_eq!(a.points.len(), 3);
        for p in &a.points {
            assert!(p.delay_margin > 1e-3 && p.min_damping_ratio > 0.3, "{p:?}");
        }
        // The open-loop baseline needs no loop check.
        let a = with(|p| p.mode = ControlMode::OpenLoop).unwrap();
        assert!(a.points.is_empty());
    }

    #[test]
    fn values_slightly_off_the_defaults_are_admitted() {
        with(|p| p.spool.moving_mass = 0.5).unwrap();
        with(|p| p.spool.damping = 1000.0).unwrap();
        with(|p| p.spool.max_set_pressure = 100e5).unwrap();
        // Ten times the damping (tests/interop/rclpy_closed_loop.py sets it live): a slow
        // spool, RK4 still stable at 50 us.
        with(|p| p.spool.damping = 16_500.0).unwrap();
    }

    #[test]
    fn the_reported_bad_values_are_refused_naming_them() {
        refused(
            |p| p.spool.moving_mass = 1e-3,
            "spool.moving_mass",
            "outside RK4's stability region",
        );
        refused(
            |p| p.spool.moving_mass = 1e-300,
            "spool.moving_mass",
            "outside RK4's stability region",
        );
        refused(
            |p| p.spool.spring_stiffness = 1e12,
            "spool.spring_stiffness",
            "outside RK4's stability region",
        );
        refused(
            |p| p.spool.max_set_pressure = 1e30,
            "spool.max_set_pressure",
            "the nominal plant can produce at all",
        );
        refused(
            |p| p.spool.damping = 0.0,
            "spool.damping",
            "the closed loop is unstable",
        );
        // Open loop: the range checks still apply.
        refused(
            |p| {
                p.mode = ControlMode::OpenLoop;
                p.spool.max_set_pressure = 1e30;
            },
            "spool.max_set_pressure",
            "the nominal plant can produce at all",
        );
        // A pilot limit no brake can meet (within the command range).
        refused(
            |p| p.spool.max_set_pressure = 1e9,
            "spool.max_set_pressure",
            "the nominal plant can produce at all",
        );
    }

    #[test]
    fn a_too_long_step_or_too_small_margin_is_refused() {
        let mut s = settings();
        s.rk4_step = 1e-3;
        let e = admit(&ControllerParams::default(), &s)
            .unwrap_err()
            .to_string();
        assert!(e.contains("integration.substeps"), "{e}");
        let mut s = settings();
        s.min_delay_margin = 20e-3;
        let e = admit(&ControllerParams::default(), &s)
            .unwrap_err()
            .to_string();
        assert!(e.contains("delay margin"), "{e}");
    }
}
