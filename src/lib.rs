//! radalign: multi-radar bias audit.
//!
//! The modules follow the pipeline, each owning one stage and its data type;
//! data flows one way: `model` <- `geo` <- `sim` / `ingest` -> `store` ->
//! `track` + `bias` -> `registration` -> `report`, with `eval` reading truth
//! and tracker output; `pipeline` wires one replay from typed options.

pub mod bias;
pub mod eval;
pub mod fusion;
#[doc(hidden)]
pub mod fuzzing;
pub mod geo;
pub mod ingest;
pub mod model;
pub mod pipeline;
pub mod registration;
pub mod report;
pub mod run_folder;
pub mod sim;
pub mod store;
pub mod track;
pub mod util;
