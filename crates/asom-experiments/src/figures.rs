//! The figures `asom reproduce` draws: the paper's Fig. 2 (simulated against original A-SOM
//! activation patterns) and its companions (the imagined postures' error against steps
//! ahead; the imagined postures drawn above the real ones), Fig. 3 (prediction error
//! against the simulated share), confusion matrices, and the trained A-SOM's U-matrix.

use std::path::{Path, PathBuf};

use asom_model::simulation_quality::SimulationQuality;
use asom_model::{Dataset, Pipeline};
use plotters::style::RGBColor;

use crate::error::{ExperimentError, Result};
use crate::plot::{self, Heatmap, MapPanel, Series};
use crate::results::{accuracies, prefix_only_accuracies, simulated_with_prefix_accuracies, Run, PAPER_TABLE_3, SIMULATED_PERCENT};

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];
const ORIGINAL: RGBColor = RGBColor(31, 119, 180);
const SIMULATED: RGBColor = RGBColor(255, 127, 14);

/// The lighter shade of a colour, for the paper's line beside ours.
fn light(c: RGBColor) -> RGBColor {
    let up = |v: u8| (v as u16 + (255 - v as u16) * 55 / 100) as u8;
    RGBColor(up(c.0), up(c.1), up(c.2))
}

/// Fig. 3: the A-SOM's prediction error (100 - accuracy, mean over seeds) against the
/// percentage simulated, one line per dataset, the paper's beside it in a lighter shade.
pub fn prediction_error(protocol_name: &str, runs: &[&Run], out: &Path) -> Result<Option<PathBuf>> {
    let mut datasets: Vec<&str> = runs.iter().filter(|r| r.architecture == "asom").map(|r| r.dataset.as_str()).collect();
    datasets.dedup();
    if datasets.is_empty() {
        return Ok(None);
    }
    let names: Vec<(String, String)> = datasets.iter().map(|d| (format!("{d} (ours)"), format!("{d} (paper)"))).collect();
    let mut series = Vec::new();
    for (i, d) in datasets.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        let ours: Vec<(f64, f64)> = SIMULATED_PERCENT
            .iter()
            .enumerate()
            .filter_map(|(k, &p)| {
                let values = accuracies(runs, d, "asom", k);
                (!values.is_empty()).then(|| (p as f64, 100.0 - values.iter().sum::<f64>() / values.len() as f64))
            })
            .collect();
        series.push(Series { name: &names[i].0, points: ours, colour });
        if let Some((_, row)) = PAPER_TABLE_3.iter().find(|(n, _)| n == d) {
            let paper = SIMULATED_PERCENT.iter().zip(row).map(|(&p, &acc)| (p as f64, 100.0 - acc)).collect();
            series.push(Series { name: &names[i].1, points: paper, colour: light(colour) });
        }
    }
    let path = out.join(format!("fig3-prediction-error-{protocol_name}.png"));
    let seeds = runs.iter().map(|r| r.seed).collect::<std::collections::BTreeSet<_>>().len();
    plot::lines(
        &path,
        &format!("Prediction error with the end internally simulated ({protocol_name} protocol, {seeds} seed{})", if seeds == 1 { "" } else { "s" }),
        "% of each test sequence simulated",
        "error %",
        &series,
        false,
    )?;
    Ok(Some(path))
}

/// Fig. 3's companion (issue 18): Table 3's readings of one dataset as lines of prediction
/// error against the share simulated or cut off: the A-SOM simulating, its prefix twin, the
/// SOM on the same prefix, the simulation and its twin averaged, and the paper's. None when
/// the runs hold no A-SOM of the dataset.
pub fn readings_error(dataset: &str, protocol_name: &str, runs: &[&Run], out: &Path) -> Result<Option<PathBuf>> {
    let line = |values_at: &dyn Fn(usize) -> Vec<f64>| -> Vec<(f64, f64)> {
        SIMULATED_PERCENT
            .iter()
            .enumerate()
            .filter_map(|(k, &p)| {
                let values = values_at(k);
                (!values.is_empty()).then(|| (p as f64, 100.0 - values.iter().sum::<f64>() / values.len() as f64))
            })
            .collect()
    };
    let simulated = line(&|k| accuracies(runs, dataset, "asom", k));
    if simulated.is_empty() {
        return Ok(None);
    }
    let mut series = vec![
        Series { name: "A-SOM, simulated", points: simulated, colour: PALETTE[0] },
        Series { name: "A-SOM, prefix twin (cut off, not simulated)", points: line(&|k| prefix_only_accuracies(runs, dataset, "asom", k)), colour: PALETTE[1] },
        Series { name: "SOM on the same prefix", points: line(&|k| prefix_only_accuracies(runs, dataset, "som", k)), colour: PALETTE[3] },
        Series { name: "A-SOM, simulation and twin averaged", points: line(&|k| simulated_with_prefix_accuracies(runs, dataset, "asom", k)), colour: PALETTE[2] },
    ];
    // Runs without the SOM baseline, or from before the twin or the mean, lack those lines.
    series.retain(|s| !s.points.is_empty());
    if let Some((_, row)) = PAPER_TABLE_3.iter().find(|(n, _)| *n == dataset) {
        let paper = SIMULATED_PERCENT.iter().zip(row).map(|(&p, &acc)| (p as f64, 100.0 - acc)).collect();
        series.push(Series { name: "the paper's A-SOM", points: paper, colour: light(PALETTE[0]) });
    }
    let path = out.join(format!("fig3-readings-{dataset}-{protocol_name}.png"));
    let seeds = runs.iter().filter(|r| r.dataset == dataset).map(|r| r.seed).collect::<std::collections::BTreeSet<_>>().len();
    plot::lines(
        &path,
        &format!("{dataset}: simulating the end against cutting it off ({protocol_name} protocol, {seeds} seed{})", if seeds == 1 { "" } else { "s" }),
        "% of each test sequence simulated or cut off",
        "error %",
        &series,
        false,
    )?;
    Ok(Some(path))
}

