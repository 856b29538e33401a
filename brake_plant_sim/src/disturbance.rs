//! Disturbance and command profiles: functions of time (and, for mu, of speed and disc
//! temperature) that scenarios compose. Deterministic: the random walk is seeded and
//! evaluating the same times gives the same values bit for bit.

use crate::params::{check, join, ParamError, Rule};
use crate::rng::SplitMix64;
use serde::{Deserialize, Serialize};

/// A signal over time. Units are those of the quantity it drives (N, 1, m, rad/s, N m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Profile {
    /// Always `value`.
    Constant { value: f64 },
    /// `before` until `time` [s], then `after`.
    Step { time: f64, before: f64, after: f64 },
    /// Zero-order hold through `[t, value]` points (sorted by t); before the first: its value.
    Steps { points: Vec<[f64; 2]> },
    /// Linear from `from` to `to` between `start_time` and `start_time + duration` [s].
    Ramp {
        start_time: f64,
        duration: f64,
        from: f64,
        to: f64,
    },
    /// Linear interpolation through `[t, value]` points; held beyond the ends.
    Piecewise { points: Vec<[f64; 2]> },
    /// `offset + amplitude sin(2 pi frequency (t - start_time) + phase)` from `start_time`.
    Sinusoid {
        offset: f64,
        amplitude: f64,
        /// [Hz]
        frequency: f64,
        /// [rad]
        #[serde(default)]
        phase: f64,
        /// [s]
        #[serde(default)]
        start_time: f64,
    },
    /// Seeded Gaussian random walk, `sigma` per sqrt(second), sampled every
    /// `sample_period` [s], linearly interpolated, reflected at `min`/`max`.
    RandomWalk {
        initial: f64,
        sigma: f64,
        sample_period: f64,
        min: f64,
        max: f64,
        seed: u64,
    },
    /// `base + speed_coefficient (v - reference_speed) + temperature_coefficient (T -
    /// reference_temperature)`, v the vehicle speed [m/s], T the disc temperature [K].
    SpeedTemperature {
        base: f64,
        speed_coefficient: f64,
        reference_speed: f64,
        temperature_coefficient: f64,
        reference_temperature: f64,
    },
    /// Sum of the listed profiles.
    Sum(Vec<Profile>),
}

impl Default for Profile {
    fn default() -> Self {
        Profile::Constant { value: 0.0 }
    }
}

impl Profile {
    /// Whether the profile depends on the plant's state (speed, temperature) besides time.
    pub fn uses_context(&self) -> bool {
        match self {
            Profile::SpeedTemperature { .. } => true,
            Profile::Sum(parts) => parts.iter().any(Profile::uses_context),
            _ => false,
        }
    }

    /// The same profile with every random walk's seed mixed with `salt`: the walk of
    /// another unit, as deterministic as the first. Salt 0 keeps the profile as it is.
    pub fn reseeded(&self, salt: u64) -> Profile {
        match self {
            _ if salt == 0 => self.clone(),
            Profile::RandomWalk {
                initial,
                sigma,
                sample_period,
                min,
                max,
                seed,
            } => Profile::RandomWalk {
                initial: *initial,
                sigma: *sigma,
                sample_period: *sample_period,
                min: *min,
                max: *max,
                seed: SplitMix64::new(seed ^ salt.rotate_left(32)).next_u64(),
            },
            Profile::Sum(parts) => Profile::Sum(parts.iter().map(|p| p.reseeded(salt)).collect()),
            other => other.clone(),
        }
    }
}

/// What a profile may depend on besides time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SampleContext {
    /// Vehicle speed [m/s].
    pub speed: f64,
    /// Disc temperature [K].
    pub temperature: f64,
}

/// Most `[t, value]` points one `steps` or `piecewise` profile may have: a 100 s profile at
/// 1 ms resolution. Lookup is a binary search, so the bound is about memory and load time.
pub const MAX_PROFILE_POINTS: usize = 100_000;

fn check_points(prefix: &str, points: &[[f64; 2]]) -> Result<(), ParamError> {
    if points.len() > MAX_PROFILE_POINTS {
        return Err(ParamError::Inconsistent {
            field: join(prefix, "points"),
            message: format!(
                "{} points is more than the limit of {MAX_PROFILE_POINTS}",
                points.len()
            ),
        });
    }
    if points.is_empty() {
        return Err(ParamError::Inconsistent {
            field: join(prefix, "points"),
            message: "needs at least one [t, value] point".into(),
        });
    }
    for (i, p) in points.iter().enumerate() {
        check(
            &format!("{}[{i}][0]", join(prefix, "points")),
            p[0],
            Rule::Finite,
        )?;
        check(
            &format!("{}[{i}][1]", join(prefix, "points")),
            p[1],
            Rule::Finite,
        )?;
        if i > 0 && p[0] < points[i - 1][0] {
            return Err(ParamError::Inconsistent {
                field: format!("{}[{i}][0]", join(prefix, "points")),
                message: format!(
                    "time {} s is before the previous point's {} s",
                    p[0],
                    points[i - 1][0]
                ),
            });
        }
    }
    Ok(())
}

