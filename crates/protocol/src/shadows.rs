//! Shadow-map texels on the wire (the distributed Shadow_Calculation): a run of texels'
//! compressed transmittance functions — offsets, then (bin, transmittance) knots — as
//! little-endian bytes, LZ4-compressed, the raw length in front. The receiver bounds
//! decompression by what that many texels can hold.

use brewster_render::shadow::Knot;

/// Pack `texels` texels: `offsets` (one more than texels) into `knots`.
pub fn pack(offsets: &[u32], knots: &[Knot]) -> Vec<u8> {
    let mut raw = Vec::with_capacity(offsets.len() * 4 + knots.len() * 4);
    for o in offsets {
        raw.extend_from_slice(&o.to_le_bytes());
    }
    for (b, t) in knots {
        raw.extend_from_slice(&b.to_le_bytes());
        raw.extend_from_slice(&t.to_le_bytes());
    }
    let mut out = (raw.len() as u32).to_le_bytes().to_vec();
    out.extend_from_slice(&lz4_flex::block::compress(&raw));
    out
}

/// Unpack `texels` texels of a map with `bins` depth intervals; refuses data that
/// would decompress beyond what they can hold, or that is not well formed.
pub fn unpack(data: &[u8], texels: usize, bins: u32) -> Result<(Vec<u32>, Vec<Knot>), String> {
    let Some((len, body)) = data.split_first_chunk::<4>() else {
        return Err("shadow texels: truncated".into());
    };
    let len = u32::from_le_bytes(*len) as usize;
    let cap = 4 * (texels + 1) + 4 * texels * (bins as usize + 1);
    if len > cap || len < 4 * (texels + 1) || !(len - 4 * (texels + 1)).is_multiple_of(4) {
        return Err(format!(
            "shadow texels: {len} bytes cannot be {texels} texels"
        ));
    }
    let raw = lz4_flex::block::decompress(body, len).map_err(|e| format!("shadow texels: {e}"))?;
    if raw.len() != len {
        return Err("shadow texels: wrong length".into());
    }
    let (o, k) = raw.split_at(4 * (texels + 1));
    let offsets: Vec<u32> = o
        .chunks_exact(4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let knots: Vec<Knot> = k
        .chunks_exact(4)
        .map(|b| {
            (
                u16::from_le_bytes([b[0], b[1]]),
                u16::from_le_bytes([b[2], b[3]]),
            )
        })
        .collect();
    let ok = offsets.first() == Some(&0)
        && offsets.windows(2).all(|w| w[0] < w[1])
        && offsets.last().copied() == Some(knots.len() as u32)
        && knots.iter().all(|k| k.0 as u32 <= bins);
    if !ok {
        return Err("shadow texels: malformed offsets or knots".into());
    }
    Ok((offsets, knots))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texels_round_trip_and_bad_data_is_refused() {
        let offsets = vec![0, 2, 3, 5];
        let knots = vec![(0, 65535), (8, 100), (0, 65535), (0, 1), (8, 0)];
        let b = pack(&offsets, &knots);
        assert_eq!(unpack(&b, 3, 8).unwrap(), (offsets.clone(), knots.clone()));
        assert!(unpack(&b, 4, 8).is_err(), "wrong texel count");
        assert!(unpack(&b, 3, 4).is_err(), "bins beyond the map");
        let mut huge = b.clone();
        huge[..4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(unpack(&huge, 3, 8).is_err());
        assert!(unpack(&[1, 2], 3, 8).is_err());
        let bad = pack(&[0, 2, 2, 5], &knots);
        assert!(unpack(&bad, 3, 8).is_err(), "an empty texel");
    }
}
