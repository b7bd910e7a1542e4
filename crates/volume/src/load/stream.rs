//! Volumes read from disk slice by slice ([`FileSlices`]), so a renderer with a small
//! memory budget keeps only a few slices resident. Compressed files cannot be read in
//! place; they are inflated once into a cache file and read from there.

use super::{
    decode, metaimage_layout, nifti_layout, raw_layout, FileType, Layout, LoadOptions, Packing,
};
use crate::{SliceSource, VolumeError, VolumeInfo};
use std::fs::File;
use std::io::{Read, Write};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A volume whose voxels stay in their (uncompressed) file until a slice is asked for.
#[derive(Debug)]
pub struct FileSlices {
    layout: Layout,
    file: File,
}

impl FileSlices {
    /// Open a plain layout, checking that the file holds all the voxels it promises.
    pub fn new(layout: Layout) -> Result<FileSlices, VolumeError> {
        assert_eq!(
            layout.packing,
            Packing::Plain,
            "FileSlices reads uncompressed data"
        );
        let p = &layout.file;
        let file = File::open(p).map_err(|e| VolumeError::io(p, e))?;
        let len = file.metadata().map_err(|e| VolumeError::io(p, e))?.len();
        let need = layout.offset + layout.data_bytes() as u64;
        if len < need {
            return Err(VolumeError::Truncated {
                path: p.clone(),
                expected: layout.data_bytes() as u64,
                found: len.saturating_sub(layout.offset),
            });
        }
        Ok(FileSlices { layout, file })
    }
}

impl SliceSource for FileSlices {
    fn info(&self) -> VolumeInfo {
        self.layout.info
    }

    fn read_slice(&self, k: usize, out: &mut Vec<f32>) -> Result<(), VolumeError> {
        let l = &self.layout;
        let n = l.slice_bytes();
        let mut buf = vec![0u8; n];
        let at = l.offset + (k * n) as u64;
        self.file
            .read_exact_at(&mut buf, at)
            .map_err(|e| VolumeError::io(&l.file, e))?;
        let data = decode(&buf, l.ty, l.big_endian, l.scale);
        let start = out.len();
        data.extend_f32(0..data.len(), out);
        for v in &mut out[start..] {
            if !v.is_finite() {
                *v = 0.0;
            }
        }
        Ok(())
    }

    fn in_memory(&self) -> bool {
        false
    }
}

/// The cache of inflated copies of compressed volumes: where it is and how large it may
/// grow. Past `max_bytes`, the copies used longest ago are deleted first (each use
/// touches its copy's modification time); the copy being made is kept even when it alone
/// is larger.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InflateCache {
    /// The folder ([`cache_dir`] by default).
    pub dir: PathBuf,
    /// Bytes of inflated copies it may hold ([`InflateCache::set_default_max_bytes`],
    /// 10 GiB unless set).
    pub max_bytes: u64,
}

/// The process's default cache size (`brewster --cache-mb`).
static DEFAULT_MAX_BYTES: std::sync::atomic::AtomicU64 =
    std::sync::atomic::AtomicU64::new(10 << 30);

impl Default for InflateCache {
    fn default() -> Self {
        InflateCache {
            dir: cache_dir(),
            max_bytes: DEFAULT_MAX_BYTES.load(std::sync::atomic::Ordering::Relaxed),
        }
    }
}

impl InflateCache {
    /// The size every later [`InflateCache::default`] of this process gets.
    pub fn set_default_max_bytes(bytes: u64) {
        DEFAULT_MAX_BYTES.store(bytes, std::sync::atomic::Ordering::Relaxed);
    }

    /// Delete the copies used longest ago until `incoming` more bytes fit, never `keep`.
    fn make_room(&self, incoming: u64, keep: &Path) -> Result<(), VolumeError> {
        let Ok(dir) = std::fs::read_dir(&self.dir) else {
            return Ok(());
        };
        let mut copies: Vec<(std::time::SystemTime, u64, PathBuf)> = dir
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "raw") && p != keep)
            .filter_map(|p| {
                let m = std::fs::metadata(&p).ok()?;
                Some((m.modified().ok()?, m.len(), p))
            })
            .collect();
        copies.sort();
        let mut total: u64 = copies.iter().map(|c| c.1).sum::<u64>() + incoming;
        for (_, len, p) in copies {
            if total <= self.max_bytes {
                break;
            }
            match std::fs::remove_file(&p) {
                Ok(()) => {
                    total -= len;
                    tracing::info!(copy = %p.display(), bytes = len, "inflate cache full: removed the copy used longest ago");
                }
                // (Another process removed it first.)
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => total -= len,
                Err(e) => return Err(VolumeError::io(&p, e)),
            }
        }
        Ok(())
    }
}

/// Where inflated copies of compressed volumes are kept: `$BREWSTER_CACHE`, else
/// `$XDG_CACHE_HOME/brewster`, else `~/.cache/brewster`, else the temporary directory.
pub fn cache_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("BREWSTER_CACHE") {
        return PathBuf::from(d);
    }
    if let Some(d) = std::env::var_os("XDG_CACHE_HOME") {
        return PathBuf::from(d).join("brewster");
    }
    if let Some(h) = std::env::var_os("HOME") {
        return PathBuf::from(h).join(".cache/brewster");
    }
    std::env::temp_dir().join("brewster-cache")
}

