//! The whole architecture: configured, fitted on labelled sequences, then used.
//!
//! `PipelineConfig::fit` runs the paper's two training phases: phase I trains the first layer
//! (A-SOM, or the baseline's SOM) on every training frame; phase II turns each training
//! sequence into its ordered vector and trains the SOM layer and the output layer together, in
//! one epoch loop, as the author's code does (optionally also on trajectories whose end the
//! A-SOM simulated, `som.simulated_training`). The fitted [`Pipeline`] recognises sequences and
//! predicts the intended action from a prefix with the rest internally simulated.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Mutex};

use serde::{Deserialize, Serialize};

use crate::asom::{Asom, AsomTrainingStep, Trajectory};
use crate::calibration::{Calibration, Evidence};
use crate::config::{Architecture, Classifier, Embedding, EnsembleConfig, Mirror, OrderedConfig, PipelineConfig, SomDistance, SpectrumSteps, Summary};
use crate::error::{ModelError, Result};
use crate::layout::{JointLayout, JointMapping};
use crate::map::Grid;
use crate::metrics::Evaluation;
use crate::ordered;
use crate::output::OutputLayer;
use crate::preprocess::{FrameMirror, Handedness, Preprocessor};
use crate::reader::{SequenceReader, Side};
use crate::segment::ContinuousReader;
use crate::simulation_quality::Continuation;
use crate::rng::Rng;
use crate::schedule::{DecayEvery, Decaying};
use crate::sequence::{Dataset, LabelledSequence, Sequence};
use crate::departure::Departure;
use crate::softmax::Softmax;
use crate::som::{Som, SomScratch, TrainingStep};

/// Independent random streams, so that e.g. changing the SOM layer's size does not change the
/// A-SOM's initial weights. A new random draw gets a stream of its own (the next number),
/// never a share of an existing one: models fitted before keep their weights bit for bit.
const STREAM_FIRST_LAYER_INIT: u64 = 1;
const STREAM_FIRST_LAYER_ORDER: u64 = 2;
const STREAM_SOM_INIT: u64 = 3;
const STREAM_OUTPUT_INIT: u64 = 4;
const STREAM_SOM_ORDER: u64 = 5;

/// The map that reads preprocessed frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) enum FirstLayer {
    Asom(Asom),
    Som(Som),
}

/// Which training phase a progress report is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Phase I: the A-SOM (or the baseline's first SOM) on frames.
    FirstLayer,
    /// Phase II: the SOM layer and the output layer on ordered vectors.
    SomAndOutput,
}

/// Reported after every epoch of training.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    pub phase: Phase,
    pub epoch: usize,
    pub epochs: usize,
    /// Which model of an ensemble is training (0 for the first) and how many there are
    /// (`ensemble.members`; 1 for one model).
    pub member: usize,
    pub members: usize,
}

/// A decision and the output layer's score for every class (eq. 9 activities).
#[derive(Clone, Debug, PartialEq)]
pub struct Recognition {
    pub class: usize,
    pub scores: Vec<f32>,
}

impl Recognition {
    /// Two readings of one sequence taken together: the mean of their scores, and the class
    /// it favours (the first on ties, as eq. 6).
    pub fn mean_of(a: &Recognition, b: &Recognition) -> Recognition {
        let scores: Vec<f32> = a.scores.iter().zip(&b.scores).map(|(x, y)| (x + y) / 2.0).collect();
        Recognition { class: crate::map::argmax(&scores), scores }
    }
}

/// A recognition from a partly observed sequence, with the trajectory it was made from.
#[derive(Clone, Debug, PartialEq)]
pub struct Prediction {
    pub recognition: Recognition,
    pub trajectory: Trajectory,
    /// The A-SOM's total activity (eq. 5) after the trajectory's last step, observed or
    /// imagined: the map a trace shows. `None` for the SOM baseline.
    pub activity: Option<Vec<f32>>,
}

/// A fitted model: every layer's weights plus what is needed to use and describe them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pipeline {
    config: PipelineConfig,
    class_names: Vec<String>,
    preprocessor: Preprocessor,
    first_layer: FirstLayer,
    k_max: usize,
    /// The paper's readout: layers 4 and 5 (or the softmax standing in for them) trained on
    /// the observed trajectories.
    layers: ReadoutLayers,
    /// Extra readouts for partly simulated trajectories (`som.simulated_readouts`), in config
    /// order.
    simulated_readouts: Vec<Readout>,
    /// Extra readouts for observed prefixes (`som.prefix_readouts`), in config order.
    prefix_readouts: Vec<Readout>,
    /// Mean number of usable frames of a training sequence: a live stream's default horizon.
    mean_training_frames: f32,
    /// Median motion energy of a training frame (mean joint displacement about the centroid
    /// over `segment.energy_frames`, metres): the scale of a continuous stream's onset and
    /// offset thresholds.
    motion_median: f32,
    /// The map from a prediction's evidence to the probability that it is right, fitted on
    /// validation streams after training (`asom calibrate`); `None` until then, when a
    /// prediction's confidence is its margin.
    calibration: Option<Calibration>,
    /// The readout of a reading's first frames (`departure.frames`); `None` when off.
    departure: Option<Departure>,
    /// The mirror a canonical-mirror model reads sequences through; derived from the
    /// preprocessor, so not stored in files.
    #[serde(skip)]
    reading_mirror: Option<FrameMirror>,
    /// The other members of the vote (`ensemble.members`), each a whole model of one seed
    /// fitted on the same data: every answer averages their readouts' scores with this
    /// model's. Empty for one model. Stored without voters of their own, so a file cannot
    /// nest models to any depth.
    #[serde(with = "voters_codec")]
    voters: Vec<Pipeline>,
}

/// A vote's members in a model file: each one's fields but `voters`, in [`Pipeline`]'s
/// order.
mod voters_codec {
    use super::*;

    #[derive(Serialize)]
    struct MemberRef<'a> {
        config: &'a PipelineConfig,
        class_names: &'a [String],
        preprocessor: &'a Preprocessor,
        first_layer: &'a FirstLayer,
        k_max: usize,
        layers: &'a ReadoutLayers,
        simulated_readouts: &'a [Readout],
        prefix_readouts: &'a [Readout],
        mean_training_frames: f32,
        motion_median: f32,
        calibration: &'a Option<Calibration>,
        departure: &'a Option<Departure>,
    }

    #[derive(Deserialize)]
    struct Member {
        config: PipelineConfig,
        class_names: Vec<String>,
        preprocessor: Preprocessor,
        first_layer: FirstLayer,
        k_max: usize,
        layers: ReadoutLayers,
        simulated_readouts: Vec<Readout>,
        prefix_readouts: Vec<Readout>,
        mean_training_frames: f32,
        motion_median: f32,
        calibration: Option<Calibration>,
        departure: Option<Departure>,
    }

    pub fn serialize<S: serde::Serializer>(voters: &[Pipeline], out: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = out.serialize_seq(Some(voters.len()))?;
        for v in voters {
            seq.serialize_element(&MemberRef {
                config: &v.config,
                class_names: &v.class_names,
                preprocessor: &v.preprocessor,
                first_layer: &v.first_layer,
                k_max: v.k_max,
                layers: &v.layers,
                simulated_readouts: &v.simulated_readouts,
                prefix_readouts: &v.prefix_readouts,
                mean_training_frames: v.mean_training_frames,
                motion_median: v.motion_median,
                calibration: &v.calibration,
                departure: &v.departure,
            })?;
        }
        seq.end()
    }

    pub fn deserialize<'de, D: serde::Deserializer<'de>>(input: D) -> std::result::Result<Vec<Pipeline>, D::Error> {
        let members = Vec::<Member>::deserialize(input)?;
        Ok(members
            .into_iter()
            .map(|m| Pipeline {
                config: m.config,
                class_names: m.class_names,
                preprocessor: m.preprocessor,
                first_layer: m.first_layer,
                k_max: m.k_max,
                layers: m.layers,
                simulated_readouts: m.simulated_readouts,
                prefix_readouts: m.prefix_readouts,
                mean_training_frames: m.mean_training_frames,
                motion_median: m.motion_median,
                calibration: m.calibration,
                departure: m.departure,
                reading_mirror: None,
                voters: Vec::new(),
            })
            .collect())
    }
}

/// A readout (a SOM layer and output layer, or the softmax standing in for them) trained on
/// trajectories with `share` of their end simulated
/// (`som.simulated_readouts`) or cut off (`som.prefix_readouts`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Readout {
    pub share: f32,
    layers: ReadoutLayers,
}

