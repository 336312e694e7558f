//! Serde for a vector given as `[x, y]` in a 2D scene or `[x, y, z]` in a 3D one.
//!
//! Use on a `[Real; 3]` field as `#[serde(with = "ff_grid::xyz")]`: two numbers read as
//! `z = 0`; a vector whose `z` is 0 is written as two numbers, so a 2D scene's text
//! (and fingerprint) is what it was before the field had a third component.
//!
//! ```
//! #[derive(serde::Serialize, serde::Deserialize)]
//! struct Wind {
//!     #[serde(with = "ff_grid::xyz")]
//!     velocity: [f32; 3],
//! }
//! let w: Wind = serde_json::from_str(r#"{"velocity": [0.5, 0.0]}"#)?;
//! assert_eq!(w.velocity, [0.5, 0.0, 0.0]);
//! assert_eq!(serde_json::to_string(&w)?, r#"{"velocity":[0.5,0.0]}"#);
//! let w: Wind = serde_json::from_str(r#"{"velocity": [0.5, 0.0, -1.0]}"#)?;
//! assert_eq!(serde_json::to_string(&w)?, r#"{"velocity":[0.5,0.0,-1.0]}"#);
//! # Ok::<(), serde_json::Error>(())
//! ```

use serde::de::{Deserializer, Error, SeqAccess, Visitor};
use serde::ser::{SerializeTuple, Serializer};

use crate::math::Real;

/// Writes `[x, y]` when `z == 0`, else `[x, y, z]`.
pub fn serialize<S: Serializer>(v: &[Real; 3], s: S) -> Result<S::Ok, S::Error> {
    let n = if v[2] == 0.0 { 2 } else { 3 };
    let mut t = s.serialize_tuple(n)?;
    for x in &v[..n] {
        t.serialize_element(x)?;
    }
    t.end()
}

/// Reads two or three numbers (`z = 0` when two).
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[Real; 3], D::Error> {
    struct Xyz;
    impl<'de> Visitor<'de> for Xyz {
        type Value = [Real; 3];
        fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("an array of two or three numbers, [x, y] or [x, y, z]")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
            let mut v = [0.0; 3];
            for (k, slot) in v.iter_mut().enumerate() {
                match seq.next_element::<Real>()? {
                    Some(x) => *slot = x,
                    None if k == 2 => return Ok(v),
                    None => return Err(A::Error::invalid_length(k, &self)),
                }
            }
            if seq.next_element::<serde::de::IgnoredAny>()?.is_some() {
                return Err(A::Error::invalid_length(4, &self));
            }
            Ok(v)
        }
    }
    d.deserialize_seq(Xyz)
}
