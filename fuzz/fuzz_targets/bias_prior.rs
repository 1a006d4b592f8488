//! Fuzz target: any bytes as a --bias-prior file; no panic, and the
//! invariants `radalign::fuzzing::bias_prior` checks hold.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| radalign::fuzzing::bias_prior(data));
