//! Node parameters: a string map (`--param key=value`) with typed getters whose errors name
//! the parameter and the offending text.

use std::collections::BTreeMap;
use std::fmt;

/// A parameter that is missing or does not parse.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// `--param` text without `=`, or with an empty key.
    #[error("parameter '{0}': expected key=value")]
    Syntax(String),
    /// The value does not parse as the expected type.
    #[error("param '{key}': expected {expected}, got \"{value}\"")]
    Type {
        key: String,
        expected: &'static str,
        value: String,
    },
    /// A required parameter is absent.
    #[error("param '{0}': required but not given")]
    Missing(String),
    /// No setting of the node reads this parameter (a misspelt one would otherwise be
    /// silently ignored).
    #[error("param '{key}': unknown to this node; it reads: {known}")]
    Unknown { key: String, known: String },
}

/// Parameters `catena run` gives every node it launches; a node need not read them.
pub const LAUNCHER_PARAMS: &[&str] = &["world", "seed", "out", "dt_s", "participants", "realtime"];

/// Node parameters, sorted by key (deterministic iteration).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Params(BTreeMap<String, String>);

impl Params {
    pub fn new() -> Self {
        Self::default()
    }

    /// Parses `key=value` items (the value may contain further `=`); a later key overrides an
    /// earlier one.
    pub fn parse<I, S>(items: I) -> Result<Params, ParamError>
    where
        I: IntoIterator<Item = S>,
        S: AsRef<str>,
    {
        let mut p = Params::new();
        for item in items {
            let (k, v) = parse_pair(item.as_ref())?;
            p.0.insert(k, v);
        }
        Ok(p)
    }

    /// Sets `key` (overriding).
    pub fn set(&mut self, key: impl Into<String>, value: impl Into<String>) -> &mut Self {
        self.0.insert(key.into(), value.into());
        self
    }

    /// Builder form of [`Params::set`].
    pub fn with(mut self, key: impl Into<String>, value: impl Into<String>) -> Self {
        self.set(key, value);
        self
    }

    /// Copies every entry of `other` into `self` (other wins).
    pub fn merge(&mut self, other: &Params) {
        for (k, v) in &other.0 {
            self.0.insert(k.clone(), v.clone());
        }
    }

    pub fn get(&self, key: &str) -> Option<&str> {
        self.0.get(key).map(String::as_str)
    }

    pub fn contains(&self, key: &str) -> bool {
        self.0.contains_key(key)
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Entries in key order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &str)> {
        self.0.iter().map(|(k, v)| (k.as_str(), v.as_str()))
    }

    /// Fails on the first key (in key order) that is neither in `known` nor one of
    /// [`LAUNCHER_PARAMS`].
    pub fn check_known(&self, known: &[&str]) -> Result<(), ParamError> {
        match self
            .0
            .keys()
            .find(|k| !known.contains(&k.as_str()) && !LAUNCHER_PARAMS.contains(&k.as_str()))
        {
            Some(k) => Err(ParamError::Unknown {
                key: k.clone(),
                known: known.join(", "),
            }),
            None => Ok(()),
        }
    }

    /// `key=value` strings, in key order (the form `--param` takes).
    pub fn to_args(&self) -> Vec<String> {
        self.iter().map(|(k, v)| format!("{k}={v}")).collect()
    }

