//! PNG line plots (plotters, drawn with the DejaVu Sans font from the system: Debian's
//! fonts-dejavu-core; `ASOM_FONT` names another TTF file).

use std::path::Path;

use plotters::prelude::*;

use crate::error::{ExperimentError, Result};

const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/local/share/fonts/DejaVuSans.ttf",
];

/// Registers the plot font once; an error says which files were tried.
fn register_font(path: &Path) -> Result<()> {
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
        .map_err(|reason| ExperimentError::Plot { path: path.to_path_buf(), reason })
}

/// One named line of (x, y) points.
pub struct Series<'a> {
    pub name: &'a str,
    pub points: Vec<(f64, f64)>,
    pub colour: RGBColor,
}

/// Draws lines into a PNG: title, axis labels, legend (upper left: the lines here rise to the right); y on a log scale when `log_y`.
pub fn lines(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series<'_>], log_y: bool) -> Result<()> {
    register_font(path)?;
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
                chart.configure_series_labels().position(SeriesLabelPosition::UpperLeft).background_style(WHITE.mix(0.85)).border_style(BLACK).label_font(("sans-serif", 15)).draw()?;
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
    draw().map_err(|e| ExperimentError::Plot { path: path.to_path_buf(), reason: format!("plot {title:?}: {e}") })
}

/// White to dark blue: how much of a row a cell holds, or how large a value is.
fn sequential(t: f64) -> RGBColor {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let mix = |a: f64, b: f64| (a + (b - a) * t).round() as u8;
    RGBColor(mix(255.0, 8.0), mix(255.0, 48.0), mix(255.0, 107.0))
}

/// A matrix as coloured cells (`values[row][col]`, scaled to its own range), with optional
/// text in each cell and labels on both axes: confusion matrices and U-matrices.
pub struct Heatmap<'a> {
    pub title: &'a str,
    pub values: &'a [Vec<f64>],
    pub cell_text: Option<&'a [Vec<String>]>,
    pub row_labels: &'a [String],
    pub col_labels: &'a [String],
    pub row_desc: &'a str,
    pub col_desc: &'a str,
}

pub fn heatmap(path: &Path, map: &Heatmap<'_>) -> Result<()> {
    register_font(path)?;
    let rows = map.values.len();
    let cols = map.values.first().map_or(0, |r| r.len());
    if rows == 0 || cols == 0 {
        return Err(ExperimentError::Plot { path: path.to_path_buf(), reason: format!("heatmap {:?}: no cells", map.title) });
    }
    let label_w = if map.row_labels.is_empty() { 40 } else { 190 };
    let label_h = if map.col_labels.is_empty() { 40 } else { 150 };
    let cell = ((760 / cols.max(rows)) as i32).clamp(12, 60);
    let (width, height) = (label_w + cell * cols as i32 + 40, 60 + cell * rows as i32 + label_h);
    let lo = map.values.iter().flatten().copied().filter(|v| v.is_finite()).fold(f64::INFINITY, f64::min);
    let hi = map.values.iter().flatten().copied().filter(|v| v.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    let span = if hi > lo { hi - lo } else { 1.0 };
    let draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(path, (width as u32, height as u32)).into_drawing_area();
        root.fill(&WHITE)?;
        root.draw(&Text::new(map.title.to_string(), (16, 16), ("sans-serif", 22).into_font()))?;
        let (x0, y0) = (label_w, 60);
        for (r, row) in map.values.iter().enumerate() {
            for (c, &v) in row.iter().enumerate() {
                let t = (v - lo) / span;
                let (x, y) = (x0 + c as i32 * cell, y0 + r as i32 * cell);
                root.draw(&Rectangle::new([(x, y), (x + cell, y + cell)], sequential(t).filled()))?;
                if let Some(text) = map.cell_text.and_then(|t| t.get(r)?.get(c)) {
                    let colour = if t > 0.55 { WHITE } else { BLACK };
                    let style = ("sans-serif", (cell / 3).clamp(9, 16)).into_font().color(&colour).pos(plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ));
                    root.draw(&Text::new(text.clone(), (x + cell / 2, y + cell / 2), style))?;
                }
            }
        }
        root.draw(&Rectangle::new([(x0, y0), (x0 + cols as i32 * cell, y0 + rows as i32 * cell)], BLACK.stroke_width(1)))?;
        let small = ("sans-serif", 14).into_font();
        for (r, label) in map.row_labels.iter().enumerate().take(rows) {
            root.draw(&Text::new(label.clone(), (8, y0 + r as i32 * cell + cell / 2 - 7), small.clone()))?;
        }
        let bottom = y0 + rows as i32 * cell;
        for (c, label) in map.col_labels.iter().enumerate().take(cols) {
            let style = small.clone().transform(FontTransform::Rotate90);
            root.draw(&Text::new(label.clone(), (x0 + c as i32 * cell + cell / 2 + 7, bottom + 6), style))?;
        }
        root.draw(&Text::new(map.row_desc.to_string(), (8, 40), ("sans-serif", 14).into_font().color(&RGBColor(90, 90, 90))))?;
        root.draw(&Text::new(map.col_desc.to_string(), (x0, height - 22), ("sans-serif", 14).into_font().color(&RGBColor(90, 90, 90))))?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| ExperimentError::Plot { path: path.to_path_buf(), reason: format!("plot {:?}: {e}", map.title) })
}

