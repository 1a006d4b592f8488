//! Bias control (Konle): collection of deviations, spatial bias estimation,
//! time-offset solver on the sensor overlap graph, feedback correction.
//! Must not touch the store or the tracker's internals.

pub mod collect;
pub mod graph;
pub mod linalg;
pub mod lowpass;
pub mod solver;
pub mod spatial;
