//! 64-bit identities in text formats: a decimal string in JSON (JavaScript's numbers hold
//! integers exactly only up to 2^53, and model and source ids pass it), the plain `u64` in
//! bincode. Either form is read back.

use serde::de::{self, Visitor};
use serde::{Deserializer, Serializer};

pub fn serialize<S: Serializer>(id: &u64, s: S) -> Result<S::Ok, S::Error> {
    if s.is_human_readable() {
        s.collect_str(id)
    } else {
        s.serialize_u64(*id)
    }
}

pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
    struct Id;
    impl Visitor<'_> for Id {
        type Value = u64;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a 64-bit id as a decimal string or an unsigned integer")
        }
        fn visit_u64<E: de::Error>(self, v: u64) -> Result<u64, E> {
            Ok(v)
        }
        fn visit_str<E: de::Error>(self, v: &str) -> Result<u64, E> {
            v.parse().map_err(|_| E::custom(format!("id {v:?} is not a decimal u64")))
        }
    }
    if d.is_human_readable() {
        d.deserialize_any(Id)
    } else {
        d.deserialize_u64(Id)
    }
}

#[cfg(test)]
mod tests {
    use crate::{decode, encode, ModelInfo, WireFormat};

    #[test]
    fn ids_past_two_to_the_53_survive_json_as_strings() {
        let info = ModelInfo {
            model_id: u64::MAX - 1,
            architecture: "asom".into(),
            layout: "kinect-v1".into(),
            classes: vec![],
            map_rows: 1,
            map_cols: 1,
            horizon_frames: 1,
            confidence: "margin".into(),
            members: 1,
        };
        let json = String::from_utf8(encode(&info, WireFormat::Json)).unwrap();
        assert!(json.contains("\"model_id\":\"18446744073709551614\""), "{json}");
        assert_eq!(decode::<ModelInfo>(json.as_bytes(), WireFormat::Json).unwrap(), info);
        let number = json.replace("\"18446744073709551614\"", "7");
        assert_eq!(decode::<ModelInfo>(number.as_bytes(), WireFormat::Json).unwrap().model_id, 7);
        assert_eq!(decode::<ModelInfo>(&encode(&info, WireFormat::Bincode), WireFormat::Bincode).unwrap(), info);
    }
}
