//! The parameters a tuning searches: TOML keys of a cueing configuration with their ranges, read
//! and written on the configuration's TOML tree, and the default set per washout.

use toml::Value;

/// One searched key: `translational.hp_omega[1]`, between `lo` and `hi`, on a log scale or not.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    /// Dotted key, with an index for an array entry.
    pub key: String,
    /// Smallest value searched.
    pub lo: f64,
    /// Largest value searched.
    pub hi: f64,
    /// Searched on a log scale (for rates, frequencies and weights that span decades).
    pub log: bool,
}

/// A parameter that cannot be searched.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ParameterError {
    /// `--parameter` text that is not `KEY=LO..HI` or `KEY=LO..HI:log`.
    #[error(
        "parameter `{text}`: expected KEY=LO..HI or KEY=LO..HI:log (e.g. tilt.rate_limit_deg_s=1..10)"
    )]
    Syntax {
        /// What was given (its first 80 characters).
        text: String,
    },
    /// The range is empty, not finite, or not positive on a log scale.
    #[error("parameter {key}: range [{lo}, {hi}] {why}")]
    Range {
        /// The key.
        key: String,
        /// Its lower end.
        lo: f64,
        /// Its upper end.
        hi: f64,
        /// What is wrong.
        why: &'static str,
    },
    /// The configuration has no number at the key.
    #[error("parameter {key}: the configuration has no number there")]
    NoSuchKey {
        /// The key.
        key: String,
    },
}

impl Parameter {
    /// Parses `KEY=LO..HI` or `KEY=LO..HI:log`.
    pub fn parse(text: &str) -> Result<Self, ParameterError> {
        let syntax = || ParameterError::Syntax {
            text: text.chars().take(80).collect(),
        };
        let (key, range) = text.split_once('=').ok_or_else(syntax)?;
        let (range, log) = match range.strip_suffix(":log") {
            Some(range) => (range, true),
            None => (range, false),
        };
        let (lo, hi) = range.split_once("..").ok_or_else(syntax)?;
        let number = |s: &str| s.trim().parse::<f64>().map_err(|_| syntax());
        let parameter = Self {
            key: key.trim().to_owned(),
            lo: number(lo)?,
            hi: number(hi)?,
            log,
        };
        parameter.check()?;
        Ok(parameter)
    }

    /// Checks the range.
    pub fn check(&self) -> Result<(), ParameterError> {
        let range = |why| ParameterError::Range {
            key: self.key.clone(),
            lo: self.lo,
            hi: self.hi,
            why,
        };
        if self.key.is_empty() {
            return Err(ParameterError::Syntax {
                text: String::new(),
            });
        }
        if !(self.lo.is_finite() && self.hi.is_finite() && self.lo < self.hi) {
            return Err(range("must be finite with LO < HI"));
        }
        if self.log && self.lo <= 0.0 {
            return Err(range("must be > 0 on a log scale"));
        }
        Ok(())
    }

    /// The value at `u` ∈ [0, 1] of the range.
    pub fn value_at(&self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        if self.log {
            (self.lo.ln() + u * (self.hi.ln() - self.lo.ln())).exp()
        } else {
            self.lo + u * (self.hi - self.lo)
        }
    }

    /// Where `value` sits in the range, in [0, 1].
    pub fn position_of(&self, value: f64) -> f64 {
        let u = if self.log {
            (value.max(self.lo).ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln())
        } else {
            (value - self.lo) / (self.hi - self.lo)
        };
        u.clamp(0.0, 1.0)
    }
}

/// `table.key[3]` → `["table", "key"]` and `Some(3)`.
fn split(key: &str) -> (Vec<&str>, Option<usize>) {
    let (path, index) = match key.strip_suffix(']').and_then(|k| k.rsplit_once('[')) {
        Some((path, index)) => (path, index.parse().ok()),
        None => (key, None),
    };
    (path.split('.').collect(), index)
}

fn slot<'a>(tree: &'a mut Value, key: &str) -> Option<&'a mut Value> {
    let (path, index) = split(key);
    let mut at = tree;
    for part in path {
        at = at.as_table_mut()?.get_mut(part)?;
    }
    match index {
        Some(i) => at.as_array_mut()?.get_mut(i),
        None => Some(at),
    }
}

/// The number at `key` of a configuration's TOML tree.
pub fn get(tree: &Value, key: &str) -> Option<f64> {
    let mut copy = tree.clone();
    match slot(&mut copy, key)? {
        Value::Float(v) => Some(*v),
        Value::Integer(v) => Some(*v as f64),
        _ => None,
    }
}

/// Sets the number at `key`, rounded to an integer when `integer` (a key such as
/// `solver.max_iterations`, which a fraction would not parse as).
pub fn set(tree: &mut Value, key: &str, value: f64, integer: bool) -> Result<(), ParameterError> {
    match slot(tree, key) {
        Some(v @ (Value::Float(_) | Value::Integer(_))) => {
            *v = if integer {
                Value::Integer(value.round() as i64)
            } else {
                Value::Float(value)
            };
            Ok(())
        }
        _ => Err(ParameterError::NoSuchKey { key: key.into() }),
    }
}

/// Whether `key` takes integers only: it holds an integer, and the configuration does not parse
/// with a fraction there (`parses` reads a TOML tree).
pub fn is_integer(tree: &Value, key: &str, parses: impl Fn(&Value) -> bool) -> bool {
    let mut probe = tree.clone();
    match slot(&mut probe, key) {
        Some(v @ Value::Integer(_)) => {
            let Value::Integer(i) = *v else {
                return false;
            };
            *v = Value::Float(i as f64 + 0.5);
            !parses(&probe)
        }
        _ => false,
    }
}

