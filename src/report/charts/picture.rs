//! The paper's Figure 3-1 as SVG: the busiest area's tracks and their
//! correlated plots without and with bias control, side by side, on one
//! scale. Plots take their track's colour and their sensor's marker.

use std::collections::BTreeMap;

use plotters::prelude::*;

use super::{err, palette};
use crate::report::picture::{PicturePanel, TrackPicture};
use crate::report::ReportError;

const PANEL_PX: u32 = 450;
/// Marker shapes, by the sensor's index among the picture's sensors.
const MARKERS: usize = 6;

/// The sensors of both panels, sorted: one marker each across the figure.
pub(crate) fn picture_sensors(p: &TrackPicture) -> Vec<&str> {
    let mut ids: Vec<&str> = p
        .with_bias_control
        .plots
        .iter()
        .chain(&p.without_bias_control.plots)
        .map(|x| x.sensor.as_str())
        .collect();
    ids.sort_unstable();
    ids.dedup();
    ids
}

/// The marker of sensor number `k`.
pub(crate) fn marker_name(k: usize) -> &'static str {
    ["dot", "triangle", "square", "cross", "diamond", "ring"][k % MARKERS]
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    panel: &PicturePanel,
    half_km: f64,
    sensors: &[&str],
) -> Result<(), ReportError> {
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 14))
        .margin(6)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(-half_km..half_km, -half_km..half_km)
        .map_err(err("track picture"))?;
    chart
        .configure_mesh()
        .x_desc("east, km")
        .y_desc("north, km")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style(("sans-serif", 10))
        .light_line_style(RGBColor(242, 242, 242))
        .draw()
        .map_err(err("track picture"))?;
    // Colours by the track's rank in this panel: neighbouring ids differ.
    let colour: BTreeMap<u64, RGBColor> = panel
        .tracks
        .keys()
        .enumerate()
        .map(|(i, &id)| (id, palette(i)))
        .collect();
    let grey = RGBColor(150, 150, 150);
    for (id, path) in &panel.tracks {
        let c = colour.get(id).copied().unwrap_or(grey);
        chart
            .draw_series(LineSeries::new(
                path.iter().map(|&(e, n)| (e / 1e3, n / 1e3)),
                c.stroke_width(2),
            ))
            .map_err(err("track picture"))?;
    }
    for p in &panel.plots {
        let c = colour.get(&p.track).copied().unwrap_or(grey);
        let at = (p.east_m / 1e3, p.north_m / 1e3);
        let k = sensors.iter().position(|s| *s == p.sensor).unwrap_or(0) % MARKERS;
        let style = c.mix(0.85).filled();
        let r = match k {
            0 => chart.draw_series(std::iter::once(Circle::new(at, 2, style))),
            1 => chart.draw_series(std::iter::once(TriangleMarker::new(at, 3, style))),
            2 => chart.draw_series(std::iter::once(Rectangle::new(
                [at, at],
                style.stroke_width(4),
            ))),
            3 => chart.draw_series(std::iter::once(Cross::new(at, 3, c.stroke_width(1)))),
            4 => chart.draw_series(std::iter::once(
                EmptyElement::at(at) + Polygon::new(vec![(0, -4), (3, 0), (0, 4), (-3, 0)], style),
            )),
            _ => chart.draw_series(std::iter::once(Circle::new(at, 3, c.stroke_width(1)))),
        };
        r.map_err(err("track picture"))?;
    }
    Ok(())
}

/// Both panels in one SVG, the comparison (without) on the left.
pub(crate) fn track_picture(p: &TrackPicture) -> Result<String, ReportError> {
    let half_km = p.side_m / 2e3;
    let sensors = picture_sensors(p);
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (2 * PANEL_PX, PANEL_PX)).into_drawing_area();
        root.fill(&WHITE).map_err(err("track picture"))?;
        let (left, right) = root.split_horizontally(PANEL_PX);
        let title = |what: &str, panel: &PicturePanel| {
            format!(
                "{what}: {} tracks, RMS deviation {}",
                panel.tracks.len(),
                panel
                    .rms_deviation_m()
                    .map(|v| format!("{v:.0} m"))
                    .unwrap_or_else(|| "—".into())
            )
        };
        draw_panel(
            &left,
            &title("without bias control", &p.without_bias_control),
            &p.without_bias_control,
            half_km,
            &sensors,
        )?;
        draw_panel(
            &right,
            &title("with bias control", &p.with_bias_control),
            &p.with_bias_control,
            half_km,
            &sensors,
        )?;
        root.present().map_err(err("track picture"))?;
    }
    Ok(buf)
}