/// What reads a readout's ordered vectors (`output.classifier`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
enum ReadoutLayers {
    /// The paper's: the SOM layer, then the output layer on its unit-length activity.
    SomLayer { som: Som, output: OutputLayer },
    /// A softmax regression on the ordered vectors.
    Softmax(Softmax),
}

impl ReadoutLayers {
    /// Every class's score for an ordered vector: output-layer activities (eq. 9) or class
    /// probabilities.
    fn scores(&self, vector: &[f32], softmax_clip: f32) -> Vec<f32> {
        match self {
            ReadoutLayers::SomLayer { som, output } => {
                let mut activity = vec![0.0; som.grid().neurons()];
                som.activity(vector, &mut SomScratch::default(), &mut activity);
                unit_length(&mut activity);
                output.activity(&activity)
            }
            ReadoutLayers::Softmax(softmax) => softmax.scores_within(vector, softmax_clip),
        }
    }

    /// Checks a readout read from a file against the sizes the rest of the model implies,
    /// refreshing the SOM layer's derived data.
    fn check_and_refresh(&mut self, share: f32, config: &PipelineConfig, input: usize, classes: usize) -> std::result::Result<(), String> {
        match (self, config.output.classifier) {
            (ReadoutLayers::SomLayer { som, output }, Classifier::SomLayer) => {
                som.check_and_refresh(&format!("SOM layer (share {share})"))?;
                if som.dim() != input || som.grid() != Grid::new(config.som.rows, config.som.cols) {
                    return Err(format!("SOM layer (share {share}): {} inputs on a {:?} grid, the config and K_max ask for {input} on {} x {}", som.dim(), som.grid(), config.som.rows, config.som.cols));
                }
                output.check()?;
                if output.classes() != classes || output.dim() != som.grid().neurons() {
                    return Err(format!(
                        "output layer (share {share}): {} neurons over {} inputs for {classes} classes and {} SOM neurons",
                        output.classes(),
                        output.dim(),
                        som.grid().neurons()
                    ));
                }
                Ok(())
            }
            (ReadoutLayers::Softmax(softmax), Classifier::Softmax) => {
                softmax.check()?;
                if softmax.dim() != input || softmax.classes() != classes {
                    return Err(format!("softmax readout (share {share}): {} classes over {} inputs, the model has {classes} classes and {input}-number ordered vectors", softmax.classes(), softmax.dim()));
                }
                Ok(())
            }
            (_, kind) => Err(format!("readout (share {share}) is not the {kind:?} readout the config names")),
        }
    }
}

/// What one readout of phase II is trained on.
enum ReadoutJob<'a> {
    /// The paper's: the observed trajectories (and any `simulated_training` ones).
    Paper { vectors: &'a [Vec<f32>], labels: &'a [usize] },
    /// `som.simulated_readouts`: the training sequences with `share` of their end simulated.
    Simulated { share: f32, asom: &'a Asom, encoded: &'a [Vec<Vec<f32>>] },
    /// `som.prefix_readouts`: the training trajectories with `share` of their end cut off.
    Prefix { share: f32, trajectories: &'a [Vec<usize>], encoded: &'a [Vec<Vec<f32>>] },
}

impl ReadoutJob<'_> {
    fn share(&self) -> f32 {
        match *self {
            ReadoutJob::Paper { .. } => 0.0,
            ReadoutJob::Simulated { share, .. } | ReadoutJob::Prefix { share, .. } => share,
        }
    }
}

/// What every readout job shares.
#[derive(Clone, Copy)]
struct ReadoutInputs<'a> {
    first_layer: &'a FirstLayer,
    observed_labels: &'a [usize],
    classes: usize,
    som_input: usize,
    k_max: usize,
    seed: u64,
}

struct Rates {
    alpha: Decaying,
    rho: Decaying,
    beta: Option<Decaying>,
    every: DecayEvery,
}

impl Rates {
    fn tick(&mut self, unit: DecayEvery) {
        if unit == self.every {
            self.alpha.advance();
            self.rho.advance();
            if let Some(b) = &mut self.beta {
                b.advance();
            }
        }
    }
}

impl PipelineConfig {
    /// Fits every layer on a labelled dataset. Deterministic: the same config, data and seed
    /// give the same model, bit for bit.
    pub fn fit(&self, data: &Dataset, seed: u64, progress: &mut dyn FnMut(Progress)) -> Result<Pipeline> {
        self.fit_on_threads(data, seed, 1, progress)
    }

    /// [`PipelineConfig::fit`] with phase II's readouts (the paper's, the simulated and the
    /// prefix ones) trained side by side on up to `threads` threads, or, for a lone SOM-layer
    /// readout, its map split between two threads within every step: the same model, bit for
    /// bit, on any number of threads.
    /// With `ensemble.members` above 1, the members after the first are fitted on the seeds
    /// after `seed`, up to `threads` of them side by side, and vote in every answer.
    pub fn fit_on_threads(&self, data: &Dataset, seed: u64, threads: usize, progress: &mut dyn FnMut(Progress)) -> Result<Pipeline> {
        self.validate()?;
        unknown_confidence_needs_calibration(&self.segment, false)?;
        check_training_data(data)?;
        let member = PipelineConfig { ensemble: EnsembleConfig::default(), ..self.clone() };
        let members = self.ensemble.members;
        let mut fitted = Vec::with_capacity(members);
        // Members share nothing, so a model is the same bits however they are spread: side by
        // side, one per thread (an A-SOM first layer runs on one thread, so a lone member
        // would leave the other cores idle in phase I); a member left over alone gets them all.
        for first in (0..members).step_by(threads.max(1)) {
            let group: Vec<usize> = (first..members.min(first + threads.max(1))).collect();
            fitted.extend(member.fit_members(data, seed, &group, threads, members, progress)?);
        }
        let mut fitted = fitted.into_iter();
        let mut model = fitted.next().expect("at least one member");
        model.voters = fitted.collect();
        model.config = self.clone();
        Ok(model)
    }

    /// The members numbered `group` of a vote of `members`, side by side on `threads` threads
    /// (shared evenly), in group order; `progress` hears every member's epochs on this thread.
    fn fit_members(&self, data: &Dataset, seed: u64, group: &[usize], threads: usize, members: usize, progress: &mut dyn FnMut(Progress)) -> Result<Vec<Pipeline>> {
        let member_seed = |k: usize| seed.wrapping_add(k as u64);
        if let [k] = *group {
            return Ok(vec![self.fit_one(data, member_seed(k), threads, &mut |p| progress(Progress { member: k, members, ..p }))?]);
        }
        let each = (threads / group.len()).max(1);
        let (report, reports) = mpsc::channel::<Progress>();
        std::thread::scope(|scope| {
            let workers: Vec<_> = group
                .iter()
                .map(|&k| {
                    let report = report.clone();
                    // The receiver lives until every member is done, so a send cannot fail.
                    scope.spawn(move || self.fit_one(data, member_seed(k), each, &mut |p| report.send(Progress { member: k, members, ..p }).unwrap_or(())))
                })
                .collect();
            drop(report);
            for p in reports {
                progress(p);
            }
            workers.into_iter().map(|w| w.join().expect("a member's training panicked")).collect()
        })
    }