/// One panel of winner trajectories on a map.
pub struct MapPanel {
    pub title: String,
    /// (winners as row-major neuron indices, colour), drawn in order; each path's first
    /// point is ringed.
    pub paths: Vec<(Vec<usize>, RGBColor)>,
}

/// Panels of trajectories on a `rows` x `cols` map, `per_row` panels to a row, with a legend.
pub fn map_panels(path: &Path, title: &str, rows: usize, cols: usize, panels: &[MapPanel], per_row: usize, legend: &[(&str, RGBColor)]) -> Result<()> {
    register_font(path)?;
    if panels.is_empty() || rows == 0 || cols == 0 {
        return Err(ExperimentError::Plot { path: path.to_path_buf(), reason: format!("map figure {title:?}: nothing to draw") });
    }
    let per_row = per_row.max(1);
    let lines = panels.len().div_ceil(per_row);
    let cell = (300 / cols.max(rows)).max(4) as i32;
    let (pw, ph) = (cell * cols as i32 + 30, cell * rows as i32 + 50);
    let (width, height) = (pw * per_row as i32 + 20, ph * lines as i32 + 90);
    let draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(path, (width as u32, height as u32)).into_drawing_area();
        root.fill(&WHITE)?;
        root.draw(&Text::new(title.to_string(), (16, 14), ("sans-serif", 20).into_font()))?;
        let mut lx = 16;
        for (name, colour) in legend {
            root.draw(&PathElement::new(vec![(lx, 54), (lx + 24, 54)], colour.stroke_width(3)))?;
            root.draw(&Text::new(name.to_string(), (lx + 30, 46), ("sans-serif", 14).into_font()))?;
            lx += 40 + 8 * name.len() as i32;
        }
        for (i, panel) in panels.iter().enumerate() {
            let (px, py) = (10 + (i % per_row) as i32 * pw, 70 + (i / per_row) as i32 * ph);
            root.draw(&Text::new(panel.title.clone(), (px + 4, py), ("sans-serif", 14).into_font()))?;
            let (x0, y0) = (px + 4, py + 22);
            root.draw(&Rectangle::new([(x0, y0), (x0 + cell * cols as i32, y0 + cell * rows as i32)], RGBColor(245, 246, 248).filled()))?;
            root.draw(&Rectangle::new([(x0, y0), (x0 + cell * cols as i32, y0 + cell * rows as i32)], RGBColor(200, 200, 200).stroke_width(1)))?;
            let centre = |n: usize| (x0 + (n % cols) as i32 * cell + cell / 2, y0 + (n / cols) as i32 * cell + cell / 2);
            for (winners, colour) in &panel.paths {
                let points: Vec<(i32, i32)> = winners.iter().filter(|&&n| n < rows * cols).map(|&n| centre(n)).collect();
                root.draw(&PathElement::new(points.clone(), colour.stroke_width(2)))?;
                for &p in &points {
                    root.draw(&Circle::new(p, 2, colour.filled()))?;
                }
                if let Some(&first) = points.first() {
                    root.draw(&Circle::new(first, 5, colour.stroke_width(2)))?;
                }
            }
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| ExperimentError::Plot { path: path.to_path_buf(), reason: format!("plot {title:?}: {e}") })
}

