//! Model files: a fixed header, then the fitted pipeline encoded with bincode 2.
//!
//! ```text
//! offset  size  field
//!      0     8  magic "ASOMMODL"
//!      8     4  format version, u32 little-endian
//!     12     8  payload length in bytes, u64 little-endian
//!     20     4  CRC-32 (IEEE) of the payload, u32 little-endian
//!     24     n  payload: bincode 2 (standard config) of the Pipeline, which carries the
//!               full config, the joint layout, the class names and every layer's weights
//! ```
//! Every way a file can be wrong (foreign, truncated, corrupted, newer, oversized,
//! inconsistent) is a [`ModelFileError`]; decoding is bounded so a hostile length cannot make
//! the loader allocate without limit.

use std::path::Path;

use crate::error::{ModelError, ModelFileError, Result};
use crate::pipeline::Pipeline;

pub const MAGIC: &[u8; 8] = b"ASOMMODL";
/// 2: the config gained `ordered.embedding` and `som.simulated_training`; 3: it gained
/// `som.simulated_readouts` and the pipeline their layers; 4: it gained `preprocess.mirror`;
/// 5: the config gained `segment` and the pipeline the training motion scale; 6: `segment` is
/// stored as TOML text (settings added to it later need no new version) and gained the
/// posture detector (older files: retrain); 7: the config gained `som.prefix_readouts` and
/// the pipeline their layers; 8: the joint layout gained its wire id, sides, parents, SDK names,
/// `stands_for` and averaged anchors (layouts became files), the preprocessor the training
/// people's mean skeleton (for reading other layouts); 9: the pipeline gained its confidence
/// calibration (`asom calibrate`); 10: a readout's layers are tagged as the paper's SOM layer
/// and output layer or the softmax readout standing in for them (`output.classifier`), and
/// the config gained `output.classifier` and `output.softmax_*`; 11: the config gained
/// `preprocess.bones` and the preprocessor the training frames' mean bone lengths; 12: the
/// config gained `ensemble.members` and the pipeline the other members of its vote; 13: the
/// config gained `departure` and the pipeline (and each member) its departure readout; 14: the
/// config gained `augment`; 15: the config gained `ordered.summary`, `ordered.spectrum_coefficients`, `ordered.spectrum_steps` and `output.softmax_clip`.
pub const FORMAT_VERSION: u32 = 15;
pub const HEADER_LEN: usize = 24;
/// The largest payload the loader accepts (and the decoder's allocation bound).
pub const MAX_PAYLOAD: u64 = 1 << 30;

fn bincode_config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<{ MAX_PAYLOAD as usize }>()
}

impl Pipeline {
    /// The model file's bytes. Deterministic: the same model always gives the same bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let payload = bincode::serde::encode_to_vec(self, bincode_config())
            .map_err(|e| ModelFileError::Encode(e.to_string()))?;
        let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        out.extend_from_slice(&payload);
        Ok(out)
    }

    /// Reads a model file's bytes, checking everything before trusting anything.
    pub fn from_bytes(bytes: &[u8]) -> Result<Pipeline, ModelFileError> {
        let available = bytes.len() as u64;
        if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
            return Err(ModelFileError::BadMagic {
                found: bytes[..bytes.len().min(MAGIC.len())].to_vec(),
                expected: MAGIC.to_vec(),
            });
        }
        if bytes.len() < HEADER_LEN {
            return Err(ModelFileError::Truncated { what: "header", needed: HEADER_LEN as u64, available });
        }
        let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
        if version > FORMAT_VERSION {
            return Err(ModelFileError::NewerVersion { found: version, supported: FORMAT_VERSION });
        }
        if version != FORMAT_VERSION {
            return Err(ModelFileError::UnsupportedVersion { found: version, supported: FORMAT_VERSION });
        }
        let declared = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
        if declared > MAX_PAYLOAD {
            return Err(ModelFileError::TooLarge { declared, limit: MAX_PAYLOAD });
        }
        let stored = u32::from_le_bytes(bytes[20..24].try_into().expect("4 bytes"));
        let body = &bytes[HEADER_LEN..];
        if (body.len() as u64) < declared {
            return Err(ModelFileError::Truncated {
                what: "payload",
                needed: HEADER_LEN as u64 + declared,
                available,
            });
        }
        if body.len() as u64 > declared {
            return Err(ModelFileError::TrailingBytes { extra: body.len() as u64 - declared });
        }
        let computed = crc32fast::hash(body);
        if computed != stored {
            return Err(ModelFileError::ChecksumMismatch { stored, computed });
        }
        let (mut pipeline, used): (Pipeline, usize) = bincode::serde::decode_from_slice(body, bincode_config())
            .map_err(|e| ModelFileError::Decode(e.to_string()))?;
        if used != body.len() {
            return Err(ModelFileError::Inconsistent(format!("payload decodes in {used} of {} bytes", body.len())));
        }
        pipeline.check_and_refresh().map_err(ModelFileError::Inconsistent)?;
        Ok(pipeline)
    }

    /// Writes the model file.
    pub fn save(&self, path: &Path) -> Result<()> {
        let bytes = self.to_bytes()?;
        std::fs::write(path, bytes).map_err(|e| ModelError::Io { path: path.display().to_string(), reason: e.to_string() })
    }

    /// Reads a model file, refusing files larger than the format allows before reading them.
    pub fn load(path: &Path) -> Result<Pipeline> {
        Ok(Self::load_with_id(path)?.0)
    }

    /// [`Pipeline::load`], also returning the file's [`model_id`].
    pub fn load_with_id(path: &Path) -> Result<(Pipeline, u64)> {
        let io = |e: std::io::Error| ModelError::Io { path: path.display().to_string(), reason: e.to_string() };
        let size = std::fs::metadata(path).map_err(io)?.len();
        if size > MAX_PAYLOAD + HEADER_LEN as u64 {
            return Err(ModelFileError::TooLarge { declared: size, limit: MAX_PAYLOAD }.into());
        }
        let bytes = std::fs::read(path).map_err(io)?;
        let pipeline = Pipeline::from_bytes(&bytes)?;
        Ok((pipeline, model_id(&bytes)))
    }
}

/// A model file's identity on the wire: its payload CRC-32 (high 32 bits) and payload length
/// (low 32 bits), both read from the header. Two files with the same id hold the same model.
pub fn model_id(file: &[u8]) -> u64 {
    if file.len() < HEADER_LEN {
        return 0;
    }
    let length = u64::from_le_bytes(file[12..20].try_into().expect("8 bytes"));
    let crc = u32::from_le_bytes(file[20..24].try_into().expect("4 bytes"));
    (u64::from(crc) << 32) | (length & 0xffff_ffff)
}
