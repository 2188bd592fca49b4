//! The pipeline's hyperparameters. `Default` is the paper's Table 1; every choice the paper
//! leaves open is a field here, with the choice we made as its default and the alternative one
//! setting away. Configs are TOML files; unknown keys are rejected so that a typo is an error.

use serde::{Deserialize, Serialize};

use crate::error::{invalid_config, ModelError, Result};
use crate::schedule::{DecayEvery, DecayRule, Schedule};

/// Which map reads the preprocessed frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Architecture {
    /// The paper's architecture: an A-SOM fed back its own activity, able to simulate.
    #[default]
    Asom,
    /// The baseline ("SOM" row of Table 2): a plain SOM first layer, no simulation.
    Som,
}

/// Body-size normalisation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Scaling {
    /// Divide by the frame's centre-to-neck length, then multiply by `scale_units`.
    #[default]
    BodyLength,
    /// Keep the input units (multiplied by `scale_units`).
    None,
}

/// Which joints enter the A-SOM.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Attention {
    /// The `attention_joints` joints with the highest mean speed over the training set.
    #[default]
    TopK,
    /// Every joint except the centre (which is the origin and never moves).
    All,
}

/// First- and second-order dynamics appended to each frame vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Dynamics {
    #[default]
    None,
    Velocity,
    VelocityAcceleration,
}

/// What to do with a frame whose body axes are undefined (hips on top of each other, or the
/// centre on the hip line).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DegenerateFrame {
    /// Reuse the last good body frame of the sequence (skip if there is none yet).
    #[default]
    KeepLast,
    /// Drop the frame.
    Skip,
}

/// Left/right mirroring through the body's sagittal plane (not in the paper): actors wave,
/// drink or phone with either hand, and a map that learned one side's posture does not read
/// the other's. Joints pair by name, `left X` with `right X`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Mirror {
    /// Frames are used as captured (the paper).
    #[default]
    Off,
    /// Training also sees every sequence mirrored; recognition is unchanged.
    Augment,
    /// Every sequence is mirrored when its left side has moved further than its right so far,
    /// in training and in recognition, so the more active side is always the right one. The
    /// decision uses only frames already observed.
    Canonical,
}

/// Layer 1: preprocessing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PreprocessConfig {
    pub scaling: Scaling,
    /// Units per body length after scaling. 1000 puts a posture's squared distances in the
    /// range where Table 1's sigma = 1e6 gives a peaked activity.
    pub scale_units: f32,
    pub attention: Attention,
    pub attention_joints: usize,
    pub dynamics: Dynamics,
    /// Multiplies the appended velocity and acceleration: a frame-to-frame difference is an
    /// order of magnitude smaller than a position and would barely count otherwise.
    pub dynamics_gain: f32,
    pub degenerate: DegenerateFrame,
    /// Causal moving average over this many frames of the selected joints' positions (1 = off):
    /// damps tracker jitter that would make the winner jump across the map.
    pub smoothing_frames: usize,
    pub mirror: Mirror,
    /// Where the body frame's z axis points (issue 16): the paper's `centre` (from the hip line
    /// to the body centre) or `neck` (from the hip line up to the neck, square to it).
    pub up: BodyUp,
    /// The performer's proportions (issue 17, not in the paper): `as-captured` (the paper) or
    /// `canonical`, every bone rescaled along its own direction to its mean length over the
    /// training frames.
    pub bones: Bones,
}

/// Bone lengths of the frames the preprocessing reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Bones {
    /// As the sensor measured them.
    #[default]
    AsCaptured,
    /// Each bone (a joint and its parent in the layout) rescaled to the mean length it had in
    /// the training frames, from the layout's roots outwards: a posture keeps its joint angles
    /// and loses its performer's limb and trunk lengths.
    Canonical,
}

/// The body frame's up direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum BodyUp {
    /// NOTES.md's frame: z = unit(p3 - p4), the centre's offset from the hip line. The hip
    /// centre lies a few centimetres from that line, so a centre another sensor lacks (and
    /// that is stood in for) can turn the frame round.
    #[default]
    Centre,
    /// z along the neck's offset from the hip line, square to it: a direction half a metre
    /// long, which a stood-in centre does not move.
    Neck,
}

impl Default for PreprocessConfig {
    fn default() -> Self {
        PreprocessConfig {
            scaling: Scaling::BodyLength,
            scale_units: 1000.0,
            attention: Attention::TopK,
            attention_joints: 4,
            dynamics: Dynamics::None,
            dynamics_gain: 1.0,
            degenerate: DegenerateFrame::KeepLast,
            smoothing_frames: 1,
            mirror: Mirror::Off,
            up: BodyUp::Centre,
            bones: Bones::AsCaptured,
        }
    }
}

/// The external activity of eq. 4.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ExternalActivity {
    /// The original A-SOM's dot product with the unit-length external input: eq. 8 is then an
    /// exact normalised least-mean-squares step towards the native activity.
    #[default]
    Cosine,
    /// Eq. 4 as printed: `exp(-||x^e - w^e||^2 / external_sigma)`.
    Euclidean,
}

/// How the A-SOM runs when native input is absent (internal simulation).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SimulationMode {
    /// The total activity is the external activity alone, standing in for the missing native one.
    #[default]
    ExternalOnly,
    /// The paper's literal wording: the native input is a zero vector and eqs. 2-5 run as usual.
    ZeroPadding,
    /// The posture the external activity points at is perceived as if it were seen: the
    /// native input is the external winner's native weights and eqs. 2-5 run as usual, so the
    /// fed-back activity stays as peaked as an observed one instead of spreading step by step.
    Reperceive,
}

