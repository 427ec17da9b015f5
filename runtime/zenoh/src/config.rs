//! Loading zenoh configurations (JSON5) with overrides, with errors that name the file.

use std::path::Path;

#[derive(Debug, thiserror::Error)]
#[error("{file}: {reason}")]
pub struct ZenohConfigError {
    pub file: String,
    pub reason: String,
}

/// Loads a zenoh JSON5 file, then applies `overrides` as `(path, json5 value)` pairs,
/// e.g. `("connect/endpoints", "[\"tcp/127.0.0.1:7447\"]")`.
pub fn load_zenoh_config(
    path: &Path,
    overrides: &[(String, String)],
) -> Result<zenoh::Config, ZenohConfigError> {
    let file = path.display().to_string();
    let err = |reason: String| ZenohConfigError {
        file: file.clone(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    let mut config = zenoh::Config::from_json5(&text).map_err(|e| err(e.to_string()))?;
    for (key, value) in overrides {
        config
            .insert_json5(key, value)
            .map_err(|e| err(format!("override {key} = {value}: {e}")))?;
    }
    Ok(config)
}
