//! Reports: report.json (CONTRACT section 4), HTML, corrections, diff.
