//! Centralized multi-sensor tracker (IMM, gating, assignment, lifecycle).
