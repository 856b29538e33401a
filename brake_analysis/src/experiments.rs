//! The paper's experiments (figs. 4, 5b, 9a, 9b, 10, the linear analysis and the delay
//! margin; README, "What the outputs mean") run on the nonlinear model. Each function
//! is pure: parameters in, results and time series out. `paper` runs them in parallel.

use crate::metrics::{linear_fit, mean_and_cv, step_metrics, Demodulator, StepMetrics};
use brake_controller::closed_loop::{run_scenario, LoopInputs, SimError};
use brake_controller::linear::{analyse, operating_point, FullLinearisation, ReducedModel};
use brake_controller::valve::ControlMode;
use brake_controller::{BrakeLoop, ControllerParams, Trace};
use brake_plant_sim::disturbance::Profile;
use brake_plant_sim::params::{DiscMode, PlantParams};
use brake_plant_sim::scenario::{Drive, Scenario};
use brake_vehicle::VehicleParams;
use serde::{Deserialize, Serialize};

/// Parameters every experiment starts from.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Setup {
    pub plant: PlantParams,
    pub controller: ControllerParams,
    /// Nominal friction coefficient [1].
    pub mu0: f64,
    /// The vehicle around the unit, for the stops ([`crate::stopping`]).
    pub vehicle: VehicleParams,
}

impl Default for Setup {
    fn default() -> Self {
        Self {
            plant: PlantParams::default(),
            controller: ControllerParams::default(),
            mu0: 0.38,
            vehicle: VehicleParams::default(),
        }
    }
}

impl Setup {
    /// F_S,set for a set pressure p_set [bar] -> [N] (F_S,set = p_set A_valve).
    pub fn demand_for_bar(&self, bar: f64) -> f64 {
        bar * 1e5 * self.controller.spool.set_area()
    }

    pub fn bar_per_newton(&self) -> f64 {
        1.0 / self.demand_for_bar(1.0)
    }

    pub fn build(&self, mode: ControlMode) -> Result<BrakeLoop, SimError> {
        let controller = ControllerParams {
            mode,
            ..self.controller.clone()
        };
        Ok(BrakeLoop::new(self.plant.clone(), controller)?)
    }
}

// ---------------------------------------------------------------- fig. 4: alpha map

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AlphaMap {
    pub alpha0: f64,
    /// Suspension travel grid [m].
    pub dy: Vec<f64>,
    /// Arm length change grid [m].
    pub dx: Vec<f64>,
    /// alpha over dy, one curve per dx in `curve_dx`.
    pub alpha_vs_dy: Vec<Vec<f64>>,
    pub curve_dx: Vec<f64>,
    /// alpha over dx, one curve per dy in `curve_dy`.
    pub alpha_vs_dx: Vec<Vec<f64>>,
    pub curve_dy: Vec<f64>,
    pub pct_dy_minus_12mm: f64,
    pub pct_dy_plus_20mm: f64,
    pub pct_dx_minus_10mm: f64,
    pub pct_dx_plus_10mm: f64,
    /// Largest deviation of alpha from a straight line over the dy range, in % of alpha0.
    pub nonlinearity_dy_pct: f64,
    /// Same over the dx range.
    pub nonlinearity_dx_pct: f64,
}

