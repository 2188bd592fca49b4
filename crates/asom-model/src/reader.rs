//! Reading one sequence frame by frame: the one door through which a live stream and the
//! offline evaluation enter a fitted model, so that what the recognizer decides on a stream is
//! what `asom eval` decides on the same frames by construction, not by a test holding two
//! copies together.
//!
//! A [`SequenceReader`] carries what a sequence carries from frame to frame: the
//! preprocessing state (smoothing, velocity, the last good body axes), the first layer's
//! state (the A-SOM's fed-back activity, eq. 4's input) and the winners so far.
//! [`SequenceReader::push`] advances it by one observed frame. [`SequenceReader::predict`]
//! copies the A-SOM's state and lets it *imagine* the rest of the action up to a horizon
//! (external input only), then classifies the whole winner trajectory with layers 3-5:
//! the paper's intention prediction. [`SequenceReader::finish`] classifies what was observed.
//! With `departure.frames` set, an action in progress (something left to simulate, or a share
//! cut off) read for that many frames or fewer is named by the direction of its first movement
//! instead ([`crate::departure`]); the simulation still runs, for the trace. A final
//! recognition is always the maps': a whole short action is what they were trained on.
//!
//! Canonical-mirror models (`preprocess.mirror = "canonical"`) read a sequence mirrored when
//! its left side has moved further *so far*. A live reader cannot know what comes, so it reads
//! both sides, each with its own A-SOM state, and every prediction takes the side the movement
//! so far picks. Offline the observed part is known before reading, so [`Pipeline`] picks the
//! side first and reads only that one: the same decision at half the cost.

use glam::Vec3;

use crate::asom::{AsomState, Trajectory};
use crate::pipeline::{FirstLayer, ObservedFrames, Pipeline, Prediction, Recognition};
use crate::preprocess::{FrameEncoder, FrameMirror, FrameRejection, Handedness};
use crate::som::SomScratch;

/// Which way a reader reads its sequence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Side {
    /// As captured.
    Captured,
    /// Through the body's sagittal plane (canonical-mirror models only).
    Mirrored,
    /// Both, choosing at each prediction (live streams of canonical-mirror models).
    Both,
}

/// One reading of the sequence through the first layer: its state and its winners.
#[derive(Clone, Debug)]
struct Track {
    /// The A-SOM's state after the last observed frame (`None` for the SOM baseline).
    asom_state: Option<AsomState>,
    winners: Vec<usize>,
    /// The first and the latest encoded frame, while the departure readout names the reading
    /// (`departure.frames`; empty otherwise).
    first: Vec<f32>,
    latest: Vec<f32>,
    /// Every encoded frame read, as this track read it, when layer 3 reads frames (a spectrum
    /// of `ordered.spectrum_steps = "frames"`) and this reader leads its vote (its voters read the
    /// same frames and are handed these); empty otherwise.
    frames: Vec<Vec<f32>>,
    keeps_frames: bool,
}

impl Track {
    fn new(model: &Pipeline, leads: bool) -> Self {
        let keeps_frames = leads && model.reads_frames();
        Track { asom_state: model.asom().map(|a| a.start()), winners: Vec::new(), first: Vec::new(), latest: Vec::new(), frames: Vec::new(), keeps_frames }
    }

    /// One observed frame through the first layer (eq. 6's winner; the A-SOM's state advances).
    fn observe(&mut self, model: &Pipeline, frame: &[f32], scratch: &mut SomScratch) {
        let winner = match (model.first_layer(), self.asom_state.as_mut()) {
            (FirstLayer::Asom(asom), Some(state)) => asom.observe(state, frame),
            (FirstLayer::Som(som), _) => som.winner(frame, scratch),
            (FirstLayer::Asom(_), None) => unreachable!("an A-SOM track starts with a state"),
        };
        self.winners.push(winner);
        if self.keeps_frames {
            self.frames.push(frame.to_vec());
        }
        if model.departure().is_some_and(|d| self.winners.len() <= d.last_frame()) {
            if self.first.is_empty() {
                self.first.extend_from_slice(frame);
            }
            self.latest.clear();
            self.latest.extend_from_slice(frame);
        }
    }

