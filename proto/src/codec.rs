//! Payload encodings for the variable-size messages.
//!
//! The default is bincode 2 with fixed-width little-endian integers, so the layout is plain:
//! integers and floats in their natural width, `bool` one byte, a `Vec` or `String` a `u64`
//! length then its items, an `Option` a one-byte tag then the value, an enum a `u32` variant
//! index then its fields. `docs/wire-format.md` writes each message out field by field. JSON
//! is the option for tools, with the same field names.

use serde::{de::DeserializeOwned, Serialize};

/// Largest payload a decoder accepts: a bound on what a hostile sender can make us allocate.
pub const MAX_PAYLOAD_BYTES: usize = 4 << 20;

/// Zenoh encoding strings (`Encoding::from(..)`), naming the schema beside the format.
pub const BINCODE_MIME: &str = "application/octet-stream";
pub const JSON_MIME: &str = "application/json";

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WireFormat {
    #[default]
    Bincode,
    Json,
}

impl WireFormat {
    pub fn mime(self) -> &'static str {
        match self {
            WireFormat::Bincode => BINCODE_MIME,
            WireFormat::Json => JSON_MIME,
        }
    }

    /// Recognises an encoding string (with or without a `;schema` suffix).
    pub fn from_mime(mime: &str) -> Option<Self> {
        match mime.split(';').next().unwrap_or("") {
            BINCODE_MIME => Some(WireFormat::Bincode),
            JSON_MIME | "text/json" => Some(WireFormat::Json),
            _ => None,
        }
    }
}

impl std::str::FromStr for WireFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "bincode" => Ok(WireFormat::Bincode),
            "json" => Ok(WireFormat::Json),
            _ => Err(format!("unknown wire format {s:?} (bincode or json)")),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("payload of {0} bytes is over the {MAX_PAYLOAD_BYTES}-byte limit")]
    TooLarge(usize),
    #[error("bincode: {0}")]
    Bincode(String),
    #[error("{0} trailing bytes after the message")]
    Trailing(usize),
    #[error("json: {0}")]
    Json(String),
}

fn bincode_config() -> impl bincode::config::Config {
    bincode::config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
        .with_limit::<MAX_PAYLOAD_BYTES>()
}

pub fn encode<T: Serialize>(message: &T, format: WireFormat) -> Vec<u8> {
    match format {
        // Our own message types always serialise; a failure here is a bug, not bad input.
        WireFormat::Bincode => bincode::serde::encode_to_vec(message, bincode_config()).expect("message serialises"),
        WireFormat::Json => serde_json::to_vec(message).expect("message serialises"),
    }
}

/// Decodes untrusted bytes: bounded size, no trailing garbage.
pub fn decode<T: DeserializeOwned>(bytes: &[u8], format: WireFormat) -> Result<T, DecodeError> {
    if bytes.len() > MAX_PAYLOAD_BYTES {
        return Err(DecodeError::TooLarge(bytes.len()));
    }
    match format {
        WireFormat::Bincode => {
            let (value, used) = bincode::serde::decode_from_slice(bytes, bincode_config())
                .map_err(|e| DecodeError::Bincode(e.to_string()))?;
            if used != bytes.len() {
                return Err(DecodeError::Trailing(bytes.len() - used));
            }
            Ok(value)
        }
        WireFormat::Json => serde_json::from_slice(bytes).map_err(|e| DecodeError::Json(e.to_string())),
    }
}