    /// A finite float.
    pub fn get_f64(&self, key: &str, default: f64) -> Result<f64, ParamError> {
        match self.get(key) {
            None => Ok(default),
            Some(v) => match v.trim().parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(x),
                _ => Err(type_error(key, "a finite number", v)),
            },
        }
    }

    /// A non-negative integer.
    pub fn get_u64(&self, key: &str, default: u64) -> Result<u64, ParamError> {
        match self.get(key) {
            None => Ok(default),
            Some(v) => v
                .trim()
                .parse::<u64>()
                .map_err(|_| type_error(key, "a non-negative integer", v)),
        }
    }

    /// A signed integer.
    pub fn get_i64(&self, key: &str, default: i64) -> Result<i64, ParamError> {
        match self.get(key) {
            None => Ok(default),
            Some(v) => v
                .trim()
                .parse::<i64>()
                .map_err(|_| type_error(key, "an integer", v)),
        }
    }

    /// `true/false`, `1/0`, `yes/no`, `on/off` (any case).
    pub fn get_bool(&self, key: &str, default: bool) -> Result<bool, ParamError> {
        match self.get(key) {
            None => Ok(default),
            Some(v) => match v.trim().to_ascii_lowercase().as_str() {
                "true" | "1" | "yes" | "on" => Ok(true),
                "false" | "0" | "no" | "off" => Ok(false),
                _ => Err(type_error(key, "a boolean (true/false)", v)),
            },
        }
    }

    /// The text as given.
    pub fn get_str(&self, key: &str, default: &str) -> Result<String, ParamError> {
        Ok(self.get(key).unwrap_or(default).to_string())
    }

    /// A required text parameter.
    pub fn require_str(&self, key: &str) -> Result<String, ParamError> {
        self.get(key)
            .map(str::to_string)
            .ok_or_else(|| ParamError::Missing(key.to_string()))
    }

    /// A comma-separated list; items are trimmed, empty items dropped (`""` is the empty list).
    pub fn get_list(&self, key: &str, default: &[&str]) -> Result<Vec<String>, ParamError> {
        match self.get(key) {
            None => Ok(default.iter().map(|s| s.to_string()).collect()),
            Some(v) => Ok(v
                .split(',')
                .map(str::trim)
                .filter(|s| !s.is_empty())
                .map(str::to_string)
                .collect()),
        }
    }
}

impl fmt::Display for Params {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.to_args().join(" "))
    }
}

fn type_error(key: &str, expected: &'static str, value: &str) -> ParamError {
    ParamError::Type {
        key: key.to_string(),
        expected,
        value: value.to_string(),
    }
}

/// Splits `key=value` (trimmed key, value as given).
pub fn parse_pair(item: &str) -> Result<(String, String), ParamError> {
    match item.split_once('=') {
        Some((k, v)) if !k.trim().is_empty() => Ok((k.trim().to_string(), v.to_string())),
        _ => Err(ParamError::Syntax(item.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_keys_are_named_and_launcher_keys_pass() {
        let p = Params::parse(["seed=3", "gain=1", "out=/tmp/x"]).expect("params");
        assert_eq!(p.check_known(&["gain"]), Ok(()));
        let err = p.check_known(&["gian"]).expect_err("typo");
        assert_eq!(
            err.to_string(),
            "param 'gain': unknown to this node; it reads: gian"
        );
    }

    #[test]
    fn typed_getters_and_located_errors() {
        let p =
            Params::parse(["seed=x", "dt_s=0.01", "on=Yes", "list= a, b ,,c", "eq=a=b"]).unwrap();
        assert_eq!(
            p.get_u64("seed", 1).unwrap_err().to_string(),
            "param 'seed': expected a non-negative integer, got \"x\""
        );
        assert_eq!(p.get_f64("dt_s", 1.0).unwrap(), 0.01);
        assert_eq!(p.get_f64("missing", 2.5).unwrap(), 2.5);
        assert!(p.get_bool("on", false).unwrap());
        assert_eq!(p.get_list("list", &[]).unwrap(), vec!["a", "b", "c"]);
        assert_eq!(p.get_str("eq", "").unwrap(), "a=b");
        assert_eq!(p.get_list("none", &["z"]).unwrap(), vec!["z"]);
        assert!(p.require_str("nope").is_err());
        let nan = Params::parse(["v=NaN"]).unwrap();
        assert!(nan.get_f64("v", 0.0).is_err());
    }

    #[test]
    fn syntax_errors_name_the_item() {
        assert_eq!(
            Params::parse(["novalue"]).unwrap_err(),
            ParamError::Syntax("novalue".into())
        );
        assert!(Params::parse(["=v"]).is_err());
    }

    #[test]
    fn args_round_trip_in_key_order() {
        let p = Params::new().with("b", "2").with("a", "1");
        assert_eq!(p.to_args(), vec!["a=1", "b=2"]);
        assert_eq!(Params::parse(p.to_args()).unwrap(), p);
    }
}
