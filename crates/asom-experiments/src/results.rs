//! What a reproduction produces and how it is reported: the run records, the paper's own
//! Tables 2 and 3, accuracies per seed, and the Markdown report that sets ours beside them.

use std::fmt::Write as _;

use asom_model::metrics::Evaluation;
use serde::Serialize;

/// The paper's Table 2 (SOM, A-SOM) and Table 3, per dataset.
pub const PAPER_TABLE_2: [(&str, f64, f64); 3] = [("msr1", 86.00, 86.50), ("msr2", 59.61, 72.22), ("florence", 72.22, 74.10)];
pub const PAPER_TABLE_3: [(&str, [f64; 11]); 3] = [
    ("msr1", [86.50, 80.41, 79.87, 78.24, 79.19, 79.60, 78.24, 78.11, 73.65, 72.16, 70.41]),
    ("msr2", [72.22, 63.81, 63.35, 61.34, 61.50, 62.11, 61.96, 60.57, 59.57, 57.95, 54.32]),
    ("florence", [74.10, 72.22, 70.74, 70.74, 68.89, 69.63, 64.26, 62.59, 54.81, 49.63, 45.37]),
];
/// Cross-subject figures of skeleton-only methods in the literature, for scale beside ours
/// (issue 17): dataset, accuracy in %, source. Quoted from the sources' tables as the
/// literature cites them; MSR Action3D's 20-action figure is on the 557 sequences of
/// `files_used_in_cvpr12_paper.txt` (`msr-cvpr12`), odd subjects train, so it stands beside
/// `msr2` (566 sequences) only roughly.
pub const LITERATURE_CROSS_SUBJECT: [(&str, f64, &str); 6] = [
    ("msr2", 89.48, "Lie group (Vemulapalli, Arrate and Chellappa, CVPR 2014), 20 actions, 557 sequences"),
    ("msr-cvpr12", 89.48, "Lie group (Vemulapalli et al., CVPR 2014)"),
    ("msr-as1", 95.29, "Lie group (Vemulapalli et al., CVPR 2014)"),
    ("msr-as2", 83.87, "Lie group (Vemulapalli et al., CVPR 2014)"),
    ("msr-as3", 98.22, "Lie group (Vemulapalli et al., CVPR 2014)"),
    ("florence", 90.88, "Lie group (Vemulapalli et al., CVPR 2014), leave one actor out"),
];
pub const SIMULATED_PERCENT: [u32; 11] = [0, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50];

/// How a dataset is split into training and test sequences.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Protocol {
    /// 25 % stratified test set, 10 folds of the rest, the best model on validation tested once.
    Paper,
    /// MSR: odd subjects train, even test. Florence: leave one actor out.
    CrossSubject,
}

impl Protocol {
    /// The name figures and files use.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Paper => "paper",
            Protocol::CrossSubject => "cross-subject",
        }
    }
}

/// One (dataset, protocol, architecture, seed) run.
#[derive(Serialize)]
pub struct Run {
    pub dataset: String,
    pub protocol: Protocol,
    pub architecture: String,
    pub seed: u64,
    pub training_sequences: usize,
    pub test_sequences: usize,
    /// Validation accuracy of each fold's model (paper protocol).
    pub validation_accuracy: Vec<f64>,
    pub chosen_fold: Option<usize>,
    /// Test accuracy with 0, 5, ..., 50 % simulated (A-SOM), or just 0 % (SOM).
    pub test: Vec<Evaluation>,
    /// Test accuracy with 0, 5, ..., 50 % of each sequence cut off instead of simulated,
    /// the observed part classified by the prefix readouts (Table 3's "prefix only" rows;
    /// empty in results written before them).
    #[serde(default)]
    pub prefix_only: Vec<Evaluation>,
    /// A-SOM test accuracy at the same shares by the mean of the simulation's scores and
    /// its prefix twin's: what the imagined part adds to the observed one (empty for the SOM
    /// baseline and in results written before it).
    #[serde(default)]
    pub simulated_with_prefix: Vec<Evaluation>,
    pub fit_seconds: f64,
}

/// The protocols the runs used, in declaration order, each once.
pub fn protocols_of(runs: &[Run]) -> Vec<Protocol> {
    let mut protocols: Vec<Protocol> = runs.iter().map(|r| r.protocol).collect();
    protocols.sort_by_key(|p| *p as u8);
    protocols.dedup();
    protocols
}

/// Test accuracy in % of each seed's run of `dataset` and `architecture` at simulated
/// percentage index `k` (runs of one protocol).
pub fn accuracies(runs: &[&Run], dataset: &str, architecture: &str, k: usize) -> Vec<f64> {
    accuracies_of(runs, dataset, architecture, |r| r.test.get(k))
}

/// The same for the prefix twin: percentage index `k` cut off, the rest classified alone.
pub fn prefix_only_accuracies(runs: &[&Run], dataset: &str, architecture: &str, k: usize) -> Vec<f64> {
    accuracies_of(runs, dataset, architecture, |r| r.prefix_only.get(k))
}