pub fn alpha_map(setup: &Setup) -> Result<AlphaMap, SimError> {
    let plant = brake_plant_sim::Plant::new(setup.plant.clone())?;
    let alpha = |dy: f64, dx: f64| {
        plant
            .pose(dy, dx)
            .map(|p| p.alpha)
            .map_err(|source| SimError::Linkage { time: 0.0, source })
    };
    let alpha0 = alpha(0.0, 0.0)?;
    let dy: Vec<f64> = (0..=64).map(|i| -0.012 + 0.032 * i as f64 / 64.0).collect();
    let dx: Vec<f64> = (0..=40).map(|i| -0.010 + 0.020 * i as f64 / 40.0).collect();
    let curve_dx = vec![-0.010, 0.0, 0.010];
    let curve_dy = vec![-0.012, 0.0, 0.020];
    let alpha_vs_dy = curve_dx
        .iter()
        .map(|&x| dy.iter().map(|&y| alpha(y, x)).collect())
        .collect::<Result<Vec<Vec<f64>>, _>>()?;
    let alpha_vs_dx = curve_dy
        .iter()
        .map(|&y| dx.iter().map(|&x| alpha(y, x)).collect())
        .collect::<Result<Vec<Vec<f64>>, _>>()?;
    let pct = |a: f64| (a / alpha0 - 1.0) * 100.0;
    let (_, _, worst_y) = linear_fit(&dy, &alpha_vs_dy[1]);
    let (_, _, worst_x) = linear_fit(&dx, &alpha_vs_dx[1]);
    Ok(AlphaMap {
        alpha0,
        pct_dy_minus_12mm: pct(alpha(-0.012, 0.0)?),
        pct_dy_plus_20mm: pct(alpha(0.020, 0.0)?),
        pct_dx_minus_10mm: pct(alpha(0.0, -0.010)?),
        pct_dx_plus_10mm: pct(alpha(0.0, 0.010)?),
        nonlinearity_dy_pct: worst_y / alpha0 * 100.0,
        nonlinearity_dx_pct: worst_x / alpha0 * 100.0,
        dy,
        dx,
        alpha_vs_dy,
        curve_dx,
        alpha_vs_dx,
        curve_dy,
    })
}

// ---------------------------------------------------------------- fig. 9a: steps

/// The step schedule of fig. 9a: the time each set pressure starts [s] and the set
/// pressure [bar]. Steps between applied levels get 0.25 s each; the zero demand before the
/// step from released to 100 bar lasts 2.5 s, because the piston is back on its rear stop
/// only 1.6 s after a zero demand (the return spring's preload keeps 0.4 bar on the oil
/// that drains through the barely open tank edge: docs/model.md, "The laminar transition
/// and the release time"), so that step starts from a fully released brake.
pub const STEP_SCHEDULE_BAR: [(f64, f64); 9] = [
    (0.0, 0.0),
    (0.05, 10.0),
    (0.30, 50.0),
    (0.55, 100.0),
    (0.80, 50.0),
    (1.05, 10.0),
    (1.30, 0.0),
    (3.80, 100.0),
    (4.05, 0.0),
];
pub const STEP_END: f64 = 4.30;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StepsResult {
    pub trace: Trace,
    pub steps: Vec<StepMetrics>,
}

pub fn steps(setup: &Setup) -> Result<StepsResult, SimError> {
    let mut lp = setup.build(ControlMode::Hydromechanical)?;
    let points = STEP_SCHEDULE_BAR
        .iter()
        .map(|&(t, bar)| [t, setup.demand_for_bar(bar)])
        .collect();
    let mut scenario = Scenario::with_demand(
        "fig9a_steps",
        STEP_END,
        Profile::Steps { points },
        setup.mu0,
    );
    scenario.record_period = lp.step_period();
    let start = lp.initial_state();
    let (trace, _) = run_scenario(&mut lp, &scenario, start)?;
    // Each scheduled change is a step from the previous level, measured until the next one.
    let mut metrics = Vec::new();
    for (i, &(t0, bar)) in STEP_SCHEDULE_BAR.iter().enumerate().skip(1) {
        let prev = STEP_SCHEDULE_BAR[i - 1].1;
        let t_end = STEP_SCHEDULE_BAR.get(i + 1).map_or(STEP_END, |p| p.0);
        metrics.push(step_metrics(
            &trace.time,
            &trace.supporting_force,
            t0,
            t_end,
            setup.demand_for_bar(prev),
            setup.demand_for_bar(bar),
            setup.bar_per_newton(),
        ));
    }
    Ok(StepsResult {
        trace,
        steps: metrics,
    })
}