/// Which activity picks the neuron whose neighbourhood learns (eq. 7) during training.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TrainingWinner {
    /// The native activity alone, as in the original A-SOM: the map organises on the frames,
    /// undisturbed by external weights that have not learned yet.
    #[default]
    Native,
    /// The total activity of eq. 5, a literal reading of eq. 6.
    Total,
}

/// When eq. 8 teaches the external weights (`asom.recurrence`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Recurrence {
    /// At every training frame, as the paper does. At 30 fps consecutive frames mostly share
    /// a winner, so the weights mostly learn "stay where you are".
    #[default]
    EveryFrame,
    /// Only at frames whose training winner differs from the previous frame's: the weights
    /// learn where a posture goes next, and simulation moves one learned posture per step.
    OnChange,
}

/// Layer 2: the A-SOM (eqs. 1-8), or the plain first-layer SOM of the baseline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AsomConfig {
    pub rows: usize,
    pub cols: usize,
    /// sigma of eqs. 3 and 4.
    pub sigma: f32,
    /// s_exp of eq. 3.
    pub s_exp: f32,
    pub alpha: Schedule,
    pub rho: Schedule,
    pub beta: Schedule,
    pub epochs: usize,
    pub external: ExternalActivity,
    /// sigma of eq. 4 in the Euclidean variant (the paper uses one sigma for both).
    pub external_sigma: f32,
    /// Entries of the fed-back total activity below this fraction of its maximum are dropped.
    /// The external weights are 900 x 900: a sparse feedback is what makes a step cheap. 0
    /// keeps every positive entry (exact); docs/performance.md compares 0.2 with exact.
    pub feedback_threshold: f32,
    /// At most this many fed-back entries (the largest): bounds the cost of a step whatever
    /// the data. The number of neurons keeps every entry.
    pub feedback_max_entries: usize,
    pub simulation: SimulationMode,
    pub training_winner: TrainingWinner,
    pub recurrence: Recurrence,
}

impl Default for AsomConfig {
    fn default() -> Self {
        AsomConfig {
            rows: 30,
            cols: 30,
            sigma: 1e6,
            s_exp: 10.0,
            alpha: Schedule::new(0.1, 0.99, 0.01),
            rho: Schedule::new(30.0, 0.999, 1.0),
            beta: Schedule::new(0.35, 1.0, 0.01),
            epochs: 300,
            external: ExternalActivity::Cosine,
            external_sigma: 1e6,
            feedback_threshold: 0.2,
            feedback_max_entries: 256,
            simulation: SimulationMode::ExternalOnly,
            training_winner: TrainingWinner::Native,
            recurrence: Recurrence::EveryFrame,
        }
    }
}

/// The SOM layer's net input. The paper's text says `||x - w||` for this layer, eq. 2 squares
/// it. With sigma = 1e3 on grid coordinates the unsquared distance gives an almost flat activity
/// map and the output layer learns nothing (chance level on synthetic data, docs/model.md);
/// the squared one is the default.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SomDistance {
    /// `||x - w||`, as the SOM layer's text prints it.
    Euclidean,
    /// `||x - w||^2`, as eq. 2.
    #[default]
    SquaredEuclidean,
}

impl SomDistance {
    /// A neuron's net input z from its squared distance `||x - w||^2`.
    pub fn net_input(self, squared: f32) -> f32 {
        match self {
            SomDistance::Euclidean => squared.sqrt(),
            SomDistance::SquaredEuclidean => squared,
        }
    }

    /// [`SomDistance::net_input`] in place over a whole map's squared distances.
    pub fn to_net_inputs(self, squared: &mut [f32]) {
        if self == SomDistance::Euclidean {
            for z in squared.iter_mut() {
                *z = z.sqrt();
            }
        }
    }
}

/// Layer 4: the SOM layer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SomConfig {
    pub rows: usize,
    pub cols: usize,
    pub sigma: f32,
    pub s_exp: f32,
    pub alpha: Schedule,
    pub rho: Schedule,
    pub epochs: usize,
    pub distance: SomDistance,
    /// Phase II also learns, for every training sequence, the trajectory with this share of
    /// its end internally simulated (one extra ordered vector per entry, same label), so the
    /// SOM and output layers know what the A-SOM's simulations look like, not only what it
    /// observed. Empty (the paper): observed trajectories only. The SOM baseline cannot
    /// simulate and trains on its observed trajectories whatever this says.
    pub simulated_training: Vec<f32>,
    /// One more SOM layer and output layer per entry, trained only on trajectories with that
    /// share of their end simulated. A trajectory is read by the readout with the largest
    /// share not above its own simulated share (the paper's layers, trained on observed
    /// trajectories, count as share 0), so a mostly imagined trajectory is not judged
    /// against fully observed ones. Empty (the paper): one readout.
    pub simulated_readouts: Vec<f32>,
    /// One more SOM layer and output layer per entry, trained on the *observed prefixes* of
    /// the training sequences with that share of their end cut off (nothing simulated): the
    /// fair twin of internal simulation, which classifies the observed part alone. A prefix
    /// is read by the readout whose share is nearest its own cut share (the paper's layers
    /// count as share 0). Used by `asom eval`'s `prefix_only_accuracy` and, with
    /// `segment.in_progress = "prefix"`, by continuous streams. Empty (the paper): none.
    pub prefix_readouts: Vec<f32>,
}

impl Default for SomConfig {
    fn default() -> Self {
        SomConfig {
            rows: 40,
            cols: 40,
            sigma: 1e3,
            s_exp: 10.0,
            alpha: Schedule::new(0.1, 0.99, 0.01),
            rho: Schedule::new(30.0, 0.999, 1.0),
            epochs: 1500,
            distance: SomDistance::SquaredEuclidean,
            simulated_training: Vec::new(),
            simulated_readouts: Vec::new(),
            prefix_readouts: Vec::new(),
        }
    }
}

