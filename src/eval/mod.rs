//! Truth metrics: compares tracker output with simulated ground truth.
