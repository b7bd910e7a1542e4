//! Automatic streaming: whether a volume fits in memory as the renderer keeps it, or must
//! stay in its file and be streamed in blocks of slices (as `--memory-mb` asks).

use crate::VolumeInfo;

/// Bytes the renderer keeps per voxel of a volume held in memory: the float voxels (4)
/// and the packed blocks of value and gradient (12 or more; measured 17 per voxel on the
/// head resampled to 113 MB, whatever the voxel type).
pub const RESIDENT_BYTES_PER_VOXEL: u64 = 17;

/// What a volume of `info`'s size takes held in memory ([`RESIDENT_BYTES_PER_VOXEL`]).
pub fn resident_bytes(info: &VolumeInfo) -> u64 {
    let [x, y, z] = info.dims.map(|n| n as u64);
    x.saturating_mul(y)
        .saturating_mul(z)
        .saturating_mul(RESIDENT_BYTES_PER_VOXEL)
}

/// The memory this machine has available (Linux's `MemAvailable`), or what
/// `BREWSTER_MEMORY_AVAILABLE_MB` says (tests, and machines without `/proc`); `None`
/// when neither tells.
pub fn memory_available() -> Option<u64> {
    if let Some(mb) = std::env::var("BREWSTER_MEMORY_AVAILABLE_MB")
        .ok()
        .and_then(|v| v.trim().parse::<u64>().ok())
    {
        return Some(mb.saturating_mul(1 << 20));
    }
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    available_in(&text)
}

/// `MemAvailable` of a `/proc/meminfo` text, in bytes.
fn available_in(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb.saturating_mul(1024))
}

/// The budget a volume of `info`'s size is streamed within when it does not fit in half
/// of `available` bytes (`None`: it fits, or nothing is known of the memory). Half, so that
/// the picture, the BSP trees and everything else keep room.
pub fn streaming_budget(info: &VolumeInfo, available: Option<u64>) -> Option<u64> {
    let budget = available? / 2;
    (resident_bytes(info) > budget).then_some(budget)
}

#[cfg(test)]
mod tests {
    use super::*;
    use brewster_math::{Mat3, Vec3};

    fn info(dims: [usize; 3]) -> VolumeInfo {
        VolumeInfo {
            dims,
            spacing: Vec3::ONE,
            origin: Vec3::ZERO,
            direction: Mat3::IDENTITY,
        }
    }

    #[test]
    fn a_volume_is_streamed_when_it_needs_more_than_half_the_available_memory() {
        let gib = 1u64 << 30;
        // 1024³ voxels hold 17 GiB in memory.
        let big = info([1024; 3]);
        assert_eq!(resident_bytes(&big), 17 * gib);
        assert_eq!(streaming_budget(&big, Some(24 * gib)), Some(12 * gib));
        assert_eq!(streaming_budget(&big, Some(40 * gib)), None);
        // The head (181 × 217 × 181, 120 MB held) fits in a 1 GiB machine.
        assert_eq!(streaming_budget(&info([181, 217, 181]), Some(gib)), None);
        // Nothing known of the memory: load it.
        assert_eq!(streaming_budget(&big, None), None);
    }

    #[test]
    fn mem_available_is_read_from_proc_meminfo() {
        let text = "MemTotal:       24000000 kB\nMemFree:  100 kB\nMemAvailable:   20000000 kB\n";
        assert_eq!(available_in(text), Some(20_000_000 * 1024));
        assert_eq!(available_in("MemTotal: 5 kB\n"), None);
    }
}