/// Where layer 3 places each activation of a winner trajectory before resampling it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Embedding {
    /// The winner's (row, column) on the first layer's grid: eqs. 16-20 as printed.
    #[default]
    Grid,
    /// The winner's native weight vector, i.e. the posture the map has learned for that
    /// neuron. Two neighbours far apart on the grid can hold near postures (the map folds);
    /// this keeps the distance between the postures, not between grid cells.
    Posture,
}

/// What the spectrum (`ordered.summary`) is taken of, step by step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SpectrumSteps {
    /// Every step where `ordered.embedding` places its winner.
    Placed,
    /// An observed step at its own encoded frame (what the winner stands for, as the sensor
    /// gave it, small swings included), a simulated step (no frame) at its winner's posture.
    #[default]
    Frames,
}

/// How layer 3 turns a trajectory of placed activations into one vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Summary {
    /// Eqs. 16-20: repeats collapsed, the path resampled to K_max points at equal arc length
    /// (the frames' timing is dropped).
    #[default]
    Path,
    /// Not in the paper (issue 17): a Fourier temporal pyramid of the trajectory in time, one
    /// point per step (`ordered::spectrum`, the steps as `spectrum_steps` says): per part of
    /// the whole, its halves and its quarters, the mean point and the magnitudes of the next
    /// `spectrum_coefficients - 1` lowest frequencies. K_max is then unused.
    Spectrum,
    /// Both, the path's numbers followed by the spectrum's.
    PathAndSpectrum,
}

/// Layer 3: the ordered vector representation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OrderedConfig {
    /// K_max; learned on the training set when absent.
    pub k_max: Option<usize>,
    pub embedding: Embedding,
    pub summary: Summary,
    /// With a spectrum: the coefficients kept per part (4, as Wang et al. 2012 and
    /// Vemulapalli et al. 2014 keep; 1 is the pyramid of means) ...
    pub spectrum_coefficients: usize,
    /// ... and what it is taken of.
    pub spectrum_steps: SpectrumSteps,
}

impl Default for OrderedConfig {
    fn default() -> Self {
        OrderedConfig { k_max: None, embedding: Embedding::Grid, summary: Summary::Path, spectrum_coefficients: 4, spectrum_steps: SpectrumSteps::Frames }
    }
}

/// What reads the ordered vectors.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Classifier {
    /// The paper's: the SOM layer (layer 4), then the output layer (layer 5) on its activity.
    #[default]
    SomLayer,
    /// A multinomial logistic regression on the standardised ordered vectors in place of
    /// layers 4 and 5 (`softmax` module): a prediction's scores are class probabilities.
    /// The `som.*` map settings are then unused; its readout shares still apply.
    Softmax,
}

/// Layer 5: the supervised output layer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// gamma of eq. 10.
    pub gamma: f32,
    pub classifier: Classifier,
    /// With `classifier = "softmax"`: gradient-descent epochs (full batch) ...
    pub softmax_epochs: usize,
    /// ... their first step size (halved whenever a step would raise the loss) ...
    pub softmax_rate: f32,
    /// ... and the L2 penalty on the weights (0 = none).
    pub softmax_l2: f32,
    /// Not in the paper (issue 17): when a softmax readout reads a vector, each standardised
    /// component is bounded to +- this many training standard deviations (0 = unbounded, the
    /// default). A component the training vectors barely vary (a spectrum of a coordinate the
    /// body frame holds fixed) turns a tiny deviation into thousands of deviations otherwise,
    /// and names whatever it meets with certainty. The fit is unchanged.
    pub softmax_clip: f32,
}

impl Default for OutputConfig {
    fn default() -> Self {
        OutputConfig { gamma: 0.35, classifier: Classifier::SomLayer, softmax_epochs: 400, softmax_rate: 0.5, softmax_l2: 1e-2, softmax_clip: 0.0 }
    }
}

impl OutputConfig {
    /// The softmax settings, for every softmax the model fits (the readouts and the departure).
    pub fn softmax_params(&self) -> crate::softmax::SoftmaxParams {
        crate::softmax::SoftmaxParams { epochs: self.softmax_epochs, rate: self.softmax_rate, l2: self.softmax_l2 }
    }
}

/// How the schedules of Table 1 are applied.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct DecayConfig {
    pub rule: DecayRule,
    pub every: DecayEvery,
}

