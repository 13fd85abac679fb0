//! `key=value` overrides for any serde config: the one implementation behind every `--set`.
//!
//! A config struct is serialized to a JSON value (which keeps `u64` seeds and `None` as `null`),
//! each override replaces one entry, and the result is deserialized back, so the struct's own rules
//! (`deny_unknown_fields`, custom parsers such as schedules') decide what is valid. Keys are field
//! names; a dotted key (`bc.epochs`) reaches into a nested table. A value is read as a TOML literal
//! when it is one (`1e-3`, `[256, 256]`, `true`, `"text"`, `{ type = "adam" }`), else as JSON
//! (`null` clears an optional field), else as a bare string (`huber`, `const:0.5`). For a field
//! holding a `type`-tagged enum (an optimizer), a bare name selects that variant with its defaults
//! (`optimizer=rmsprop`). Each override is checked on its own, so an error names the key at fault;
//! an unknown key lists the valid keys of its table in the struct's order.
//!
//! ```
//! use serde::{Deserialize, Serialize};
//! #[derive(Serialize, Deserialize, Debug, PartialEq)]
//! #[serde(deny_unknown_fields)]
//! struct Cfg { gamma: f64, hidden: Vec<usize>, clip: Option<f32> }
//! let base = Cfg { gamma: 0.99, hidden: vec![64], clip: None };
//! let c = mimic::config::apply_overrides(&base, &[("gamma", "0.9"), ("hidden", "[8, 8]"), ("clip", "10")]).unwrap();
//! assert_eq!(c, Cfg { gamma: 0.9, hidden: vec![8, 8], clip: Some(10.0) });
//! let e = mimic::config::apply_overrides(&base, &[("gama", "0.9")]).unwrap_err().to_string();
//! assert_eq!(e, "unknown config key 'gama'; valid keys: gamma, hidden, clip");
//! ```

use std::fmt;

use serde::de::{DeserializeOwned, DeserializeSeed, IgnoredAny, MapAccess, Visitor};
use serde::Serialize;
use serde_json::{Map, Value};

/// Why an override could not be applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A key the config does not have.
    #[error("unknown config key '{key}'; valid keys: {valid}")]
    UnknownKey {
        /// the key as given (dotted if nested)
        key: String,
        /// the valid keys of the table it names, comma-separated
        valid: String,
    },
    /// A dotted key whose prefix is a plain value, not a table of settings.
    #[error("config key '{key}': '{part}' is not a table of settings")]
    NotATable {
        /// the key as given
        key: String,
        /// the part that is not a table
        part: String,
    },
    /// A value the config does not accept for that key.
    #[error("invalid value for '{key}': '{value}': {why}")]
    BadValue {
        /// the key
        key: String,
        /// the value as given
        value: String,
        /// the deserializer's reason
        why: String,
    },
    /// The config itself does not serialize to a table (not a struct of settings).
    #[error("config cannot be represented as a table of settings: {0}")]
    NotAConfig(String),
}

/// Apply `(key, value)` overrides, values as text (see the module docs for how text is read).
pub fn apply_overrides<T, K, V>(cfg: &T, overrides: &[(K, V)]) -> Result<T, ConfigError>
where
    T: Serialize + DeserializeOwned,
    K: AsRef<str>,
    V: AsRef<str>,
{
    for (k, v) in overrides {
        let raw = v.as_ref().trim();
        if let Some(x) = non_finite(raw) {
            return Err(ConfigError::BadValue {
                key: k.as_ref().trim().to_string(),
                value: raw.to_string(),
                why: format!("{x} is not a finite number; settings take finite numbers only"),
            });
        }
    }
    let parsed: Vec<(&str, Value, &str)> = overrides
        .iter()
        .map(|(k, v)| (k.as_ref().trim(), parse_value(v.as_ref().trim()), v.as_ref().trim()))
        .collect();
    apply(cfg, &parsed)
}

