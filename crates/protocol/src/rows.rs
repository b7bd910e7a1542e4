//! A slave's result rows on the wire: colour, coverage, depth and cost of each pixel as
//! little-endian bytes, LZ4-compressed (backgrounds and smooth regions shrink to little;
//! results are what a slow link carries most). The receiver bounds decompression by the
//! pixel count it expects.

/// Bytes per pixel before compression: RGB, alpha, depth (f32) and cost (u32).
pub const PIXEL_BYTES: usize = 24;

/// Decoded rows.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Rows {
    /// Linear RGB.
    pub color: Vec<[f32; 3]>,
    /// Coverage.
    pub alpha: Vec<f32>,
    /// Depth.
    pub depth: Vec<f32>,
    /// Work units.
    pub cost: Vec<u32>,
}

/// Compress pixels (all slices the same length).
pub fn pack_rows(color: &[[f32; 3]], alpha: &[f32], depth: &[f32], cost: &[u32]) -> Vec<u8> {
    let n = color.len();
    let mut raw = Vec::with_capacity(n * PIXEL_BYTES);
    for c in color {
        for v in c {
            raw.extend_from_slice(&v.to_le_bytes());
        }
    }
    for v in alpha.iter().chain(depth) {
        raw.extend_from_slice(&v.to_le_bytes());
    }
    for v in cost {
        raw.extend_from_slice(&v.to_le_bytes());
    }
    lz4_flex::block::compress(&raw)
}

/// Decompress exactly `pixels` pixels.
pub fn unpack_rows(data: &[u8], pixels: usize) -> Result<Rows, String> {
    let raw = lz4_flex::block::decompress(data, pixels * PIXEL_BYTES)
        .map_err(|e| format!("corrupt rows: {e}"))?;
    if raw.len() != pixels * PIXEL_BYTES {
        return Err(format!(
            "rows hold {} bytes, expected {}",
            raw.len(),
            pixels * PIXEL_BYTES
        ));
    }
    let f = |b: &[u8]| f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    let (c, rest) = raw.split_at(12 * pixels);
    let (a, rest) = rest.split_at(4 * pixels);
    let (d, k) = rest.split_at(4 * pixels);
    Ok(Rows {
        color: c
            .chunks_exact(12)
            .map(|p| [f(&p[0..4]), f(&p[4..8]), f(&p[8..12])])
            .collect(),
        alpha: a.chunks_exact(4).map(f).collect(),
        depth: d.chunks_exact(4).map(f).collect(),
        cost: k
            .chunks_exact(4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_bit_for_bit_and_refuse_the_wrong_count() {
        let color = vec![[0.1, -0.0, f32::MIN_POSITIVE], [1.0, 2.0, 3.0]];
        let alpha = vec![0.5, 1.0];
        let depth = vec![f32::INFINITY, 12.25];
        let cost = vec![0, u32::MAX];
        let b = pack_rows(&color, &alpha, &depth, &cost);
        let r = unpack_rows(&b, 2).unwrap();
        let bits = |v: &[[f32; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&r.color), bits(&color));
        assert_eq!((r.alpha, r.depth, r.cost), (alpha, depth, cost));
        assert!(unpack_rows(&b, 3).is_err());
        assert!(unpack_rows(&[0xff; 10], 1000).is_err());
    }
}
