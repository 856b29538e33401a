//! Value rules for numeric parameters, and the error that names the offending one.
//!
//! Validation never clamps: a bad value is reported with its full dotted name (the ROS 2
//! parameter name, e.g. `caliper.piston_diameter`) and the value itself.

/// A parameter that fails validation. Carries the dotted field name and the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("parameter `{field}` = {value}: {requirement}")]
    OutOfRange {
        field: String,
        value: f64,
        requirement: String,
    },
    #[error("parameter `{field}`: {message}")]
    Inconsistent { field: String, message: String },
}

/// What a numeric parameter must satisfy.
#[derive(Debug, Clone, Copy)]
pub enum Rule {
    /// Finite and > 0.
    Positive,
    /// Finite and >= 0.
    NonNegative,
    /// Finite (any sign).
    Finite,
    /// Finite and within the closed interval.
    Within(f64, f64),
}

/// Checks one value against a rule; `field` is the dotted parameter name.
pub fn check(field: &str, value: f64, rule: Rule) -> Result<(), ParamError> {
    let fail = |requirement: String| {
        Err(ParamError::OutOfRange {
            field: field.to_string(),
            value,
            requirement,
        })
    };
    if !value.is_finite() {
        return fail("must be a finite number".into());
    }
    match rule {
        Rule::Positive if value <= 0.0 => fail("must be > 0".into()),
        Rule::NonNegative if value < 0.0 => fail("must be >= 0".into()),
        Rule::Within(lo, hi) if !(lo..=hi).contains(&value) => {
            fail(format!("must be within [{lo}, {hi}]"))
        }
        _ => Ok(()),
    }
}

/// Joins a prefix and a field name into a dotted parameter name.
pub fn join(prefix: &str, field: &str) -> String {
    if prefix.is_empty() {
        field.to_string()
    } else {
        format!("{prefix}.{field}")
    }
}

/// Validates a list of `(field, value, rule)` under a prefix, stopping at the first error.
pub fn check_all(prefix: &str, items: &[(&str, f64, Rule)]) -> Result<(), ParamError> {
    items
        .iter()
        .try_for_each(|(f, v, r)| check(&join(prefix, f), *v, *r))
}

/// Something that can check its own values after deserialisation.
pub trait Validate {
    fn validate(&self) -> Result<(), ParamError>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_reject_what_they_say_and_name_the_field() {
        assert!(check("a", 1.0, Rule::Positive).is_ok());
        assert!(check("a", 0.0, Rule::NonNegative).is_ok());
        assert!(check("a", -3.0, Rule::Finite).is_ok());
        assert!(check("a", 2.0, Rule::Within(1.0, 2.0)).is_ok());
        for (value, rule) in [
            (0.0, Rule::Positive),
            (-1e-300, Rule::NonNegative),
            (f64::NAN, Rule::Finite),
            (f64::INFINITY, Rule::Positive),
            (2.5, Rule::Within(1.0, 2.0)),
        ] {
            let e = check("caliper.piston_mass", value, rule).unwrap_err();
            assert!(
                e.to_string().contains("`caliper.piston_mass`"),
                "{value} {rule:?}: {e}"
            );
        }
    }

    #[test]
    fn check_all_reports_the_first_failure_under_its_prefix() {
        let e = check_all(
            "disc",
            &[
                ("inertia", 1.0, Rule::Positive),
                ("radius", -1.0, Rule::Positive),
            ],
        )
        .unwrap_err();
        assert!(e.to_string().contains("`disc.radius` = -1"), "{e}");
        assert_eq!(join("", "x"), "x");
    }
}