    /// The departure readout's recognition while it names this reading.
    fn departure(&self, model: &Pipeline) -> Option<Recognition> {
        model.departure()?.recognise(self.winners.len(), &self.first, &self.latest)
    }
}

/// The mirrored reading of a canonical-mirror model, and what decides whether to use it.
#[derive(Clone, Debug)]
struct MirroredTrack<'m> {
    mirror: &'m FrameMirror,
    track: Track,
    /// Kept only when both sides are read.
    handedness: Option<Handedness>,
}

/// One sequence being read by a fitted [`Pipeline`]: frames in, predictions out.
pub struct SequenceReader<'m> {
    model: &'m Pipeline,
    encoder: FrameEncoder<'m>,
    /// The sequence as captured (`None` when only the mirror image is read).
    captured: Option<Track>,
    mirrored: Option<MirroredTrack<'m>>,
    som_scratch: SomScratch,
    /// The other members of an ensemble model, reading the frames this reader encodes (their
    /// preprocessing is this one's: it does not depend on the seed). Empty for one model.
    voters: Vec<SequenceReader<'m>>,
}

impl<'m> SequenceReader<'m> {
    pub(crate) fn new(model: &'m Pipeline, side: Side) -> Self {
        Self::reading(model, side, true)
    }

    /// A reader that leads its vote (keeps the frames layer 3 may place) or is one of the
    /// voters (handed the leader's).
    fn reading(model: &'m Pipeline, side: Side, leads: bool) -> Self {
        let mirror = model.reading_mirror();
        let (captured, mirrored) = match (side, mirror) {
            (Side::Captured, _) | (_, None) => (true, None),
            (Side::Mirrored, Some(m)) => (false, Some((m, None))),
            (Side::Both, Some(m)) => (true, Some((m, Some(Handedness::default())))),
        };
        SequenceReader {
            model,
            encoder: model.preprocessor().encoder(),
            captured: captured.then(|| Track::new(model, leads)),
            mirrored: mirrored.map(|(mirror, handedness)| MirroredTrack { mirror, track: Track::new(model, leads), handedness }),
            som_scratch: SomScratch::default(),
            voters: model.voters().iter().map(|v| SequenceReader::reading(v, side, false)).collect(),
        }
    }

    /// Reads the next captured frame (joints in the model's layout order). A rejected frame
    /// changes nothing; [`FrameRejection::Degenerate`] (undefined body axes and no earlier good
    /// frame) is the one a valid frame can meet.
    pub fn push(&mut self, frame: &[Vec3]) -> Result<(), FrameRejection> {
        let encoded = self.encoder.push(frame)?;
        self.push_encoded(&encoded);
        Ok(())
    }

    /// Reads a frame the preprocessing has already encoded.
    pub(crate) fn push_encoded(&mut self, encoded: &[f32]) {
        if let Some(track) = &mut self.captured {
            track.observe(self.model, encoded, &mut self.som_scratch);
        }
        if let Some(m) = &mut self.mirrored {
            if let Some(h) = &mut m.handedness {
                h.push(m.mirror, encoded);
            }
            let image = m.mirror.apply(encoded);
            m.track.observe(self.model, &image, &mut self.som_scratch);
        }
        for voter in &mut self.voters {
            voter.push_encoded(encoded);
        }
    }

