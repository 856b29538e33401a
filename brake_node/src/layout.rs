//! The layout of a container of brake units: how many one process hosts and the
//! namespace of each, `<ns>/car<c>/bogie<b>/disc<d>` (`container.*` parameters). The
//! composed units' container and the disturbance generator that drives it share it, so
//! they name the same units.

use brake_params::ParamError;
use serde::{Deserialize, Serialize};

/// How many units one process hosts (`container.*` parameters of `brake_unit` and
/// `brake_disturbance`): a container of `cars` x `bogies_per_car` x `discs_per_bogie` units on one DDS participant, each a
/// node of its own in `<ns>/car<c>/bogie<b>/disc<d>` (`<ns>`: the `__ns` given, else
/// none), stepped by `threads` loop threads on one real-time deadline. `cars` 0: one unit
/// in the node's own namespace (default `/brake`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContainerLayout {
    pub cars: u32,
    /// Number of the first car (a second container of the same train goes on from the
    /// last car of the first).
    pub first_car: u32,
    pub bogies_per_car: u32,
    pub discs_per_bogie: u32,
    /// Loop threads; 0: one per core, at most one per unit.
    pub threads: u32,
}

impl Default for ContainerLayout {
    fn default() -> Self {
        // A railway car: two bogies, two axles each, two discs per axle.
        Self {
            cars: 0,
            first_car: 1,
            bogies_per_car: 2,
            discs_per_bogie: 4,
            threads: 0,
        }
    }
}

/// Most units one container hosts.
pub const MAX_CONTAINER_UNITS: u32 = 4096;

impl ContainerLayout {
    /// The units' namespaces under `base` (the node's namespace when given, else `/`):
    /// `None` for a single unit in the node's own namespace (`cars` 0).
    pub fn namespaces(&self, base: Option<&str>) -> Option<Vec<String>> {
        if self.cars == 0 {
            return None;
        }
        let base = base.unwrap_or("").trim_end_matches('/');
        let mut v = Vec::new();
        for c in self.first_car..self.first_car + self.cars {
            for b in 1..=self.bogies_per_car {
                for d in 1..=self.discs_per_bogie {
                    v.push(format!("{base}/car{c}/bogie{b}/disc{d}"));
                }
            }
        }
        Some(v)
    }

    /// Units hosted (1 for `cars` 0).
    pub fn units(&self) -> u32 {
        if self.cars == 0 {
            1
        } else {
            self.cars * self.bogies_per_car * self.discs_per_bogie
        }
    }

    /// Loop threads for `cores` cores: `threads`, or one per core, never more than units.
    pub fn loop_threads(&self, cores: usize) -> usize {
        let want = if self.threads == 0 {
            cores
        } else {
            self.threads as usize
        };
        want.clamp(1, self.units() as usize)
    }

    /// Checks the layout; a container (`cars` > 0) runs in real time only.
    pub fn validate(&self, mode: crate::timing::TimingMode) -> Result<(), ParamError> {
        let bad = |field: &str, message: String| ParamError::Inconsistent {
            field: format!("container.{field}"),
            message,
        };
        if self.cars > 0 {
            if self.bogies_per_car == 0 || self.bogies_per_car > 8 {
                return Err(bad(
                    "bogies_per_car",
                    format!("{} is not within 1..=8", self.bogies_per_car),
                ));
            }
            if self.discs_per_bogie == 0 || self.discs_per_bogie > 16 {
                return Err(bad(
                    "discs_per_bogie",
                    format!("{} is not within 1..=16", self.discs_per_bogie),
                ));
            }
            let units = u64::from(self.cars)
                * u64::from(self.bogies_per_car)
                * u64::from(self.discs_per_bogie);
            if units > u64::from(MAX_CONTAINER_UNITS) {
                return Err(bad(
                    "cars",
                    format!(
                        "{units} units, more than the {MAX_CONTAINER_UNITS} one container hosts"
                    ),
                ));
            }
            if self.first_car.checked_add(self.cars).is_none() {
                return Err(bad("first_car", format!("{} overflows", self.first_car)));
            }
            if mode == crate::timing::TimingMode::Lockstep {
                return Err(bad(
                    "cars",
                    "a container steps its units in real time (node.mode: real_time); a lockstep unit runs one per process".into(),
                ));
            }
        }
        if self.threads > 256 {
            return Err(bad("threads", format!("{} is more than 256", self.threads)));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_container_names_its_units_by_car_bogie_and_disc() {
        let c = ContainerLayout {
            cars: 2,
            first_car: 3,
            ..Default::default()
        };
        let ns = c.namespaces(None).unwrap();
        assert_eq!(ns.len(), 16);
        assert_eq!(c.units(), 16);
        assert_eq!(ns[0], "/car3/bogie1/disc1");
        assert_eq!(ns[15], "/car4/bogie2/disc4");
        assert_eq!(
            c.namespaces(Some("/train7/"))
                .unwrap()
                .first()
                .map(String::as_str),
            Some("/train7/car3/bogie1/disc1")
        );
        assert_eq!(ContainerLayout::default().namespaces(Some("/x")), None);
        assert_eq!(c.loop_threads(2), 2);
        let one = ContainerLayout::default();
        assert_eq!(one.loop_threads(8), 1, "never more threads than units");
    }
}