// ---------------------------------------------------------------- fig. 9b: mu ramp

pub const RAMP_START: f64 = 0.5;
pub const RAMP_DURATION: f64 = 5.0;
pub const RAMP_END: f64 = 6.5;
pub const MU_END: f64 = 0.28;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MuRampRun {
    pub p_set_bar: f64,
    pub mode: ControlMode,
    pub trace: Trace,
    /// Largest |F_S - F_S(ramp start)| / F_S(ramp start) during ramp and hold [%].
    pub max_dev_pct: f64,
    /// (F_S(end) - F_S(ramp start)) / F_S(ramp start) [%].
    pub end_dev_pct: f64,
    /// Pressure rise over the run [bar].
    pub pressure_rise_bar: f64,
}

pub fn mu_ramp(setup: &Setup, p_set_bar: f64, mode: ControlMode) -> Result<MuRampRun, SimError> {
    let mut lp = setup.build(mode)?;
    let demand = setup.demand_for_bar(p_set_bar);
    let mut scenario = Scenario::with_demand(
        "fig9b_mu_ramp",
        RAMP_END,
        Profile::Constant { value: demand },
        setup.mu0,
    );
    scenario.friction = Profile::Ramp {
        start_time: RAMP_START,
        duration: RAMP_DURATION,
        from: setup.mu0,
        to: MU_END,
    };
    scenario.record_period = 2e-3;
    let start = lp.initial_state();
    let (trace, _) = run_scenario(&mut lp, &scenario, start)?;
    let i0 = trace
        .time
        .iter()
        .position(|&t| t >= RAMP_START)
        .unwrap_or(0);
    let f0 = trace.supporting_force[i0];
    let dev = |f: f64| (f - f0) / f0 * 100.0;
    let max_dev_pct = trace.supporting_force[i0..]
        .iter()
        .map(|&f| dev(f).abs())
        .fold(0.0, f64::max);
    let last = trace.len() - 1;
    Ok(MuRampRun {
        p_set_bar,
        mode,
        end_dev_pct: dev(trace.supporting_force[last]),
        pressure_rise_bar: (trace.pressure[last] - trace.pressure[i0]) / 1e5,
        max_dev_pct,
        trace,
    })
}

// ---------------------------------------------------------------- fig. 10: Bode

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct BodePoint {
    /// [Hz]
    pub frequency_hz: f64,
    /// Stepped-sine response of the nonlinear model [dB], phase [deg].
    pub nonlinear_db: f64,
    pub nonlinear_deg: f64,
    /// Reduced third-order model (eq. 7, corrected).
    pub reduced_db: f64,
    pub reduced_deg: f64,
    /// Jacobian linearisation of the full model.
    pub full_db: f64,
    pub full_deg: f64,
}

/// Frequencies of the stepped-sine sweeps [Hz].
pub fn bode_frequencies() -> Vec<f64> {
    let n = 36;
    (0..n)
        .map(|i| 2.0 * (300.0f64 / 2.0).powf(i as f64 / (n - 1) as f64))
        .collect()
}