/// Fig. 2's companion (issue 18): how far the imagined postures (the simulated winners'
/// native weights) are from the frames that really followed, against steps ahead, beside
/// holding the last observed frame, with 30 and 50 % of each test sequence simulated.
fn simulation_error(model: &Pipeline, test: &Dataset, out: &Path) -> Result<PathBuf> {
    let asom = model.asom().expect("map figures are drawn for A-SOM models");
    let names: Vec<(String, String)> = [30u32, 50].iter().map(|p| (format!("imagined, {p} % simulated"), format!("holding the last frame, {p} % cut"))).collect();
    let mut series = Vec::new();
    for (i, p) in [30u32, 50].into_iter().enumerate() {
        let fraction = p as f32 / 100.0;
        let continuations = crate::parallel::map(&test.sequences, |s| model.continuation(s, fraction))
            .into_iter()
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(ExperimentError::model(format!("simulating the test sequences of {}", test.name)))?;
        let q = SimulationQuality::measure(&continuations, &[], asom.native_weights(), asom.native_dim(), fraction);
        let steps = |errors: &[f64]| errors.iter().enumerate().map(|(k, &e)| ((k + 1) as f64, e)).collect();
        let colour = PALETTE[i];
        series.push(Series { name: &names[i].0, points: steps(&q.error_by_step_simulated), colour });
        series.push(Series { name: &names[i].1, points: steps(&q.error_by_step_hold_last), colour: light(colour) });
    }
    let path = out.join(format!("fig2-simulation-error-{}.png", test.name));
    plot::lines(
        &path,
        &format!("{}: imagined postures against the frames that followed", test.name),
        "steps ahead of the last observed frame",
        "posture error (preprocessed frame units)",
        &series,
        false,
    )?;
    Ok(path)
}

/// A confusion matrix pooled over seeds, whole sequences observed: rows are the true action,
/// each row's shade its share of the row, the count written in the cell.
pub fn confusion(dataset: &str, architecture: &str, protocol_name: &str, class_names: &[String], runs: &[&Run], out: &Path) -> Result<Option<PathBuf>> {
    let chosen: Vec<&&Run> = runs.iter().filter(|r| r.dataset == dataset && r.architecture == architecture).collect();
    let Some(first) = chosen.first().and_then(|r| r.test.first()) else { return Ok(None) };
    let n = first.confusion.len();
    let mut counts = vec![vec![0u32; n]; n];
    for r in &chosen {
        if let Some(e) = r.test.first() {
            for (t, row) in e.confusion.iter().enumerate().take(n) {
                for (p, &c) in row.iter().enumerate().take(n) {
                    counts[t][p] += c;
                }
            }
        }
    }
    let shares: Vec<Vec<f64>> = counts
        .iter()
        .map(|row| {
            let total: u32 = row.iter().sum();
            row.iter().map(|&c| if total > 0 { c as f64 / total as f64 } else { 0.0 }).collect()
        })
        .collect();
    let text: Vec<Vec<String>> = counts.iter().map(|row| row.iter().map(|&c| if c > 0 { c.to_string() } else { String::new() }).collect()).collect();
    let correct: u32 = (0..n).map(|i| counts[i][i]).sum();
    let total: u32 = counts.iter().flatten().sum();
    let path = out.join(format!("confusion-{dataset}-{architecture}-{protocol_name}.png"));
    plot::heatmap(
        &path,
        &Heatmap {
            title: &format!(
                "{dataset}, {}: {correct} of {total} test sequences ({:.1} %), {}",
                if architecture == "asom" { "A-SOM" } else { "SOM" },
                100.0 * correct as f64 / total.max(1) as f64,
                if chosen.len() == 1 { "one seed".to_string() } else { format!("{} seeds pooled", chosen.len()) }
            ),
            values: &shares,
            cell_text: Some(&text),
            row_labels: class_names,
            col_labels: class_names,
            row_desc: "true action (rows)",
            col_desc: "predicted action (columns)",
        },
    )?;
    Ok(Some(path))
}