impl Profile {
    /// Checks the profile's own fields; `prefix` is its dotted path in the file.
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        match self {
            Profile::Constant { value } => {
                check(&join(prefix, "constant.value"), *value, Rule::Finite)
            }
            Profile::Step {
                time,
                before,
                after,
            } => {
                let p = join(prefix, "step");
                check(&join(&p, "time"), *time, Rule::NonNegative)?;
                check(&join(&p, "before"), *before, Rule::Finite)?;
                check(&join(&p, "after"), *after, Rule::Finite)
            }
            Profile::Steps { points } => check_points(&join(prefix, "steps"), points),
            Profile::Piecewise { points } => check_points(&join(prefix, "piecewise"), points),
            Profile::Ramp {
                start_time,
                duration,
                from,
                to,
            } => {
                let p = join(prefix, "ramp");
                check(&join(&p, "start_time"), *start_time, Rule::NonNegative)?;
                check(&join(&p, "duration"), *duration, Rule::Positive)?;
                check(&join(&p, "from"), *from, Rule::Finite)?;
                check(&join(&p, "to"), *to, Rule::Finite)
            }
            Profile::Sinusoid {
                offset,
                amplitude,
                frequency,
                phase,
                start_time,
            } => {
                let p = join(prefix, "sinusoid");
                check(&join(&p, "offset"), *offset, Rule::Finite)?;
                check(&join(&p, "amplitude"), *amplitude, Rule::Finite)?;
                check(&join(&p, "frequency"), *frequency, Rule::Within(0.0, 1e5))?;
                check(&join(&p, "phase"), *phase, Rule::Finite)?;
                check(&join(&p, "start_time"), *start_time, Rule::NonNegative)
            }
            Profile::RandomWalk {
                initial,
                sigma,
                sample_period,
                min,
                max,
                ..
            } => {
                let p = join(prefix, "random_walk");
                check(&join(&p, "sigma"), *sigma, Rule::NonNegative)?;
                check(
                    &join(&p, "sample_period"),
                    *sample_period,
                    Rule::Within(1e-6, 1e6),
                )?;
                check(&join(&p, "min"), *min, Rule::Finite)?;
                check(&join(&p, "max"), *max, Rule::Finite)?;
                if min >= max {
                    return Err(ParamError::Inconsistent {
                        field: join(&p, "max"),
                        message: format!("max {max} must exceed min {min}"),
                    });
                }
                check(&join(&p, "initial"), *initial, Rule::Within(*min, *max))
            }
            Profile::SpeedTemperature {
                base,
                speed_coefficient,
                reference_speed,
                temperature_coefficient,
                reference_temperature,
            } => {
                let p = join(prefix, "speed_temperature");
                check(&join(&p, "base"), *base, Rule::Finite)?;
                check(
                    &join(&p, "speed_coefficient"),
                    *speed_coefficient,
                    Rule::Finite,
                )?;
                check(&join(&p, "reference_speed"), *reference_speed, Rule::Finite)?;
                check(
                    &join(&p, "temperature_coefficient"),
                    *temperature_coefficient,
                    Rule::Finite,
                )?;
                check(
                    &join(&p, "reference_temperature"),
                    *reference_temperature,
                    Rule::Positive,
                )
            }
            Profile::Sum(parts) => parts
                .iter()
                .enumerate()
                .try_for_each(|(i, part)| part.validate(&format!("{}[{i}]", join(prefix, "sum")))),
        }
    }

    /// Bounds of the values the profile can take, where they follow from the file alone.
    pub fn bounds(&self) -> Option<(f64, f64)> {
        let span = |a: f64, b: f64| Some((a.min(b), a.max(b)));
        match self {
            Profile::Constant { value } => span(*value, *value),
            Profile::Step { before, after, .. } => span(*before, *after),
            Profile::Ramp { from, to, .. } => span(*from, *to),
            Profile::Steps { points } | Profile::Piecewise { points } => {
                let lo = points.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
                let hi = points
                    .iter()
                    .map(|p| p[1])
                    .fold(f64::NEG_INFINITY, f64::max);
                Some((lo, hi))
            }
            Profile::Sinusoid {
                offset, amplitude, ..
            } => Some((offset - amplitude.abs(), offset + amplitude.abs())),
            Profile::RandomWalk { min, max, .. } => Some((*min, *max)),
            Profile::SpeedTemperature { .. } => None,
            Profile::Sum(parts) => parts.iter().try_fold((0.0, 0.0), |(lo, hi), p| {
                p.bounds().map(|(a, b)| (lo + a, hi + b))
            }),
        }
    }

    /// Checks that every value the profile can take lies in `[lo, hi]` (where knowable).
    pub fn validate_within(&self, prefix: &str, lo: f64, hi: f64) -> Result<(), ParamError> {
        self.validate(prefix)?;
        match self.bounds() {
            Some((a, b)) if a < lo || b > hi => Err(ParamError::Inconsistent {
                field: prefix.to_string(),
                message: format!("profile spans [{a}, {b}], outside the allowed [{lo}, {hi}]"),
            }),
            _ => Ok(()),
        }
    }

    /// A stateful sampler (random walks keep their generator).
    pub fn sampler(&self) -> ProfileSampler {
        ProfileSampler::new(self)
    }
}