    /// One model (the whole pipeline, one seed).
    fn fit_one(&self, data: &Dataset, seed: u64, threads: usize, progress: &mut dyn FnMut(Progress)) -> Result<Pipeline> {
        let sequences: Vec<&Sequence> = data.sequences.iter().map(|s| &s.sequence).collect();
        let preprocessor = Preprocessor::fit(&self.preprocess, &data.layout, &sequences)?;
        let mut encoded: Vec<Vec<Vec<f32>>> =
            sequences.iter().map(|s| preprocessor.encode(s)).collect::<Result<_>>()?;
        let mut observed_labels: Vec<usize> = data.sequences.iter().map(|s| s.label).collect();
        match (self.preprocess.mirror, preprocessor.frame_mirror()?) {
            (Mirror::Augment, Some(mirror)) => {
                let mirrored: Vec<Vec<Vec<f32>>> = encoded.iter().map(|frames| frames.iter().map(|f| mirror.apply(f)).collect()).collect();
                encoded.extend(mirrored);
                observed_labels.extend_from_within(..);
            }
            (Mirror::Canonical, Some(_)) => {
                for frames in &mut encoded {
                    let whole = frames.len();
                    preprocessor.orient(frames, whole)?;
                }
            }
            _ => {}
        }
        crate::augment::extend_with_copies(&mut encoded, &mut observed_labels, preprocessor.selected_joints().len(), &self.augment, seed);
        let dim = preprocessor.dim();

        // Phase I.
        let first_layer = self.fit_first_layer(&encoded, dim, seed, threads, progress);
        let trajectories: Vec<Vec<usize>> = encoded.iter().map(|frames| first_layer_winners(&first_layer, frames, 0)).collect();
        let k_max = self.ordered.k_max.unwrap_or_else(|| ordered::k_max(trajectories.iter().map(|t| t.as_slice())));
        let mut vectors: Vec<Vec<f32>> =
            trajectories.iter().zip(&encoded).map(|(t, frames)| ordered_vector(&self.ordered, &first_layer, t, &ObservedFrames::new(frames), k_max)).collect();
        let mut labels = observed_labels.clone();
        if let FirstLayer::Asom(asom) = &first_layer {
            for &fraction in &self.som.simulated_training {
                vectors.extend(self.simulated_vectors(asom, &first_layer, &encoded, fraction, k_max));
                labels.extend_from_slice(&observed_labels);
            }
        }

        // Phase II: the paper's readout, then one per `simulated_readouts` share, then one per
        // `prefix_readouts` share.
        let som_input = ordered_dim(&self.ordered, &first_layer, k_max);
        let mut jobs = vec![ReadoutJob::Paper { vectors: &vectors, labels: &labels }];
        if let FirstLayer::Asom(asom) = &first_layer {
            jobs.extend(self.som.simulated_readouts.iter().map(|&share| ReadoutJob::Simulated { share, asom, encoded: &encoded }));
        }
        jobs.extend(self.som.prefix_readouts.iter().map(|&share| ReadoutJob::Prefix { share, trajectories: &trajectories, encoded: &encoded }));
        let inputs = ReadoutInputs { first_layer: &first_layer, observed_labels: &observed_labels, classes: data.class_names.len(), som_input, k_max, seed };
        let mut fitted = self.fit_readouts(&jobs, &inputs, threads, progress).into_iter();
        let layers = fitted.next().expect("the paper's readout is the first job");
        let mut readouts = jobs[1..].iter().zip(fitted).map(|(job, layers)| Readout { share: job.share(), layers });
        let simulated_count = jobs.iter().filter(|j| matches!(j, ReadoutJob::Simulated { .. })).count();
        let simulated_readouts: Vec<Readout> = readouts.by_ref().take(simulated_count).collect();
        let prefix_readouts: Vec<Readout> = readouts.collect();

        let mean_training_frames = encoded.iter().map(|e| e.len()).sum::<usize>() as f32 / encoded.len() as f32;
        let motion_median = crate::segment::median_energy(&sequences, self.segment.energy_frames, preprocessor.layout());
        let reading_mirror = reading_mirror(&preprocessor)?;
        let departure = (self.departure.frames >= 2)
            .then(|| Departure::fit(&encoded, &observed_labels, data.class_names.len(), &self.departure, self.output.softmax_params()));
        Ok(Pipeline {
            reading_mirror,
            motion_median,
            config: self.clone(),
            class_names: data.class_names.clone(),
            preprocessor,
            first_layer,
            k_max,
            layers,
            simulated_readouts,
            prefix_readouts,
            mean_training_frames,
            calibration: None,
            departure,
            voters: Vec::new(),
        })
    }

    /// Fits every readout job, each from the same seeded weights and order, on up to
    /// `threads` threads (the jobs share nothing, so the models are the same bits on any
    /// number); results in job order. `progress` hears of every finished epoch, on this thread.
    fn fit_readouts(&self, jobs: &[ReadoutJob], inputs: &ReadoutInputs, threads: usize, progress: &mut dyn FnMut(Progress)) -> Vec<ReadoutLayers> {
        let per_job = match self.output.classifier {
            Classifier::SomLayer => self.som.epochs,
            Classifier::Softmax => self.output.softmax_epochs,
        };
        let epochs = per_job * jobs.len();
        let mut done = 0;
        let mut tick = move |progress: &mut dyn FnMut(Progress)| {
            done += 1;
            progress(Progress { phase: Phase::SomAndOutput, epoch: done, epochs, member: 0, members: 1 });
        };
        if threads <= 1 || jobs.len() == 1 {
            // One readout alone gets the threads within each of its steps.
            return jobs.iter().map(|job| self.fit_readout_job(job, inputs, threads, &mut |_| tick(progress))).collect();
        }
        let next = AtomicUsize::new(0);
        let fitted: Vec<Mutex<Option<ReadoutLayers>>> = jobs.iter().map(|_| Mutex::new(None)).collect();
        let (epoch_done, epochs_done) = mpsc::channel::<()>();
        std::thread::scope(|scope| {
            for _ in 0..threads.min(jobs.len()) {
                let (next, fitted, epoch_done) = (&next, &fitted, epoch_done.clone());
                scope.spawn(move || loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(i) else { break };
                    // The receiver lives until every worker is done, so a send cannot fail.
                    let readout = self.fit_readout_job(job, inputs, 1, &mut |_| epoch_done.send(()).unwrap_or(()));
                    *fitted[i].lock().expect("a worker panicked") = Some(readout);
                });
            }
            drop(epoch_done);
            for () in epochs_done {
                tick(progress);
            }
        });
        fitted.into_iter().map(|slot| slot.into_inner().expect("a worker panicked").expect("every job ran")).collect()
    }

    /// One readout job: its ordered vectors, then the readout on them.
    fn fit_readout_job(&self, job: &ReadoutJob, inputs: &ReadoutInputs, threads: usize, progress: &mut dyn FnMut(usize)) -> ReadoutLayers {
        let ReadoutInputs { first_layer, observed_labels, k_max, .. } = *inputs;
        match *job {
            ReadoutJob::Paper { vectors, labels } => self.fit_readout(vectors, labels, inputs, threads, progress),
            ReadoutJob::Simulated { share, asom, encoded } => {
                let vectors = self.simulated_vectors(asom, first_layer, encoded, share, k_max);
                self.fit_readout(&vectors, observed_labels, inputs, threads, progress)
            }
            ReadoutJob::Prefix { share, trajectories, encoded } => {
                let vectors = self.prefix_vectors(first_layer, trajectories, encoded, share, k_max);
                self.fit_readout(&vectors, observed_labels, inputs, threads, progress)
            }
        }
    }

    /// The ordered vector of every training sequence's observed prefix with `share` of its
    /// end cut off (the first layer is causal: a prefix's winners begin its whole trajectory).
    fn prefix_vectors(&self, first_layer: &FirstLayer, trajectories: &[Vec<usize>], encoded: &[Vec<Vec<f32>>], share: f32, k_max: usize) -> Vec<Vec<f32>> {
        trajectories
            .iter()
            .zip(encoded)
            .map(|(winners, frames)| {
                let observed = winners.len() - simulated_steps(winners.len(), share);
                ordered_vector(&self.ordered, first_layer, &winners[..observed], &ObservedFrames::new(&frames[..observed]), k_max)
            })
            .collect()
    }

    /// The ordered vector of every training sequence with `share` of its end simulated.
    fn simulated_vectors(&self, asom: &Asom, first_layer: &FirstLayer, encoded: &[Vec<Vec<f32>>], share: f32, k_max: usize) -> Vec<Vec<f32>> {
        encoded
            .iter()
            .map(|frames| {
                let simulated = simulated_steps(frames.len(), share);
                let observed = &frames[..frames.len() - simulated];
                let winners = asom.run(observed, simulated, false).winners;
                ordered_vector(&self.ordered, first_layer, &winners, &ObservedFrames::new(observed), k_max)
            })
            .collect()
    }

    /// One readout on ordered vectors: layers 4 and 5 trained together in one epoch loop, as
    /// the author's code does, every readout from the same seeded weights and order; or the
    /// softmax standing in for them (`output.classifier`).
    fn fit_readout(
        &self,
        vectors: &[Vec<f32>],
        labels: &[usize],
        inputs: &ReadoutInputs,
        threads: usize,
        progress: &mut dyn FnMut(usize),
    ) -> ReadoutLayers {
        let ReadoutInputs { classes, som_input, seed, .. } = *inputs;
        if self.output.classifier == Classifier::Softmax {
            return ReadoutLayers::Softmax(Softmax::fit(vectors, labels, classes, self.output.softmax_params(), progress));
        }
        let s = &self.som;
        let som_grid = Grid::new(s.rows, s.cols);
        let mut som = Som::new(som_grid, som_input, s.sigma, s.s_exp, s.distance, &mut Rng::derive(seed, STREAM_SOM_INIT));
        let mut output = OutputLayer::new(classes, som_grid.neurons(), &mut Rng::derive(seed, STREAM_OUTPUT_INIT));
        let steps = self.phase_two_steps(vectors.len(), seed);
        som.train_with_activity(vectors, &steps, threads, |t, activity| {
            unit_length(activity);
            output.train_step(activity, labels[steps[t].input], self.output.gamma);
            if (t + 1) % vectors.len() == 0 {
                progress((t + 1) / vectors.len());
            }
        });
        ReadoutLayers::SomLayer { som, output }
    }

    /// Phase II's steps: every epoch the inputs in a new seeded order, each at the rates the
    /// decay schedule has reached.
    fn phase_two_steps(&self, inputs: usize, seed: u64) -> Vec<TrainingStep> {
        let s = &self.som;
        let mut rates = Rates {
            alpha: Decaying::new(s.alpha, self.decay.rule),
            rho: Decaying::new(s.rho, self.decay.rule),
            beta: None,
            every: self.decay.every,
        };
        let mut order: Vec<usize> = (0..inputs).collect();
        let mut rng = Rng::derive(seed, STREAM_SOM_ORDER);
        let mut steps = Vec::with_capacity(s.epochs * inputs);
        for _ in 0..s.epochs {
            rng.shuffle(&mut order);
            for &input in &order {
                steps.push(TrainingStep { input, alpha: rates.alpha.value(), rho: rates.rho.value() });
                rates.tick(DecayEvery::Step);
            }
            rates.tick(DecayEvery::Epoch);
        }
        steps
    }

    fn fit_first_layer(&self, encoded: &[Vec<Vec<f32>>], dim: usize, seed: u64, threads: usize, progress: &mut dyn FnMut(Progress)) -> FirstLayer {
        let a = &self.asom;
        let mut init = Rng::derive(seed, STREAM_FIRST_LAYER_INIT);
        let mut order_rng = Rng::derive(seed, STREAM_FIRST_LAYER_ORDER);
        let mut order: Vec<usize> = (0..encoded.len()).collect();
        let mut rates = Rates {
            alpha: Decaying::new(a.alpha, self.decay.rule),
            rho: Decaying::new(a.rho, self.decay.rule),
            beta: Some(Decaying::new(a.beta, self.decay.rule)),
            every: self.decay.every,
        };
        let mut report = |epoch: usize| progress(Progress { phase: Phase::FirstLayer, epoch: epoch + 1, epochs: a.epochs, member: 0, members: 1 });
        // Every frame of every sequence, numbered for the epoch's steps.
        let frames: Vec<&[f32]> = encoded.iter().flatten().map(Vec::as_slice).collect();
        let firsts: Vec<usize> = encoded.iter().scan(0, |next, frames| Some(std::mem::replace(next, *next + frames.len()))).collect();
        match self.architecture {
            Architecture::Asom => {
                let mut asom = Asom::new(a, dim, &mut init).training();
                let mut steps = Vec::with_capacity(frames.len());
                for epoch in 0..a.epochs {
                    order_rng.shuffle(&mut order);
                    steps.clear();
                    for &i in &order {
                        let (first, len) = (firsts[i], encoded[i].len());
                        for input in first..first + len {
                            let beta = rates.beta.as_ref().map_or(0.0, |b| b.value());
                            let (starts_sequence, ends_sequence) = (input == first, input + 1 == first + len);
                            steps.push(AsomTrainingStep { input, alpha: rates.alpha.value(), rho: rates.rho.value(), beta, starts_sequence, ends_sequence });
                            rates.tick(DecayEvery::Step);
                        }
                    }
                    asom.train_steps(&frames, &steps, threads);
                    rates.tick(DecayEvery::Epoch);
                    report(epoch);
                }
                FirstLayer::Asom(asom.finish())
            }
            Architecture::Som => {
                // The baseline's first layer: eq. 2's squared distance on frames, Table 1's A-SOM column.
                let grid = Grid::new(a.rows, a.cols);
                let mut som = Som::new(grid, dim, a.sigma, a.s_exp, SomDistance::SquaredEuclidean, &mut init).training();
                let mut steps = Vec::with_capacity(frames.len());
                for epoch in 0..a.epochs {
                    order_rng.shuffle(&mut order);
                    steps.clear();
                    for &i in &order {
                        for input in firsts[i]..firsts[i] + encoded[i].len() {
                            steps.push(TrainingStep { input, alpha: rates.alpha.value(), rho: rates.rho.value() });
                            rates.tick(DecayEvery::Step);
                        }
                    }
                    som.train_steps(&frames, &steps, threads);
                    rates.tick(DecayEvery::Epoch);
                    report(epoch);
                }
                FirstLayer::Som(som.finish())
            }
        }
    }
}