/// One stepped-sine point: the loop starts at the operating point, settles, then is
/// driven with `F_set = F0 + amplitude sin(2 pi f t)`; F_S is demodulated over whole periods.
pub fn bode_point(
    setup: &Setup,
    p_set_bar: f64,
    amplitude: f64,
    f: f64,
) -> Result<BodePoint, SimError> {
    let mut lp = setup.build(ControlMode::Hydromechanical)?;
    let f0 = setup.demand_for_bar(p_set_bar);
    let base = LoopInputs::constant(f0, setup.mu0);
    let op = operating_point(&mut lp, &base)?;
    let reduced = ReducedModel::at(&lp, &op);
    let full = FullLinearisation::at(&lp, &op);
    let dt = lp.step_period();
    let mut s = op.state(&lp);
    for _ in 0..(0.03 / dt).round() as usize {
        s = lp.step(&s, &base)?;
    }
    let period = 1.0 / f;
    let discard = (0.05f64.max(2.0 * period) / period).ceil() * period;
    let measure = (0.05f64.max(4.0 * period) / period).ceil() * period;
    let n_discard = (discard / dt).round() as u64;
    let n_total = ((discard + measure) / dt).round() as u64;
    let mut demod = Demodulator::new(f);
    for k in 0..n_total {
        let t = k as f64 * dt;
        let inputs = LoopInputs {
            demand: f0 + amplitude * (std::f64::consts::TAU * f * t).sin(),
            ..base
        };
        if k >= n_discard {
            let o = lp.outputs(&s, &inputs)?;
            demod.add(t, o.supporting_force);
        }
        s = lp.step(&s, &inputs)?;
    }
    let (amp, phase) = demod.result();
    let db = |c: nalgebra::Complex<f64>| 20.0 * c.norm().log10();
    let r = reduced.response(f);
    let fl = full.response(f);
    Ok(BodePoint {
        frequency_hz: f,
        nonlinear_db: 20.0 * (amp / amplitude).log10(),
        nonlinear_deg: phase.to_degrees(),
        reduced_db: db(r),
        reduced_deg: r.arg().to_degrees(),
        full_db: db(fl),
        full_deg: fl.arg().to_degrees(),
    })
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BodeSweep {
    pub p_set_bar: f64,
    /// Sine amplitude of the demand [N].
    pub amplitude_n: f64,
    pub points: Vec<BodePoint>,
    /// Highest gain of the nonlinear sweep: where [Hz] and how high [dB].
    pub peak_hz: f64,
    pub peak_db: f64,
    /// Whether that is a resonance: inside the swept range and at least 0.1 dB above the
    /// low-frequency gain. A large-amplitude sweep at high pressure has none.
    pub has_peak: bool,
    /// First frequency above the peak where the gain is 3 dB below the low-frequency gain [Hz].
    pub bandwidth_hz: f64,
}

/// Peak (parabolic interpolation in log f) and -3 dB bandwidth of a sampled magnitude curve.
pub fn peak_and_bandwidth(f: &[f64], db: &[f64]) -> (f64, f64, f64) {
    let i = db
        .iter()
        .enumerate()
        .fold(0, |b, (i, v)| if *v > db[b] { i } else { b });
    let (mut peak_hz, mut peak_db) = (f[i], db[i]);
    if i > 0 && i + 1 < f.len() {
        let (x0, x1, x2) = (f[i - 1].ln(), f[i].ln(), f[i + 1].ln());
        let (y0, y1, y2) = (db[i - 1], db[i], db[i + 1]);
        let denom = (x0 - x1) * (x0 - x2) * (x1 - x2);
        let a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / denom;
        let b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / denom;
        if a < 0.0 {
            let xv = -b / (2.0 * a);
            let c = y1 - a * x1 * x1 - b * x1;
            peak_hz = xv.exp();
            peak_db = a * xv * xv + b * xv + c;
        }
    }
    let reference = db[0] - 3.0;
    let bandwidth_hz = (i..f.len() - 1)
        .find(|&k| db[k] >= reference && db[k + 1] < reference)
        .map_or(f64::NAN, |k| {
            let r = (db[k] - reference) / (db[k] - db[k + 1]);
            (f[k].ln() + r * (f[k + 1].ln() - f[k].ln())).exp()
        });
    (peak_hz, peak_db, bandwidth_hz)
}

/// A sampled magnitude curve [dB] has a resonance if its maximum lies inside the range and
/// stands at least 0.1 dB above the low-frequency gain.
pub fn is_resonance(db: &[f64]) -> bool {
    let Some(first) = db.first() else {
        return false;
    };
    let i = db
        .iter()
        .enumerate()
        .fold(0, |b, (i, v)| if *v > db[b] { i } else { b });
    i > 0 && i + 1 < db.len() && db[i] > first + 0.1
}

/// Unwraps a phase curve [deg] along frequency so it runs continuously past -180.
fn unwrap_deg(points: &mut [BodePoint], get: fn(&mut BodePoint) -> &mut f64) {
    let mut prev: Option<f64> = None;
    for p in points.iter_mut() {
        let v = get(p);
        if let Some(q) = prev {
            while *v - q > 180.0 {
                *v -= 360.0;
            }
            while *v - q < -180.0 {
                *v += 360.0;
            }
        }
        prev = Some(*v);
    }
}

pub fn bode_summary(p_set_bar: f64, amplitude_n: f64, mut points: Vec<BodePoint>) -> BodeSweep {
    points.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
    unwrap_deg(&mut points, |p| &mut p.nonlinear_deg);
    unwrap_deg(&mut points, |p| &mut p.reduced_deg);
    unwrap_deg(&mut points, |p| &mut p.full_deg);
    let f: Vec<f64> = points.iter().map(|p| p.frequency_hz).collect();
    let db: Vec<f64> = points.iter().map(|p| p.nonlinear_db).collect();
    let (peak_hz, peak_db, bandwidth_hz) = peak_and_bandwidth(&f, &db);
    let has_peak = is_resonance(&db);
    BodeSweep {
        p_set_bar,
        amplitude_n,
        points,
        peak_hz,
        peak_db,
        has_peak,
        bandwidth_hz,
    }
}

// ---------------------------------------------------------------- linear analysis

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LinearRow {
    pub p_set_bar: f64,
    pub a3: f64,
    pub a2: f64,
    pub a1: f64,
    pub a0: f64,
    /// Routh-Hurwitz verdict on the reduced model.
    pub stable: bool,
    /// Eigenvalue verdict on the full linearisation.
    pub full_stable: bool,
    /// Delay margin of the full linearisation [ms].
    pub delay_margin_ms: f64,
    /// Delay margin of the reduced model [ms].
    pub reduced_delay_margin_ms: f64,
    pub crossover_hz: f64,
    pub phase_margin_deg: f64,
    pub gain_margin_db: f64,
    pub static_gain: f64,
    /// Damped frequency of the reduced model's oscillating pole pair [Hz] (imaginary part /
    /// 2 pi). Not the resonance: the Bode sweep's peak is that (57 Hz against 66 Hz here at
    /// 10 bar, for instance).
    pub dominant_pole_damped_hz: f64,
    /// Natural frequency |lambda| / 2 pi of the same pole pair [Hz].
    pub dominant_pole_natural_hz: f64,
    /// Routh-Hurwitz ratio a2 a1 / (a3 a0) of the reduced model [1]: stable above 1.
    pub routh_ratio: f64,
    /// Delay margin of the full linearisation at the ends of [`MU_RANGE`] [ms]: the loop
    /// gain grows with mu, so the margin is smallest at the high end.
    pub delay_margin_ms_low_mu: f64,
    pub delay_margin_ms_high_mu: f64,
    pub operating_pressure_bar: f64,
    pub operating_spool_um: f64,
}

/// The pads' friction coefficients the margins are also given at [1] (the stopping-distance
/// range of docs/model.md, "Vehicle").
pub const MU_RANGE: [f64; 2] = [0.28, 0.45];

pub fn linear_row(setup: &Setup, p_set_bar: f64) -> Result<LinearRow, SimError> {
    let mut lp = setup.build(ControlMode::Hydromechanical)?;
    let r = analyse(
        &mut lp,
        &LoopInputs::constant(setup.demand_for_bar(p_set_bar), setup.mu0),
    )?;
    // The oscillating pair: the poles with the largest imaginary part.
    let dominant = r
        .reduced_poles
        .iter()
        .copied()
        .fold([0.0f64, 0.0f64], |b, p| {
            if p[1].abs() > b[1].abs() {
                p
            } else {
                b
            }
        });
    let tau = std::f64::consts::TAU;
    let margin_at = |mu: f64| -> Result<f64, SimError> {
        Ok(delay_margin_at(setup, p_set_bar, mu)?.delay_margin_ms)
    };
    let red = &r.reduced;
    Ok(LinearRow {
        p_set_bar,
        a3: r.reduced.a3,
        a2: r.reduced.a2,
        a1: r.reduced.a1,
        a0: r.reduced.a0,
        stable: r.reduced_stable,
        full_stable: r.full_stable,
        delay_margin_ms: r.full_margins.delay_margin * 1e3,
        reduced_delay_margin_ms: r.reduced_margins.delay_margin * 1e3,
        crossover_hz: r.full_margins.crossover_hz,
        phase_margin_deg: r.full_margins.phase_margin_deg,
        gain_margin_db: r.full_margins.gain_margin_db,
        static_gain: r.reduced.static_gain(),
        dominant_pole_damped_hz: dominant[1].abs() / tau,
        dominant_pole_natural_hz: dominant[0].hypot(dominant[1]) / tau,
        routh_ratio: red.a2 * red.a1 / (red.a3 * red.a0),
        delay_margin_ms_low_mu: margin_at(MU_RANGE[0])?,
        delay_margin_ms_high_mu: margin_at(MU_RANGE[1])?,
        operating_pressure_bar: r.operating_point.pressure / 1e5,
        operating_spool_um: r.operating_point.spool_position * 1e6,
    })
}

// ---------------------------------------------------------------- delay margin map

/// Set pressures of the delay-margin map [bar]: the valve's working range.
pub const MAP_PRESSURES_BAR: [f64; 10] =
    [10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0];
/// Pads' friction coefficients of the map [1]: [`MU_RANGE`] with the nominal 0.38 inside.
pub const MAP_MUS: [f64; 6] = [0.28, 0.32, 0.35, 0.38, 0.42, 0.45];

/// The delay margin at one operating point of the envelope.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DelayMarginPoint {
    pub p_set_bar: f64,
    /// Pads' friction coefficient [1].
    pub mu: f64,
    /// Delay margin of the full linearisation [ms]; 0 where the loop is unstable without
    /// any delay.
    pub delay_margin_ms: f64,
}

