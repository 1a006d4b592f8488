//! report.md: the short Markdown summary for the nightly mail. Free text
//! from input is escaped for Markdown tables; layout only.

use std::fmt::Write as _;

use super::corrections::Corrections;
use super::html::{estimate_text, utc};
use super::model::{Estimate, Report};

/// Escapes characters that would break a Markdown table cell or inline
/// markup.
pub(super) fn md_esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '|' | '\\' | '*' | '_' | '`' | '[' | ']' | '<' | '>' | '#' => {
                out.push('\\');
                out.push(ch);
            }
            '\n' | '\r' => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

/// Lighter escaping for running text (list items): only what starts
/// markup there. Underscores inside words and arrows stay readable.
pub(super) fn md_esc_inline(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '\\' | '`' | '*' | '<' | '[' | ']' | '|' => {
                out.push('\\');
                out.push(ch);
            }
            '\n' | '\r' => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

pub(super) fn render(r: &Report, corr: &Corrections) -> String {
    let mut out = String::new();
    out.push_str("# radalign bias report\n\n");
    if let Some([a, b]) = r.time_range_ns {
        let _ = writeln!(out, "Data {} to {} UTC.", utc(a), utc(b));
    }
    if !r.warnings.is_empty() {
        out.push_str("\n**Input: part of the night is missing or was left out.**\n\n");
        for w in &r.warnings {
            let _ = writeln!(out, "- {}", md_esc(w));
        }
        out.push('\n');
    }
    let rec = corr.sensors.iter().filter(|c| c.recommended).count();
    let params: u32 = corr.sensors.iter().map(|c| c.apply_count).sum();
    let _ = writeln!(
        out,
        "**{rec} of {} sensors** have corrections to apply ({params} parameters). Tracking: {} tracks ({} confirmed), {:.1} % of {} plots associated; {} input messages, {} quarantined.\n",
        r.sensors.len(),
        r.tracking.tracks,
        r.tracking.confirmed_tracks,
        100.0 * r.tracking.associated_fraction,
        r.tracking.plots,
        r.input.messages,
        r.input.quarantined,
    );
    out.push_str("| sensor | group |");
    for e in Estimate::ALL {
        let _ = write!(out, " {} ({}) |", e.label(), e.unit());
    }
    out.push_str(" action |\n|---|---|---:|---:|---:|---:|---|\n");
    for (s, c) in r.sensors.iter().zip(&corr.sensors) {
        let _ = write!(
            out,
            "| {} | {} |",
            md_esc(&s.id),
            md_esc(s.group.as_deref().unwrap_or("-"))
        );
        for (e, v, sigma) in s.estimates() {
            let _ = write!(out, " {} |", estimate_text(e, v, sigma));
        }
        let _ = writeln!(out, " {} |", md_esc(&c.action_summary()));
    }
    out.push('\n');
    let _ = writeln!(out, "Rule: {}.\n", md_esc(&corr.apply_rule.describe()));
    let loose: Vec<String> = r
        .groups
        .iter()
        .filter(|g| g.loosely_coupled)
        .map(|g| {
            let links: Vec<String> = g
                .weak_links
                .iter()
                .map(|[a, b]| format!("{a}-{b}"))
                .collect();
            if links.is_empty() {
                md_esc(&g.id)
            } else {
                format!(
                    "{} (weak links {})",
                    md_esc(&g.id),
                    md_esc(&links.join(", "))
                )
            }
        })
        .collect();
    if !loose.is_empty() {
        let _ = writeln!(out, "Loosely coupled groups: {}.\n", loose.join("; "));
    }
    if let Some(reg) = &r.registration {
        let _ = writeln!(
            out,
            "Estimates: whole-night registration ({}; clocks {}; chi-square per degree of freedom {:.2}); the online control's final values are in report.json (`online`) and report.html.\n",
            md_esc_inline(&reg.method),
            md_esc_inline(&reg.time_gauge),
            reg.chi2_per_dof
        );
        if reg.steps.is_empty() {
            out.push_str("No bias step within the recording.\n\n");
        } else {
            out.push_str("Bias steps within the recording (values above are after the step):\n\n| sensor | parameter | from (UTC) | before | after |\n|---|---|---|---:|---:|\n");
            for st in &reg.steps {
                let _ = writeln!(
                    out,
                    "| {} | {} | {} | {:.4} ± {:.4} | {:.4} ± {:.4} |",
                    md_esc(&st.sensor),
                    md_esc(&st.parameter),
                    utc(st.time_ns),
                    st.before,
                    st.before_sigma,
                    st.after,
                    st.after_sigma
                );
            }
            out.push('\n');
        }
    }
    let _ = writeln!(
        out,
        "Values are each sensor's systematic error (estimate ± standard error); maintenance subtracts them. {}",
        corr.time_offsets
    );
    if let Some(id) = &r.run_id {
        let _ = writeln!(out, "\nRun {}.", md_esc(id));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_table_breakers() {
        assert_eq!(md_esc("a|b_c\nd"), "a\\|b\\_c d");
        assert_eq!(md_esc_inline("a_b -> <c>"), "a_b -> \\<c>");
    }
}