fn interpolate(points: &[[f64; 2]], t: f64) -> f64 {
    let i = points.partition_point(|p| p[0] <= t);
    if i == 0 {
        return points[0][1];
    }
    if i == points.len() {
        return points[i - 1][1];
    }
    let (a, b) = (points[i - 1], points[i]);
    if b[0] == a[0] {
        return b[1];
    }
    a[1] + (b[1] - a[1]) * (t - a[0]) / (b[0] - a[0])
}

fn hold(points: &[[f64; 2]], t: f64) -> f64 {
    let i = points.partition_point(|p| p[0] <= t);
    points[i.saturating_sub(1)][1]
}

/// Random-walk state: the walk's values at sample indices `index` and `index + 1`.
#[derive(Debug, Clone)]
struct WalkState {
    rng: SplitMix64,
    index: u64,
    current: f64,
    next: f64,
}

impl WalkState {
    /// The walk at sample index 0, straight from its seed.
    fn fresh(p: &Profile) -> Self {
        let Profile::RandomWalk { initial, seed, .. } = p else {
            unreachable!("WalkState::fresh is only called for random walks")
        };
        let mut rng = SplitMix64::new(*seed);
        let next = walk_increment(p, &mut rng, *initial);
        Self {
            rng,
            index: 0,
            current: *initial,
            next,
        }
    }
}

/// Evaluates a [`Profile`]; holds random-walk state so sampling is O(1) per step.
#[derive(Debug, Clone)]
pub struct ProfileSampler {
    profile: Profile,
    walks: Vec<WalkState>,
}

impl ProfileSampler {
    fn new(profile: &Profile) -> Self {
        let mut s = Self {
            profile: profile.clone(),
            walks: Vec::new(),
        };
        s.reset();
        s
    }

    /// Restarts random walks from their seeds (evaluating earlier times does this itself).
    pub fn reset(&mut self) {
        self.walks.clear();
        fn collect(p: &Profile, out: &mut Vec<WalkState>) {
            match p {
                Profile::RandomWalk { .. } => out.push(WalkState::fresh(p)),
                Profile::Sum(parts) => parts.iter().for_each(|q| collect(q, out)),
                _ => {}
            }
        }
        collect(&self.profile, &mut self.walks);
    }

    /// Value at time `t` [s].
    pub fn sample(&mut self, t: f64, ctx: &SampleContext) -> f64 {
        let mut walk = 0;
        let profile = std::mem::take(&mut self.profile);
        let v = self.eval(&profile, t, ctx, &mut walk);
        self.profile = profile;
        v
    }

