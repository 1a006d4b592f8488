//! Plots far from the rest of their sensor's data: per sensor, the runs of
//! plots separated by more than a gap, and among them the small ones that
//! are not the sensor's largest. A lone plot dated a day late (a clock
//! jump, a stray message) would otherwise let the replay's decaying
//! statistics fade to nothing before the night ends. Reads the store;
//! decides nothing about what the replay does with the runs.

use super::reader::{PlotColumns, StoreReader, TimeRange};
use super::StoreError;
use crate::model::SensorIdx;

/// A run of one sensor's plots that lies apart from its other data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct IsolatedRun {
    pub sensor: SensorIdx,
    pub first_ns: i64,
    pub last_ns: i64,
    pub plots: u64,
}

impl IsolatedRun {
    pub(crate) fn contains(&self, sensor: SensorIdx, time_ns: i64) -> bool {
        sensor == self.sensor && (self.first_ns..=self.last_ns).contains(&time_ns)
    }
}

/// The isolated runs and what is left.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Isolation {
    /// Sorted by (sensor, first time).
    pub runs: Vec<IsolatedRun>,
    /// First and last time of the plots in the range that are not
    /// isolated, if any.
    pub kept_ns: Option<(i64, i64)>,
}

/// Per sensor the runs of plots whose consecutive times are at most
/// `gap_ns` apart; a run of at most `max_plots` plots that is not its
/// sensor's largest is isolated.
pub(crate) fn isolated_runs(
    store: &StoreReader,
    range: TimeRange,
    gap_ns: i64,
    max_plots: u64,
) -> Result<Isolation, StoreError> {
    let n = store.sensors().len();
    let mut runs: Vec<Vec<IsolatedRun>> = vec![Vec::new(); n];
    let none = PlotColumns {
        height: false,
        elevation: false,
        codes: false,
    };
    for p in store.plots_projected(range, none)? {
        let p = p?;
        let rs = &mut runs[p.sensor as usize];
        match rs.last_mut() {
            Some(r) if p.time_ns - r.last_ns <= gap_ns => {
                r.last_ns = r.last_ns.max(p.time_ns);
                r.plots += 1;
            }
            _ => rs.push(IsolatedRun {
                sensor: p.sensor,
                first_ns: p.time_ns,
                last_ns: p.time_ns,
                plots: 1,
            }),
        }
    }
    let mut out = Isolation {
        runs: Vec::new(),
        kept_ns: None,
    };
    for rs in runs {
        // The first of equally large runs is the sensor's main body.
        let main = rs
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.plots.cmp(&b.1.plots).then(b.0.cmp(&a.0)))
            .map(|(i, _)| i);
        for (i, r) in rs.into_iter().enumerate() {
            if Some(i) != main && r.plots <= max_plots {
                out.runs.push(r);
            } else {
                out.kept_ns = Some(match out.kept_ns {
                    None => (r.first_ns, r.last_ns),
                    Some((a, b)) => (a.min(r.first_ns), b.max(r.last_ns)),
                });
            }
        }
    }
    Ok(out)
}