/// Only canonical models mirror at recognition time; augmented ones learned both sides.
fn reading_mirror(preprocessor: &Preprocessor) -> Result<Option<FrameMirror>> {
    match preprocessor.config().mirror {
        Mirror::Canonical => preprocessor.frame_mirror(),
        Mirror::Off | Mirror::Augment => Ok(None),
    }
}

fn check_training_data(data: &Dataset) -> Result<()> {
    if data.sequences.is_empty() {
        return Err(ModelError::InvalidTrainingData("no training sequences".into()));
    }
    if data.class_names.is_empty() {
        return Err(ModelError::InvalidTrainingData("no class names".into()));
    }
    if let Some(s) = data.sequences.iter().find(|s| s.label >= data.class_names.len()) {
        return Err(ModelError::InvalidTrainingData(format!(
            "sequence {} has label {} but there are {} classes",
            s.sequence.id,
            s.label,
            data.class_names.len()
        )));
    }
    Ok(())
}

fn unit_length(v: &mut [f32]) {
    let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if norm > 0.0 {
        for x in v.iter_mut() {
            *x /= norm;
        }
    }
}

/// `segment.unknown_confidence` is a probability: only a calibrated model's confidence is one.
fn unknown_confidence_needs_calibration(segment: &crate::config::SegmentConfig, calibrated: bool) -> Result<()> {
    if segment.unknown_confidence > 0.0 && !calibrated {
        return Err(ModelError::InvalidConfig {
            field: "segment.unknown_confidence".into(),
            reason: format!("{} is a probability, which only a calibrated model's confidence is: calibrate the model on validation streams first (asom calibrate --unknown-confidence), or use segment.unknown_below (a margin)", segment.unknown_confidence),
        });
    }
    Ok(())
}

fn check_fraction(fraction: f32) -> Result<()> {
    if (0.0..=1.0).contains(&fraction) {
        Ok(())
    } else {
        Err(ModelError::InvalidConfig { field: "simulated fraction".into(), reason: format!("{fraction} is outside [0, 1]") })
    }
}

/// What each first-layer neuron pictures ([`Pipeline::neuron_postures`]): a skeleton in the
/// body frame of the preprocessing (origin the body centre, x forward, y towards the left
/// hip, z up; in its units, the standard body length), as smoothed and mirrored as the map
/// was trained. Joints the model does not attend to are absent.
#[derive(Clone, Debug, PartialEq)]
pub struct NeuronPostures {
    /// The layout's indices of the joints drawn, in layout order.
    pub joints: Vec<usize>,
    /// (child, parent) as indices into `joints`: the layout's bones between drawn joints.
    pub bones: Vec<(usize, usize)>,
    /// The drawn joints whose mean is the layout's neck (indices into `joints`; empty when
    /// none is drawn). The paper's body frame takes "up" from the body centre's offset from
    /// the hip line, which is small and unsteady for trackers whose centre sits between the
    /// hips: turned about the hip line (y) until the neck is straight above the origin, a
    /// posture is drawn upright.
    pub neck: Vec<usize>,
    /// Neuron-major (row-major neuron index, then `joints`' order).
    pub positions: Vec<[f32; 3]>,
}

/// Table 3's cut: the last `fraction` of `frames` steps simulated, at least one observed.
fn simulated_steps(frames: usize, fraction: f32) -> usize {
    ((fraction * frames as f32).round() as usize).min(frames.saturating_sub(1))
}

