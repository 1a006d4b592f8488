//! Fuzz target: any bytes as an MCAP recording through ingest's reader (linear pass, chunks, channels, messages, summary resumption); no panic, and the
//! invariants `radalign::fuzzing::mcap_file` checks hold.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| radalign::fuzzing::mcap_file(data));