/// The delay margin of the full linearisation at set pressure `p_set_bar` and pad mu `mu`.
/// The loop gain grows with mu (F_S = 2 mu alpha F_N: the pressure's path to the fed-back
/// force is proportional to mu), so at a given set pressure the margin shrinks as mu rises.
pub fn delay_margin_at(
    setup: &Setup,
    p_set_bar: f64,
    mu: f64,
) -> Result<DelayMarginPoint, SimError> {
    let mut lp = setup.build(ControlMode::Hydromechanical)?;
    let at = analyse(
        &mut lp,
        &LoopInputs::constant(setup.demand_for_bar(p_set_bar), mu),
    )?;
    Ok(DelayMarginPoint {
        p_set_bar,
        mu,
        delay_margin_ms: if at.full_stable {
            at.full_margins.delay_margin * 1e3
        } else {
            0.0
        },
    })
}

// ---------------------------------------------------------------- spool mass

/// The loop at one spool moving mass.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SpoolMassRow {
    /// Moving mass on the spool [kg].
    pub moving_mass_kg: f64,
    /// Routh-Hurwitz ratio a2 a1 / (a3 a0) of the reduced model [1]: stable above 1.
    pub routh_ratio: f64,
    /// Eigenvalue verdict on the full linearisation.
    pub full_stable: bool,
    /// Delay margin of the full linearisation [ms] (0 when unstable).
    pub delay_margin_ms: f64,
}

