//! What a loader kept, repaired and left out, so that every exclusion is counted and shown.

use serde::{Deserialize, Serialize};

/// One thing a loader noticed in a file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Issue {
    /// File (and line, when known) the issue is in.
    pub location: String,
    pub what: String,
}

/// Counts of everything a load did besides keeping frames as they were.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LoadReport {
    pub files_read: usize,
    pub sequences_kept: usize,
    pub frames_kept: usize,
    /// Frames with every joint exactly zero (no skeleton tracked).
    pub zero_frames_dropped: usize,
    /// Joint values that overflowed (e.g. 2.147e9 in MSR's screen files) and were repaired
    /// from the nearest frame where that joint is valid.
    pub overflow_values_repaired: usize,
    /// Sequences left with no frame after cleaning.
    pub empty_sequences_excluded: usize,
    /// Files excluded because a line could not be parsed (each also in `issues`).
    pub malformed_files_excluded: usize,
    /// Sequences outside the requested subset.
    pub sequences_not_in_subset: usize,
    /// Incomplete last lines of JSON Lines files (an interrupted recording), skipped.
    pub torn_last_lines_skipped: usize,
    pub issues: Vec<Issue>,
}

impl LoadReport {
    pub fn issue(&mut self, location: impl Into<String>, what: impl Into<String>) {
        self.issues.push(Issue { location: location.into(), what: what.into() });
    }

    /// One line per count that is not zero, for printing.
    pub fn summary_lines(&self) -> Vec<String> {
        let mut lines = vec![format!(
            "{} files read, {} sequences and {} frames kept",
            self.files_read, self.sequences_kept, self.frames_kept
        )];
        let counts = [
            (self.zero_frames_dropped, "all-zero frames dropped"),
            (self.overflow_values_repaired, "overflow values repaired"),
            (self.empty_sequences_excluded, "empty sequences excluded"),
            (self.malformed_files_excluded, "malformed files excluded"),
            (self.sequences_not_in_subset, "sequences outside the subset"),
            (self.torn_last_lines_skipped, "incomplete last lines skipped"),
        ];
        for (n, what) in counts {
            if n > 0 {
                lines.push(format!("{n} {what}"));
            }
        }
        lines
    }
}
