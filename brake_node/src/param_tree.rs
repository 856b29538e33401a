//! ROS 2 parameters backed by a node's serde config struct. Nested fields become dotted
//! parameter names (`spool.damping`); setting one rebuilds the struct from the edited tree
//! and validates it, so a rejected value leaves the old configuration in place.

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_yaml_ng::{Mapping, Value};

/// A scalar parameter value as ROS 2 types it.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    Bool(bool),
    Integer(i64),
    Double(f64),
    String(String),
    DoubleArray(Vec<f64>),
}

impl ParamValue {
    pub fn from_yaml(v: &Value) -> Option<Self> {
        match v {
            Value::Bool(b) => Some(Self::Bool(*b)),
            Value::Number(n) if n.is_i64() || n.is_u64() => n.as_i64().map(Self::Integer),
            Value::Number(n) => n.as_f64().map(Self::Double),
            Value::String(s) => Some(Self::String(s.clone())),
            Value::Sequence(s) => s
                .iter()
                .map(Value::as_f64)
                .collect::<Option<Vec<f64>>>()
                .map(Self::DoubleArray),
            _ => None,
        }
    }

    pub fn to_yaml(&self) -> Value {
        match self {
            Self::Bool(b) => Value::Bool(*b),
            Self::Integer(i) => Value::Number((*i).into()),
            Self::Double(d) => Value::Number((*d).into()),
            Self::String(s) => Value::String(s.clone()),
            Self::DoubleArray(a) => {
                Value::Sequence(a.iter().map(|d| Value::Number((*d).into())).collect())
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamSetError {
    #[error("no parameter `{0}`")]
    Unknown(String),
    #[error("parameter `{name}`: {message}")]
    Rejected { name: String, message: String },
    #[error("{message}")]
    Invalid { name: String, message: String },
}

/// The live parameter set of a node, as a YAML tree mirroring its config struct.
#[derive(Debug, Clone)]
pub struct ParamTree<T> {
    tree: Value,
    config: T,
    validate: fn(&T) -> Result<(), String>,
    /// Why sets that change a value are refused (parameters fixed while running).
    frozen: Option<String>,
}

fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, ParamValue)>) {
    match v {
        Value::Mapping(m) => {
            for (k, v) in m {
                if let Some(k) = k.as_str() {
                    let name = if prefix.is_empty() {
                        k.to_string()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    flatten(&name, v, out);
                }
            }
        }
        other => {
            if let Some(p) = ParamValue::from_yaml(other) {
                out.push((prefix.to_string(), p));
            }
        }
    }
}

fn slot<'a>(tree: &'a mut Value, name: &str) -> Option<&'a mut Value> {
    let mut cur = tree;
    for part in name.split('.') {
        cur = match cur {
            Value::Mapping(m) => m.get_mut(part)?,
            _ => return None,
        };
    }
    if matches!(cur, Value::Mapping(_)) {
        None
    } else {
        Some(cur)
    }
}

impl<T: Serialize + DeserializeOwned + Clone> ParamTree<T> {
    pub fn new(config: T, validate: fn(&T) -> Result<(), String>) -> Result<Self, String> {
        let tree = serde_yaml_ng::to_value(&config).map_err(|e| e.to_string())?;
        Ok(Self {
            tree,
            config,
            validate,
            frozen: None,
        })
    }

    /// Refuses every set that changes a value, with `reason`; re-setting the current value
    /// (as a node does when it declares its parameters) still succeeds.
    pub fn frozen(mut self, reason: &str) -> Self {
        self.frozen = Some(reason.to_string());
        self
    }

    pub fn config(&self) -> &T {
        &self.config
    }

    /// Every parameter, dotted name and value, in declaration order.
    pub fn list(&self) -> Vec<(String, ParamValue)> {
        let mut out = Vec::new();
        flatten("", &self.tree, &mut out);
        out
    }

    pub fn get(&self, name: &str) -> Option<ParamValue> {
        self.list()
            .into_iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v)
    }

    /// Sets one parameter. Integers are accepted where a double is expected (ROS clients
    /// often send `1500` for `1500.0`). On any error nothing changes.
    pub fn set(&mut self, name: &str, value: &ParamValue) -> Result<(), ParamSetError> {
        let mut tree = self.tree.clone();
        let target =
            slot(&mut tree, name).ok_or_else(|| ParamSetError::Unknown(name.to_string()))?;
        if let Some(reason) = &self.frozen {
            if ParamValue::from_yaml(target).as_ref() != Some(value) {
                return Err(ParamSetError::Rejected {
                    name: name.into(),
                    message: reason.clone(),
                });
            }
            return Ok(());
        }
        let new = match (&*target, value) {
            (Value::Number(n), ParamValue::Integer(i)) if n.is_f64() => {
                Value::Number((*i as f64).into())
            }
            _ => value.to_yaml(),
        };
        *target = new;
        let text = serde_yaml_ng::to_string(&tree).map_err(|e| ParamSetError::Rejected {
            name: name.into(),
            message: e.to_string(),
        })?;
        let config: T = serde_yaml_ng::with::singleton_map_recursive::deserialize(
            serde_yaml_ng::Deserializer::from_str(&text),
        )
        .map_err(|e: serde_yaml_ng::Error| ParamSetError::Rejected {
            name: name.into(),
            message: e.to_string(),
        })?;
        // Validation messages already name the offending field; keep them as they are.
        (self.validate)(&config).map_err(|message| ParamSetError::Invalid {
            name: name.into(),
            message,
        })?;
        self.tree = serde_yaml_ng::to_value(&config).unwrap_or(tree);
        self.config = config;
        Ok(())
    }