/// The layout of a single-file volume from its header alone (`None`: a directory of
/// slices, or a format only `load` reads).
fn file_layout(path: &Path, opts: &LoadOptions) -> Result<Option<Layout>, VolumeError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    Ok(Some(if let Some(spec) = &opts.raw {
        raw_layout(path, spec)?
    } else if path.is_dir() {
        return Ok(None);
    } else if name.ends_with(".nii") || name.ends_with(".nii.gz") {
        nifti_layout(path)?
    } else if name.ends_with(".mha") || name.ends_with(".mhd") {
        metaimage_layout(path)?
    } else if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
        super::nrrd_layout(path)?
    } else {
        return Ok(None);
    }))
}

/// A single-file volume's size and placement from its header, without reading its
/// voxels (`None` where only loading it tells: a directory of slices, another format).
pub fn peek(path: &Path, opts: &LoadOptions) -> Result<Option<VolumeInfo>, VolumeError> {
    Ok(file_layout(path, opts)?.map(|l| super::place(l.info, opts)))
}

/// Open a volume for streaming: plain files are read in place; compressed ones are
/// inflated once into `cache` (keyed by path, size and modification time) and read from
/// there. Directories of slice images are loaded into memory.
pub fn open(
    path: &Path,
    opts: &LoadOptions,
    cache: &InflateCache,
) -> Result<Arc<dyn SliceSource>, VolumeError> {
    let Some(layout) = file_layout(path, opts)? else {
        // Directories of slices, and formats `load` names the error of.
        return Ok(Arc::new(super::load(path, opts)?) as Arc<dyn SliceSource>);
    };
    let mut layout = layout;
    let info = super::place(layout.info, opts);
    if info != layout.info {
        crate::frame::check_direction(info.direction, &layout.header)?;
        layout = Layout::new(
            &layout.header.clone(),
            &layout.file.clone(),
            info,
            layout.offset,
            layout.ty,
            layout.big_endian,
            layout.scale,
            layout.packing,
        )?;
    }
    if layout.packing != Packing::Plain {
        layout = inflate_into_cache(&layout, cache)?;
    }
    Ok(Arc::new(FileSlices::new(layout)?))
}

/// Inflate a compressed layout's voxel bytes into a cache file (once) and return the
/// plain layout that reads it.
fn inflate_into_cache(l: &Layout, cache: &InflateCache) -> Result<Layout, VolumeError> {
    let meta = std::fs::metadata(&l.file).map_err(|e| VolumeError::io(&l.file, e))?;
    let mtime = meta
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos());
    let canon = std::fs::canonicalize(&l.file).unwrap_or_else(|_| l.file.clone());
    let key = brewster_math::hash::hash([
        fnv(canon.to_string_lossy().as_bytes()),
        meta.len(),
        mtime as u64,
        l.offset,
        l.data_bytes() as u64,
    ]);
    let dir = &cache.dir;
    let target = dir.join(format!("{key:016x}.raw"));
    let ok = std::fs::metadata(&target).is_ok_and(|m| m.len() == l.data_bytes() as u64);
    if ok {
        // Used now: the last copy to go when the cache is full.
        if let Err(e) = File::options()
            .write(true)
            .open(&target)
            .and_then(|f| f.set_modified(std::time::SystemTime::now()))
        {
            tracing::warn!(copy = %target.display(), error = %e, "cannot mark the cached copy as used");
        }
    } else {
        std::fs::create_dir_all(dir).map_err(|e| VolumeError::io(dir, e))?;
        cache.make_room(l.data_bytes() as u64, &target)?;
        let mut tmp = tempfile::NamedTempFile::new_in(dir).map_err(|e| VolumeError::io(dir, e))?;
        let mut r = l.reader()?;
        let copied = std::io::copy(
            &mut r.by_ref().take(l.data_bytes() as u64),
            tmp.as_file_mut(),
        )
        .map_err(|e| {
            VolumeError::format(
                &l.file,
                format!("compressed voxel data cannot be inflated: {e}"),
            )
        })?;
        if copied < l.data_bytes() as u64 {
            return Err(VolumeError::Truncated {
                path: l.file.clone(),
                expected: l.data_bytes() as u64,
                found: copied,
            });
        }
        tmp.as_file_mut()
            .flush()
            .map_err(|e| VolumeError::io(&target, e))?;
        tmp.persist(&target)
            .map_err(|e| VolumeError::io(&target, e.error))?;
        tracing::info!(file = %l.file.display(), cache = %target.display(), "inflated into the cache");
    }
    Ok(Layout {
        file: target,
        offset: 0,
        packing: Packing::Plain,
        ..l.clone()
    })
}

/// FNV-1a of a byte string (a stable key for a path).
fn fnv(b: &[u8]) -> u64 {
    b.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &x| {
        (h ^ x as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

impl FileType {
    /// The element type a grid would store (for reporting).
    pub fn name(self) -> &'static str {
        match self {
            FileType::U8 => "u8",
            FileType::I8 => "i8",
            FileType::I16 => "i16",
            FileType::U16 => "u16",
            FileType::I32 => "i32",
            FileType::U32 => "u32",
            FileType::F32 => "f32",
            FileType::F64 => "f64",
        }
    }
}
