//! Fuzz target: any bytes as a store's Parquet plot part, read by the store
//! reader; no panic escapes, and the invariants
//! `radalign::fuzzing::store_part` checks hold.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(
    init: {
        // libfuzzer-sys aborts on every panic, caught or not. The parquet
        // crate still asserts on some damaged pages; the store reader
        // catches those and reports the part as damaged, so a panic raised
        // inside the parquet crate is not a finding. Any other panic is.
        let abort_hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let in_parquet = info
                .location()
                .is_some_and(|l| l.file().contains("/parquet-"));
            if !in_parquet {
                abort_hook(info);
            }
        }));
    },
    |data: &[u8]| radalign::fuzzing::store_part(data)
);
