//! The dataset parsers under hostile text (bounded, in CI): arbitrary strings and mutations of
//! valid files either parse or give an error naming where, never a panic.

use asom_data::{florence, generic, msr};
use proptest::prelude::*;

/// A small valid file in the documented CSV format (docs/data-formats.md).
fn valid_csv() -> String {
    let columns: Vec<String> = (0..20).map(|j| format!("x{j},y{j},z{j}")).collect();
    let mut s = format!("# fuzz seed\nsequence,label,subject,layout,{}\n", columns.join(","));
    for (sequence, label) in [("a", "wave"), ("b", "clap")] {
        for frame in 0..3 {
            let joints: Vec<String> =
                (0..20).map(|j| format!("{},{},{}", j as f32 * 0.1 + frame as f32 * 0.01, 1.0 - j as f32 * 0.07, 2.5)).collect();
            s.push_str(&format!("{sequence},{label},1,kinect-v1,{}\n", joints.join(",")));
        }
    }
    s
}

#[test]
fn the_fuzz_seed_file_is_valid() {
    let (data, _) = generic::parse_csv(&valid_csv(), "seed.csv").unwrap();
    assert_eq!(data.sequences.len(), 2);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    #[test]
    fn arbitrary_text_never_panics_a_parser(text in ".{0,400}") {
        let _ = msr::parse_rows(&text);
        let _ = florence::parse(&text, "fuzz.txt");
        let _ = generic::parse_csv(&text, "fuzz.csv");
        let _ = generic::parse_jsonl(&text, "fuzz.jsonl");
    }

    #[test]
    fn number_like_rows_never_panic(rows in prop::collection::vec(prop::collection::vec(prop_oneof![
        Just("nan".to_string()), Just("inf".to_string()), Just("-0".to_string()), Just("1e39".to_string()),
        any::<f32>().prop_map(|v| v.to_string()), "[0-9]{1,3}".prop_map(String::from)], 0..6), 0..40)) {
        let text: String = rows.iter().map(|r| r.join(" ") + "\n").collect();
        let _ = msr::parse_rows(&text);
        let _ = florence::parse(&text, "fuzz.txt");
    }

    #[test]
    fn mutated_csv_files_parse_or_fail_cleanly(flips in prop::collection::vec((any::<prop::sample::Index>(), any::<char>()), 1..6)) {
        let mut chars: Vec<char> = valid_csv().chars().collect();
        for (at, c) in flips {
            let i = at.index(chars.len());
            chars[i] = c;
        }
        let text: String = chars.into_iter().collect();
        let _ = generic::parse_csv(&text, "fuzz.csv");
    }
}
