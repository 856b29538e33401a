//! Linear analysis of the closed loop at an operating point.
//!
//! * [`operating_point`]: steady state of the nonlinear model for a demand.
//! * [`ReducedModel`]: the corrected third-order transfer function of eqs. 7-11
//!   (docs/model.md, "Linearised loop"; the paper's products of flow factors are sums):
//!   ```text
//!   G(s) = K_Q k_b / (a3 s^3 + a2 s^2 + a1 s + a0)
//!   a3 = m_v C_H   a2 = m_v K_P + d C_H   a1 = d K_P + c_f C_H   a0 = c_f K_P + K_Q k_b
//!   ```
//!   with K_Q = V_Qy1 + V_Qy2, K_P = K_lecp + G_thr + V_Qp1 + V_Qp2, k_b the quasi-static
//!   dF_S/dp and C_H = V/beta + A^2/(k_pad + k_ret) (oil plus pad compliance).
//! * [`FullLinearisation`]: central-difference Jacobian of the full nonlinear model
//!   (spool, piston, pressure), frequency response and loop gain from it.
//! * Margins: crossover, phase and gain margin, and the delay margin PM / w_c: how much
//!   transport delay the F_S feedback tolerates before the loop goes unstable.

use crate::closed_loop::{BrakeLoop, LoopInputs, LoopState};
use crate::valve::{ControlMode, Feedback, SpoolState};
use brake_plant_sim::linkage::LinkagePose;
use brake_plant_sim::orifice;
use brake_plant_sim::plant::{PlantInputs, PlantState, PlantVector};
use nalgebra::{Complex, Matrix3, SMatrix, SVector};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Steady state of the loop for one demand.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OperatingPoint {
    /// Demand F_S,set [N].
    pub demand: f64,
    /// Friction coefficient [1].
    pub friction_coefficient: f64,
    /// Spool position y [m].
    pub spool_position: f64,
    /// Brake pressure p [Pa].
    pub pressure: f64,
    /// Piston position x [m].
    pub piston_position: f64,
    /// Supporting force F_S [N].
    pub supporting_force: f64,
    /// Pad normal force [N].
    pub normal_force: f64,
    pub pose: LinkagePose,
}

impl OperatingPoint {
    /// The loop state that sits exactly at this operating point.
    pub fn state(&self, lp: &BrakeLoop) -> LoopState {
        let init = lp.initial_state();
        LoopState {
            spool: SpoolState {
                position: self.spool_position,
                velocity: 0.0,
            },
            plant: PlantState {
                piston_position: self.piston_position,
                piston_velocity: 0.0,
                pressure: self.pressure,
                ..init.plant
            },
            ..init
        }
    }
}

/// Piston position in static equilibrium at pressure p (above tank) [m].
pub(crate) fn static_piston_position(lp: &BrakeLoop, p_rel: f64) -> f64 {
    let k = &lp.plant().params().caliper;
    let a = k.piston_area();
    let f = a * p_rel - k.return_spring_preload;
    let x_free = if k.return_spring_stiffness > 0.0 {
        f / k.return_spring_stiffness
    } else {
        f64::INFINITY
    };
    if x_free <= k.running_clearance {
        if f >= 0.0 {
            x_free.max(0.0)
        } else {
            f / k.stop_stiffness
        }
    } else {
        (f + k.pad_stiffness * k.running_clearance) / (k.return_spring_stiffness + k.pad_stiffness)
    }
}

/// Solves the steady state for `inputs` by bisection on the pressure (the flow residual
/// falls monotonically with pressure), then returns the consistent state.
pub fn operating_point(
    lp: &mut BrakeLoop,
    inputs: &LoopInputs,
) -> Result<OperatingPoint, crate::closed_loop::SimError> {
    let pose = lp.pose(inputs.suspension_travel, inputs.arm_length_change, 0.0)?;
    let h = lp.plant().params().hydraulics.clone();
    let omega = lp.plant().params().disc.initial_angular_velocity;
    let set_force = lp.law().set_force(inputs.demand);
    let solve = |lp: &BrakeLoop, p: f64| {
        let x = static_piston_position(lp, p - h.tank_pressure);
        let s = PlantVector::new(x, 0.0, p, omega, 293.15);
        let fs = lp.plant().supporting_force(
            &s,
            inputs.friction_coefficient,
            inputs.drive_torque,
            &pose,
        );
        let ff = lp.law().feedback_force(&Feedback {
            supporting_force: fs,
            pressure: p - h.tank_pressure,
        });
        let y = lp.law().static_position(set_force, ff);
        let residual = lp.plant().flows(y, p).net();
        (residual, y, x, fs)
    };
    let (mut lo, mut hi) = (h.tank_pressure, h.supply_pressure);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if solve(lp, mid).0 > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-9 {
            break;
        }
    }
    let p = 0.5 * (lo + hi);
    let (_, y, x, fs) = solve(lp, p);
    Ok(OperatingPoint {
        demand: inputs.demand,
        friction_coefficient: inputs.friction_coefficient,
        spool_position: y,
        pressure: p,
        piston_position: x,
        supporting_force: fs,
        normal_force: lp.plant().normal_force(x, 0.0),
        pose,
    })
}

