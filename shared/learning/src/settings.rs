//! `key=value` settings over a serde configuration (`rivals-agent --learning`, `--task`): each
//! setting replaces one field of the value's TOML form, and the result is read back, so a
//! setting can change exactly what a configuration file could.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::LearningError;

/// `value` with `settings` applied in order. A setting is `key=value`; a dotted key reaches
/// into a table (`prior.unseen=0.02`). The value is read as TOML, and as a string when it is
/// not TOML (so `ties=random` needs no quotes). An unknown key, a value of the wrong type or a
/// malformed setting is an error naming the setting.
pub fn apply<T: Serialize + DeserializeOwned, S: AsRef<str>>(value: &T, settings: &[S]) -> Result<T, LearningError> {
    let mut table = toml::Table::try_from(value).map_err(|e| LearningError::Setting { setting: String::new(), message: format!("not a table of settings: {e}") })?;
    for setting in settings {
        let setting = setting.as_ref();
        let refuse = |message: String| LearningError::Setting { setting: setting.to_string(), message };
        let (key, raw) = setting.split_once('=').ok_or_else(|| refuse("expected KEY=VALUE".into()))?;
        let parsed: toml::Value = toml::from_str::<toml::Table>(&format!("v = {}", raw.trim())).ok().and_then(|mut t| t.remove("v")).unwrap_or_else(|| toml::Value::String(raw.trim().to_string()));
        let path: Vec<&str> = key.trim().split('.').collect();
        let (last, parents) = path.split_last().expect("split yields one part at least");
        let mut at = &mut table;
        for part in parents {
            at = at.get_mut(*part).and_then(toml::Value::as_table_mut).ok_or_else(|| refuse(format!("`{part}` is not a table of settings")))?;
        }
        if !at.contains_key(*last) {
            let known: Vec<&str> = at.keys().map(String::as_str).collect();
            return Err(refuse(format!("unknown key `{}`; known: {}", key.trim(), known.join(", "))));
        }
        at.insert(last.to_string(), parsed);
        // Read back now, so a wrong type is reported with this setting rather than a later one.
        T::deserialize(table.clone()).map_err(|e| refuse(e.message().to_string()))?;
    }
    T::deserialize(table).map_err(|e| LearningError::Setting { setting: String::new(), message: e.message().to_string() })
}