/// The first non-finite float (`nan`, `inf`, `-inf`) in a TOML value, if any.
///
/// JSON, the form configs pass through, has no NaN or infinity (`serde_json` turns them into
/// `null`), so they are refused here with their own message rather than as "invalid type: null".
///
/// ```
/// assert_eq!(mimic::config::non_finite_in(&toml::Value::Float(f64::NAN)).as_deref(), Some("nan"));
/// assert_eq!(mimic::config::non_finite_in(&toml::Value::Float(f64::NEG_INFINITY)).as_deref(), Some("-inf"));
/// assert_eq!(mimic::config::non_finite_in(&toml::Value::Float(1.0)), None);
/// ```
pub fn non_finite_in(v: &toml::Value) -> Option<String> {
    match v {
        toml::Value::Float(x) if !x.is_finite() => Some(x.to_string().to_lowercase()),
        toml::Value::Array(a) => a.iter().find_map(non_finite_in),
        toml::Value::Table(t) => t.values().find_map(non_finite_in),
        _ => None,
    }
}

/// The first non-finite float in an override's text read as a TOML literal.
fn non_finite(raw: &str) -> Option<String> {
    let mut t = format!("v = {raw}").parse::<toml::Table>().ok()?;
    non_finite_in(&t.remove("v")?)
}

/// Apply `(key, value)` overrides whose values are already parsed (e.g. the entries of a TOML file
/// converted with `serde_json::to_value`).
pub fn apply_values<T, K>(cfg: &T, values: &[(K, Value)]) -> Result<T, ConfigError>
where
    T: Serialize + DeserializeOwned,
    K: AsRef<str>,
{
    let shown: Vec<String> = values.iter().map(|(_, v)| v.to_string()).collect();
    let parsed: Vec<(&str, Value, &str)> =
        values.iter().zip(&shown).map(|((k, v), s)| (k.as_ref().trim(), v.clone(), s.as_str())).collect();
    apply(cfg, &parsed)
}

/// Read an override's text: a TOML literal, else JSON, else the bare string.
pub fn parse_value(raw: &str) -> Value {
    if let Ok(mut t) = format!("v = {raw}").parse::<toml::Table>() {
        if let Some(v) = t.remove("v") {
            if let Ok(j) = serde_json::to_value(&v) {
                return j;
            }
        }
    }
    serde_json::from_str(raw).unwrap_or_else(|_| Value::String(raw.to_string()))
}

fn apply<T: Serialize + DeserializeOwned>(
    cfg: &T,
    overrides: &[(&str, Value, &str)],
) -> Result<T, ConfigError> {
    let text = serde_json::to_string(cfg).map_err(|e| ConfigError::NotAConfig(e.to_string()))?;
    let base: Value = serde_json::from_str(&text).map_err(|e| ConfigError::NotAConfig(e.to_string()))?;
    if !base.is_object() {
        return Err(ConfigError::NotAConfig(format!("it serializes to {base}")));
    }
    // Every key first, so that an unknown key is reported before any value.
    for (key, value, _) in overrides {
        check_key::<T>(&text, &base, key, value)?;
    }
    let mut root = base;
    for (key, value, shown) in overrides {
        let parts: Vec<&str> = key.split('.').collect();
        let old = table_at(&mut root, &parts).get(parts[parts.len() - 1]).cloned();
        set(&mut root, &parts, value.clone());
        let mut result = serde_json::from_value::<T>(root.clone());
        // A bare name for a `type`-tagged enum selects that variant with its defaults.
        if let (Err(_), Some(Value::Object(o)), Value::String(s)) = (&result, &old, value) {
            if o.contains_key("type") {
                set(&mut root, &parts, serde_json::json!({ "type": s }));
                result = serde_json::from_value::<T>(root.clone());
            }
        }
        // Check each override on its own, so that the error names the key at fault.
        if let Err(e) = result {
            return Err(ConfigError::BadValue {
                key: key.to_string(),
                value: shown.to_string(),
                why: e.to_string(),
            });
        }
    }
    serde_json::from_value(root).map_err(|e| ConfigError::NotAConfig(e.to_string()))
}

