//! Fuzz target: any bytes as a store's Parquet plot part, read by the store reader; no panic, and the
//! invariants `radalign::fuzzing::store_part` checks hold.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| radalign::fuzzing::store_part(data));
