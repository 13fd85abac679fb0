//! Configs from TOML files and `--set key=value` overrides, with errors that name the file or key.

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// Read a config of type `T` from a TOML file (unknown fields are errors, from the struct's
/// `deny_unknown_fields`).
pub fn read_file<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read config file {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("config file {} is not valid", path.display()))
}

/// Apply `key=value` overrides (dotted keys reach into nested tables, e.g. `bc.epochs=20`).
/// A key that the config does not have is an error that lists the keys it does have.
pub fn apply_overrides<T: Serialize + DeserializeOwned>(cfg: T, sets: &[String]) -> Result<T> {
    if sets.is_empty() {
        return Ok(cfg);
    }
    let mut root = toml::Value::try_from(&cfg).context("config cannot be represented as TOML")?;
    for set in sets {
        let (key, raw) = set.split_once('=').with_context(|| format!("--set '{set}': expected key=value"))?;
        let key = key.trim();
        let value = parse_value(raw.trim());
        let mut table = root.as_table_mut().expect("a config is a table");
        let parts: Vec<&str> = key.split('.').collect();
        for (i, part) in parts.iter().enumerate() {
            let last = i + 1 == parts.len();
            if !table.contains_key(*part) && !last {
                bail!("--set {key}: unknown key '{part}'; valid keys: {}", keys(table));
            }
            if last {
                if !table.contains_key(*part) && !optional_key_allowed(&cfg, &parts, &value) {
                    bail!("--set {key}: unknown key '{part}'; valid keys: {}", keys(table));
                }
                table.insert(part.to_string(), value.clone());
                break;
            }
            table = match table.get_mut(*part) {
                Some(toml::Value::Table(t)) => t,
                _ => bail!("--set {key}: '{part}' is not a table of settings"),
            };
        }
    }
    let text = toml::to_string(&root)?;
    toml::from_str(&text).with_context(|| format!("invalid value in --set {}", sets.join(" --set ")))
}

/// A key that TOML serialization left out because it is `None` is still valid if setting it
/// deserializes.
fn optional_key_allowed<T: Serialize + DeserializeOwned>(cfg: &T, parts: &[&str], value: &toml::Value) -> bool {
    let Ok(mut root) = toml::Value::try_from(cfg) else { return false };
    let mut table = root.as_table_mut().expect("table");
    for part in &parts[..parts.len() - 1] {
        match table.get_mut(*part) {
            Some(toml::Value::Table(t)) => table = t,
            _ => return false,
        }
    }
    table.insert(parts[parts.len() - 1].to_string(), value.clone());
    let Ok(text) = toml::to_string(&root) else { return false };
    toml::from_str::<T>(&text).is_ok()
}

fn keys(t: &toml::map::Map<String, toml::Value>) -> String {
    t.keys().cloned().collect::<Vec<_>>().join(", ")
}

fn parse_value(raw: &str) -> toml::Value {
    // A TOML literal if it parses as one (numbers, booleans, arrays, inline tables), else a string.
    match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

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
        inner: Inner,
        budget: Option<usize>,
    }

    fn cfg() -> Cfg {
        Cfg { name: "a".into(), inner: Inner { epochs: 3, lr: 0.1 }, budget: None }
    }

    #[test]
    fn overrides_reach_nested_and_optional_keys() {
        let c = apply_overrides(cfg(), &["inner.epochs=7".into(), "name=hello".into(), "budget=9".into()]).unwrap();
        assert_eq!(c, Cfg { name: "hello".into(), inner: Inner { epochs: 7, lr: 0.1 }, budget: Some(9) });
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let e = apply_overrides(cfg(), &["inner.epoch=7".into()]).unwrap_err().to_string();
        assert!(e.contains("unknown key 'epoch'") && e.contains("epochs, lr"), "{e}");
        let e = apply_overrides(cfg(), &["nope=1".into()]).unwrap_err().to_string();
        assert!(e.contains("unknown key 'nope'"), "{e}");
        let e = format!("{:#}", apply_overrides(cfg(), &["inner.epochs=many".into()]).unwrap_err());
        assert!(e.contains("inner.epochs=many"), "{e}");
        assert!(apply_overrides(cfg(), &["inner.epochs".into()]).is_err());
    }
}
