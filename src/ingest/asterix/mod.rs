//! ASTERIX input: EUROCONTROL CAT048 target reports and CAT034 service
//! messages, in raw, pcap, pcapng or MCAP (`radalign.Asterix`) files, to
//! the same validated `model::Plot`s and scan-period facts the MCAP path
//! gives; and the way back (plots -> CAT048/CAT034 recordings) for the
//! simulator. It owns no CLI; the ingest and simulate commands call it. See docs/asterix.md.
//!
//! - `codec`, `capture`: the `radalign-asterix` crate (`crates/asterix`),
//!   bytes <-> records and pcap / pcapng / Ethernet-IP-UDP; no I/O.
//! - `framing`: files -> payloads (capture time, data blocks), and back.
//! - `time`: time of day -> absolute time.
//! - `sensors`: the SAC/SIC map file.
//! - `convert`: CAT048 record <-> plot (units, validity).
//! - `stage`: a whole file -> plots, scan periods, quarantine.
//! - `encoder`: plots -> datagrams.
//! - `store_input`: which ingest inputs are ASTERIX, and one such file
//!   into the ingest run (the only part that knows the store).
//! - `transcode`: a JSON MCAP recording -> an ASTERIX one (simulate).

pub use radalign_asterix::{capture, codec};
pub mod convert;
pub mod encoder;
pub mod framing;
pub mod sensors;
pub mod stage;
pub mod store_input;
pub mod time;
pub mod transcode;

pub use codec::cat034::Cat034Record;
pub use codec::cat048::Cat048Record;
pub use codec::{
    block_header, decode_block, decode_stream, encode_cat034, encode_cat048, for_each_record,
    AsterixError, DataBlock, Record,
};
pub use convert::{cat048_from_plot, plot_from_cat048, EncodeError, PlotError};
pub use encoder::{encode_plots, RecordingEncoder};
pub use framing::{
    detect_framing, write_recording, AsterixReader, Datagram, Framing, FramingEvent, Payload,
    SCHEMA_NAME,
};
pub use sensors::SacSicMap;
pub use stage::{
    read_asterix_file, AsterixCounts, AsterixInput, AsterixInputError, AsterixOptions, Quarantined,
    ScanPeriodFact,
};
pub use time::{TimeResolver, UtcDate};

/// CAT048 editions this decoder implements: their UAPs and the layouts of
/// the items it reads are the same (checked against the published
/// definitions of 1.21 and 1.32; later extensions of I048/020 and the new
/// I048/030 codes change no length rule).
pub const CAT048_EDITIONS: &[&str] = &[
    "1.21", "1.22", "1.23", "1.24", "1.25", "1.26", "1.27", "1.28", "1.29", "1.30", "1.31", "1.32",
];
/// CAT034 editions this decoder implements (same UAP and item layouts).
pub const CAT034_EDITIONS: &[&str] = &["1.27", "1.28", "1.29"];

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EditionError {
    #[error("ASTERIX category {0} is not read by radalign (CAT034 and CAT048 are)")]
    Category(String),
    #[error(
        "CAT{category:03} edition {edition} is not supported: radalign reads editions {supported}"
    )]
    Unsupported {
        category: u8,
        edition: String,
        supported: String,
    },
    #[error("{0:?} is not CAT=EDITION (e.g. 048=1.31)")]
    Syntax(String),
}

/// Checks that `edition` of `category` (34 or 48) is one this decoder
/// implements; the data carry no edition, so the user states it.
pub fn check_edition(category: u8, edition: &str) -> Result<(), EditionError> {
    let list = match category {
        48 => CAT048_EDITIONS,
        34 => CAT034_EDITIONS,
        other => return Err(EditionError::Category(other.to_string())),
    };
    if list.contains(&edition) {
        Ok(())
    } else {
        Err(EditionError::Unsupported {
            category,
            edition: edition.to_string(),
            supported: format!("{} to {}", list[0], list[list.len() - 1]),
        })
    }
}

/// Parses and checks `048=1.31` (or `cat048=1.31`, `48:1.31`).
pub fn parse_edition_arg(s: &str) -> Result<(u8, String), EditionError> {
    let (cat, ed) = s
        .split_once(['=', ':'])
        .ok_or_else(|| EditionError::Syntax(s.to_string()))?;
    let cat = cat
        .trim()
        .trim_start_matches(['c', 'C', 'a', 'A', 't', 'T']);
    let category: u8 = cat
        .parse()
        .map_err(|_| EditionError::Category(cat.to_string()))?;
    let ed = ed.trim();
    check_edition(category, ed)?;
    Ok((category, ed.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn editions() {
        assert!(check_edition(48, "1.21").is_ok());
        assert!(check_edition(48, "1.32").is_ok());
        assert!(check_edition(34, "1.29").is_ok());
        let e = check_edition(48, "1.15").unwrap_err();
        assert_eq!(
            e.to_string(),
            "CAT048 edition 1.15 is not supported: radalign reads editions 1.21 to 1.32"
        );
        assert!(check_edition(34, "1.26").is_err());
        assert!(matches!(
            check_edition(62, "1.18"),
            Err(EditionError::Category(_))
        ));
        assert_eq!(
            parse_edition_arg("048=1.31").unwrap(),
            (48, "1.31".to_string())
        );
        assert_eq!(
            parse_edition_arg("cat034:1.27").unwrap(),
            (34, "1.27".to_string())
        );
        assert!(parse_edition_arg("048").is_err());
        assert!(parse_edition_arg("021=2.6").is_err());
    }
}