    /// Applies `-p name:=value` overrides in order; the first failure stops with its error.
    /// All overrides are applied before the config is validated once, so values that only
    /// fit together (a step and its substeps) can be given in any order.
    pub fn apply_overrides(&mut self, overrides: &[(String, Value)]) -> Result<(), ParamSetError> {
        let saved = (self.tree.clone(), self.config.clone());
        let validate = std::mem::replace(&mut self.validate, |_| Ok(()));
        let applied = overrides.iter().try_for_each(|(name, v)| {
            let p = ParamValue::from_yaml(v).ok_or_else(|| ParamSetError::Rejected {
                name: name.clone(),
                message: "not a scalar or number list".into(),
            })?;
            self.set(name, &p)
        });
        self.validate = validate;
        let checked = applied.and_then(|_| {
            (self.validate)(&self.config).map_err(|message| ParamSetError::Invalid {
                name: overrides.last().map(|o| o.0.clone()).unwrap_or_default(),
                message,
            })
        });
        if checked.is_err() {
            (self.tree, self.config) = saved;
        }
        checked
    }
}

/// An empty mapping (for configs that have no parameters).
pub fn empty() -> Value {
    Value::Mapping(Mapping::new())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        damping: f64,
        enabled: bool,
    }
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields, rename_all = "snake_case")]
    enum Mode {
        Hydromechanical,
        OpenLoop,
    }
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Cfg {
        mode: Mode,
        spool: Inner,
        point: [f64; 2],
    }

    fn tree() -> ParamTree<Cfg> {
        let cfg = Cfg {
            mode: Mode::Hydromechanical,
            spool: Inner {
                damping: 1650.0,
                enabled: true,
            },
            point: [0.1, 0.2],
        };
        ParamTree::new(cfg, |c| {
            if c.spool.damping < 0.0 {
                Err(format!("spool.damping = {} must be >= 0", c.spool.damping))
            } else {
                Ok(())
            }
        })
        .unwrap()
    }

    #[test]
    fn lists_dotted_names_and_sets_with_validation() {
        let mut t = tree();
        let names: Vec<String> = t.list().into_iter().map(|(n, _)| n).collect();
        assert_eq!(
            names,
            vec!["mode", "spool.damping", "spool.enabled", "point"]
        );
        t.set("spool.damping", &ParamValue::Integer(1500)).unwrap();
        assert_eq!(t.config().spool.damping, 1500.0);
        t.set("mode", &ParamValue::String("open_loop".into()))
            .unwrap();
        assert_eq!(t.config().mode, Mode::OpenLoop);
        // Rejected values leave the old configuration.
        assert!(matches!(
            t.set("spool.damping", &ParamValue::Double(-1.0)),
            Err(ParamSetError::Rejected { .. } | ParamSetError::Invalid { .. })
        ));
        assert!(matches!(
            t.set("mode", &ParamValue::String("turbo".into())),
            Err(ParamSetError::Rejected { .. } | ParamSetError::Invalid { .. })
        ));
        assert!(matches!(
            t.set("spool.enabled", &ParamValue::Double(2.0)),
            Err(ParamSetError::Rejected { .. } | ParamSetError::Invalid { .. })
        ));
        assert!(matches!(
            t.set("spool", &ParamValue::Double(2.0)),
            Err(ParamSetError::Unknown(_))
        ));
        assert!(matches!(
            t.set("nope", &ParamValue::Double(2.0)),
            Err(ParamSetError::Unknown(_))
        ));
        assert_eq!(t.config().spool.damping, 1500.0);
        assert_eq!(t.get("spool.damping"), Some(ParamValue::Double(1500.0)));
        assert_eq!(
            t.get("point"),
            Some(ParamValue::DoubleArray(vec![0.1, 0.2]))
        );
        // Overrides are validated together: here both must land before the check passes.
        let mut o = tree();
        let ov = |n: &str, v: f64| (n.to_string(), Value::Number(v.into()));
        assert!(o
            .apply_overrides(&[ov("spool.damping", -1.0), ov("spool.damping", 10.0)])
            .is_ok());
        assert_eq!(o.config().spool.damping, 10.0);
        assert!(o.apply_overrides(&[ov("spool.damping", -1.0)]).is_err());
        assert_eq!(
            o.config().spool.damping,
            10.0,
            "a failed override set leaves the old config"
        );
        let mut f = t.frozen("fixed while running");
        assert!(f.set("spool.damping", &ParamValue::Double(1500.0)).is_ok());
        assert!(matches!(
            f.set("spool.damping", &ParamValue::Double(1.0)),
            Err(ParamSetError::Rejected { .. } | ParamSetError::Invalid { .. })
        ));
    }
}