/// The same for the simulation and its prefix twin averaged.
pub fn simulated_with_prefix_accuracies(runs: &[&Run], dataset: &str, architecture: &str, k: usize) -> Vec<f64> {
    accuracies_of(runs, dataset, architecture, |r| r.simulated_with_prefix.get(k))
}

fn accuracies_of(runs: &[&Run], dataset: &str, architecture: &str, pick: impl Fn(&Run) -> Option<&Evaluation>) -> Vec<f64> {
    runs.iter()
        .filter(|r| r.dataset == dataset && r.architecture == architecture)
        .filter_map(|r| pick(r).map(|e| 100.0 * e.accuracy))
        .collect()
}

#[derive(Serialize)]
pub struct Report {
    pub command: String,
    pub folds: usize,
    pub wall_seconds: f64,
    /// Each dataset's pipeline config (TOML), the architecture field aside.
    pub configs: std::collections::BTreeMap<String, String>,
    pub runs: Vec<Run>,
}

pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = if values.len() > 1 { values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    (mean, var.sqrt())
}

/// Table 2 and Table 3 with the paper's numbers beside ours (mean +- sample std over seeds).
pub fn markdown(report: &Report) -> String {
    let mut out = String::new();
    let mut datasets: Vec<&str> = report.runs.iter().map(|r| r.dataset.as_str()).collect();
    datasets.dedup();
    let tables = Tables { report, datasets };
    for protocol in protocols_of(&report.runs) {
        let name = match protocol {
            Protocol::Paper => format!("paper protocol (25 % stratified test set, best of {} folds on validation)", report.folds),
            Protocol::CrossSubject => "cross-subject protocol (MSR: odd subjects train; Florence: leave one actor out)".to_string(),
        };
        tables.table_2(&mut out, protocol, &name);
        if report.runs.iter().any(|r| r.protocol == protocol && (r.architecture == "asom" || !r.prefix_only.is_empty())) {
            tables.table_3(&mut out, protocol, &name);
        }
        out.push('\n');
    }
    let _ = writeln!(out, "Wall time {:.0} s. Command: `{}`", report.wall_seconds, report.command);
    out
}

/// A cell of a table: mean and sample std over the seeds, and how many seeds.
type Cell = Option<(f64, f64, usize)>;

/// The runs of a report, table by table.
struct Tables<'a> {
    report: &'a Report,
    datasets: Vec<&'a str>,
}

