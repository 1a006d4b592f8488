//! The replay's configuration file (`--config FILE` of `replay`, `audit`)
//! and `radalign config`, which prints its defaults, its JSON schema
//! (`schemas/config.schema.json`) or checks a file. Owns loading and
//! validating the file; the settings themselves and their defaults belong
//! to the stages (`TrackerConfig`, `BiasConfig`, `RegistrationConfig`),
//! gathered in `pipeline::ReplayConfig`.

use std::path::{Path, PathBuf};

use anyhow::Context;
pub(crate) use radalign::pipeline::ReplayConfig;

/// Reads and validates a configuration file, or the defaults when there is
/// none; errors name the file and the field.
pub(crate) fn load(path: Option<&Path>) -> anyhow::Result<ReplayConfig> {
    let name = path.map_or("(defaults)".into(), |p| p.display().to_string());
    let config: ReplayConfig = match path {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading config {}", p.display()))?;
            serde_json::from_str(&text).with_context(|| format!("config {name}"))?
        }
        None => ReplayConfig::default(),
    };
    config
        .validate()
        .with_context(|| format!("config {name}"))?;
    Ok(config)
}

/// The JSON schema of the configuration file, as committed in
/// `schemas/config.schema.json`.
pub(crate) fn schema_text() -> String {
    let schema = schemars::schema_for!(ReplayConfig);
    serde_json::to_string_pretty(&schema).expect("a schema serialises") + "\n"
}

#[derive(clap::Args)]
#[group(required = true, multiple = false)]
pub(crate) struct Args {
    /// Print the whole configuration with its defaults (a valid config file).
    #[arg(long)]
    pub defaults: bool,
    /// Print the configuration file's JSON schema.
    #[arg(long)]
    pub schema: bool,
    /// Check a configuration file (parse and range checks) without running.
    #[arg(long, value_name = "FILE")]
    pub check: Option<PathBuf>,
}

pub(crate) fn run(args: Args) -> anyhow::Result<i32> {
    if args.defaults {
        let text = serde_json::to_string_pretty(&ReplayConfig::default())?;
        super::out(&format!("{text}\n"))?;
    } else if args.schema {
        super::out(&schema_text())?;
    } else if let Some(p) = &args.check {
        load(Some(p))?;
        super::out(&format!("{}: valid\n", p.display()))?;
    }
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_round_trip_and_validate() {
        let text = serde_json::to_string(&ReplayConfig::default()).unwrap();
        let back: ReplayConfig = serde_json::from_str(&text).unwrap();
        assert_eq!(back, ReplayConfig::default());
        back.validate().unwrap();
    }

    #[test]
    fn committed_schema_is_current() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("schemas/config.schema.json");
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            committed == schema_text(),
            "schemas/config.schema.json is stale: regenerate it with `radalign config --schema`"
        );
    }

    #[test]
    fn unknown_fields_and_bad_values_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.json");
        std::fs::write(&p, r#"{"registration": {"huber": 3}}"#).unwrap();
        let e = format!("{:#}", load(Some(&p)).unwrap_err());
        assert!(e.contains("c.json") && e.contains("huber"), "{e}");
        std::fs::write(&p, r#"{"registration": {"huber_k": 9}}"#).unwrap();
        let e = format!("{:#}", load(Some(&p)).unwrap_err());
        assert!(e.contains("reject_sigmas"), "{e}");
    }
}
