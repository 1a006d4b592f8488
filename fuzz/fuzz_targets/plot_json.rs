//! Fuzz target: any bytes as a radalign.Plot, radalign.PlotBatch and radalign.Sensor payload; no panic, and the
//! invariants `radalign::fuzzing::plot_json` checks hold.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| radalign::fuzzing::plot_json(data));