/// Finding actions in a continuous stream nobody cut into sequences (not in the paper, whose
/// sequences are cut by hand), causally. The motion energy of a frame is how far the joints
/// moved about the body's centroid over the last `energy_frames` frames (camera space, both
/// ends averaged over 3 frames), relative to the median energy of the training frames; the
/// `posture` detector also measures how far the posture is from the person's rest posture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentConfig {
    /// What tells an action from no action: `posture` (default) or `motion`.
    pub detector: Detector,
    /// Frames the motion energy is measured over.
    pub energy_frames: usize,
    /// An action begins when the energy stays above `onset` x the training median for
    /// `onset_frames` frames: the detector's look-ahead, in frames.
    pub onset: f32,
    pub onset_frames: usize,
    /// The segment starts this many frames before that run (its quiet beginning, as training
    /// sequences have one).
    pub pre_roll: usize,
    /// Other onsets the segment is also read from, as more pre-rolls (frames before the run):
    /// each one more reader with its own A-SOM state, and every answer is the most confident
    /// reader's (the segment's bounds stay `pre_roll`'s). Empty (default): one reader. Each
    /// costs a reader's work inside segments.
    pub onset_hypotheses: Vec<usize>,
    /// It ends when the energy stays below `offset` x the training median for
    /// `offset_frames` frames.
    pub offset: f32,
    pub offset_frames: usize,
    /// A segment this many times the mean training length ends; the next begins if the
    /// motion goes on.
    pub max_length: f32,
    /// A segment that ends shorter than this share of the mean training length was no action.
    pub min_length: f32,
    /// Ground-plane travel of the pelvis over `energy_frames` (metres) above which the body
    /// is stepping, not acting: nothing begins then (the `motion` detector also ends what was
    /// going on). 0: no walking gate at all (neither this nor `walking_distance`), for people
    /// who stay on one spot.
    pub walking_metres: f32,
    /// `posture` detector: the pelvis covering more than `walking_distance` metres on the
    /// ground within `walking_frames` frames is a walk: what it interrupts was no action.
    pub walking_frames: usize,
    pub walking_distance: f32,
    /// Below this confidence (the margin between the two best scores of the readout: eq. 9's
    /// output activities, or the softmax readout's probabilities) the action of a segment is
    /// "unknown": chosen on validation subjects, for the readout it is used with.
    pub unknown_below: f32,
    /// Below this confidence, for a calibrated model the probability that the named action is
    /// right (`asom calibrate`), the action of a segment is "unknown" too. 0: off; a model
    /// that is not calibrated refuses any other value.
    pub unknown_confidence: f32,
    /// `posture` detector: an action begins when the posture stays further than `rest_onset`
    /// from the person's rest posture (mean joint distance after turning it to the same
    /// heading, in units of the rest posture's mean joint distance from its centroid) for
    /// `onset_frames` frames while something moves (energy above `offset`).
    pub rest_onset: f32,
    /// ... and ends when it stays closer than `rest_offset` for `offset_frames` frames.
    pub rest_offset: f32,
    /// `posture` detector: how many joints the distance from rest is the mean over, those
    /// furthest from rest (a gesture moves a few joints: a mean over all of them grows slowly
    /// and confirms an onset late). 0 (default): every joint, session 8's measure.
    pub rest_joints: usize,
    /// How fast the rest posture follows the quiet frames between actions (the weight of a
    /// new frame once the first 1 / rate frames have been averaged).
    pub rest_rate: f32,
    /// Quiet frames away from rest become the new rest only after this many in a row (a pose
    /// held still, e.g. sitting); quiet frames near rest refine it at once.
    pub rest_hold: usize,
    /// `posture` detector: a segment also ends when nothing moves (the energy below `offset`)
    /// for this many frames, wherever the posture is: a pose reached and held (sitting down,
    /// then sitting) ends the action, as a return to rest does. 0 (default): only a return to
    /// rest ends one, and an action that holds a pose stays one action however long it holds.
    pub still_frames: usize,
    /// After a segment ends, its action is still the answer for this many frames (unless the
    /// next begins or the person walks): the settling frames at an action's end look like
    /// rest, yet belong to it. 0: "no action" from the frame after the end.
    pub linger: usize,
    /// How an action in progress is predicted: `simulate` (default, the paper) continues the
    /// observed part by internal simulation up to the horizon; `prefix` classifies the
    /// observed part alone with the readout trained on prefixes cut as much
    /// (`som.prefix_readouts`). A segment's final is the observed whole either way.
    pub in_progress: InProgress,
    /// The answer about a frame is given this many frames later, with what is known then
    /// (a stated look-ahead, issue 15): a frame inside an action whose onset is confirmed
    /// within the lag is answered with the prediction of the later frame (or the action's
    /// final, if it has ended by then) instead of "no action". 0 (default): every frame is
    /// answered as it is read. Not written when 0, so models that do not use it keep their
    /// bytes.
    #[serde(skip_serializing_if = "is_zero")]
    pub answer_lag: usize,
}

fn is_zero(frames: &usize) -> bool {
    *frames == 0
}

/// The longest `segment.answer_lag`: a second at 30 fps.
pub const MAX_ANSWER_LAG: usize = 30;

/// How the answer to an action in progress is made (`segment.in_progress`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InProgress {
    /// The observed winners continued by internal simulation up to the horizon, classified
    /// by the readout for that simulated share.
    #[default]
    Simulate,
    /// The observed winners alone, classified by the prefix readout nearest their cut share.
    Prefix,
    /// The mean of the two readings' scores, and the class they favour together (as
    /// `asom eval --simulated`'s `simulated_with_prefix_accuracy`, docs/results.md runs 32-33):
    /// what the imagined continuation adds to what the observed part alone tells.
    #[serde(rename = "simulate-and-prefix")]
    SimulateAndPrefix,
}

/// How a continuous stream's actions are told from the rest of it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Detector {
    /// Away from the person's own rest posture, learned from the stream's quiet frames: an
    /// action that holds a pose stays one action, and two actions with no pause between them
    /// part where the posture passes through rest.
    #[default]
    Posture,
    /// Motion energy alone (session 7's detector; its walking gate now measures the pelvis):
    /// above `onset` begins, below `offset` ends.
    Motion,
}

