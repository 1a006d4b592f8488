//! ASTERIX for radalign, on std and thiserror alone (so the fuzz target
//! and the benchmarks build it without the rest of radalign):
//!
//! - `codec`: bytes <-> CAT048 and CAT034 records (data blocks, FSPEC,
//!   length rules, damage spans and resynchronisation); no I/O.
//! - `capture`: pcap / pcapng files and Ethernet-IP-UDP frames; no ASTERIX.
//!
//! What the records mean for a radar (units, validity, time of day, the
//! SAC/SIC map, the store) belongs to `radalign::ingest::asterix`.

pub mod capture;
pub mod codec;