    /// This reader's prediction with the voters' scores averaged in (an ensemble model): the
    /// class is the largest mean score; the trajectory and activity stay this model's.
    fn with_votes(&self, own: Prediction, vote: impl Fn(&SequenceReader<'m>) -> Option<Prediction>) -> Prediction {
        if self.voters.is_empty() {
            return own;
        }
        let mut sum = own.recognition.scores;
        for voter in &self.voters {
            let theirs = vote(voter).expect("voters read the frames this reader reads");
            for (s, v) in sum.iter_mut().zip(&theirs.recognition.scores) {
                *s += v;
            }
        }
        let members = (self.voters.len() + 1) as f32;
        let scores: Vec<f32> = sum.iter().map(|s| s / members).collect();
        let class = crate::map::argmax(&scores);
        Prediction { recognition: crate::pipeline::Recognition { class, scores }, ..own }
    }

    /// The reading predictions use: the mirrored one when it is the only one or when the left
    /// side has moved further so far.
    fn track(&self) -> &Track {
        match (&self.captured, &self.mirrored) {
            (Some(captured), Some(m)) if m.handedness.as_ref().is_some_and(|h| !h.prefers_mirror()) => captured,
            (_, Some(m)) => &m.track,
            (Some(captured), None) => captured,
            (None, None) => unreachable!("a reader reads at least one side"),
        }
    }

    /// Frames observed so far (accepted by the preprocessing).
    pub fn observed(&self) -> usize {
        self.track().winners.len()
    }

    /// The intended action: the observed winners continued by internal simulation until the
    /// trajectory is `horizon` steps long, classified by layers 3-5 (the readout the
    /// simulated share picks). The SOM baseline has no feedback: it classifies what it saw.
    /// `None` before the first observed frame.
    pub fn predict(&self, horizon: usize) -> Option<Prediction> {
        self.simulate(horizon.saturating_sub(self.observed()))
    }

    /// The prefix twin of [`SequenceReader::predict`]: the observed winners alone, classified
    /// by the prefix readout (`som.prefix_readouts`) for the share of a `horizon`-step action
    /// still to come. `None` before the first observed frame.
    pub fn predict_prefix(&self, horizon: usize) -> Option<Prediction> {
        let observed = self.observed();
        let cut_share = if horizon > observed { 1.0 - observed as f32 / horizon as f32 } else { 0.0 };
        self.prefix(cut_share)
    }

    /// The observed winners classified as a prefix missing `cut_share` of its action.
    pub(crate) fn prefix(&self, cut_share: f32) -> Option<Prediction> {
        self.prefix_of(cut_share, &ObservedFrames::new(&self.track().frames))
    }

    /// [`SequenceReader::prefix`] with the observed frames the vote's leader kept.
    fn prefix_of(&self, cut_share: f32, frames: &ObservedFrames) -> Option<Prediction> {
        let track = self.track();
        if track.winners.is_empty() {
            return None;
        }
        let in_progress = if cut_share > 0.0 { track.departure(self.model) } else { None };
        let recognition = in_progress.unwrap_or_else(|| self.model.classify_prefix_of(&track.winners, cut_share, frames));
        let observed = track.winners.len();
        let activity = track.asom_state.as_ref().map(|state| state.total.clone());
        let own = Prediction { recognition, trajectory: Trajectory { winners: track.winners.clone(), observed, activities: Vec::new() }, activity };
        Some(self.with_votes(own, |v| v.prefix_of(cut_share, frames)))
    }

    /// The recognition of what was observed, nothing simulated. `None` before the first
    /// observed frame.
    pub fn finish(&self) -> Option<Prediction> {
        self.simulate(0)
    }

    /// The observed winners followed by `steps` steps of internal simulation (A-SOM only),
    /// classified; the reader's own state is left as it was.
    pub(crate) fn simulate(&self, steps: usize) -> Option<Prediction> {
        self.simulate_from(steps, &ObservedFrames::new(&self.track().frames))
    }

    /// [`SequenceReader::simulate`] with the observed frames the vote's leader kept.
    fn simulate_from(&self, steps: usize, frames: &ObservedFrames) -> Option<Prediction> {
        let track = self.track();
        if track.winners.is_empty() {
            return None;
        }
        let observed = track.winners.len();
        let mut winners = track.winners.clone();
        let mut activity = None;
        if let (Some(asom), Some(state)) = (self.model.asom(), &track.asom_state) {
            let mut imagined = state.clone();
            winners.reserve(steps);
            for _ in 0..steps {
                winners.push(asom.imagine(&mut imagined));
            }
            activity = Some(imagined.total);
        }
        let in_progress = if steps > 0 { track.departure(self.model) } else { None };
        let recognition = in_progress.unwrap_or_else(|| self.model.classify_trajectory_of(&winners, observed, frames));
        let own = Prediction { recognition, trajectory: Trajectory { winners, observed, activities: Vec::new() }, activity };
        Some(self.with_votes(own, |v| v.simulate_from(steps, frames)))
    }
}
