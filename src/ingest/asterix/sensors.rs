//! The SAC/SIC -> sensor id mapping (`--asterix-map FILE`): a JSON list of
//! `{"id": "R1", "sac": 1, "sic": 2}`. ASTERIX names a radar only by its
//! System Area and Identification Codes; the site, noise and kind stay in
//! the `--sensors` file. Owns no other sensor facts.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::model::validate_sensor_id;

/// One line of the mapping file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SacSicEntry {
    pub id: String,
    pub sac: u8,
    pub sic: u8,
}

#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{origin}: not a JSON list of {{\"id\", \"sac\", \"sic\"}}: {source}")]
    Json {
        origin: String,
        #[source]
        source: serde_json::Error,
    },
    #[error("{origin}: {reason}")]
    Invalid { origin: String, reason: String },
}

/// SAC/SIC pairs to sensor ids, both ways one-to-one.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SacSicMap {
    by_code: BTreeMap<(u8, u8), String>,
    by_id: BTreeMap<String, (u8, u8)>,
}

impl SacSicMap {
    pub fn new(entries: &[SacSicEntry], origin: &str) -> Result<Self, MapError> {
        let mut m = SacSicMap::default();
        for e in entries {
            let invalid = |reason: String| MapError::Invalid {
                origin: origin.to_string(),
                reason,
            };
            validate_sensor_id(&e.id).map_err(|x| invalid(x.to_string()))?;
            if let Some(other) = m.by_code.get(&(e.sac, e.sic)) {
                return Err(invalid(format!(
                    "SAC/SIC {}/{} is given to both {other} and {}",
                    e.sac, e.sic, e.id
                )));
            }
            if m.by_id.contains_key(&e.id) {
                return Err(invalid(format!("sensor {} is listed twice", e.id)));
            }
            m.by_code.insert((e.sac, e.sic), e.id.clone());
            m.by_id.insert(e.id.clone(), (e.sac, e.sic));
        }
        Ok(m)
    }

    pub fn from_json(bytes: &[u8], origin: &str) -> Result<Self, MapError> {
        let entries: Vec<SacSicEntry> =
            serde_json::from_slice(bytes).map_err(|source| MapError::Json {
                origin: origin.to_string(),
                source,
            })?;
        Self::new(&entries, origin)
    }

    pub fn from_file(path: &Path) -> Result<Self, MapError> {
        let bytes = std::fs::read(path).map_err(|source| MapError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_json(&bytes, &path.display().to_string())
    }

    pub fn sensor(&self, sac: u8, sic: u8) -> Option<&str> {
        self.by_code.get(&(sac, sic)).map(String::as_str)
    }

    pub fn code(&self, id: &str) -> Option<(u8, u8)> {
        self.by_id.get(id).copied()
    }

    /// Entries sorted by sensor id.
    pub fn entries(&self) -> Vec<SacSicEntry> {
        self.by_id
            .iter()
            .map(|(id, &(sac, sic))| SacSicEntry {
                id: id.clone(),
                sac,
                sic,
            })
            .collect()
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(&self.entries()).expect("plain data serialises")
    }

    /// A mapping for `ids` in order: SAC 0, SIC 1, 2, ... (for simulated
    /// recordings, which need some codes).
    pub fn sequential(ids: &[&str]) -> Result<Self, MapError> {
        if ids.len() > 255 {
            return Err(MapError::Invalid {
                origin: "sequential map".into(),
                reason: format!("{} sensors: at most 255 get SAC 0 codes", ids.len()),
            });
        }
        let entries: Vec<_> = ids
            .iter()
            .enumerate()
            .map(|(i, id)| SacSicEntry {
                id: id.to_string(),
                sac: 0,
                sic: i as u8 + 1,
            })
            .collect();
        Self::new(&entries, "sequential map")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_check() {
        let m = SacSicMap::from_json(
            br#"[{"id":"R1","sac":25,"sic":201},{"id":"R2","sac":25,"sic":14}]"#,
            "m.json",
        )
        .unwrap();
        assert_eq!(m.sensor(25, 14), Some("R2"));
        assert_eq!(m.code("R1"), Some((25, 201)));
        assert_eq!(m.sensor(1, 1), None);
        assert_eq!(
            SacSicMap::from_json(m.to_json().as_bytes(), "x").unwrap(),
            m
        );
        for bad in [
            &br#"[{"id":"R1","sac":1,"sic":2},{"id":"R2","sac":1,"sic":2}]"#[..],
            br#"[{"id":"R1","sac":1,"sic":2},{"id":"R1","sac":1,"sic":3}]"#,
            br#"[{"id":"../x","sac":1,"sic":2}]"#,
            br#"[{"id":"R1","sac":256,"sic":2}]"#,
            br#"[{"id":"R1","sac":1,"sic":2,"lat":5}]"#,
            br#"{"id":"R1"}"#,
        ] {
            let e = SacSicMap::from_json(bad, "m.json").unwrap_err();
            assert!(e.to_string().starts_with("m.json: "), "{e}");
        }
    }
}