/// The grid and the native weights (neuron-major) of the first layer.
fn first_layer_map(layer: &FirstLayer) -> (Grid, &[f32], usize) {
    match layer {
        FirstLayer::Asom(a) => (a.grid(), a.native_weights(), a.native_dim()),
        FirstLayer::Som(s) => (s.grid(), s.weights(), s.dim()),
    }
}

/// Numbers per ordered vector: K_max activations (eqs. 16-20) of 2 (grid) or frame-dimension
/// (posture) numbers, or the spectrum's parts times its coefficients times its steps'
/// numbers, or both.
fn ordered_dim(ordered: &OrderedConfig, layer: &FirstLayer, k_max: usize) -> usize {
    let frame_dim = first_layer_map(layer).2;
    let placed = match ordered.embedding {
        Embedding::Grid => 2,
        Embedding::Posture => frame_dim,
    };
    let step = match ordered.spectrum_steps {
        SpectrumSteps::Placed => placed,
        SpectrumSteps::Frames => frame_dim,
    };
    // Saturating: k_max may come from a model file that has not been validated yet.
    let path = placed.saturating_mul(k_max);
    let spectrum = step.saturating_mul(ordered::SPECTRUM_PARTS).saturating_mul(ordered.spectrum_coefficients);
    match ordered.summary {
        Summary::Path => path,
        Summary::Spectrum => spectrum,
        Summary::PathAndSpectrum => path.saturating_add(spectrum),
    }
}

/// Layer 3 on a first-layer winner trajectory, summarised as configured. `frames` are the
/// encoded frames of the trajectory's first (observed) steps; only a spectrum of
/// `spectrum_steps = "frames"` reads them, and takes the steps after them (simulated) at their
/// winners' postures.
fn ordered_vector(ordered: &OrderedConfig, layer: &FirstLayer, winners: &[usize], frames: &ObservedFrames, k_max: usize) -> Vec<f32> {
    let (grid, weights, dim) = first_layer_map(layer);
    let posture = |w: usize| &weights[w * dim..(w + 1) * dim];
    let path = || match ordered.embedding {
        Embedding::Grid => ordered::ordered_vector(grid, winners, k_max),
        Embedding::Posture => ordered::ordered_vector_with(winners, k_max, dim, |w, out| out.extend_from_slice(posture(w))),
    };
    let spectrum = || {
        let coefficients = ordered.spectrum_coefficients;
        match (ordered.spectrum_steps, ordered.embedding) {
            (SpectrumSteps::Placed, Embedding::Grid) => {
                let points: Vec<f32> = winners.iter().flat_map(|&w| grid.position(w)).collect();
                ordered::spectrum(&points, 2, coefficients)
            }
            (SpectrumSteps::Placed, Embedding::Posture) => {
                let points: Vec<f32> = winners.iter().flat_map(|&w| posture(w)).copied().collect();
                ordered::spectrum(&points, dim, coefficients)
            }
            (SpectrumSteps::Frames, _) => frames_spectrum(winners, frames, dim, coefficients, posture),
        }
    };
    match ordered.summary {
        Summary::Path => path(),
        Summary::Spectrum => spectrum(),
        Summary::PathAndSpectrum => {
            let mut both = path();
            both.extend(spectrum());
            both
        }
    }
}

/// The observed frames a reading hands layer 3, with the spectrum sums over them that the
/// members of a vote share: they read the same frames and simulate to the same length, so
/// the sums over the frames are taken once per prediction, not once per member.
pub(crate) struct ObservedFrames<'f> {
    frames: &'f [Vec<f32>],
    shared: std::cell::RefCell<Option<ordered::SpectrumSums>>,
}

impl<'f> ObservedFrames<'f> {
    pub(crate) fn new(frames: &'f [Vec<f32>]) -> Self {
        ObservedFrames { frames, shared: std::cell::RefCell::new(None) }
    }

    /// How many of a trajectory's `steps` steps have a frame.
    fn observed(&self, steps: usize) -> usize {
        self.frames.len().min(steps)
    }

    /// The sums over the frames of a trajectory of `steps` steps.
    fn sums(&self, steps: usize, dim: usize, coefficients: usize) -> ordered::SpectrumSums {
        let mut shared = self.shared.borrow_mut();
        if let Some(sums) = shared.as_ref().filter(|s| s.steps() == steps) {
            return sums.clone();
        }
        let mut sums = ordered::SpectrumSums::new(steps, dim, coefficients);
        for frame in &self.frames[..self.observed(steps)] {
            sums.extend(frame);
        }
        *shared = Some(sums.clone());
        sums
    }
}

/// The spectrum of a trajectory's observed frames followed by its simulated steps at their
/// winners' postures.
fn frames_spectrum<'w>(winners: &[usize], frames: &ObservedFrames, dim: usize, coefficients: usize, posture: impl Fn(usize) -> &'w [f32]) -> Vec<f32> {
    let mut sums = frames.sums(winners.len(), dim, coefficients);
    for &w in &winners[frames.observed(winners.len())..] {
        sums.extend(posture(w));
    }
    sums.finish()
}

fn first_layer_winners(layer: &FirstLayer, frames: &[Vec<f32>], simulate_steps: usize) -> Vec<usize> {
    match layer {
        FirstLayer::Asom(asom) => asom.run(frames, simulate_steps, false).winners,
        FirstLayer::Som(som) => {
            let mut scratch = SomScratch::default();
            frames.iter().map(|x| som.winner(x, &mut scratch)).collect()
        }
    }
}

impl Pipeline {
    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    pub fn class_names(&self) -> &[String] {
        &self.class_names
    }

    pub fn preprocessor(&self) -> &Preprocessor {
        &self.preprocessor
    }

    /// How this model reads frames of another layout: by joint name, its joints the other
    /// layout lacks placed where its training people had them (docs/wire-format.md).
    pub fn mapping_from(&self, from: &JointLayout) -> Result<JointMapping> {
        Ok(JointMapping::between(from, self.preprocessor.layout())?.placed_as(self.preprocessor.canonical_skeleton()))
    }

    pub(crate) fn first_layer(&self) -> &FirstLayer {
        &self.first_layer
    }

    /// The grid of the first layer (the A-SOM, or the baseline's first SOM): the map a
    /// trajectory's winners index.
    pub fn first_layer_grid(&self) -> Grid {
        first_layer_map(&self.first_layer).0
    }

    /// Numbers per preprocessed frame: the first layer's (native) input dimension.
    pub fn first_layer_dim(&self) -> usize {
        first_layer_map(&self.first_layer).2
    }

    /// The posture each first-layer neuron pictures (issue 18: what the map imagines is a
    /// posture): the position part of its native weights as a skeleton in the body frame.
    pub fn neuron_postures(&self) -> NeuronPostures {
        let layout = self.preprocessor.layout();
        let (_, weights, dim) = first_layer_map(&self.first_layer);
        let joints = self.drawn_joints();
        let slot = |joint: usize| joints.iter().position(|&j| j == joint);
        let bones = joints
            .iter()
            .enumerate()
            .filter_map(|(child, &joint)| Some((child, slot(layout.parents[joint]?)?)))
            .collect();
        let neck = layout.neck.joints().iter().filter_map(|&j| slot(j)).collect();
        let positions = weights.chunks_exact(dim.max(1)).flat_map(|neuron| self.posture_with(&joints, neuron)).collect();
        NeuronPostures { joints, bones, neck, positions }
    }

    /// An encoded frame, or a neuron's native weights, as the skeleton
    /// [`Pipeline::neuron_postures`] draws (its joints, in its order).
    pub fn posture_of(&self, native: &[f32]) -> Vec<[f32; 3]> {
        self.posture_with(&self.drawn_joints(), native)
    }

    /// [`Pipeline::posture_of`] for the drawn joints `joints`.
    fn posture_with(&self, joints: &[usize], native: &[f32]) -> Vec<[f32; 3]> {
        let selected = self.preprocessor.selected_joints();
        joints
            .iter()
            .map(|joint| match selected.iter().position(|j| j == joint) {
                Some(s) if native.len() >= 3 * s + 3 => [native[3 * s], native[3 * s + 1], native[3 * s + 2]],
                // The one-joint body centre: the body frame's origin.
                _ => [0.0; 3],
            })
            .collect()
    }

    /// The attended joints, in layout order, and a centre that is one joint (the body
    /// frame's origin, never a weight of its own).
    fn drawn_joints(&self) -> Vec<usize> {
        let pre = &self.preprocessor;
        let centre = pre.layout().centre.single().filter(|c| !pre.selected_joints().contains(c));
        let mut joints: Vec<usize> = pre.selected_joints().iter().copied().chain(centre).collect();
        joints.sort_unstable();
        joints
    }