    fn eval(&mut self, p: &Profile, t: f64, ctx: &SampleContext, walk: &mut usize) -> f64 {
        match p {
            Profile::Constant { value } => *value,
            Profile::Step {
                time,
                before,
                after,
            } => {
                if t < *time {
                    *before
                } else {
                    *after
                }
            }
            Profile::Steps { points } => hold(points, t),
            Profile::Piecewise { points } => interpolate(points, t),
            Profile::Ramp {
                start_time,
                duration,
                from,
                to,
            } => {
                let r = ((t - start_time) / duration).clamp(0.0, 1.0);
                from + (to - from) * r
            }
            Profile::Sinusoid {
                offset,
                amplitude,
                frequency,
                phase,
                start_time,
            } => {
                if t < *start_time {
                    *offset
                } else {
                    offset
                        + amplitude
                            * (std::f64::consts::TAU * frequency * (t - start_time) + phase).sin()
                }
            }
            Profile::RandomWalk { sample_period, .. } => {
                let k = (t.max(0.0) / sample_period).floor() as u64;
                let idx = *walk;
                *walk += 1;
                if k < self.walks[idx].index {
                    self.walks[idx] = WalkState::fresh(p);
                }
                let w = &mut self.walks[idx];
                while w.index < k {
                    w.current = w.next;
                    w.next = walk_increment(p, &mut w.rng, w.current);
                    w.index += 1;
                }
                let frac = t.max(0.0) / sample_period - k as f64;
                w.current + (w.next - w.current) * frac
            }
            Profile::SpeedTemperature {
                base,
                speed_coefficient,
                reference_speed,
                temperature_coefficient,
                reference_temperature,
            } => {
                base + speed_coefficient * (ctx.speed - reference_speed)
                    + temperature_coefficient * (ctx.temperature - reference_temperature)
            }
            Profile::Sum(parts) => parts.iter().map(|q| self.eval(q, t, ctx, walk)).sum(),
        }
    }
}

/// One step of a random walk, reflected into [min, max].
fn walk_increment(p: &Profile, rng: &mut SplitMix64, x: f64) -> f64 {
    let Profile::RandomWalk {
        sigma,
        sample_period,
        min,
        max,
        ..
    } = p
    else {
        unreachable!("walk_increment is only called for random walks")
    };
    let mut y = x + sigma * sample_period.sqrt() * rng.next_standard_normal();
    let span = max - min;
    // Reflect (possibly several times for huge steps) so the walk stays in bounds.
    for _ in 0..64 {
        if y < *min {
            y = 2.0 * min - y;
        } else if y > *max {
            y = 2.0 * max - y;
        } else {
            return y;
        }
    }
    min + (y - min).rem_euclid(span)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(p: &Profile, t: f64) -> f64 {
        p.sampler().sample(t, &SampleContext::default())
    }

    #[test]
    fn ramp_interpolates_and_holds_its_ends() {
        let p = Profile::Ramp {
            start_time: 1.0,
            duration: 5.0,
            from: 0.38,
            to: 0.28,
        };
        assert_eq!(at(&p, 0.0), 0.38);
        assert!((at(&p, 3.5) - 0.33).abs() < 1e-15);
        assert_eq!(at(&p, 9.0), 0.28);
    }

    #[test]
    fn random_walk_is_reproducible_bounded_and_rewindable() {
        let p = Profile::RandomWalk {
            initial: 0.35,
            sigma: 0.05,
            sample_period: 0.01,
            min: 0.2,
            max: 0.5,
            seed: 42,
        };
        let mut a = p.sampler();
        let mut b = p.sampler();
        let ctx = SampleContext::default();
        let first: Vec<f64> = (0..2000)
            .map(|i| a.sample(i as f64 * 0.003, &ctx))
            .collect();
        for (i, v) in first.iter().enumerate() {
            assert_eq!(v.to_bits(), b.sample(i as f64 * 0.003, &ctx).to_bits());
            assert!((0.2..=0.5).contains(v));
        }
        // Going back in time regenerates the same walk.
        assert_eq!(
            a.sample(100.0 * 0.003, &ctx).to_bits(),
            first[100].to_bits()
        );
        assert!(
            first.iter().any(|v| (v - 0.35).abs() > 0.01),
            "walk never moved"
        );
    }

    #[test]
    fn sum_and_bounds_compose() {
        let p = Profile::Sum(vec![
            Profile::Constant { value: 0.3 },
            Profile::Sinusoid {
                offset: 0.0,
                amplitude: 0.02,
                frequency: 1.0,
                phase: 0.0,
                start_time: 0.0,
            },
        ]);
        assert!((at(&p, 0.25) - 0.32).abs() < 1e-12);
        let (lo, hi) = p.bounds().unwrap();
        assert!((lo - 0.28).abs() < 1e-12 && (hi - 0.32).abs() < 1e-12);
    }

    #[test]
    fn speed_temperature_friction_depends_on_context() {
        let p = Profile::SpeedTemperature {
            base: 0.38,
            speed_coefficient: -0.002,
            reference_speed: 0.0,
            temperature_coefficient: -0.0005,
            reference_temperature: 293.15,
        };
        let mut s = p.sampler();
        let v = s.sample(
            0.0,
            &SampleContext {
                speed: 20.0,
                temperature: 393.15,
            },
        );
        assert!((v - (0.38 - 0.04 - 0.05)).abs() < 1e-12, "{v}");
    }
}
