//! SVG figures of a propeller fit (`plotters`, SVG backend): measured thrust against speed
//! with the fitted curve and its 95 % confidence band (the paper's Fig. 5), residuals
//! against speed, and two propellers side by side. Axes in r/min and N.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::fit::propeller_fit::OriginFit;
use crate::units::{rad_s_to_rpm, rpm_to_rad_s};

/// A figure could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("{file}: cannot draw the figure: {message}")]
pub struct PlotError {
    /// The output file.
    pub file: String,
    /// What went wrong.
    pub message: String,
}

fn err(file: &Path) -> impl Fn(String) -> PlotError + '_ {
    move |message| PlotError {
        file: file.display().to_string(),
        message,
    }
}

const SIZE: (u32, u32) = (800, 560);

fn draw_fit<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    name: &str,
    fit: &OriginFit,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let w = &fit.speeds_rad_s;
    let n_max = rad_s_to_rpm(w[w.len() - 1]) * 1.05;
    let f_max = fit
        .observed
        .iter()
        .copied()
        .chain(std::iter::once(fit.band95(rpm_to_rad_s(n_max)).1))
        .fold(0.0, f64::max)
        * 1.05;
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{name}: thrust vs speed, F = C_th n²"),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..n_max, 0.0..f_max)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("speed (r/min)")
        .y_desc("thrust (N)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .draw()
        .map_err(|e| e.to_string())?;
    let grid: Vec<f64> = (0..=100).map(|i| n_max * i as f64 / 100.0).collect();
    let mut band: Vec<(f64, f64)> = grid
        .iter()
        .map(|&n| (n, fit.band95(rpm_to_rad_s(n)).1))
        .collect();
    band.extend(
        grid.iter()
            .rev()
            .map(|&n| (n, fit.band95(rpm_to_rad_s(n)).0)),
    );
    chart
        .draw_series(std::iter::once(Polygon::new(band, RED.mix(0.25).filled())))
        .map_err(|e| e.to_string())?
        .label("95 % confidence band")
        .legend(|(x, y)| Rectangle::new([(x, y - 4), (x + 16, y + 4)], RED.mix(0.25).filled()));
    chart
        .draw_series(LineSeries::new(
            grid.iter().map(|&n| (n, fit.predict(rpm_to_rad_s(n)))),
            RED.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?
        .label("fit")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED.stroke_width(2)));
    chart
        .draw_series(
            w.iter()
                .zip(&fit.observed)
                .map(|(&om, &f)| Circle::new((rad_s_to_rpm(om), f), 4, BLUE.filled())),
        )
        .map_err(|e| e.to_string())?
        .label("measured")
        .legend(|(x, y)| Circle::new((x + 8, y), 4, BLUE.filled()));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// Data, fit and 95 % band of one propeller, written to `path` (SVG).
pub fn fit_figure(path: &Path, name: &str, fit: &OriginFit) -> Result<(), PlotError> {
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path)(e.to_string()))?;
    draw_fit(&root, name, fit).map_err(err(path))?;
    root.present().map_err(|e| err(path)(e.to_string()))
}

/// Residuals (N) against speed (r/min), written to `path` (SVG).
pub fn residual_figure(path: &Path, name: &str, fit: &OriginFit) -> Result<(), PlotError> {
    let e = err(path);
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
    let w = &fit.speeds_rad_s;
    let n_max = rad_s_to_rpm(w[w.len() - 1]) * 1.05;
    let r_max = fit
        .residuals
        .iter()
        .fold(0.0f64, |m, r| m.max(r.abs()))
        .max(1e-12)
        * 1.2;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{name}: thrust residuals"), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..n_max, -r_max..r_max)
        .map_err(|x| e(x.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("speed (r/min)")
        .y_desc("residual thrust (N)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .draw()
        .map_err(|x| e(x.to_string()))?;
    chart
        .draw_series(LineSeries::new([(0.0, 0.0), (n_max, 0.0)], BLACK))
        .map_err(|x| e(x.to_string()))?;
    chart
        .draw_series(
            w.iter()
                .zip(&fit.residuals)
                .map(|(&om, &r)| Circle::new((rad_s_to_rpm(om), r), 4, BLUE.filled())),
        )
        .map_err(|x| e(x.to_string()))?;
    root.present().map_err(|x| e(x.to_string()))
}

/// Two (or more) propellers side by side, each with its fit and band.
pub fn side_by_side(path: &Path, fits: &[(&str, &OriginFit)]) -> Result<(), PlotError> {
    let e = err(path);
    let cols = fits.len().max(1);
    let root = SVGBackend::new(path, (SIZE.0 * cols as u32 * 3 / 4, SIZE.1)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
    let areas = root.split_evenly((1, cols));
    for ((name, fit), area) in fits.iter().zip(&areas) {
        draw_fit(area, name, fit).map_err(&e)?;
    }
    root.present().map_err(|x| e(x.to_string()))
}