/// Linearised flow factors of the metering edges at an operating point (eq. 4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlowFactors {
    /// dQ1/dy [m^2/s]
    pub v_qy1: f64,
    /// -dQ2/dy [m^2/s]
    pub v_qy2: f64,
    /// -dQ1/dp [m^3/(s Pa)]
    pub v_qp1: f64,
    /// dQ2/dp [m^3/(s Pa)]
    pub v_qp2: f64,
    /// dQ_thr/dp [m^3/(s Pa)]
    pub g_throttle: f64,
    /// K_lecp [m^3/(s Pa)]
    pub k_lecp: f64,
}

impl FlowFactors {
    pub fn at(lp: &BrakeLoop, y: f64, p: f64) -> Self {
        let prm = lp.plant().params();
        let (h, e) = (&prm.hydraulics, &prm.metering_edges);
        let (rho, dpl) = (h.oil_density, h.laminar_transition_pressure);
        let x1 = y + e.supply_edge_underlap;
        let x2 = e.tank_edge_underlap - y;
        let cd = e.discharge_coefficient;
        let (dp1, dp2) = (h.supply_pressure - p, p - h.tank_pressure);
        let open = |x: f64| if x > 0.0 { 1.0 } else { 0.0 };
        Self {
            v_qy1: open(x1) * orifice::flow(cd * e.supply_edge_width, dp1, rho, dpl),
            v_qy2: open(x2) * orifice::flow(cd * e.tank_edge_width, dp2, rho, dpl),
            v_qp1: orifice::flow_gain(cd * e.supply_edge_width * x1.max(0.0), dp1, rho, dpl),
            v_qp2: orifice::flow_gain(cd * e.tank_edge_width * x2.max(0.0), dp2, rho, dpl),
            g_throttle: orifice::flow_gain(
                h.throttle_discharge_coefficient * h.throttle_area(),
                dp2,
                rho,
                dpl,
            ),
            k_lecp: h.leakage_coefficient,
        }
    }

    /// K_Q = V_Qy1 + V_Qy2 [m^2/s]
    pub fn k_q(&self) -> f64 {
        self.v_qy1 + self.v_qy2
    }

    /// K_P = K_lecp + G_thr + V_Qp1 + V_Qp2 [m^3/(s Pa)]
    pub fn k_p(&self) -> f64 {
        self.k_lecp + self.g_throttle + self.v_qp1 + self.v_qp2
    }
}

/// The reduced third-order model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReducedModel {
    pub flow: FlowFactors,
    /// Hydraulic capacity C_H [m^3/Pa] incl. pad compliance.
    pub capacity: f64,
    /// Quasi-static feedback gain dF_fb/dp [m^2] (k_b = 2 mu alpha A k_pad/(k_pad+k_ret)).
    pub feedback_gain: f64,
    /// Output gain dF_S/dp [m^2].
    pub output_gain: f64,
    pub mass: f64,
    pub damping: f64,
    pub spring: f64,
    pub a3: f64,
    pub a2: f64,
    pub a1: f64,
    pub a0: f64,
}

impl ReducedModel {
    pub fn at(lp: &BrakeLoop, op: &OperatingPoint) -> Self {
        let prm = lp.plant().params();
        let k = &prm.caliper;
        let area = k.piston_area();
        let in_contact = op.piston_position > k.running_clearance;
        let k_total = k.return_spring_stiffness + if in_contact { k.pad_stiffness } else { 0.0 };
        let volume = prm.hydraulics.dead_volume + area * op.piston_position.max(0.0);
        let capacity = volume / prm.hydraulics.bulk_modulus
            + if k_total > 0.0 {
                area * area / k_total
            } else {
                0.0
            };
        let contact_gain = if in_contact {
            k.pad_stiffness / k_total
        } else {
            0.0
        };
        let output_gain =
            k.pad_count * op.friction_coefficient * op.pose.alpha * area * contact_gain;
        let feedback_gain = match lp.law().params().mode {
            ControlMode::Hydromechanical => output_gain,
            ControlMode::OpenLoop => lp.law().params().spool.set_area(),
        };
        let s = &lp.law().params().spool;
        let flow = FlowFactors::at(lp, op.spool_position, op.pressure);
        let (kq, kp) = (flow.k_q(), flow.k_p());
        let (m, d, c) = (s.moving_mass, s.damping, s.spring_stiffness);
        Self {
            flow,
            capacity,
            feedback_gain,
            output_gain,
            mass: m,
            damping: d,
            spring: c,
            a3: m * capacity,
            a2: m * kp + d * capacity,
            a1: d * kp + c * capacity,
            a0: c * kp + kq * feedback_gain,
        }
    }

