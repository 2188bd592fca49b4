//! Issue 18: is what the simulation adds to the observed part more than a second opinion?
//! Run 32 found that the mean of the simulation's scores and its prefix twin's beats the twin
//! alone in every cell. Any two readers averaged may beat one, so this sets the same budget
//! without a simulation beside it: the twin of model A averaged with the twin of model B (the
//! same config and people, another seed: a second vote of five that never imagines), and the
//! twin averaged with the whole-sequence readout reading the same observed frames (a second
//! readout of the same model, no simulation). If the simulation carries something the
//! observed part does not, simulation + twin beats both; and with both models, the four
//! readings beat the two twins.
//!
//! ```sh
//! ASOM_DATA_DIR=../shared/data cargo run --profile test -p asom-experiments --example second_opinion -- msr2 7 MODEL_A MODEL_B [MODEL_A MODEL_B ...]
//! ASOM_DATA_DIR=../shared/data cargo run --profile test -p asom-experiments --example second_opinion -- msr2 test even MODEL_A MODEL_B [...]
//! ```
//!
//! People as in `remembered_continuation`: a training person held out (the models trained on
//! the data set's training people less that person), or `test` and the test people (MSR:
//! `even`; Florence: one actor). Models come in pairs, A then B.

mod common;

use asom_model::{Pipeline, Recognition};

/// The readings of one sequence by one model at one cut.
struct Readings {
    simulated: Recognition,
    twin: Recognition,
    /// The whole-sequence readout on the observed frames alone.
    bare: Recognition,
}

fn read(model: &Pipeline, s: &asom_model::LabelledSequence, fraction: f32) -> Readings {
    let simulated = model.predict_with_simulated_fraction(&s.sequence, fraction).expect("an A-SOM model").recognition;
    let twin = model.predict_prefix_only(&s.sequence, fraction).expect("prefix readouts").recognition;
    let frames = model.preprocessor().encode(&s.sequence).expect("a usable sequence").len();
    // As `Pipeline::predict_with_simulated_fraction` cuts: at least one frame stays observed.
    let cut = ((fraction * frames as f32).round() as usize).min(frames.saturating_sub(1));
    let bare = model.predict_from_prefix(&s.sequence, frames - cut, 0).expect("an A-SOM model").recognition;
    Readings { simulated, twin, bare }
}

/// The mean of any number of readings' scores, and the class they favour together.
fn mean(readings: &[&Recognition]) -> usize {
    let n = readings.len() as f32;
    let scores: Vec<f32> = (0..readings[0].scores.len()).map(|c| readings.iter().map(|r| r.scores[c]).sum::<f32>() / n).collect();
    asom_model::map::argmax(&scores)
}

/// The class favoured by `w` x the simulation's scores + (1 - w) x the twin's.
fn weighted(simulated: &Recognition, twin: &Recognition, w: f32) -> usize {
    let scores: Vec<f32> = simulated.scores.iter().zip(&twin.scores).map(|(s, t)| w * s + (1.0 - w) * t).collect();
    asom_model::map::argmax(&scores)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let common::HeldOut { which, held_out, data, folds, first_model, .. } = common::held_out(&args);
    let test: Vec<_> = data.sequences.iter().filter(|s| held_out.contains(&s.subject)).collect();
    let training = data.sequences.iter().filter(|s| (folds.train)(s.subject) && !held_out.contains(&s.subject)).count();
    eprintln!("{which}: {} sequences of {held_out:?} read; the models must have been trained on the other {training}", test.len());
    let models = &args[first_model..];
    assert!(!models.is_empty() && models.len() % 2 == 0, "models come in pairs, A then B");
    let held_out = held_out.iter().map(u32::to_string).collect::<Vec<_>>().join(",");
    for pair in models.chunks(2) {
        let load = |p: &String| Pipeline::load(std::path::Path::new(p)).expect("a model file");
        let (a, b) = (load(&pair[0]), load(&pair[1]));
        for fraction in [0.3f32, 0.5] {
            let ra: Vec<Readings> = test.iter().map(|s| read(&a, s, fraction)).collect();
            let rb: Vec<Readings> = test.iter().map(|s| read(&b, s, fraction)).collect();
            let share_right = |decide: &dyn Fn(usize) -> usize| 100.0 * (0..test.len()).filter(|&i| decide(i) == test[i].label).count() as f64 / test.len().max(1) as f64;
            println!(
                "{which} {held_out} {} {} {:.0} % ({} sequences): simulated {:.2}, twin {:.2}, bare {:.2}; simulated+twin {:.2}, bare+twin {:.2}, twin+twin of B {:.2}; \
                 with B: simulated+simulated {:.2}, all four {:.2}, simulated+twin of A and twin of B {:.2}",
                pair[0],
                pair[1],
                100.0 * fraction,
                test.len(),
                share_right(&|i| ra[i].simulated.class),
                share_right(&|i| ra[i].twin.class),
                share_right(&|i| ra[i].bare.class),
                share_right(&|i| mean(&[&ra[i].simulated, &ra[i].twin])),
                share_right(&|i| mean(&[&ra[i].bare, &ra[i].twin])),
                share_right(&|i| mean(&[&ra[i].twin, &rb[i].twin])),
                share_right(&|i| mean(&[&ra[i].simulated, &rb[i].simulated])),
                share_right(&|i| mean(&[&ra[i].simulated, &ra[i].twin, &rb[i].simulated, &rb[i].twin])),
                share_right(&|i| mean(&[&ra[i].simulated, &ra[i].twin, &rb[i].twin])),
            );
            // The simulation's weight in the mean (0.5 above), as a config field would choose it.
            let weighted: Vec<String> = [0.3f32, 0.4, 0.6, 0.7, 0.8]
                .iter()
                .map(|&w| format!("w{w} {:.2}", share_right(&|i| weighted(&ra[i].simulated, &ra[i].twin, w))))
                .collect();
            println!("{which} {held_out} {} {} {:.0} % ({} sequences): weighted {}", pair[0], pair[1], 100.0 * fraction, test.len(), weighted.join(", "));
        }
    }
}
