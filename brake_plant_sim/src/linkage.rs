//! Planar linkage of caliper, pivot bearing and support arm (fig. 3), giving the force
//! ratio `alpha = F_S / F_R` (eq. 2) as a function of suspension travel dy and support-arm
//! length change dx.
//!
//! Geometry (bogie frame): the caliper turns about the pivot bearing P. The support arm is a
//! two-force member between joint A on the caliper and joint B on the bogie; a length
//! change dx turns the caliper by the angle that keeps |A(theta) - B| = L0 + dx. The
//! suspension moves the disc centre to (0, dy) relative to the bogie. The friction force
//! acts at the pad centre C, tangential to the disc (perpendicular to C - O). Moment
//! balance of the caliper about P: `F_R h_R = F_S h_S`, so `alpha = h_R / h_S` with h_R the
//! lever of the friction force and h_S the lever of the arm about P. Reversing the
//! rotation reverses F_R and hence F_S (pulling <-> pushing); |alpha| is unchanged.

use crate::params::LinkageParams;
use nalgebra::{Rotation2, Vector2};
use serde::{Deserialize, Serialize};

/// Solved pose of the linkage at one (dy, dx).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LinkagePose {
    /// Force ratio alpha = F_S / F_R [1].
    pub alpha: f64,
    /// Friction radius: distance of the pad centre from the disc centre [m].
    pub friction_radius: f64,
    /// Caliper rotation about the pivot caused by dx [rad].
    pub caliper_angle: f64,
}

/// Why a pose cannot be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinkageError {
    #[error("support arm length change dx = {dx} m cannot be reached by turning the caliper")]
    Unreachable { dx: f64 },
    #[error("linkage is singular at dy = {dy} m, dx = {dx} m (arm line passes through the pivot)")]
    Singular { dy: f64, dx: f64 },
}

#[derive(Debug, Clone)]
pub struct Linkage {
    pivot: Vector2<f64>,
    pad: Vector2<f64>,
    arm_a: Vector2<f64>,
    arm_b: Vector2<f64>,
    arm_length: f64,
}

fn v(p: [f64; 2]) -> Vector2<f64> {
    Vector2::new(p[0], p[1])
}

fn cross(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

impl Linkage {
    pub fn new(p: &LinkageParams) -> Self {
        let arm_a = v(p.arm_caliper_joint);
        let arm_b = v(p.arm_bogie_joint);
        Self {
            pivot: v(p.pivot),
            pad: v(p.pad_centre),
            arm_length: (arm_b - arm_a).norm(),
            arm_a,
            arm_b,
        }
    }

    /// Caliper angle theta with |R(theta)(A - P) + P - B| = L0 + dx, the root nearest 0.
    ///
    /// Closed form: with a = A - P, b = B - P, |R a - b|^2 = |a|^2 + |b|^2 - 2|a||b| cos(phi)
    /// where phi is the angle between R a and b.
    fn caliper_angle(&self, dx: f64) -> Result<f64, LinkageError> {
        let a = self.arm_a - self.pivot;
        let b = self.arm_b - self.pivot;
        let (na, nb) = (a.norm(), b.norm());
        let l = self.arm_length + dx;
        let cos_phi = (na * na + nb * nb - l * l) / (2.0 * na * nb);
        if !(-1.0..=1.0).contains(&cos_phi) || l <= 0.0 {
            return Err(LinkageError::Unreachable { dx });
        }
        let phi0 = cross(&a, &b).atan2(a.dot(&b)); // signed angle from a to b
        let phi = cos_phi.acos();
        // R(theta) a makes angle phi0 - theta with b: theta = phi0 -/+ phi; take nearest 0.
        let t1 = phi0 - phi;
        let t2 = phi0 + phi;
        let wrap = |t: f64| {
            (t + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
        };
        let (t1, t2) = (wrap(t1), wrap(t2));
        Ok(if t1.abs() <= t2.abs() { t1 } else { t2 })
    }

    /// Solves the pose for suspension travel `dy` [m] and arm length change `dx` [m].
    pub fn pose(&self, dy: f64, dx: f64) -> Result<LinkagePose, LinkageError> {
        let theta = self.caliper_angle(dx)?;
        let rot = Rotation2::new(theta);
        let pad = self.pivot + rot * (self.pad - self.pivot);
        let arm_a = self.pivot + rot * (self.arm_a - self.pivot);
        let radius_vec = pad - Vector2::new(0.0, dy);
        let friction_radius = radius_vec.norm();
        let tangent = Vector2::new(-radius_vec.y, radius_vec.x) / friction_radius;
        let h_r = cross(&(pad - self.pivot), &tangent).abs();
        let arm_dir = (self.arm_b - arm_a).normalize();
        let h_s = cross(&(arm_a - self.pivot), &arm_dir).abs();
        if h_s < 1e-9 {
            return Err(LinkageError::Singular { dy, dx });
        }
        Ok(LinkagePose {
            alpha: h_r / h_s,
            friction_radius,
            caliper_angle: theta,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_length_change_leaves_caliper_unturned() {
        let l = Linkage::new(&LinkageParams::default());
        let pose = l.pose(0.0, 0.0).unwrap();
        assert!(pose.caliper_angle.abs() < 1e-12);
        assert!((pose.friction_radius - 0.247).abs() < 1e-12);
    }

    #[test]
    fn arm_length_is_kept_after_solving() {
        let p = LinkageParams::default();
        let l = Linkage::new(&p);
        for dx in [-0.01, -0.003, 0.004, 0.01] {
            let th = l.caliper_angle(dx).unwrap();
            let rot = Rotation2::new(th);
            let a = l.pivot + rot * (l.arm_a - l.pivot);
            let len = (l.arm_b - a).norm();
            assert!((len - (l.arm_length + dx)).abs() < 1e-12, "dx {dx}: {len}");
        }
    }

    #[test]
    fn unreachable_length_is_an_error() {
        let l = Linkage::new(&LinkageParams::default());
        assert!(matches!(
            l.pose(0.0, 5.0),
            Err(LinkageError::Unreachable { .. })
        ));
    }
}