fn range(key: impl Into<String>, lo: f64, hi: f64, log: bool) -> Parameter {
    Parameter {
        key: key.into(),
        lo,
        hi,
        log,
    }
}

fn per_axis(key: &str, axes: usize, lo: f64, hi: f64, log: bool) -> Vec<Parameter> {
    (0..axes)
        .map(|i| range(format!("{key}[{i}]"), lo, hi, log))
        .collect()
}

/// The parameters searched by default for a washout (its `algorithm`): the scales and break
/// frequencies of the filter washouts, the weights and workspace shares of the model-predictive
/// one. Keys the configuration does not have (a classical washout without tilt) are left out.
pub fn defaults(algorithm: &str, tree: &Value) -> Vec<Parameter> {
    let candidates: Vec<Parameter> = match algorithm {
        "classical" => [
            per_axis("translational.scale", 3, 0.1, 1.0, false),
            per_axis("translational.limit", 3, 0.5, 10.0, true),
            per_axis("translational.hp_omega", 3, 0.3, 10.0, true),
            per_axis("translational.hp_zeta", 3, 0.5, 1.5, false),
            per_axis("tilt.lp_omega", 2, 0.3, 10.0, true),
            per_axis("tilt.lp_zeta", 2, 0.5, 1.5, false),
            vec![range("tilt.rate_limit_deg_s", 1.0, 10.0, false)],
            per_axis("rotational.scale", 3, 0.1, 1.0, false),
            per_axis("rotational.hp_omega", 3, 0.3, 10.0, true),
        ]
        .concat(),
        "coordinated" => [
            per_axis("force.scale", 3, 0.1, 1.0, false),
            per_axis("force.limit", 3, 0.5, 5.0, true),
            vec![range("normal.hp_omega", 0.3, 10.0, true)],
            per_axis("rotational.scale", 3, 0.1, 1.0, false),
        ]
        .concat(),
        "adaptive" => [
            per_axis("input_conditioning.scale", 6, 0.1, 1.0, false),
            vec![
                range("longitudinal.position_penalty", 0.01, 10.0, true),
                range("lateral.position_penalty", 0.01, 10.0, true),
            ],
        ]
        .concat(),
        "spherical" => [
            per_axis("force.scale", 3, 0.1, 1.0, false),
            vec![
                range("coordination.tilt_rate_limit_deg_s", 1.0, 25.0, false),
                range("cab_yaw.hp_omega", 0.05, 2.0, true),
            ],
        ]
        .concat(),
        "mpc" => [
            vec![range("limit_share", 0.5, 1.0, false)],
            per_axis("workspace_weights", 6, 0.02, 1.0, true),
            per_axis("weights.perceived_force", 3, 0.1, 10.0, true),
            per_axis("weights.perceived_rate", 3, 0.1, 10.0, true),
            per_axis("weights.position", 6, 1e-3, 10.0, true),
            per_axis("weights.acceleration", 6, 1e-5, 0.1, true),
        ]
        .concat(),
        _ => Vec::new(),
    };
    candidates
        .into_iter()
        .filter(|p| get(tree, &p.key).is_some())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_parameter_parses_with_its_scale() {
        assert_eq!(
            Parameter::parse("tilt.lp_omega[1]=0.5..8:log"),
            Ok(range("tilt.lp_omega[1]", 0.5, 8.0, true))
        );
        assert_eq!(
            Parameter::parse("tilt.rate_limit_deg_s = 1 .. 10"),
            Ok(range("tilt.rate_limit_deg_s", 1.0, 10.0, false))
        );
        assert!(matches!(
            Parameter::parse("tilt.rate_limit_deg_s"),
            Err(ParameterError::Syntax { .. })
        ));
        assert!(matches!(
            Parameter::parse("a=0..1:log"),
            Err(ParameterError::Range { .. })
        ));
        assert!(matches!(
            Parameter::parse("a=2..1"),
            Err(ParameterError::Range { .. })
        ));
    }

    #[test]
    fn values_map_to_positions_and_back() {
        for p in [range("a", 0.3, 10.0, true), range("b", -1.0, 3.0, false)] {
            for u in [0.0, 0.25, 0.5, 1.0] {
                assert!((p.position_of(p.value_at(u)) - u).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn keys_are_read_and_written_in_tables_and_arrays() {
        let mut tree: Value = toml::from_str(
            "algorithm = \"classical\"\n[tilt]\nrate_limit_deg_s = 3\nlp_omega = [2.0, 7.0]\n",
        )
        .expect("toml");
        assert_eq!(get(&tree, "tilt.lp_omega[1]"), Some(7.0));
        assert_eq!(get(&tree, "tilt.rate_limit_deg_s"), Some(3.0));
        set(&mut tree, "tilt.lp_omega[1]", 4.5, false).expect("set");
        assert_eq!(get(&tree, "tilt.lp_omega[1]"), Some(4.5));
        assert_eq!(
            set(&mut tree, "tilt.lp_omega[2]", 1.0, false),
            Err(ParameterError::NoSuchKey {
                key: "tilt.lp_omega[2]".into()
            })
        );
        assert_eq!(get(&tree, "algorithm"), None);
        set(&mut tree, "tilt.rate_limit_deg_s", 4.6, true).expect("set");
        assert_eq!(tree["tilt"]["rate_limit_deg_s"], Value::Integer(5));
        // A number written as an integer that takes fractions is searched as one.
        assert!(!is_integer(&tree, "tilt.rate_limit_deg_s", |_| true));
        assert!(is_integer(&tree, "tilt.rate_limit_deg_s", |t| {
            !t["tilt"]["rate_limit_deg_s"].is_float()
        }));
    }
}