    /// Routh-Hurwitz for a cubic: all a_i > 0 and a2 a1 > a3 a0.
    pub fn routh_hurwitz_stable(&self) -> bool {
        [self.a3, self.a2, self.a1, self.a0]
            .iter()
            .all(|&a| a > 0.0)
            && self.a2 * self.a1 > self.a3 * self.a0
    }

    /// Static gain F_S / F_set.
    pub fn static_gain(&self) -> f64 {
        self.flow.k_q() * self.output_gain / self.a0
    }

    /// Closed-loop poles [1/s].
    pub fn poles(&self) -> Vec<Complex<f64>> {
        let (b2, b1, b0) = (self.a2 / self.a3, self.a1 / self.a3, self.a0 / self.a3);
        let companion = Matrix3::new(-b2, -b1, -b0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
        companion.complex_eigenvalues().iter().copied().collect()
    }

    /// Closed-loop response F_S / F_set at `f` [Hz].
    pub fn response(&self, f: f64) -> Complex<f64> {
        let s = Complex::new(0.0, 2.0 * PI * f);
        let den = ((s * self.a3 + self.a2) * s + self.a1) * s + self.a0;
        Complex::new(self.flow.k_q() * self.output_gain, 0.0) / den
    }

    /// Loop gain L(s) with the feedback cut at the spool [1] at `f` [Hz].
    pub fn loop_gain(&self, f: f64) -> Complex<f64> {
        let s = Complex::new(0.0, 2.0 * PI * f);
        let hyd = s * self.capacity + self.flow.k_p();
        let spool = (s * self.mass + self.damping) * s + self.spring;
        Complex::new(self.flow.k_q() * self.feedback_gain, 0.0) / (hyd * spool)
    }
}

const N_LIN: usize = 5;

/// Jacobian linearisation of the full nonlinear model (spool y, y'; piston x, x'; p) at an
/// operating point. Disc speed and temperature are held (they do not feed back at constant
/// mu).
#[derive(Debug, Clone)]
pub struct FullLinearisation {
    /// Closed-loop state matrix.
    pub a: SMatrix<f64, N_LIN, N_LIN>,
    /// Open-loop state matrix (spool sees an external feedback force).
    pub a_open: SMatrix<f64, N_LIN, N_LIN>,
    /// Input vector for the demand F_set [per N].
    pub b_demand: SVector<f64, N_LIN>,
    /// Input vector for the feedback force on the spool [per N].
    pub b_feedback: SVector<f64, N_LIN>,
    /// Output row: dF_S/dz.
    pub c_output: SVector<f64, N_LIN>,
    /// Feedback row: dF_fb/dz.
    pub c_feedback: SVector<f64, N_LIN>,
}

impl FullLinearisation {
    pub fn at(lp: &BrakeLoop, op: &OperatingPoint) -> Self {
        let omega = lp.plant().params().disc.initial_angular_velocity;
        let temp = lp.plant().params().disc.initial_temperature;
        let pt = lp.plant().params().hydraulics.tank_pressure;
        let set0 = lp.law().set_force(op.demand);
        let mu = op.friction_coefficient;
        let pose = op.pose;
        let u = PlantInputs {
            spool_position: 0.0,
            friction_coefficient: mu,
            suspension_travel: 0.0,
            arm_length_change: 0.0,
            drive_torque: 0.0,
        };
        let plant_vec = |z: &SVector<f64, N_LIN>| PlantVector::new(z[2], z[3], z[4], omega, temp);
        let fs =
            |z: &SVector<f64, N_LIN>| lp.plant().supporting_force(&plant_vec(z), mu, 0.0, &pose);
        let ffb = |z: &SVector<f64, N_LIN>| {
            lp.law().feedback_force(&Feedback {
                supporting_force: fs(z),
                pressure: z[4] - pt,
            })
        };
        // f(z, set, external feedback or None)
        let f = |z: &SVector<f64, N_LIN>, set: f64, ext: Option<f64>| {
            let fb = ext.unwrap_or_else(|| ffb(z));
            let acc = lp.law().spool_acceleration(z[0], z[1], set, fb);
            let d = lp.plant().derivative(&plant_vec(z), z[0], &u, &pose);
            SVector::<f64, N_LIN>::from_column_slice(&[z[1], acc, d[0], d[1], d[2]])
        };
        let z0 = SVector::<f64, N_LIN>::from_column_slice(&[
            op.spool_position,
            0.0,
            op.piston_position,
            0.0,
            op.pressure,
        ]);
        let scale = STATE_SCALE;
        let fb0 = ffb(&z0);
        let mut a = SMatrix::<f64, N_LIN, N_LIN>::zeros();
        let mut a_open = SMatrix::<f64, N_LIN, N_LIN>::zeros();
        let mut c_output = SVector::<f64, N_LIN>::zeros();
        let mut c_feedback = SVector::<f64, N_LIN>::zeros();
        for j in 0..N_LIN {
            let mut zp = z0;
            let mut zm = z0;
            zp[j] += scale[j];
            zm[j] -= scale[j];
            let h2 = 2.0 * scale[j];
            a.set_column(j, &((f(&zp, set0, None) - f(&zm, set0, None)) / h2));
            a_open.set_column(
                j,
                &((f(&zp, set0, Some(fb0)) - f(&zm, set0, Some(fb0))) / h2),
            );
            c_output[j] = (fs(&zp) - fs(&zm)) / h2;
            c_feedback[j] = (ffb(&zp) - ffb(&zm)) / h2;
        }
        let dset = 1e-3;
        let b_demand = (f(&z0, set0 + dset, None) - f(&z0, set0 - dset, None)) / (2.0 * dset);
        let b_feedback =
            (f(&z0, set0, Some(fb0 + dset)) - f(&z0, set0, Some(fb0 - dset))) / (2.0 * dset);
        Self {
            a,
            a_open,
            b_demand,
            b_feedback,
            c_output,
            c_feedback,
        }
    }

