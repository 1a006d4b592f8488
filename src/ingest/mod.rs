//! Ingest: MCAP recordings -> validated plots for the store, with every
//! message accounted for (used, duplicate, quarantined or skipped).
pub mod asterix;
