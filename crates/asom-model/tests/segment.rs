//! Continuous-stream settings of a fitted model, and the reader that uses them.

use asom_model::metrics::ContinuousEvaluation;
use asom_model::{Pipeline, PipelineConfig};
use asom_synth::continuous::{self, ContinuousConfig};
use asom_synth::{dataset, SynthConfig};

fn model() -> Pipeline {
    let config = PipelineConfig::from_toml("[preprocess]\nattention = \"all\"\n[asom]\nrows = 10\ncols = 10\nepochs = 3\n[som]\nrows = 10\ncols = 10\nepochs = 20\n").unwrap();
    config.fit(&dataset(&SynthConfig { subjects: 3, repetitions: 1, ..Default::default() }), 1, &mut |_| {}).unwrap()
}

#[test]
fn segment_overrides_change_only_what_they_name_and_refuse_the_rest() {
    let model = model();
    let tuned = model.with_segment_overrides("[segment]\nonset = 0.7\nunknown_below = 0.05\n").unwrap();
    let (a, b) = (&model.config().segment, &tuned.config().segment);
    assert_eq!((b.onset, b.unknown_below), (0.7, 0.05));
    assert_eq!((b.offset, b.energy_frames, b.pre_roll), (a.offset, a.energy_frames, a.pre_roll), "the rest stays as fitted");
    for (text, expected) in [
        ("[segment]\nonsett = 1.0\n", "onsett"),
        ("[segment]\nenergy_frames = 9\n", "refit"),
        ("[segment]\noffset = 5.0\n", "segment.offset"),
        ("[som]\nepochs = 3\n", "[segment]"),
        ("onset = 1.0\n", "[segment]"),
        ("[segment\n", "segment"),
    ] {
        let err = model.with_segment_overrides(text).unwrap_err().to_string();
        assert!(err.contains(expected), "{text:?} -> {err}");
    }
}

#[test]
fn a_higher_onset_finds_no_more_segments_and_an_unknown_margin_asserts_no_more_frames() {
    let model = model();
    let config = SynthConfig { subjects: 10, ..Default::default() };
    let data = continuous::dataset(&config, &ContinuousConfig::default(), &[9], 1);
    let score = |m: &Pipeline| {
        let d: Vec<_> = data.streams.iter().map(|s| asom_model::segment::read_stream(m, s, 40)).collect();
        let asserted: usize = d.iter().map(|x| x.asserted.iter().filter(|a| a.is_some()).count()).sum();
        let (_, counts) = ContinuousEvaluation::from_streams(&d);
        (counts.found_segments + d.iter().map(|x| x.segments.iter().filter(|s| s.2.is_none()).count()).sum::<usize>(), asserted)
    };
    let (segments, asserted) = score(&model);
    let (fewer, _) = score(&model.with_segment_overrides("[segment]\nonset = 3.0\n").unwrap());
    let (_, unsure) = score(&model.with_segment_overrides("[segment]\nunknown_below = 0.2\n").unwrap());
    assert!(segments > 0 && asserted > 0, "{segments} {asserted}");
    assert!(fewer <= segments && unsure <= asserted, "{fewer} <= {segments}, {unsure} <= {asserted}");
    assert!(fewer < segments || unsure < asserted, "the settings change something");
}