impl SegmentConfig {
    fn validate(&self) -> Result<()> {
        let g = self;
        for (field, frames) in [("segment.energy_frames", g.energy_frames), ("segment.onset_frames", g.onset_frames), ("segment.offset_frames", g.offset_frames), ("segment.walking_frames", g.walking_frames)] {
            if !(1..=300).contains(&frames) {
                return Err(invalid_config(field, format!("{frames} must be between 1 and 300 frames")));
            }
        }
        for (field, frames) in [("segment.pre_roll", g.pre_roll), ("segment.linger", g.linger), ("segment.rest_hold", g.rest_hold), ("segment.still_frames", g.still_frames)] {
            if frames > 300 {
                return Err(invalid_config(field, format!("{frames} must be at most 300 frames")));
            }
        }
        if g.answer_lag > MAX_ANSWER_LAG {
            return Err(invalid_config("segment.answer_lag", format!("{} frames: at most {MAX_ANSWER_LAG} (a second at 30 fps)", g.answer_lag)));
        }
        if g.rest_joints > 64 {
            return Err(invalid_config("segment.rest_joints", format!("{} joints: at most 64 (0 for all of them)", g.rest_joints)));
        }
        if let Some(h) = g.onset_hypotheses.iter().find(|&&h| h > 300 || h == g.pre_roll) {
            return Err(invalid_config("segment.onset_hypotheses", format!("{h}: each must be at most 300 frames and differ from segment.pre_roll (read already)")));
        }
        if g.onset_hypotheses.len() > 8 {
            return Err(invalid_config("segment.onset_hypotheses", format!("{} hypotheses: at most 8 (each costs a reader)", g.onset_hypotheses.len())));
        }
        positive("segment.onset", g.onset)?;
        positive("segment.offset", g.offset)?;
        if g.offset > g.onset {
            return Err(invalid_config("segment.offset", format!("{} is above segment.onset {}: a segment would end as it begins", g.offset, g.onset)));
        }
        positive("segment.max_length", g.max_length)?;
        if !(g.min_length.is_finite() && g.min_length >= 0.0 && g.min_length < g.max_length) {
            return Err(invalid_config("segment.min_length", format!("{} must be within [0, segment.max_length)", g.min_length)));
        }
        if !(g.walking_metres.is_finite() && g.walking_metres >= 0.0) {
            return Err(invalid_config("segment.walking_metres", format!("{} must be a finite number >= 0", g.walking_metres)));
        }
        positive("segment.walking_distance", g.walking_distance)?;
        positive("segment.rest_onset", g.rest_onset)?;
        positive("segment.rest_offset", g.rest_offset)?;
        if g.rest_offset > g.rest_onset {
            return Err(invalid_config("segment.rest_offset", format!("{} is above segment.rest_onset {}: a segment would end as it begins", g.rest_offset, g.rest_onset)));
        }
        if !(g.rest_rate.is_finite() && g.rest_rate > 0.0 && g.rest_rate <= 1.0) {
            return Err(invalid_config("segment.rest_rate", format!("{} must be within (0, 1]", g.rest_rate)));
        }
        if !(g.unknown_below.is_finite() && (0.0..=2.0).contains(&g.unknown_below)) {
            return Err(invalid_config("segment.unknown_below", format!("{} must be within [0, 2] (a margin of cosine activities or of probabilities)", g.unknown_below)));
        }
        if !(g.unknown_confidence.is_finite() && (0.0..1.0).contains(&g.unknown_confidence)) {
            return Err(invalid_config("segment.unknown_confidence", format!("{} must be within [0, 1) (a probability)", g.unknown_confidence)));
        }
        Ok(())
    }
}

impl Default for SegmentConfig {
    fn default() -> Self {
        SegmentConfig {
            detector: Detector::Posture,
            energy_frames: 6,
            onset: 0.9,
            onset_frames: 2,
            pre_roll: 6,
            onset_hypotheses: Vec::new(),
            offset: 0.3,
            offset_frames: 3,
            max_length: 2.5,
            min_length: 0.25,
            walking_metres: 0.08,
            walking_frames: 30,
            walking_distance: 0.3,
            unknown_below: 0.0,
            unknown_confidence: 0.0,
            rest_onset: 0.1,
            rest_offset: 0.06,
            rest_joints: 0,
            rest_rate: 0.1,
            rest_hold: 30,
            still_frames: 0,
            linger: 2,
            in_progress: InProgress::Simulate,
            answer_lag: 0,
        }
    }
}

/// A vote of models trained alike on different seeds (issue 17, not in the paper).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnsembleConfig {
    /// How many models vote: the first trained on the given seed, the others on the seeds
    /// after it (seed + 1, seed + 2, ...); every answer averages their readouts' scores. Each
    /// member costs a training and, live, a reader. 1 (default): one model, the paper's.
    pub members: usize,
}

impl Default for EnsembleConfig {
    fn default() -> Self {
        EnsembleConfig { members: 1 }
    }
}

/// At most this many models vote (each costs a training and a live reader).
pub const MAX_ENSEMBLE_MEMBERS: usize = 16;

/// How a departure's displacement is brought to unit length ([`crate::departure`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DepartureUnit {
    /// Each joint's displacement (each three encoded values): a small first movement of a
    /// hand weighs as much as a large one of the trunk.
    #[default]
    Joint,
    /// The whole frame's displacement.
    Whole,
}

/// Which frames of the training sequences a departure readout learns from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DepartureTiming {
    /// One readout per count of observed frames, each fitted on the training sequences'
    /// frame at that count.
    #[default]
    PerFrame,
    /// One readout for every count, fitted on all of the training sequences' first frames up
    /// to `frames`: a stream's segment begins a few frames before its action does (the
    /// pre-roll), so a count does not say how far the action has gone.
    Pooled,
}

/// The first frames of a reading named by the direction of the first movement (issue 15, not
/// in the paper; [`crate::departure`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct DepartureConfig {
    /// While an action in progress (a marked sequence, or a continuous stream's segment from
    /// its pre-roll) has been read for 2 to `frames` frames, a readout of its displacement
    /// from its first frame predicts it instead of the maps; finals stay the maps'. 0
    /// (default): off, the paper's path.
    pub frames: usize,
    pub unit: DepartureUnit,
    pub timing: DepartureTiming,
}

/// At most this many frames are named by their departure (one readout per frame).
pub const MAX_DEPARTURE_FRAMES: usize = 60;

