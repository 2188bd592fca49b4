//! PNG line plots (plotters, drawn with the DejaVu Sans font from the system: Debian's
//! fonts-dejavu-core; `ASOM_FONT` names another TTF file).

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;

const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/local/share/fonts/DejaVuSans.ttf",
];

/// Registers the plot font once; an error says which files were tried.
fn register_font() -> Result<()> {
    static REGISTERED: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let candidates: Vec<String> =
                std::env::var("ASOM_FONT").into_iter().chain(FONT_PATHS.iter().map(|s| s.to_string())).collect();
            for path in &candidates {
                if let Ok(bytes) = std::fs::read(path) {
                    // plotters keeps the font for the life of the process.
                    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                    return plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
                        .map_err(|_| format!("{path} is not a usable TTF font"));
                }
            }
            Err(format!("no font for plot text: tried {} (install fonts-dejavu-core or set ASOM_FONT)", candidates.join(", ")))
        })
        .clone()
        .map_err(|e| anyhow!(e))
}

/// One named line of (x, y) points.
pub struct Series<'a> {
    pub name: &'a str,
    pub points: Vec<(f64, f64)>,
    pub colour: RGBColor,
}

/// Draws lines into a PNG: title, axis labels, legend; y on a log scale when `log_y`.
pub fn lines(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series<'_>], log_y: bool) -> Result<()> {
    register_font()?;
    let draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(path, (960, 540)).into_drawing_area();
        root.fill(&WHITE)?;
        let all = series.iter().flat_map(|s| s.points.iter());
        let x_max = all.clone().map(|p| p.0).fold(1e-9, f64::max);
        let y_max = all.clone().map(|p| p.1).fold(1e-9, f64::max) * 1.2;
        let y_min = all.map(|p| p.1).filter(|v| *v > 0.0).fold(f64::INFINITY, f64::min).min(y_max / 10.0).max(1e-3);
        let mut builder = ChartBuilder::on(&root);
        builder.caption(title, ("sans-serif", 24)).margin(16).x_label_area_size(44).y_label_area_size(64);
        macro_rules! finish {
            ($chart:expr) => {{
                let mut chart = $chart;
                chart.configure_mesh().x_desc(x_label).y_desc(y_label).label_style(("sans-serif", 15)).draw()?;
                for s in series {
                    let colour = s.colour;
                    chart
                        .draw_series(LineSeries::new(s.points.iter().copied(), colour.stroke_width(2)))?
                        .label(s.name)
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
                }
                chart.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).label_font(("sans-serif", 15)).draw()?;
            }};
        }
        if log_y {
            finish!(builder.build_cartesian_2d(0.0..x_max, (y_min..y_max).log_scale())?);
        } else {
            finish!(builder.build_cartesian_2d(0.0..x_max, 0.0..y_max)?);
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| anyhow!("drawing {}: {e}", path.display())).with_context(|| format!("plot {title:?}"))
}