/// Check that the dotted `key` names a setting of the serialized config `base` (`text` is the
/// same, as text). A key the serialization left out (a skipped field) is valid if setting it alone
/// deserializes.
fn check_key<T: DeserializeOwned>(
    text: &str,
    base: &Value,
    key: &str,
    value: &Value,
) -> Result<(), ConfigError> {
    let parts: Vec<&str> = key.split('.').collect();
    let unknown = |table: &Map<String, Value>, depth: usize| ConfigError::UnknownKey {
        key: key.to_string(),
        valid: valid_keys(text, &parts[..depth], table),
    };
    let mut table = base.as_object().expect("checked by the caller");
    for (depth, part) in parts[..parts.len() - 1].iter().enumerate() {
        table = match table.get(*part) {
            None => return Err(unknown(table, depth)),
            Some(Value::Object(t)) => t,
            Some(_) => return Err(ConfigError::NotATable { key: key.to_string(), part: part.to_string() }),
        };
    }
    if table.contains_key(parts[parts.len() - 1]) {
        return Ok(());
    }
    let mut alone = base.clone();
    set(&mut alone, &parts, value.clone());
    match serde_json::from_value::<T>(alone) {
        Ok(_) => Ok(()),
        Err(_) => Err(unknown(table, parts.len() - 1)),
    }
}

/// The table holding the last part of the dotted path `parts` (whose tables exist).
fn table_at<'v>(root: &'v mut Value, parts: &[&str]) -> &'v mut Map<String, Value> {
    let mut v = root;
    for p in &parts[..parts.len() - 1] {
        v = &mut v[*p];
    }
    v.as_object_mut().expect("checked by check_key")
}

/// Put `value` at the dotted path `parts` (whose tables exist).
fn set(root: &mut Value, parts: &[&str], value: Value) {
    table_at(root, parts).insert(parts[parts.len() - 1].to_string(), value);
}

/// The keys of the table at `path`, in the struct's order (read from the serialized text, whose
/// order serde keeps), falling back to the value's sorted keys.
fn valid_keys(text: &str, path: &[&str], table: &Map<String, Value>) -> String {
    let mut de = serde_json::Deserializer::from_str(text);
    let ordered = KeysAt(path).deserialize(&mut de).ok().flatten();
    ordered.unwrap_or_else(|| table.keys().cloned().collect()).join(", ")
}