/// More training performers from the recorded ones (issue 17, not in the paper;
/// [`crate::augment`]): copies of every training sequence with another amplitude and heading.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct AugmentConfig {
    /// Copies of each training sequence, beside it (training takes 1 + `copies` times as
    /// long). 0 (default): none, the paper's path.
    pub copies: usize,
    /// Each copy moves every frame `a` times as far from the sequence's mean posture, `a`
    /// drawn uniformly within `1 - amplitude ..= 1 + amplitude`.
    pub amplitude: f32,
    /// ... and turns the body about its up axis by an angle drawn uniformly within
    /// `-turn_degrees ..= turn_degrees`.
    pub turn_degrees: f32,
}

/// At most this many copies of each training sequence.
pub const MAX_AUGMENT_COPIES: usize = 20;

/// Everything that defines a pipeline before it sees data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    pub architecture: Architecture,
    pub preprocess: PreprocessConfig,
    pub asom: AsomConfig,
    pub ordered: OrderedConfig,
    pub som: SomConfig,
    pub output: OutputConfig,
    pub decay: DecayConfig,
    /// In a model file this table is stored as its TOML text, so a setting added later takes
    /// its default in an older file instead of making it unreadable.
    #[serde(with = "segment_text")]
    pub segment: SegmentConfig,
    pub ensemble: EnsembleConfig,
    pub departure: DepartureConfig,
    pub augment: AugmentConfig,
}

/// `segment` as a table in human-readable formats (TOML, JSON) and as TOML text in binary ones
/// (the model file's bincode).
mod segment_text {
    use super::SegmentConfig;
    use serde::{de::Error as _, ser::Error as _, Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(config: &SegmentConfig, out: S) -> std::result::Result<S::Ok, S::Error> {
        if out.is_human_readable() {
            config.serialize(out)
        } else {
            toml::to_string(config).map_err(S::Error::custom)?.serialize(out)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(input: D) -> std::result::Result<SegmentConfig, D::Error> {
        if input.is_human_readable() {
            SegmentConfig::deserialize(input)
        } else {
            let text = String::deserialize(input)?;
            toml::from_str(&text).map_err(|e| D::Error::custom(format!("segment settings: {e}")))
        }
    }
}

/// At most ten shares, each within (0, 1), none twice: one extra readout per share.
fn readout_shares(field: &str, shares: &[f32]) -> Result<()> {
    if shares.len() > 10 {
        return Err(invalid_config(field, "at most 10 readouts"));
    }
    for (i, share) in shares.iter().enumerate() {
        if !(share.is_finite() && *share > 0.0 && *share < 1.0) {
            return Err(invalid_config(field, format!("{share} must be within (0, 1)")));
        }
        if shares[..i].contains(share) {
            return Err(invalid_config(field, format!("{share} is listed twice")));
        }
    }
    Ok(())
}

/// Rewrites every float of `value` as the shortest decimal of its `f32` (see `to_toml`).
fn shortest_f32_floats(value: &mut toml::Value) {
    match value {
        toml::Value::Float(f) => {
            if let Ok(shortest) = (*f as f32).to_string().parse::<f64>() {
                *f = shortest;
            }
        }
        toml::Value::Array(items) => items.iter_mut().for_each(shortest_f32_floats),
        toml::Value::Table(table) => table.iter_mut().for_each(|(_, v)| shortest_f32_floats(v)),
        _ => {}
    }
}

fn positive(field: &str, value: f32) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(invalid_config(field, format!("{value} must be a positive finite number")))
    }
}

fn grid(field: &str, rows: usize, cols: usize) -> Result<()> {
    if rows == 0 || cols == 0 || rows * cols > 250_000 {
        return Err(invalid_config(field, format!("{rows} x {cols} must be between 1 and 250000 neurons")));
    }
    Ok(())
}

impl PipelineConfig {
    /// Parses a TOML config; missing keys take their defaults, unknown keys are an error.
    pub fn from_toml(text: &str) -> Result<Self> {
        let config: PipelineConfig = toml::from_str(text).map_err(|e| ModelError::InvalidConfig {
            field: "toml".into(),
            reason: e.to_string(),
        })?;
        config.validate()?;
        Ok(config)
    }

    /// The config as TOML, in the order the fields are declared. Every number is written as
    /// the shortest decimal that reads back as the same `f32` (`0.2`, not the `f64` widening
    /// `0.20000000298023224`); the config has no `f64` field, so nothing is rounded away.
    pub fn to_toml(&self) -> String {
        let mut value = toml::Value::try_from(self).expect("a PipelineConfig always serialises to TOML");
        shortest_f32_floats(&mut value);
        toml::to_string_pretty(&value).expect("a TOML value always serialises")
    }