impl Tables<'_> {
    /// One cell: the accuracies `of` picks from the runs of `protocol`, over the seeds.
    fn cell_of(&self, of: fn(&[&Run], &str, &str, usize) -> Vec<f64>, dataset: &str, protocol: Protocol, arch: &str, k: usize) -> Cell {
        let of_protocol: Vec<&Run> = self.report.runs.iter().filter(|r| r.protocol == protocol).collect();
        let values = of(&of_protocol, dataset, arch, k);
        (!values.is_empty()).then(|| {
            let (m, s) = mean_std(&values);
            (m, s, values.len())
        })
    }

    fn cell(&self, dataset: &str, protocol: Protocol, arch: &str, k: usize) -> Cell {
        self.cell_of(accuracies, dataset, protocol, arch, k)
    }

    /// Table 2: the whole sequences, ours beside the paper's (and the literature's across people).
    fn table_2(&self, out: &mut String, protocol: Protocol, name: &str) {
        let show = |c: Cell| c.map_or("-".to_string(), |(m, s, _)| format!("{m:.2} ± {s:.2}"));
        let seeds = self.report.runs.iter().filter(|r| r.protocol == protocol).map(|r| r.seed).collect::<std::collections::BTreeSet<_>>();
        let beside = match protocol {
            Protocol::Paper => "the paper's single figures beside",
            Protocol::CrossSubject => "the paper's figures (from its own protocol: for scale only) beside",
        };
        let _ = writeln!(out, "## Table 2, {name}\n\nTest accuracy in %, mean ± standard deviation over seeds {seeds:?}; {beside}.\n");
        let cross_subject = protocol == Protocol::CrossSubject;
        let literature_header = if cross_subject { " best skeleton-only, cross-subject (literature) |" } else { "" };
        let _ = writeln!(out, "| dataset | SOM (ours) | SOM (paper) | A-SOM (ours) | A-SOM (paper) |{literature_header}\n|---|---|---|---|---|{}", if cross_subject { "---|" } else { "" });
        let mut sources = Vec::new();
        for d in &self.datasets {
            let paper = PAPER_TABLE_2.iter().find(|(n, ..)| n == d);
            let literature = match LITERATURE_CROSS_SUBJECT.iter().find(|(n, ..)| n == d) {
                _ if !cross_subject => String::new(),
                Some((_, figure, source)) => {
                    sources.push(format!("{d}: {source}"));
                    format!(" {figure:.2} |")
                }
                None => " - |".into(),
            };
            let _ = writeln!(
                out,
                "| {d} | {} | {} | {} | {} |{literature}",
                show(self.cell(d, protocol, "som", 0)),
                paper.map_or("-".into(), |p| format!("{:.2}", p.1)),
                show(self.cell(d, protocol, "asom", 0)),
                paper.map_or("-".into(), |p| format!("{:.2}", p.2)),
            );
        }
        if !sources.is_empty() {
            let _ = writeln!(out, "\nLiterature: {}.", sources.join("; "));
        }
    }

    /// Table 3: every simulated share, with the prefix twins and both readings averaged.
    fn table_3(&self, out: &mut String, protocol: Protocol, name: &str) {
        let _ = writeln!(
            out,
            "\n## Table 3, {name}\n\nA-SOM test accuracy in % with the last p % of each test sequence internally simulated; a \"(paper)\" row below a dataset is the paper's own (MSR(1), MSR(2), Florence). \
             \"Prefix only\" rows: the same share cut off instead, the observed part classified alone by readouts trained on training prefixes cut alike \
             (`som.prefix_readouts`; the whole-sequence readout where the config has none): the fair twin of internal simulation, and the SOM baseline on the same prefix.{}\n",
            if self.report.runs.iter().any(|r| r.protocol == protocol && !r.simulated_with_prefix.is_empty()) {
                " \"Simulation and prefix averaged\": the A-SOM deciding by the mean of the simulation's scores and its twin's (`simulated_with_prefix_accuracy` of `asom eval`)."
            } else {
                ""
            }
        );
        let shares = 0..SIMULATED_PERCENT.len();
        let header: Vec<String> = SIMULATED_PERCENT.iter().map(|p| p.to_string()).collect();
        let _ = writeln!(out, "| dataset | {} |\n|---|{}", header.join(" | "), "---|".repeat(header.len()));
        for d in &self.datasets {
            let ours: Vec<String> = shares.clone().map(|k| self.cell(d, protocol, "asom", k).map_or("-".into(), |(m, _, _)| format!("{m:.2}"))).collect();
            let _ = writeln!(out, "| {d} (ours) | {} |", ours.join(" | "));
            if let Some((_, row)) = PAPER_TABLE_3.iter().find(|(n, _)| n == d) {
                let paper: Vec<String> = row.iter().map(|v| format!("{v:.2}")).collect();
                let _ = writeln!(out, "| {d} (paper) | {} |", paper.join(" | "));
            }
            let rows: [(&str, Vec<Cell>); 3] = [
                ("prefix only, A-SOM", shares.clone().map(|k| self.cell_of(prefix_only_accuracies, d, protocol, "asom", k)).collect()),
                ("prefix only, SOM", shares.clone().map(|k| self.cell_of(prefix_only_accuracies, d, protocol, "som", k)).collect()),
                ("simulation and prefix averaged, A-SOM", shares.clone().map(|k| self.cell_of(simulated_with_prefix_accuracies, d, protocol, "asom", k)).collect()),
            ];
            for (label, row) in rows {
                if row.iter().any(Option::is_some) {
                    let cells: Vec<String> = row.iter().map(|c| c.map_or("-".into(), |(m, _, _)| format!("{m:.2}"))).collect();
                    let _ = writeln!(out, "| {d} ({label}) | {} |", cells.join(" | "));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(dataset: &str, protocol: Protocol, right: usize) -> Run {
        let names = vec!["a".to_string(), "b".to_string()];
        let decisions: Vec<(usize, usize)> = (0..4).map(|i| (i % 2, if i < right { i % 2 } else { 1 - i % 2 })).collect();
        Run {
            dataset: dataset.into(),
            protocol,
            architecture: "asom".into(),
            seed: 1,
            training_sequences: 8,
            test_sequences: 4,
            validation_accuracy: Vec::new(),
            chosen_fold: None,
            test: vec![Evaluation::from_decisions(&names, &decisions, 0.0)],
            prefix_only: Vec::new(),
            simulated_with_prefix: Vec::new(),
            fit_seconds: 1.0,
        }
    }

    #[test]
    fn cross_subject_tables_cite_the_literature_and_paper_tables_do_not() {
        let runs = vec![run("msr-as1", Protocol::Paper, 4), run("msr-as1", Protocol::CrossSubject, 3), run("synthetic", Protocol::CrossSubject, 2)];
        let report = Report { command: "asom reproduce".into(), folds: 2, wall_seconds: 1.0, configs: Default::default(), runs };
        let text = markdown(&report);
        let (paper, cross) = text.split_at(text.find("## Table 2, cross-subject").expect("a cross-subject table"));
        assert!(paper.contains("| msr-as1 | - | - | 100.00 ± 0.00 | - |\n"), "{paper}");
        assert!(!paper.contains("literature"), "{paper}");
        assert!(cross.contains("| msr-as1 | - | - | 75.00 ± 0.00 | - | 95.29 |\n"), "{cross}");
        assert!(cross.contains("| synthetic | - | - | 50.00 ± 0.00 | - | - |\n"), "{cross}");
        assert!(cross.contains("Literature: msr-as1: Lie group (Vemulapalli et al., CVPR 2014)."), "{cross}");
    }
}