/// Moving masses the sensitivity is computed for [kg]: the default spool, then a spool
/// that carries part of the caliper (the paper's fig. 12 design moves it with the support
/// arm).
pub const SPOOL_MASSES_KG: [f64; 7] = [0.37, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0];

/// How the loop at `p_set_bar` depends on the spool's moving mass.
pub fn spool_mass_sensitivity(
    setup: &Setup,
    p_set_bar: f64,
) -> Result<Vec<SpoolMassRow>, SimError> {
    SPOOL_MASSES_KG
        .iter()
        .map(|&m| {
            let mut s = setup.clone();
            s.controller.spool.moving_mass = m;
            let mut lp = s.build(ControlMode::Hydromechanical)?;
            let r = analyse(
                &mut lp,
                &LoopInputs::constant(s.demand_for_bar(p_set_bar), s.mu0),
            )?;
            let red = &r.reduced;
            Ok(SpoolMassRow {
                moving_mass_kg: m,
                routh_ratio: red.a2 * red.a1 / (red.a3 * red.a0),
                full_stable: r.full_stable,
                delay_margin_ms: if r.full_stable {
                    r.full_margins.delay_margin * 1e3
                } else {
                    0.0
                },
            })
        })
        .collect()
}

// ---------------------------------------------------------------- delay margin check

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DelayCheck {
    pub p_set_bar: f64,
    /// Transport delay put into the F_S feedback [ms].
    pub delay_ms: f64,
    /// Delay over the linear delay margin [1].
    pub delay_ratio: f64,
    /// Peak-to-peak F_S over the last 0.1 s of a 0.6 s run after a demand step of
    /// [`DELAY_CHECK_STEP`] [N].
    pub late_peak_to_peak_n: f64,
    /// Whether the nonlinear loop settled (late peak-to-peak below 1 % of the step).
    pub stable_in_simulation: bool,
}