    fn transfer(
        a: &SMatrix<f64, N_LIN, N_LIN>,
        b: &SVector<f64, N_LIN>,
        c: &SVector<f64, N_LIN>,
        f: f64,
    ) -> Complex<f64> {
        let s = Complex::new(0.0, 2.0 * PI * f);
        let m =
            SMatrix::<Complex<f64>, N_LIN, N_LIN>::identity() * s - a.map(|v| Complex::new(v, 0.0));
        let bc = b.map(|v| Complex::new(v, 0.0));
        match m.lu().solve(&bc) {
            Some(x) => c.map(|v| Complex::new(v, 0.0)).dot(&x),
            None => Complex::new(f64::NAN, f64::NAN),
        }
    }

    /// Closed-loop response F_S / F_set at `f` [Hz] (F_S signed as F_fb for |F_S| capture).
    pub fn response(&self, f: f64) -> Complex<f64> {
        Self::transfer(&self.a, &self.b_demand, &self.c_output, f)
    }

    /// Loop gain with the feedback cut at the spool: L = -c_fb (sI - A_open)^-1 b_fb.
    pub fn loop_gain(&self, f: f64) -> Complex<f64> {
        -Self::transfer(&self.a_open, &self.b_feedback, &self.c_feedback, f)
    }

    /// Closed-loop eigenvalues [1/s]. The eigen solver gets A in units of [`STATE_SCALE`]
    /// (D^-1 A D, the same eigenvalues): in SI its entries span about 20 decades (states
    /// from 1e-8 m to 1e7 Pa), and at some operating points the unscaled solve returned a
    /// spurious real pole (+497 1/s where the neighbours 2e-5 m of dx away have
    /// -180 +- 390i).
    pub fn poles(&self) -> Vec<Complex<f64>> {
        let mut a = self.a;
        for i in 0..N_LIN {
            for j in 0..N_LIN {
                a[(i, j)] *= STATE_SCALE[j] / STATE_SCALE[i];
            }
        }
        a.complex_eigenvalues().iter().copied().collect()
    }

    pub fn stable(&self) -> bool {
        self.poles().iter().all(|p| p.re < 0.0)
    }
}

/// Typical size of each state of [`FullLinearisation`] (spool position [m], velocity
/// [m/s], piston position [m], velocity [m/s], pressure [Pa]): the finite-difference steps,
/// and the units the eigenvalues are computed in.
const STATE_SCALE: [f64; N_LIN] = [1e-8, 1e-5, 1e-8, 1e-5, 1.0];

/// Stability margins of a loop gain.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Margins {
    /// Gain crossover frequency |L| = 1 [Hz] (the one with the smallest delay margin).
    pub crossover_hz: f64,
    /// Phase margin at that crossover [deg].
    pub phase_margin_deg: f64,
    /// Gain margin at the phase crossover (-180 deg) [dB]; infinite if the phase never gets there.
    pub gain_margin_db: f64,
    /// Transport delay in the feedback that brings the loop to the stability limit [s].
    pub delay_margin: f64,
}

