//! Scenario simulator with ground truth.