    /// Checks every value's range, section by section; `fit` calls this before it touches data.
    pub fn validate(&self) -> Result<()> {
        self.preprocess.validate()?;
        self.asom.validate()?;
        self.ordered.validate()?;
        self.som.validate()?;
        self.output.validate()?;
        if !(1..=MAX_ENSEMBLE_MEMBERS).contains(&self.ensemble.members) {
            return Err(invalid_config("ensemble.members", format!("{} must be within 1..={MAX_ENSEMBLE_MEMBERS}", self.ensemble.members)));
        }
        let frames = self.departure.frames;
        if frames == 1 || frames > MAX_DEPARTURE_FRAMES {
            return Err(invalid_config("departure.frames", format!("{frames} must be 0 (off) or within 2..={MAX_DEPARTURE_FRAMES}: a first frame has no departure")));
        }
        self.augment.validate()?;
        self.segment.validate()
    }
}

impl PreprocessConfig {
    fn validate(&self) -> Result<()> {
        positive("preprocess.scale_units", self.scale_units)?;
        positive("preprocess.dynamics_gain", self.dynamics_gain)?;
        if !(1..=100).contains(&self.smoothing_frames) {
            return Err(invalid_config("preprocess.smoothing_frames", "must be within 1..=100"));
        }
        if self.attention == Attention::TopK && self.attention_joints == 0 {
            return Err(invalid_config("preprocess.attention_joints", "must be at least 1"));
        }
        Ok(())
    }
}

impl AsomConfig {
    fn validate(&self) -> Result<()> {
        grid("asom.rows/cols", self.rows, self.cols)?;
        if self.rows * self.cols > 6400 {
            // The external weights grow with the square of the map: 6400 neurons is 164 MB.
            return Err(invalid_config("asom.rows/cols", "the A-SOM can have at most 6400 neurons"));
        }
        positive("asom.sigma", self.sigma)?;
        positive("asom.s_exp", self.s_exp)?;
        positive("asom.external_sigma", self.external_sigma)?;
        self.alpha.validate("asom.alpha", Some(1.0))?;
        self.rho.validate("asom.rho", None)?;
        self.beta.validate("asom.beta", Some(2.0))?;
        if self.epochs == 0 {
            return Err(invalid_config("asom.epochs", "must be at least 1"));
        }
        if !(0.0..1.0).contains(&self.feedback_threshold) {
            return Err(invalid_config("asom.feedback_threshold", "must be within [0, 1)"));
        }
        if self.feedback_max_entries == 0 {
            return Err(invalid_config("asom.feedback_max_entries", "must be at least 1"));
        }
        Ok(())
    }
}

impl OrderedConfig {
    fn validate(&self) -> Result<()> {
        if let Some(k) = self.k_max {
            if !(2..=10_000).contains(&k) {
                return Err(invalid_config("ordered.k_max", format!("{k} must be within 2..=10000")));
            }
        }
        if self.summary != Summary::Path && !(1..=crate::ordered::MAX_SPECTRUM_COEFFICIENTS).contains(&self.spectrum_coefficients) {
            return Err(invalid_config(
                "ordered.spectrum_coefficients",
                format!("{} must be within 1..={}", self.spectrum_coefficients, crate::ordered::MAX_SPECTRUM_COEFFICIENTS),
            ));
        }
        if self.embedding == Embedding::Posture && self.summary != Summary::Spectrum && self.k_max.is_none() {
            // A learned K_max (often 100+) times the frame dimension would make SOM-layer
            // inputs of thousands of numbers for no measured gain.
            return Err(invalid_config("ordered.k_max", "must be set when ordered.embedding = \"posture\" places a path (e.g. 20)"));
        }
        Ok(())
    }
}

impl SomConfig {
    fn validate(&self) -> Result<()> {
        grid("som.rows/cols", self.rows, self.cols)?;
        positive("som.sigma", self.sigma)?;
        positive("som.s_exp", self.s_exp)?;
        self.alpha.validate("som.alpha", Some(1.0))?;
        self.rho.validate("som.rho", None)?;
        if self.epochs == 0 {
            return Err(invalid_config("som.epochs", "must be at least 1"));
        }
        if self.simulated_training.len() > 20 {
            return Err(invalid_config("som.simulated_training", "at most 20 shares"));
        }
        if let Some(bad) = self.simulated_training.iter().find(|f| !(f.is_finite() && **f > 0.0 && **f < 1.0)) {
            return Err(invalid_config("som.simulated_training", format!("{bad} must be within (0, 1)")));
        }
        readout_shares("som.simulated_readouts", &self.simulated_readouts)?;
        readout_shares("som.prefix_readouts", &self.prefix_readouts)
    }
}

impl OutputConfig {
    fn validate(&self) -> Result<()> {
        positive("output.gamma", self.gamma)?;
        if !(1..=100_000).contains(&self.softmax_epochs) {
            return Err(invalid_config("output.softmax_epochs", format!("{} must be within 1..=100000", self.softmax_epochs)));
        }
        positive("output.softmax_rate", self.softmax_rate)?;
        if !(self.softmax_l2.is_finite() && self.softmax_l2 >= 0.0) {
            return Err(invalid_config("output.softmax_l2", format!("{} must be a finite number, at least 0", self.softmax_l2)));
        }
        if !(self.softmax_clip.is_finite() && self.softmax_clip >= 0.0) {
            return Err(invalid_config("output.softmax_clip", format!("{} must be a finite number, at least 0 (0: unbounded)", self.softmax_clip)));
        }
        Ok(())
    }
}

impl AugmentConfig {
    fn validate(&self) -> Result<()> {
        if self.copies > MAX_AUGMENT_COPIES {
            return Err(invalid_config("augment.copies", format!("{} must be at most {MAX_AUGMENT_COPIES}", self.copies)));
        }
        if !(self.amplitude.is_finite() && (0.0..1.0).contains(&self.amplitude)) {
            return Err(invalid_config("augment.amplitude", format!("{} must be within [0, 1): a copy keeps the direction of each movement", self.amplitude)));
        }
        if !(self.turn_degrees.is_finite() && (0.0..=180.0).contains(&self.turn_degrees)) {
            return Err(invalid_config("augment.turn_degrees", format!("{} must be within [0, 180]", self.turn_degrees)));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_table_1() {
        let c = PipelineConfig::default();
        assert_eq!((c.asom.rows * c.asom.cols, c.som.rows * c.som.cols), (900, 1600));
        assert_eq!((c.asom.sigma, c.som.sigma), (1e6, 1e3));
        assert_eq!((c.asom.s_exp, c.som.s_exp), (10.0, 10.0));
        assert_eq!(c.asom.alpha, Schedule::new(0.1, 0.99, 0.01));
        assert_eq!(c.asom.rho, Schedule::new(30.0, 0.999, 1.0));
        assert_eq!(c.asom.beta, Schedule::new(0.35, 1.0, 0.01));
        assert_eq!((c.asom.epochs, c.som.epochs), (300, 1500));
        assert_eq!(c.output.gamma, 0.35);
        c.validate().unwrap();
    }

    #[test]
    fn toml_round_trips_and_partial_files_take_defaults() {
        let c = PipelineConfig::default();
        let text = c.to_toml();
        assert_eq!(PipelineConfig::from_toml(&text).unwrap(), c);
        // Written as people write them, and in the declared order (architecture first, the
        // layers in the paper's order).
        assert!(text.contains("feedback_threshold = 0.2\n") && text.contains("decay = 0.99\n"), "{text}");
        let sections: Vec<&str> = text.lines().filter(|l| l.starts_with('[') && !l.starts_with("[[")).collect();
        assert_eq!(sections.first(), Some(&"[preprocess]"), "{sections:?}");
        let mut odd = PipelineConfig::default();
        odd.output.gamma = 0.1 + 1e-7;
        assert_eq!(PipelineConfig::from_toml(&odd.to_toml()).unwrap(), odd, "every f32 reads back bit for bit");
        let partial = PipelineConfig::from_toml("architecture = \"som\"\n[asom]\nepochs = 5\n").unwrap();
        assert_eq!(partial.architecture, Architecture::Som);
        assert_eq!(partial.asom.epochs, 5);
        assert_eq!(partial.asom.rows, 30);
    }

    #[test]
    fn bad_configs_name_the_field() {
        let e = PipelineConfig::from_toml("[asom]\nepochz = 5\n").unwrap_err().to_string();
        assert!(e.contains("epochz"), "{e}");
        let e = PipelineConfig::from_toml("[som]\nsigma = -1.0\n").unwrap_err().to_string();
        assert!(e.contains("som.sigma"), "{e}");
        let e = PipelineConfig::from_toml("[asom.alpha]\ninitial = 0.1\ndecay = 3.0\nfinal = 0.01\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("asom.alpha"), "{e}");
        let e = PipelineConfig::from_toml("[output]\nclassifier = \"svm\"\n").unwrap_err().to_string();
        assert!(e.contains("svm") && e.contains("softmax"), "{e}");
        for (setting, field) in [("softmax_epochs = 0", "output.softmax_epochs"), ("softmax_rate = 0.0", "output.softmax_rate"), ("softmax_l2 = -1.0", "output.softmax_l2"), ("softmax_l2 = nan", "output.softmax_l2"), ("softmax_clip = -1.0", "output.softmax_clip"), ("softmax_clip = inf", "output.softmax_clip")] {
            let e = PipelineConfig::from_toml(&format!("[output]\nclassifier = \"softmax\"\n{setting}\n")).unwrap_err().to_string();
            assert!(e.contains(field), "{setting}: {e}");
        }
        let e = PipelineConfig::from_toml("[preprocess]\nbones = \"normalised\"\n").unwrap_err().to_string();
        assert!(e.contains("normalised") && e.contains("canonical"), "{e}");
        assert_eq!(PipelineConfig::from_toml("[preprocess]\nbones = \"canonical\"\n").unwrap().preprocess.bones, Bones::Canonical);
        let e = PipelineConfig::from_toml("[asom]\nexternal = \"manhattan\"\n").unwrap_err().to_string();
        assert!(e.contains("manhattan"), "{e}");
        let e = PipelineConfig::from_toml("[ordered]\nembedding = \"posture\"\n").unwrap_err().to_string();
        assert!(e.contains("ordered.k_max"), "{e}");
        assert!(PipelineConfig::from_toml("[ordered]\nembedding = \"posture\"\nk_max = 10\n").is_ok());
        let e = PipelineConfig::from_toml("[ordered]\nembedding = \"posture\"\nsummary = \"path-and-spectrum\"\n").unwrap_err().to_string();
        assert!(e.contains("ordered.k_max"), "{e}");
        // The spectrum alone needs no K_max.
        let spectrum = PipelineConfig::from_toml("[ordered]\nembedding = \"posture\"\nsummary = \"spectrum\"\n").unwrap();
        let o = &spectrum.ordered;
        assert_eq!((o.summary, o.spectrum_coefficients, o.spectrum_steps), (Summary::Spectrum, 4, SpectrumSteps::Frames));
        let e = PipelineConfig::from_toml("[ordered]\nspectrum_steps = \"winners\"\n").unwrap_err().to_string();
        assert!(e.contains("winners") && e.contains("placed"), "{e}");
        for coefficients in [0, 17] {
            let e = PipelineConfig::from_toml(&format!("[ordered]\nsummary = \"spectrum\"\nspectrum_coefficients = {coefficients}\n")).unwrap_err().to_string();
            assert!(e.contains("ordered.spectrum_coefficients") && e.contains(&coefficients.to_string()), "{e}");
        }
        let e = PipelineConfig::from_toml("[ordered]\nsummary = \"fourier\"\n").unwrap_err().to_string();
        assert!(e.contains("fourier") && e.contains("spectrum"), "{e}");
        let e = PipelineConfig::from_toml("[som]\nsimulated_training = [0.25, 1.5]\n").unwrap_err().to_string();
        assert!(e.contains("som.simulated_training") && e.contains("1.5"), "{e}");
        let e = PipelineConfig::from_toml("[som]\nsimulated_readouts = [0.5, 0.0]\n").unwrap_err().to_string();
        assert!(e.contains("som.simulated_readouts") && e.contains('0'), "{e}");
        let e = PipelineConfig::from_toml("[som]\nsimulated_readouts = [0.5, 0.25, 0.5]\n").unwrap_err().to_string();
        assert!(e.contains("som.simulated_readouts") && e.contains("twice"), "{e}");
        let e = PipelineConfig::from_toml("[som]\nprefix_readouts = [0.3, 1.0]\n").unwrap_err().to_string();
        assert!(e.contains("som.prefix_readouts") && e.contains('1'), "{e}");
    }
}