/// Demand step that perturbs the delay check [N]: small, so the loop stays in the
/// operating point's linear range (both metering edges keep their open/closed state).
pub const DELAY_CHECK_STEP: f64 = 1.0;

/// Runs the nonlinear loop with a transport delay in the F_S path from the operating
/// point, perturbed by a small demand step, and reports whether it settles.
pub fn delay_check(
    setup: &Setup,
    p_set_bar: f64,
    delay: f64,
    delay_margin: f64,
) -> Result<DelayCheck, SimError> {
    let lp0 = setup.build(ControlMode::Hydromechanical)?;
    let mut lp = lp0.with_feedback_delay(delay);
    let f0 = setup.demand_for_bar(p_set_bar);
    let base = LoopInputs::constant(f0, setup.mu0);
    let op = operating_point(&mut lp, &base)?;
    let mut s = op.state(&lp);
    let dt = lp.step_period();
    // Run at the operating point first (the delay line starts filled with it).
    for _ in 0..(delay / dt).ceil() as usize + 10 {
        s = lp.step(&s, &base)?;
    }
    let stepped = LoopInputs {
        demand: f0 + DELAY_CHECK_STEP,
        ..base
    };
    let n = (0.6 / dt).round() as usize;
    let n_late = (0.1 / dt).round() as usize;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..n {
        s = lp.step(&s, &stepped)?;
        if k >= n - n_late {
            let fs = lp.outputs(&s, &stepped)?.supporting_force;
            lo = lo.min(fs);
            hi = hi.max(fs);
        }
    }
    let ptp = hi - lo;
    Ok(DelayCheck {
        p_set_bar,
        delay_ms: lp.feedback_delay() * 1e3,
        delay_ratio: lp.feedback_delay() / delay_margin,
        late_peak_to_peak_n: ptp,
        stable_in_simulation: ptp < 0.01 * DELAY_CHECK_STEP,
    })
}

// ---------------------------------------------------------------- fig. 5b: test rig

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RigRun {
    pub trace: Trace,
    /// Mean F_S / M_Br while braking [1/m] and its coefficient of variation [%].
    pub fs_over_torque_mean: f64,
    pub fs_over_torque_cv_pct: f64,
    /// Mean F_N / M_Br while braking [1/m] and its coefficient of variation [%].
    pub fn_over_torque_mean: f64,
    pub fn_over_torque_cv_pct: f64,
    /// Mean F_S / F_N while braking [%] (the paper: about 10 %).
    pub fs_over_fn_pct: f64,
    /// Range of mu seen while braking.
    pub mu_min: f64,
    pub mu_max: f64,
}