/// Computes margins of `loop_gain` on a log grid from `f_lo` to `f_hi` [Hz], unwrapping the
/// phase from the low-frequency end (where a positive DC loop gain has phase 0).
pub fn margins(loop_gain: impl Fn(f64) -> Complex<f64>, f_lo: f64, f_hi: f64) -> Margins {
    let n = 4000;
    let freq = |i: usize| f_lo * (f_hi / f_lo).powf(i as f64 / (n - 1) as f64);
    let mut phase = Vec::with_capacity(n);
    let mut mag = Vec::with_capacity(n);
    let mut prev = 0.0f64;
    for i in 0..n {
        let l = loop_gain(freq(i));
        let mut ph = l.arg();
        if i > 0 {
            while ph - prev > PI {
                ph -= 2.0 * PI;
            }
            while ph - prev < -PI {
                ph += 2.0 * PI;
            }
        }
        prev = ph;
        phase.push(ph);
        mag.push(l.norm());
    }
    let lerp = |i: usize, x0: f64, x1: f64, target: f64| {
        let r = (target - x0) / (x1 - x0);
        let lf = freq(i).ln() + r * (freq(i + 1).ln() - freq(i).ln());
        (lf.exp(), r)
    };
    let mut best: Option<Margins> = None;
    let mut gain_margin_db = f64::INFINITY;
    for i in 0..n - 1 {
        if (mag[i] - 1.0) * (mag[i + 1] - 1.0) <= 0.0 && mag[i] != mag[i + 1] {
            let (fc, r) = lerp(i, mag[i].ln(), mag[i + 1].ln(), 0.0);
            let ph = phase[i] + r * (phase[i + 1] - phase[i]);
            let pm = PI + ph;
            let dm = if pm > 0.0 { pm / (2.0 * PI * fc) } else { 0.0 };
            if best.is_none_or(|b| dm < b.delay_margin) {
                best = Some(Margins {
                    crossover_hz: fc,
                    phase_margin_deg: pm.to_degrees(),
                    gain_margin_db: f64::INFINITY,
                    delay_margin: dm,
                });
            }
        }
        let t = -PI;
        if (phase[i] - t) * (phase[i + 1] - t) <= 0.0
            && phase[i] != phase[i + 1]
            && gain_margin_db.is_infinite()
        {
            let (_, r) = lerp(i, phase[i], phase[i + 1], t);
            let m = (mag[i].ln() + r * (mag[i + 1].ln() - mag[i].ln())).exp();
            gain_margin_db = -20.0 * m.log10();
        }
    }
    let mut m = best.unwrap_or(Margins {
        crossover_hz: f64::NAN,
        phase_margin_deg: f64::INFINITY,
        gain_margin_db: f64::INFINITY,
        delay_margin: f64::INFINITY,
    });
    m.gain_margin_db = gain_margin_db;
    m
}

/// Everything the linear analysis says about one operating point.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LinearReport {
    pub operating_point: OperatingPoint,
    pub reduced: ReducedModel,
    pub reduced_stable: bool,
    pub reduced_poles: Vec<[f64; 2]>,
    pub reduced_margins: Margins,
    pub full_stable: bool,
    pub full_poles: Vec<[f64; 2]>,
    pub full_margins: Margins,
}

/// Runs the whole linear analysis at `inputs`.
pub fn analyse(
    lp: &mut BrakeLoop,
    inputs: &LoopInputs,
) -> Result<LinearReport, crate::closed_loop::SimError> {
    let op = operating_point(lp, inputs)?;
    let reduced = ReducedModel::at(lp, &op);
    let full = FullLinearisation::at(lp, &op);
    let poles = |v: Vec<Complex<f64>>| v.iter().map(|c| [c.re, c.im]).collect();
    Ok(LinearReport {
        operating_point: op,
        reduced_stable: reduced.routh_hurwitz_stable(),
        reduced_poles: poles(reduced.poles()),
        reduced_margins: margins(|f| reduced.loop_gain(f), 0.01, 20_000.0),
        full_stable: full.stable(),
        full_poles: poles(full.poles()),
        full_margins: margins(|f| full.loop_gain(f), 0.01, 20_000.0),
        reduced,
    })
}
