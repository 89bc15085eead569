//! A parameter study: `--set KEY=V1,V2,...` runs every target once per value of one
//! configuration key, each value overlaid on the configuration as the last overlay.

use shared_types::config::{Config, ConfigError, DEFAULT_TOML};

/// Why a `--set` could not be used.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error("--set {0:?}: expected KEY=V1,V2,... (a configuration key and its values)")]
    Syntax(String),
    #[error("--set: unknown configuration key {0:?} (the keys are those of config/default.toml)")]
    UnknownKey(String),
    #[error("--set: {key} is a table; give one of its keys")]
    Table { key: String },
    #[error("the configuration")]
    Config(#[source] ConfigError),
    #[error("--set {key}={value}")]
    Value {
        key: String,
        value: String,
        #[source]
        source: ConfigError,
    },
}

/// One configuration key and the values a study gives it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Study {
    pub key: String,
    pub values: Vec<String>,
}

/// The configuration overlay (TOML) that gives `key` the value `value`: the value as TOML
/// when it is a TOML value (a number, a boolean, an array), else as a string (`hard`).
pub fn overlay(key: &str, value: &str) -> String {
    let line = format!("{key} = {value}");
    if line.parse::<toml::Table>().is_ok() {
        line
    } else {
        format!("{key} = {}", toml::Value::String(value.to_owned()))
    }
}

impl Study {
    /// Parses `KEY=V1,V2,...`, checking that the key is one of the configuration's.
    pub fn parse(text: &str) -> Result<Self, StudyError> {
        let (key, values) = text
            .split_once('=')
            .ok_or_else(|| StudyError::Syntax(text.to_owned()))?;
        let key = key.trim();
        let values: Vec<String> = values
            .split(',')
            .map(|v| v.trim().to_owned())
            .filter(|v| !v.is_empty())
            .collect();
        if key.is_empty() || values.is_empty() {
            return Err(StudyError::Syntax(text.to_owned()));
        }
        let defaults: toml::Table = DEFAULT_TOML
            .parse()
            .map_err(|_| StudyError::UnknownKey(key.to_owned()))?;
        let mut at = toml::Value::Table(defaults);
        for part in key.split('.') {
            at = match at {
                toml::Value::Table(mut t) => t
                    .remove(part)
                    .ok_or_else(|| StudyError::UnknownKey(key.to_owned()))?,
                _ => return Err(StudyError::UnknownKey(key.to_owned())),
            };
        }
        if at.is_table() {
            return Err(StudyError::Table {
                key: key.to_owned(),
            });
        }
        Ok(Self {
            key: key.to_owned(),
            values,
        })
    }

    /// The configuration of each value: `base` (the `--config` overlay and its origin) then
    /// the value; an invalid value is refused by the configuration's own checks.
    pub fn configs(&self, base: Option<(&str, &str)>) -> Result<Vec<Config>, StudyError> {
        self.values
            .iter()
            .map(|v| config_with(base, Some((&self.key, v))))
            .collect()
    }
}

/// The configuration of one run of a sweep: the defaults, `base`, then `set` (key, value).
pub fn config_with(
    base: Option<(&str, &str)>,
    set: Option<(&str, &str)>,
) -> Result<Config, StudyError> {
    let line = set.map(|(k, v)| overlay(k, v));
    let mut overlays: Vec<(&str, &str)> = base.into_iter().collect();
    if let Some(l) = &line {
        overlays.push((l, "--set"));
    }
    Config::from_overlays(&overlays).map_err(|source| match set {
        Some((key, value)) => StudyError::Value {
            key: key.to_owned(),
            value: value.to_owned(),
            source,
        },
        None => StudyError::Config(source),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_study_names_a_key_of_the_configuration() {
        let s = Study::parse("planner.trajectory.mean_speed_mps=0.2, 0.3").expect("study");
        assert_eq!(s.values, ["0.2", "0.3"]);
        let cfgs = s.configs(None).expect("configs");
        assert_eq!(cfgs[1].planner.trajectory.mean_speed_mps, 0.3);
        assert!(matches!(
            Study::parse("planner.no_such_key=1"),
            Err(StudyError::UnknownKey(k)) if k == "planner.no_such_key"
        ));
        assert!(matches!(
            Study::parse("planner.trajectory=1"),
            Err(StudyError::Table { .. })
        ));
        assert!(matches!(
            Study::parse("planner.mode"),
            Err(StudyError::Syntax(_))
        ));
        assert!(matches!(Study::parse("a="), Err(StudyError::Syntax(_))));
    }

    #[test]
    fn a_word_is_a_string_and_a_bad_value_is_refused_by_the_configuration() {
        assert_eq!(overlay("planner.mode", "hard"), "planner.mode = \"hard\"");
        assert_eq!(overlay("timing.dt_s", "0.002"), "timing.dt_s = 0.002");
        let s = Study::parse("planner.mode=hard,soft").expect("study");
        assert!(s.configs(None).is_ok());
        let s = Study::parse("planner.trajectory.mean_speed_mps=0.3,-1").expect("study");
        let e = s.configs(None).expect_err("negative speed");
        let text = format!("{e}: {}", std::error::Error::source(&e).expect("source"));
        assert!(text.contains("mean_speed_mps"), "{text}");
    }
}