/// Collects the keys of the map at a path, in document order.
struct KeysAt<'a>(&'a [&'a str]);

impl<'de> DeserializeSeed<'de> for KeysAt<'_> {
    type Value = Option<Vec<String>>;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for KeysAt<'_> {
    type Value = Option<Vec<String>>;
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a table of settings")
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let mut keys = Vec::new();
        let mut found = None;
        while let Some(k) = map.next_key::<String>()? {
            match self.0.split_first() {
                Some((head, rest)) if *head == k => found = map.next_value_seed(KeysAt(rest))?,
                _ => {
                    map.next_value::<IgnoredAny>()?;
                }
            }
            keys.push(k);
        }
        Ok(if self.0.is_empty() { Some(keys) } else { found })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[test]
    fn non_finite_numbers_are_refused_by_name() {
        #[derive(Serialize, Deserialize, Debug)]
        #[serde(deny_unknown_fields)]
        struct C {
            learning_rate: f32,
            net_arch: Vec<f64>,
        }
        let c = C { learning_rate: 1e-3, net_arch: vec![1.0] };
        // Before: "invalid type: null, expected f32" (serde_json turns NaN into null).
        for (k, v) in [("learning_rate", "nan"), ("learning_rate", "inf"), ("net_arch", "[1.0, -inf]")] {
            let e = apply_overrides(&c, &[(k, v)]).unwrap_err().to_string();
            assert!(e.contains("is not a finite number") && e.contains(k) && !e.contains("null"), "{e}");
        }
        assert_eq!(apply_overrides(&c, &[("learning_rate", "2e-3")]).unwrap().learning_rate, 2e-3);
    }

    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        epochs: usize,
        lr: f64,
    }
    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Cfg {
        name: String,
        seed: u64,
        inner: Inner,
        budget: Option<usize>,
        #[serde(skip_serializing_if = "Option::is_none", default)]
        note: Option<String>,
        optimizer: crate::nn::OptimizerConfig,
    }

    fn cfg() -> Cfg {
        Cfg {
            name: "a".into(),
            seed: 0,
            inner: Inner { epochs: 3, lr: 0.1 },
            budget: None,
            note: None,
            optimizer: crate::nn::OptimizerConfig::adam(),
        }
    }

    #[test]
    fn overrides_reach_nested_optional_and_skipped_keys() {
        let c = apply_overrides(
            &cfg(),
            &[
                ("inner.epochs", "7"),
                ("name", "hello"),
                ("budget", "9"),
                ("note", "n"),
                ("seed", "18446744073709551615"),
            ],
        )
        .unwrap();
        assert_eq!(c.inner, Inner { epochs: 7, lr: 0.1 });
        assert_eq!(
            (c.name.as_str(), c.budget, c.note.as_deref(), c.seed),
            ("hello", Some(9), Some("n"), u64::MAX)
        );
        let c =
            apply_overrides(&c, &[("budget", "null"), ("inner.lr", "1e-3"), ("name", "\"x y\"")]).unwrap();
        assert_eq!((c.budget, c.inner.lr, c.name.as_str()), (None, 1e-3, "x y"));
        // A bare name selects a tagged variant with its defaults; an inline table sets fields.
        let c = apply_overrides(&c, &[("optimizer", "rmsprop")]).unwrap();
        assert_eq!(c.optimizer, crate::nn::OptimizerConfig::rmsprop());
        let c = apply_overrides(&c, &[("optimizer", "{ type = \"adamw\" }")]).unwrap();
        assert_eq!(c.optimizer, crate::nn::OptimizerConfig::adamw());
        assert_eq!(apply_values(&c, &[("inner.epochs", serde_json::json!(2))]).unwrap().inner.epochs, 2);
    }

    #[test]
    fn errors_name_the_key_and_list_the_valid_ones_in_order() {
        let e = apply_overrides(&cfg(), &[("inner.epoch", "7")]).unwrap_err();
        assert_eq!(e.to_string(), "unknown config key 'inner.epoch'; valid keys: epochs, lr");
        let e = apply_overrides(&cfg(), &[("nope", "1")]).unwrap_err().to_string();
        assert!(e.contains("'nope'") && e.contains("name, seed, inner, budget, optimizer"), "{e}");
        let e = apply_overrides(&cfg(), &[("nope.x", "1")]).unwrap_err().to_string();
        assert!(e.contains("'nope.x'") && e.contains("name, seed"), "{e}");
        let e = apply_overrides(&cfg(), &[("name.x", "1")]).unwrap_err().to_string();
        assert!(e.contains("'name' is not a table"), "{e}");
        let e = apply_overrides(&cfg(), &[("inner.epochs", "many")]).unwrap_err();
        assert!(
            matches!(&e, ConfigError::BadValue { key, value, .. } if key == "inner.epochs" && value == "many"),
            "{e}"
        );
        let e = apply_overrides(&cfg(), &[("optimizer", "lbfgs")]).unwrap_err().to_string();
        assert!(e.contains("optimizer") && e.contains("lbfgs"), "{e}");
        // Unknown keys are reported before bad values, wherever they come.
        let e = apply_overrides(&cfg(), &[("inner.epochs", "many"), ("nope", "1")]).unwrap_err().to_string();
        assert!(e.contains("'nope'"), "{e}");
        // No overrides give the config back unchanged.
        assert_eq!(apply_overrides::<Cfg, &str, &str>(&cfg(), &[]).unwrap(), cfg());
    }
}