/// Steps ahead drawn at most per strip of [`imagined_postures`].
const POSTURE_COLUMNS: usize = 8;

/// Fig. 2's sequences with their last half simulated, as postures: the simulated winners'
/// (what the map imagines) above the frames that really followed, a few steps ahead apart.
fn imagined_postures(model: &Pipeline, test: &Dataset, picked: &[usize], out: &Path) -> Result<Option<PathBuf>> {
    const SHARE: f32 = 0.5;
    let postures = model.neuron_postures();
    let joints = postures.joints.len();
    let mut strips = Vec::new();
    for &i in picked {
        let s = &test.sequences[i];
        let c = model.continuation(s, SHARE).map_err(ExperimentError::model(format!("imagining {} for the posture figure", s.sequence.id)))?;
        let steps = c.simulated_winners.len();
        if steps == 0 {
            continue;
        }
        let columns = (0..POSTURE_COLUMNS.min(steps))
            .map(|k| k * (steps - 1) / POSTURE_COLUMNS.min(steps).saturating_sub(1).max(1))
            .map(|step| {
                let neuron = c.simulated_winners[step];
                let imagined = postures.positions[neuron * joints..(neuron + 1) * joints].to_vec();
                (step + 1, imagined, model.posture_of(&c.frames[c.observed + step]))
            })
            .collect();
        strips.push(plot::PostureStrip { title: format!("{}: the last {} frames imagined from the first {}", test.class_names[s.label], steps, c.observed), columns });
    }
    if strips.is_empty() {
        return Ok(None);
    }
    let path = out.join(format!("fig2-imagined-postures-{}.png", test.name));
    let title = format!("{}: what the A-SOM imagines (its winners' postures, front view, turned upright) and what followed", test.name);
    plot::posture_strips(&path, &title, &postures.bones, &postures.neck, &strips, SIMULATED, ORIGINAL)?;
    Ok(Some(path))
}

/// Fig. 2 and the U-matrix, from one trained A-SOM and its test set: three test sequences of
/// different actions, each with its original winner trajectory (all frames observed) and the
/// trajectory with the last p % internally simulated.
pub fn map_figures(model: &Pipeline, test: &Dataset, out: &Path) -> Result<Vec<PathBuf>> {
    let Some(asom) = model.asom() else { return Ok(Vec::new()) };
    let grid = asom.grid();
    let mut written = Vec::new();
    // The first test sequence of each of three different actions.
    let mut picked: Vec<usize> = Vec::new();
    for (i, s) in test.sequences.iter().enumerate() {
        if picked.len() < 3 && !picked.iter().any(|&j| test.sequences[j].label == s.label) {
            picked.push(i);
        }
    }
    let percents = [20u32, 40, 50];
    let mut panels = Vec::new();
    for &i in &picked {
        let s = &test.sequences[i];
        let predicting = || format!("predicting {} for Fig. 2", s.sequence.id);
        let original = model.predict_with_simulated_fraction(&s.sequence, 0.0).map_err(ExperimentError::model(predicting()))?;
        for &p in &percents {
            let simulated = model.predict_with_simulated_fraction(&s.sequence, p as f32 / 100.0).map_err(ExperimentError::model(predicting()))?;
            let t = &simulated.trajectory;
            // The simulated part starts at the last observed winner.
            let tail = t.winners[t.observed.saturating_sub(1)..].to_vec();
            let predicted = &model.class_names()[simulated.recognition.class];
            panels.push(MapPanel {
                title: format!("{} ({} % simulated) -> {}", test.class_names[s.label], p, predicted),
                paths: vec![(original.trajectory.winners.clone(), ORIGINAL), (tail, SIMULATED)],
            });
        }
    }
    if !panels.is_empty() {
        let path = out.join(format!("fig2-simulated-vs-original-{}.png", test.name));
        plot::map_panels(
            &path,
            &format!("{}: A-SOM winners, original against internally simulated ({} x {} map)", test.name, grid.rows, grid.cols),
            grid.rows,
            grid.cols,
            &panels,
            percents.len(),
            &[("original (all frames observed; ring: first frame)", ORIGINAL), ("internally simulated continuation (ring: last observed frame)", SIMULATED)],
        )?;
        written.push(path);
    }
    written.push(simulation_error(model, test, out)?);
    if let Some(path) = imagined_postures(model, test, &picked, out)? {
        written.push(path);
    }
    let u = asom_model::map::u_matrix(grid, asom.native_weights(), asom.native_dim());
    let values: Vec<Vec<f64>> = u.chunks(grid.cols).map(|row| row.iter().map(|&v| v as f64).collect()).collect();
    let path = out.join(format!("asom-umatrix-{}.png", test.name));
    plot::heatmap(
        &path,
        &Heatmap {
            title: &format!("{}: U-matrix of the trained A-SOM (dark: far from its neighbours)", test.name),
            values: &values,
            cell_text: None,
            row_labels: &[],
            col_labels: &[],
            row_desc: "",
            col_desc: "",
        },
    )?;
    written.push(path);
    Ok(written)
}