/// A skeleton as points and (child, parent) bones between them.
pub type Skeleton = Vec<[f32; 3]>;

/// One sequence's strip: the postures imagined step by step above those really performed.
pub struct PostureStrip {
    pub title: String,
    /// Per column: (steps ahead, imagined posture, real posture).
    pub columns: Vec<(usize, Skeleton, Skeleton)>,
}

/// A posture turned about y until the mean of its `neck` joints is straight above the origin
/// (the body frame's own "up" wanders for trackers whose centre lies between the hips), seen
/// from the front: (y, height).
fn upright(posture: &[[f32; 3]], neck: &[usize]) -> Vec<(f32, f32)> {
    let (nx, nz) = neck.iter().filter_map(|&j| posture.get(j)).fold((0.0, 0.0), |(x, z), p| (x + p[0], z + p[2]));
    let angle = if neck.is_empty() { 0.0 } else { nx.atan2(nz) };
    let (s, c) = angle.sin_cos();
    posture.iter().map(|p| (p[1], p[0] * s + p[2] * c)).collect()
}

/// Strips of stick figures seen from the front (y to the right, up up, each turned upright by
/// its `neck` joints), one strip per sequence: the imagined postures in `imagined` above the
/// real ones in `real`, all on one scale.
pub fn posture_strips(path: &Path, title: &str, bones: &[(usize, usize)], neck: &[usize], strips: &[PostureStrip], imagined: RGBColor, real: RGBColor) -> Result<()> {
    register_font(path)?;
    let columns = strips.iter().map(|s| s.columns.len()).max().unwrap_or(0);
    if columns == 0 {
        return Err(ExperimentError::Plot { path: path.to_path_buf(), reason: format!("posture figure {title:?}: nothing to draw") });
    }
    let extent = strips
        .iter()
        .flat_map(|s| &s.columns)
        .flat_map(|(_, a, b)| a.iter().chain(b))
        .map(|p| p[1].abs().max(p[0].hypot(p[2])))
        .fold(1e-6f32, f32::max);
    let (cw, ch) = (110i32, 120i32);
    let sh = 2 * ch + 40;
    let (width, height) = (cw * columns as i32 + 120, sh * strips.len() as i32 + 60);
    let scale = 0.45 * ch as f32 / extent;
    let draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(path, (width as u32, height as u32)).into_drawing_area();
        root.fill(&WHITE)?;
        root.draw(&Text::new(title.to_string(), (16, 14), ("sans-serif", 20).into_font()))?;
        for (s, strip) in strips.iter().enumerate() {
            let top = 50 + s as i32 * sh;
            root.draw(&Text::new(strip.title.clone(), (16, top), ("sans-serif", 15).into_font()))?;
            for (row, (name, colour)) in [("imagined", imagined), ("real", real)].into_iter().enumerate() {
                let cy = top + 24 + row as i32 * ch + ch / 2;
                root.draw(&Text::new(name.to_string(), (16, cy - 8), ("sans-serif", 14).into_font().color(&colour)))?;
                for (c, (ahead, imagined_posture, real_posture)) in strip.columns.iter().enumerate() {
                    let cx = 110 + c as i32 * cw + cw / 2;
                    let posture = upright(if row == 0 { imagined_posture } else { real_posture }, neck);
                    let at = |&(y, up): &(f32, f32)| (cx + (y * scale) as i32, cy - (up * scale) as i32);
                    for &(child, parent) in bones {
                        if let (Some(a), Some(b)) = (posture.get(child), posture.get(parent)) {
                            root.draw(&PathElement::new(vec![at(a), at(b)], colour.stroke_width(2)))?;
                        }
                    }
                    if row == 1 {
                        root.draw(&Text::new(format!("+{ahead}"), (cx - 10, cy + ch / 2 - 6), ("sans-serif", 12).into_font()))?;
                    }
                }
            }
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| ExperimentError::Plot { path: path.to_path_buf(), reason: format!("plot {title:?}: {e}") })
}