/// Test rig of fig. 5: the conventional (open-loop) brake on a driven disc with flywheel;
/// mu depends on speed and disc temperature, the suspension shakes a little. Three cycles
/// of spin-up and braking at 30, 50 and 70 bar.
pub fn rig(setup: &Setup) -> Result<RigRun, SimError> {
    let mut plant = setup.plant.clone();
    plant.disc.mode = DiscMode::Inertia;
    plant.disc.initial_angular_velocity = 0.0;
    plant.disc.heat_capacity = 3000.0; // friction-ring surface layer that heats within a stop
    let rig_setup = Setup {
        plant,
        ..setup.clone()
    };
    let mut lp = rig_setup.build(ControlMode::OpenLoop)?;
    let cycle = 5.0;
    let mut demand = vec![[0.0, 0.0]];
    let mut target = vec![[0.0, 60.0]];
    for (i, bar) in [30.0, 50.0, 70.0].iter().enumerate() {
        let t = i as f64 * cycle;
        demand.push([t + 2.5, setup.demand_for_bar(*bar)]);
        demand.push([t + cycle, 0.0]);
        target.push([t + 2.5, 0.0]);
        target.push([t + cycle, 60.0]);
    }
    let scenario = Scenario {
        name: "fig5b_test_rig".into(),
        description: "conventional brake on the rig: speed- and temperature-dependent mu".into(),
        duration: 3.0 * cycle,
        demand: Profile::Steps { points: demand },
        friction: Profile::SpeedTemperature {
            base: 0.40,
            speed_coefficient: -0.0025,
            reference_speed: 0.0,
            temperature_coefficient: -0.0008,
            reference_temperature: 293.15,
        },
        suspension_travel: Profile::RandomWalk {
            initial: 0.0,
            sigma: 0.004,
            sample_period: 0.01,
            min: -0.003,
            max: 0.003,
            seed: 5,
        },
        arm_length_change: Profile::default(),
        drive: Drive::SpeedControl {
            target_speed: Profile::Steps { points: target },
            gain: 400.0,
            max_torque: 3000.0,
        },
        record_period: 2e-3,
    };
    let start = lp.initial_state();
    let (trace, _) = run_scenario(&mut lp, &scenario, start)?;
    let m_max = trace
        .brake_torque
        .iter()
        .fold(0.0f64, |a, b| a.max(b.abs()));
    let braking: Vec<usize> = (0..trace.len())
        .filter(|&i| trace.brake_torque[i].abs() > 0.2 * m_max && trace.angular_velocity[i] > 2.0)
        .collect();
    let ratio = |num: &Vec<f64>| {
        braking
            .iter()
            .map(|&i| num[i] / trace.brake_torque[i])
            .collect::<Vec<f64>>()
    };
    let (fs_m, fs_cv) = mean_and_cv(&ratio(&trace.supporting_force));
    let (fn_m, fn_cv) = mean_and_cv(&ratio(&trace.normal_force));
    let fs_fn = braking
        .iter()
        .map(|&i| trace.supporting_force[i] / trace.normal_force[i])
        .sum::<f64>()
        / braking.len().max(1) as f64;
    let mu: Vec<f64> = braking
        .iter()
        .map(|&i| trace.friction_coefficient[i])
        .collect();
    Ok(RigRun {
        fs_over_torque_mean: fs_m,
        fs_over_torque_cv_pct: fs_cv * 100.0,
        fn_over_torque_mean: fn_m,
        fn_over_torque_cv_pct: fn_cv * 100.0,
        fs_over_fn_pct: fs_fn * 100.0,
        mu_min: mu.iter().copied().fold(f64::INFINITY, f64::min),
        mu_max: mu.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        trace,
    })
}
