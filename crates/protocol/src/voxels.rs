//! One slice of voxels in the narrowest type that holds it exactly: CT and MRI data are
//! integers, so they cross the wire at 1 or 2 bytes a voxel instead of 4.

use serde::{Deserialize, Serialize};

/// A slice's voxels, losslessly packed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Voxels {
    /// Integers 0..=255.
    U8(Vec<u8>),
    /// Integers −32768..=32767.
    I16(Vec<i16>),
    /// Integers 0..=65535.
    U16(Vec<u16>),
    /// Anything else.
    F32(Vec<f32>),
}

impl Voxels {
    /// Pack floats into the narrowest exact type.
    pub fn pack(v: &[f32]) -> Voxels {
        let int = v.iter().all(|x| x.fract() == 0.0 && x.is_finite());
        let (lo, hi) = v
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        // −0.0 is an integer by `fract`, but packing it would turn it into +0.0.
        let neg_zero = v.iter().any(|x| *x == 0.0 && x.is_sign_negative());
        match (int && !neg_zero, lo, hi) {
            (true, lo, hi) if lo >= 0.0 && hi <= 255.0 => {
                Voxels::U8(v.iter().map(|&x| x as u8).collect())
            }
            (true, lo, hi) if lo >= -32768.0 && hi <= 32767.0 => {
                Voxels::I16(v.iter().map(|&x| x as i16).collect())
            }
            (true, lo, hi) if lo >= 0.0 && hi <= 65535.0 => {
                Voxels::U16(v.iter().map(|&x| x as u16).collect())
            }
            _ => Voxels::F32(v.to_vec()),
        }
    }

    /// Voxel count.
    pub fn len(&self) -> usize {
        match self {
            Voxels::U8(v) => v.len(),
            Voxels::I16(v) => v.len(),
            Voxels::U16(v) => v.len(),
            Voxels::F32(v) => v.len(),
        }
    }

    /// True for an empty slice.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes of voxel data.
    pub fn bytes(&self) -> usize {
        match self {
            Voxels::U8(v) => v.len(),
            Voxels::I16(v) => 2 * v.len(),
            Voxels::U16(v) => 2 * v.len(),
            Voxels::F32(v) => 4 * v.len(),
        }
    }

    /// Append the voxels as floats, exactly as they were packed.
    pub fn unpack_into(&self, out: &mut Vec<f32>) {
        match self {
            Voxels::U8(v) => out.extend(v.iter().map(|&x| x as f32)),
            Voxels::I16(v) => out.extend(v.iter().map(|&x| x as f32)),
            Voxels::U16(v) => out.extend(v.iter().map(|&x| x as f32)),
            Voxels::F32(v) => out.extend_from_slice(v),
        }
    }
}

/// A packed slice, LZ4-compressed for the wire: scans are mostly air, and the master's
/// link is the farm's bottleneck. Decompression is bounded by the slice size the
/// receiver expects, never by a length the sender claims.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Compressed {
    /// 0: u8, 1: i16, 2: u16, 3: f32.
    pub kind: u8,
    /// LZ4 block of the voxels' little-endian bytes.
    pub data: Vec<u8>,
}

impl Compressed {
    /// Compress packed voxels.
    pub fn new(v: &Voxels) -> Compressed {
        let (kind, raw): (u8, Vec<u8>) = match v {
            Voxels::U8(x) => (0, x.clone()),
            Voxels::I16(x) => (1, x.iter().flat_map(|v| v.to_le_bytes()).collect()),
            Voxels::U16(x) => (2, x.iter().flat_map(|v| v.to_le_bytes()).collect()),
            Voxels::F32(x) => (3, x.iter().flat_map(|v| v.to_le_bytes()).collect()),
        };
        Compressed {
            kind,
            data: lz4_flex::block::compress(&raw),
        }
    }

    /// The voxels, which must be exactly `count` of them.
    pub fn decompress(&self, count: usize) -> Result<Voxels, String> {
        let width = match self.kind {
            0 => 1,
            1 | 2 => 2,
            3 => 4,
            k => return Err(format!("unknown voxel kind {k}")),
        };
        let raw = lz4_flex::block::decompress(&self.data, count * width)
            .map_err(|e| format!("corrupt slice: {e}"))?;
        if raw.len() != count * width {
            return Err(format!(
                "slice holds {} bytes, expected {}",
                raw.len(),
                count * width
            ));
        }
        Ok(match self.kind {
            0 => Voxels::U8(raw),
            1 => Voxels::I16(
                raw.chunks_exact(2)
                    .map(|b| i16::from_le_bytes([b[0], b[1]]))
                    .collect(),
            ),
            2 => Voxels::U16(
                raw.chunks_exact(2)
                    .map(|b| u16::from_le_bytes([b[0], b[1]]))
                    .collect(),
            ),
            _ => Voxels::F32(
                raw.chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect(),
            ),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn integers_pack_narrow() {
        assert!(matches!(Voxels::pack(&[0.0, 255.0]), Voxels::U8(_)));
        assert!(matches!(Voxels::pack(&[-1024.0, 3071.0]), Voxels::I16(_)));
        assert!(matches!(Voxels::pack(&[0.0, 65535.0]), Voxels::U16(_)));
        assert!(matches!(Voxels::pack(&[0.5]), Voxels::F32(_)));
        assert!(matches!(Voxels::pack(&[-0.0]), Voxels::F32(_)));
    }

    #[test]
    fn compression_round_trips_and_refuses_the_wrong_size() {
        for v in [
            Voxels::U8(vec![0, 0, 0, 7, 255]),
            Voxels::I16(vec![-1024, 0, 3071]),
            Voxels::U16(vec![0, 65535]),
            Voxels::F32(vec![0.5, -1.25]),
        ] {
            let c = Compressed::new(&v);
            assert_eq!(c.decompress(v.len()).unwrap(), v);
            assert!(c.decompress(v.len() + 1).is_err());
        }
        let junk = Compressed {
            kind: 0,
            data: vec![0xff; 40],
        };
        assert!(junk.decompress(1 << 20).is_err());
    }

    proptest! {
        #[test]
        fn packing_is_lossless(v in prop::collection::vec(prop_oneof![
            (0u8..=255).prop_map(f32::from),
            (-40000i32..70000).prop_map(|x| x as f32),
            any::<f32>().prop_filter("finite", |x| x.is_finite()),
        ], 0..64)) {
            let mut out = Vec::new();
            Voxels::pack(&v).unpack_into(&mut out);
            let a: Vec<u32> = v.iter().map(|x| x.to_bits()).collect();
            let b: Vec<u32> = out.iter().map(|x| x.to_bits()).collect();
            prop_assert_eq!(a, b);
        }
    }
}