    /// The other members of the vote (`ensemble.members`); empty for one model.
    pub fn voters(&self) -> &[Pipeline] {
        &self.voters
    }

    /// The readout of a reading's first frames, if `departure.frames` asked for one.
    pub fn departure(&self) -> Option<&Departure> {
        self.departure.as_ref()
    }

    pub(crate) fn reading_mirror(&self) -> Option<&FrameMirror> {
        self.reading_mirror.as_ref()
    }

    /// A reader for a live sequence, fed one captured frame at a time. A canonical-mirror
    /// model's reader reads both sides (see [`crate::reader`]).
    pub fn reader(&self) -> SequenceReader<'_> {
        SequenceReader::new(self, if self.reading_mirror.is_some() { Side::Both } else { Side::Captured })
    }

    /// The side a canonical-mirror model reads a sequence on, knowing its observed frames.
    fn side_for(&self, observed: &[Vec<f32>]) -> Side {
        match &self.reading_mirror {
            Some(mirror) if Handedness::of(mirror, observed).prefers_mirror() => Side::Mirrored,
            _ => Side::Captured,
        }
    }

    /// A reader that has read these encoded frames, the whole observed part of a sequence:
    /// knowing it, a canonical-mirror model picks the side first and reads only that one.
    fn read_observed(&self, frames: &[Vec<f32>]) -> SequenceReader<'_> {
        let mut reader = SequenceReader::new(self, self.side_for(frames));
        for frame in frames {
            reader.push_encoded(frame);
        }
        reader
    }

    pub fn k_max(&self) -> usize {
        self.k_max
    }

    pub fn mean_training_frames(&self) -> f32 {
        self.mean_training_frames
    }

    /// Median motion energy of a training frame: the scale of `segment.onset` and `offset`.
    pub fn motion_median(&self) -> f32 {
        self.motion_median
    }

    /// The calibration of this model's confidences, if it has been calibrated.
    pub fn calibration(&self) -> Option<&Calibration> {
        self.calibration.as_ref()
    }

    /// This model with its confidences calibrated (fitted on validation streams: see
    /// [`crate::calibration`]); nothing else changes.
    pub fn with_calibration(&self, calibration: Calibration) -> Pipeline {
        let mut model = self.clone();
        model.calibration = Some(calibration);
        model
    }

    /// This model as fitted, its confidences margins again (and `segment.unknown_confidence`,
    /// a probability, off).
    pub fn without_calibration(&self) -> Pipeline {
        let mut model = self.clone();
        model.calibration = None;
        model.config.segment.unknown_confidence = 0.0;
        model
    }

    /// What a prediction's confidence is computed from.
    pub fn evidence(&self, prediction: &Prediction) -> Evidence {
        Evidence::of(prediction, self.mean_training_frames)
    }

    /// A prediction's confidence: the probability that it names the right action for a
    /// calibrated model, the margin of its two best output activities (eq. 9) otherwise.
    pub fn confidence(&self, prediction: &Prediction) -> f32 {
        match &self.calibration {
            Some(c) => c.confidence(&self.evidence(prediction)),
            None => crate::segment::margin(&prediction.recognition.scores),
        }
    }

    /// This model with other continuous-stream settings (`segment.*`), e.g. thresholds chosen
    /// on validation streams after fitting. `energy_frames` must stay as fitted: the training
    /// motion scale was measured over it.
    pub fn with_segment_config(&self, segment: crate::config::SegmentConfig) -> Result<Pipeline> {
        if segment.energy_frames != self.config.segment.energy_frames {
            return Err(ModelError::InvalidConfig {
                field: "segment.energy_frames".into(),
                reason: format!("the model measured its training motion over {} frames; refit to change it", self.config.segment.energy_frames),
            });
        }
        unknown_confidence_needs_calibration(&segment, self.calibration.is_some())?;
        let mut model = self.clone();
        model.config.segment = segment;
        model.config.validate()?;
        Ok(model)
    }

    /// This model with some `segment.*` settings changed by a TOML text holding a `[segment]`
    /// table (e.g. `[segment]\nonset = 0.7`); the settings it does not name keep the model's
    /// values. Unknown keys are errors.
    pub fn with_segment_overrides(&self, text: &str) -> Result<Pipeline> {
        let invalid = |reason: String| ModelError::InvalidConfig { field: "segment".into(), reason };
        let mut file: toml::Table = text.parse().map_err(|e: toml::de::Error| invalid(e.to_string()))?;
        let overrides = match file.remove("segment") {
            Some(toml::Value::Table(t)) => t,
            Some(_) => return Err(invalid("`segment` must be a table: [segment]".into())),
            None => return Err(invalid("no [segment] table".into())),
        };
        if let Some(other) = file.keys().next() {
            return Err(invalid(format!("only a [segment] table can be changed on a fitted model, not {other:?}")));
        }
        let mut merged = toml::Table::try_from(&self.config.segment).map_err(|e| invalid(e.to_string()))?;
        merged.extend(overrides);
        let segment: crate::config::SegmentConfig = toml::Value::Table(merged).try_into().map_err(|e: toml::de::Error| invalid(e.to_string()))?;
        self.with_segment_config(segment)
    }

    /// A reader for a continuous stream: it finds the actions and reads each from its onset
    /// (see [`crate::segment`]).
    pub fn continuous_reader(&self) -> ContinuousReader<'_> {
        ContinuousReader::new(self)
    }

    /// The A-SOM, when the architecture has one.
    pub fn asom(&self) -> Option<&Asom> {
        match &self.first_layer {
            FirstLayer::Asom(a) => Some(a),
            FirstLayer::Som(_) => None,
        }
    }

    /// The simulated share each readout was trained on: 0 (the paper's layers) first.
    pub fn readout_shares(&self) -> Vec<f32> {
        std::iter::once(0.0).chain(self.simulated_readouts.iter().map(|r| r.share)).collect()
    }

    /// The readout trained on the largest share not above `simulated_share` (the observed one
    /// when none is): a readout reads trajectories at least as imagined as those it learned.
    fn readout_for(&self, simulated_share: f32) -> &ReadoutLayers {
        let mut best = &self.layers;
        let mut best_share = 0.0;
        for r in &self.simulated_readouts {
            if r.share <= simulated_share && r.share > best_share {
                best = &r.layers;
                best_share = r.share;
            }
        }
        best
    }

    /// The share each prefix readout was trained with cut off (`som.prefix_readouts`), in
    /// config order; empty when the model has none.
    pub fn prefix_readout_shares(&self) -> Vec<f32> {
        self.prefix_readouts.iter().map(|r| r.share).collect()
    }

    /// The prefix readout trained on the cut share nearest `cut_share` (the paper's layers
    /// count as share 0; on a tie the smaller share).
    fn prefix_readout_for(&self, cut_share: f32) -> &ReadoutLayers {
        let mut best = &self.layers;
        let mut best_gap = cut_share.abs();
        for r in &self.prefix_readouts {
            let gap = (r.share - cut_share).abs();
            if gap < best_gap {
                best = &r.layers;
                best_gap = gap;
            }
        }
        best
    }

    /// Layers 3-5 on a first-layer winner trajectory whose first `observed` winners came from
    /// native input and the rest from internal simulation. `frames`: the encoded frames of the
    /// observed steps, which a spectrum of `ordered.spectrum_steps = "frames"` reads (others
    /// ignore them; pass `&[]`).
    pub fn classify_trajectory(&self, winners: &[usize], observed: usize, frames: &[Vec<f32>]) -> Recognition {
        self.classify_trajectory_of(winners, observed, &ObservedFrames::new(frames))
    }

    /// [`Pipeline::classify_trajectory`] with frames whose spectrum sums a vote shares.
    pub(crate) fn classify_trajectory_of(&self, winners: &[usize], observed: usize, frames: &ObservedFrames) -> Recognition {
        let simulated = winners.len().saturating_sub(observed);
        let share = if winners.is_empty() { 0.0 } else { simulated as f32 / winners.len() as f32 };
        self.read_out(winners, frames, self.readout_for(share))
    }

    /// Layers 3-5 on the winners of an observed prefix believed to miss `cut_share` of its
    /// action (nothing simulated): the prefix twin of [`Pipeline::classify_trajectory`].
    pub fn classify_prefix(&self, winners: &[usize], cut_share: f32, frames: &[Vec<f32>]) -> Recognition {
        self.classify_prefix_of(winners, cut_share, &ObservedFrames::new(frames))
    }

    /// [`Pipeline::classify_prefix`] with frames whose spectrum sums a vote shares.
    pub(crate) fn classify_prefix_of(&self, winners: &[usize], cut_share: f32, frames: &ObservedFrames) -> Recognition {
        self.read_out(winners, frames, self.prefix_readout_for(cut_share))
    }

    /// Whether layer 3 reads the observed frames themselves (a spectrum of
    /// `spectrum_steps = "frames"`), so that a reader must keep them.
    pub(crate) fn reads_frames(&self) -> bool {
        let o = &self.config.ordered;
        o.summary != Summary::Path && o.spectrum_steps == SpectrumSteps::Frames
    }

    /// Layer 3's ordered vector of `winners`, read by one readout.
    fn read_out(&self, winners: &[usize], frames: &ObservedFrames, layers: &ReadoutLayers) -> Recognition {
        let vector = ordered_vector(&self.config.ordered, &self.first_layer, winners, frames, self.k_max);
        let scores = layers.scores(&vector, self.config.output.softmax_clip);
        let class = crate::map::argmax(&scores);
        Recognition { class, scores }
    }

    /// Recognises a whole observed sequence.
    pub fn recognise(&self, sequence: &Sequence) -> Result<Recognition> {
        let frames = self.preprocessor.encode(sequence)?;
        Ok(self.read_observed(&frames).finish().expect("encode yields at least one frame").recognition)
    }

    /// Predicts the intended action from the first `observed` usable frames of a sequence,
    /// simulating `simulate_steps` more steps internally. Needs the A-SOM architecture.
    pub fn predict_from_prefix(&self, sequence: &Sequence, observed: usize, simulate_steps: usize) -> Result<Prediction> {
        self.asom().ok_or_else(|| ModelError::Unsupported("internal simulation (the SOM baseline has no feedback)".into()))?;
        let frames = self.preprocessor.encode(sequence)?;
        let observed = observed.clamp(1, frames.len());
        Ok(self.read_observed(&frames[..observed]).simulate(simulate_steps).expect("at least one frame observed"))
    }

    /// Table 3's experiment on one sequence: the last `fraction` of its usable frames is
    /// internally simulated instead of observed (at least one frame stays observed).
    pub fn predict_with_simulated_fraction(&self, sequence: &Sequence, fraction: f32) -> Result<Prediction> {
        check_fraction(fraction)?;
        let frames = self.preprocessor.encode(sequence)?;
        let simulated = simulated_steps(frames.len(), fraction);
        if simulated > 0 && self.asom().is_none() {
            return Err(ModelError::Unsupported("internal simulation (the SOM baseline has no feedback)".into()));
        }
        // Whether to mirror is decided on the observed frames alone.
        let observed = frames.len() - simulated;
        Ok(self.read_observed(&frames[..observed]).simulate(simulated).expect("at least one frame observed"))
    }

    /// The prefix twin of [`Pipeline::predict_with_simulated_fraction`]: the last `fraction`
    /// of the usable frames is cut off, not simulated, and the observed part alone is
    /// classified by the prefix readout for that share.
    pub fn predict_prefix_only(&self, sequence: &Sequence, fraction: f32) -> Result<Prediction> {
        check_fraction(fraction)?;
        let frames = self.preprocessor.encode(sequence)?;
        let observed = frames.len() - simulated_steps(frames.len(), fraction);
        Ok(self.read_observed(&frames[..observed]).prefix(fraction).expect("at least one frame observed"))
    }

    /// What the simulation adds to the observed part: the mean of the scores of
    /// [`Pipeline::predict_with_simulated_fraction`] (the observed part, then `fraction`
    /// imagined) and of its prefix twin [`Pipeline::predict_prefix_only`] (the observed part
    /// alone), and the class they favour together ([`Recognition::mean_of`]). Each is already
    /// a vote's mean, so this is the mean over every member's two readings. The trajectory and
    /// activity are the simulation's. Needs the A-SOM when `fraction` is above 0.
    pub fn predict_simulated_with_prefix(&self, sequence: &Sequence, fraction: f32) -> Result<Prediction> {
        let mut simulated = self.predict_with_simulated_fraction(sequence, fraction)?;
        let twin = self.predict_prefix_only(sequence, fraction)?;
        simulated.recognition = Recognition::mean_of(&simulated.recognition, &twin.recognition);
        Ok(simulated)
    }

    /// Every sequence read three ways at `fraction`, the simulation and its twin once each:
    /// (true label, predicted class) by [`Pipeline::decide`], by
    /// [`Pipeline::decide_prefix_only`] and by [`Pipeline::predict_simulated_with_prefix`].
    /// With nothing cut off all three read the whole sequence with the paper's readout, so it
    /// is read once.
    pub fn decide_simulated_and_twin(&self, sequences: &[LabelledSequence], fraction: f32) -> Result<Vec<[(usize, usize); 3]>> {
        if fraction == 0.0 {
            return Ok(self.decide(sequences, 0.0)?.into_iter().map(|d| [d; 3]).collect());
        }
        self.decide_each_reading(sequences, |s| {
            let simulated = self.predict_with_simulated_fraction(s, fraction)?.recognition;
            let twin = self.predict_prefix_only(s, fraction)?.recognition;
            let together = Recognition::mean_of(&simulated, &twin);
            Ok([simulated, twin, together])
        })
    }

    /// (true label, predicted class) of every sequence with `fraction` of its end cut off and
    /// the rest classified by the prefix readouts ([`Pipeline::predict_prefix_only`]).
    pub fn decide_prefix_only(&self, sequences: &[LabelledSequence], fraction: f32) -> Result<Vec<(usize, usize)>> {
        self.decide_each(sequences, |s| self.predict_prefix_only(s, fraction))
    }

    /// Table 3's cut on one sequence, kept for judging the simulation
    /// ([`crate::simulation_quality`]): the frames as read, the winners imagined for the last
    /// `fraction` and the winners observing those frames gives. Needs the A-SOM.
    pub fn continuation(&self, sequence: &LabelledSequence, fraction: f32) -> Result<Continuation> {
        check_fraction(fraction)?;
        let asom = self.asom().ok_or_else(|| ModelError::Unsupported("internal simulation (the SOM baseline has no feedback)".into()))?;
        let mut frames = self.preprocessor.encode(&sequence.sequence)?;
        let simulated = simulated_steps(frames.len(), fraction);
        let observed = frames.len() - simulated;
        if let (Side::Mirrored, Some(mirror)) = (self.side_for(&frames[..observed]), &self.reading_mirror) {
            frames = frames.iter().map(|f| mirror.apply(f)).collect();
        }
        // The reader's steps (observe, then imagine from a copy of the state), keeping the
        // state after the observed part for both continuations.
        let mut state = asom.start();
        for frame in &frames[..observed] {
            asom.observe(&mut state, frame);
        }
        let mut imagined = state.clone();
        let simulated_winners = (0..simulated).map(|_| asom.imagine(&mut imagined)).collect();
        let real_winners = frames[observed..].iter().map(|frame| asom.observe(&mut state, frame)).collect();
        Ok(Continuation { label: sequence.label, frames, observed, simulated_winners, real_winners })
    }

    /// Scores the pipeline on labelled sequences with `fraction` of each internally simulated.
    pub fn evaluate(&self, sequences: &[LabelledSequence], fraction: f32) -> Result<Evaluation> {
        let decisions = self.decide(sequences, fraction)?;
        Ok(Evaluation::from_decisions(&self.class_names, &decisions, fraction))
    }

    /// (true label, predicted class) of every sequence with `fraction` of it simulated: what
    /// an [`Evaluation`] is made of, for callers that pool or split the work.
    pub fn decide(&self, sequences: &[LabelledSequence], fraction: f32) -> Result<Vec<(usize, usize)>> {
        self.decide_each(sequences, |s| self.predict_with_simulated_fraction(s, fraction))
    }

    fn decide_each(&self, sequences: &[LabelledSequence], predict: impl Fn(&Sequence) -> Result<Prediction>) -> Result<Vec<(usize, usize)>> {
        let decisions = self.decide_each_reading(sequences, |s| Ok([predict(s)?.recognition]))?;
        Ok(decisions.into_iter().map(|[d]| d).collect())
    }

    /// (true label, predicted class) of every sequence under each of the `N` readings `read`
    /// makes of it, after checking the label is one the model knows.
    fn decide_each_reading<const N: usize>(
        &self,
        sequences: &[LabelledSequence],
        read: impl Fn(&Sequence) -> Result<[Recognition; N]>,
    ) -> Result<Vec<[(usize, usize); N]>> {
        let mut decisions = Vec::with_capacity(sequences.len());
        for s in sequences {
            if s.label >= self.class_names.len() {
                return Err(ModelError::InvalidSequence {
                    sequence: s.sequence.id.clone(),
                    reason: format!("label {} but the model knows {} classes", s.label, self.class_names.len()),
                });
            }
            decisions.push(read(&s.sequence)?.map(|r| (s.label, r.class)));
        }
        Ok(decisions)
    }

    /// Checks that a decoded pipeline is internally consistent; rebuilds derived data.
    pub(crate) fn check_and_refresh(&mut self) -> std::result::Result<(), String> {
        self.config.validate().map_err(|e| e.to_string())?;
        if let Some(c) = &self.calibration {
            c.check()?;
        }
        unknown_confidence_needs_calibration(&self.config.segment, self.calibration.is_some()).map_err(|e| e.to_string())?;
        self.preprocessor.layout().validate().map_err(|e| e.to_string())?;
        if self.preprocessor.canonical_skeleton().len() != self.preprocessor.layout().joint_count() {
            return Err("the canonical skeleton does not match the layout's joints".into());
        }
        self.preprocessor.check_bones()?;
        let dim = self.preprocessor.dim();
        if dim == 0 || self.preprocessor.selected_joints().iter().any(|&j| j >= self.preprocessor.layout().joint_count()) {
            return Err("preprocessor selects joints outside its layout".into());
        }
        self.reading_mirror = reading_mirror(&self.preprocessor).map_err(|e| e.to_string())?;
        let first_grid = Grid::new(self.config.asom.rows, self.config.asom.cols);
        match &mut self.first_layer {
            FirstLayer::Asom(a) => {
                a.check_and_refresh()?;
                if a.native_dim() != dim || a.grid() != first_grid {
                    return Err("A-SOM size does not match the preprocessing or the config".into());
                }
            }
            FirstLayer::Som(s) => {
                s.check_and_refresh("first-layer SOM")?;
                if s.dim() != dim || s.grid() != first_grid {
                    return Err("first-layer SOM size does not match the preprocessing or the config".into());
                }
            }
        }
        let expected_input = ordered_dim(&self.config.ordered, &self.first_layer, self.k_max);
        if self.k_max < 2 {
            return Err(format!("K_max {} is below 2", self.k_max));
        }
        let expected_shares: &[f32] = match self.first_layer {
            FirstLayer::Asom(_) => &self.config.som.simulated_readouts,
            FirstLayer::Som(_) => &[],
        };
        let shares: Vec<f32> = self.simulated_readouts.iter().map(|r| r.share).collect();
        if shares != expected_shares {
            return Err(format!("readouts for simulated shares {shares:?}, the config asks for {expected_shares:?}"));
        }
        let prefix_shares: Vec<f32> = self.prefix_readouts.iter().map(|r| r.share).collect();
        if prefix_shares != self.config.som.prefix_readouts {
            return Err(format!("prefix readouts for shares {prefix_shares:?}, the config asks for {:?}", self.config.som.prefix_readouts));
        }
        let classes = self.class_names.len();
        let readouts = std::iter::once((0.0, &mut self.layers))
            .chain(self.simulated_readouts.iter_mut().chain(&mut self.prefix_readouts).map(|r| (r.share, &mut r.layers)));
        for (share, layers) in readouts {
            layers.check_and_refresh(share, &self.config, expected_input, classes)?;
        }
        if !(self.mean_training_frames.is_finite() && self.mean_training_frames > 0.0) {
            return Err("mean training length is not a positive number".into());
        }
        if !(self.motion_median.is_finite() && self.motion_median > 0.0) {
            return Err("median training motion is not a positive number".into());
        }
        match (&self.departure, self.config.departure.frames) {
            (Some(_), frames) if frames < 2 => return Err("the file holds a departure readout but departure.frames is off".into()),
            (Some(d), frames) => d.check(frames, dim, classes)?,
            (None, frames) if frames >= 2 => return Err(format!("departure.frames is {frames} but the file holds no departure readout")),
            (None, _) => {}
        }
        self.check_voters()
    }

    /// An ensemble's members: as many as the config names, each a sound one-seed model that
    /// reads what this one reads (the same classes and preprocessing: they share its encoded
    /// frames).
    fn check_voters(&mut self) -> std::result::Result<(), String> {
        if self.voters.len() + 1 != self.config.ensemble.members {
            return Err(format!("{} models vote, the config's ensemble.members is {}", self.voters.len() + 1, self.config.ensemble.members));
        }
        for (k, voter) in self.voters.iter_mut().enumerate() {
            let which = format!("ensemble member {}", k + 2);
            if voter.config.ensemble.members != 1 {
                return Err(format!("{which} is an ensemble itself"));
            }
            voter.check_and_refresh().map_err(|e| format!("{which}: {e}"))?;
            if voter.class_names != self.class_names || voter.preprocessor != self.preprocessor {
                return Err(format!("{which} reads other classes or another preprocessing than the first member"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ModelFileError;

    fn vote_of(members: usize) -> Pipeline {
        let config = PipelineConfig::from_toml(&format!("[asom]\nrows = 6\ncols = 6\nepochs = 2\n[som]\nrows = 5\ncols = 5\nepochs = 5\n[ensemble]\nmembers = {members}\n")).unwrap();
        config.fit(&synthetic_in_this_crate(), 1, &mut |_| {}).unwrap()
    }

    fn synthetic_in_this_crate() -> Dataset {
        // The synthetic actions, moved into this crate's types (the generator's are those of
        // the asom-model it depends on, another copy in a unit test).
        let synthetic = asom_synth::dataset(&asom_synth::SynthConfig { subjects: 1, repetitions: 1, ..Default::default() });
        let sequences = synthetic
            .sequences
            .iter()
            .map(|s| LabelledSequence { sequence: Sequence { id: s.sequence.id.clone(), frames: s.sequence.frames.clone() }, label: s.label, subject: s.subject })
            .collect();
        Dataset { name: synthetic.name.clone(), layout: JointLayout::kinect_v1(), class_names: synthetic.class_names.clone(), sequences }
    }

    fn refused(model: &Pipeline) -> String {
        match Pipeline::from_bytes(&model.to_bytes().unwrap()) {
            Err(ModelFileError::Inconsistent(why)) => why,
            other => panic!("read: {other:?}"),
        }
    }

    #[test]
    fn a_file_whose_vote_is_not_the_one_its_config_names_is_refused() {
        let mut short = vote_of(3);
        short.voters.pop();
        assert_eq!(refused(&short), "2 models vote, the config's ensemble.members is 3");
        let mut nested = vote_of(2);
        nested.voters[0].config.ensemble.members = 2;
        assert_eq!(refused(&nested), "ensemble member 2 is an ensemble itself");
        let mut other_classes = vote_of(2);
        other_classes.voters[0].class_names.reverse();
        assert!(refused(&other_classes).contains("other classes"));
        let mut broken = vote_of(2);
        broken.voters[0].k_max = 1;
        assert_eq!(refused(&broken), "ensemble member 2: K_max 1 is below 2");
    }

    #[test]
    fn a_file_whose_departure_readout_is_not_the_one_its_config_names_is_refused() {
        let mut config = vote_of(2).config;
        config.departure.frames = 6;
        let fitted = config.fit(&synthetic_in_this_crate(), 1, &mut |_| {}).unwrap();
        assert!(Pipeline::from_bytes(&fitted.to_bytes().unwrap()).is_ok());
        let mut off = fitted.clone();
        off.config.departure.frames = 0;
        assert_eq!(refused(&off), "the file holds a departure readout but departure.frames is off");
        let mut fewer = fitted.clone();
        fewer.config.departure.frames = 4;
        assert_eq!(refused(&fewer), "a departure readout naming up to 6 frames, departure.frames is 4");
        let mut missing = fitted.clone();
        missing.departure = None;
        assert_eq!(refused(&missing), "departure.frames is 6 but the file holds no departure readout");
        let mut member = fitted;
        member.voters[0].departure = None;
        assert_eq!(refused(&member), "ensemble member 2: departure.frames is 6 but the file holds no departure readout");
    }
}
