//! Element types a tensor may hold.

use serde::{Deserialize, Serialize};
use std::fmt;

/// The element type of a tensor.
///
/// The set is deliberately small: what radar volumes (f32), raw ADC frames (i16),
/// masks and images (u8, u16), indices (u32) and poses (f64) need. Every type is
/// plain old data, so a tensor can live in shared memory and cross the plugin ABI
/// as raw bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[repr(u32)]
pub enum DType {
    /// 32-bit IEEE float.
    F32 = 1,
    /// 64-bit IEEE float.
    F64 = 2,
    /// Signed 16-bit integer (raw ADC samples).
    I16 = 3,
    /// Unsigned byte (masks, images).
    U8 = 4,
    /// Unsigned 16-bit integer.
    U16 = 5,
    /// Unsigned 32-bit integer.
    U32 = 6,
}

impl DType {
    /// Every dtype, in ABI code order.
    pub const ALL: [DType; 6] = [
        DType::F32,
        DType::F64,
        DType::I16,
        DType::U8,
        DType::U16,
        DType::U32,
    ];

    /// Size of one element in bytes.
    pub const fn size(self) -> usize {
        match self {
            DType::F32 | DType::U32 => 4,
            DType::F64 => 8,
            DType::I16 | DType::U16 => 2,
            DType::U8 => 1,
        }
    }

    /// The lower-case name used in graph files and messages (`"f32"`).
    pub const fn name(self) -> &'static str {
        match self {
            DType::F32 => "f32",
            DType::F64 => "f64",
            DType::I16 => "i16",
            DType::U8 => "u8",
            DType::U16 => "u16",
            DType::U32 => "u32",
        }
    }

    /// Parses a dtype name such as `"f32"`.
    pub fn from_name(name: &str) -> Option<DType> {
        DType::ALL.into_iter().find(|d| d.name() == name)
    }

    /// The stable numeric code used by the plugin ABI.
    pub const fn code(self) -> u32 {
        self as u32
    }

    /// Inverse of [`DType::code`].
    pub fn from_code(code: u32) -> Option<DType> {
        DType::ALL.into_iter().find(|d| d.code() == code)
    }
}

impl fmt::Display for DType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A Rust type that is the element type of some [`DType`].
///
/// Implemented for `f32`, `f64`, `i16`, `u8`, `u16` and `u32`; it lets typed
/// accessors such as [`crate::Message::tensor`] check the dtype at run time.
pub trait Element: bytemuck::Pod + Send + Sync + 'static {
    /// The dtype this Rust type stands for.
    const DTYPE: DType;
}

macro_rules! element {
    ($t:ty, $d:expr) => {
        impl Element for $t {
            const DTYPE: DType = $d;
        }
    };
}
element!(f32, DType::F32);
element!(f64, DType::F64);
element!(i16, DType::I16);
element!(u8, DType::U8);
element!(u16, DType::U16);
element!(u32, DType::U32);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_codes_round_trip() {
        for d in DType::ALL {
            assert_eq!(DType::from_name(d.name()), Some(d));
            assert_eq!(DType::from_code(d.code()), Some(d));
        }
        assert_eq!(DType::from_name("f16"), None);
        assert_eq!(DType::F64.size(), 8);
    }
}
