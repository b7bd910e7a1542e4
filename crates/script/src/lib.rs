//! The scene language (paper §3: "the hybrid raytracer is controlled by an interpreter").
//! Scripts are Rhai (`*.rhai`): C-like syntax, variables, loops, functions; sandboxed (no
//! file or network access beyond the data files a script names; bounded operations,
//! arrays, strings and call depth). The functions registered in `api/` build a scene
//! step by step; each `render(name)` emits a frame: a snapshot of the scene at that
//! moment. This crate knows nothing of rendering — the binary renders the frames.
//! [`Session`] drives the same functions call by call (the Python package's `Scene`).
//!
//! Every function and option is documented in `docs/scene-language.md`.

#![forbid(unsafe_code)]

mod api;
mod opts;
mod quality;
mod view;

pub use api::session::{Session, Value};
pub use api::{Obj, Vol};
use brewster_scene::{Scene, StereoDesc};
use std::path::{Path, PathBuf};
pub use view::{MaterialEdit, SavedView, ViewCamera, ViewClip, ViewInput, TRANSFER_MATERIAL};

/// One frame a script emitted.
#[derive(Clone, Debug)]
pub struct FrameDesc {
    /// The name passed to `render(name)`: the output file's stem.
    pub name: String,
    /// Position in the script's sequence of frames (0-based).
    pub index: usize,
    /// The scene as it was when `render` was called.
    pub scene: Scene,
    /// The stereo request in force, if any.
    pub stereo: Option<StereoDesc>,
}

/// What running a script produced.
#[derive(Clone, Debug, Default)]
pub struct Program {
    /// Frames in the order the script emitted them.
    pub frames: Vec<FrameDesc>,
}

/// A script error with its location: printed as `file:line:col: message`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{}:{line}:{col}: {message}", file.display())]
pub struct ScriptError {
    /// The script.
    pub file: PathBuf,
    /// Line (1-based; 0 when unknown).
    pub line: usize,
    /// Column (1-based; 0 when unknown).
    pub col: usize,
    /// What went wrong.
    pub message: String,
}

/// The sandbox's bounds: a runaway script stops with a clear error instead of hanging or
/// exhausting memory.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Operations a script may perform (loops count every iteration).
    pub max_operations: u64,
    /// Longest array or object map.
    pub max_collection: usize,
    /// Longest string.
    pub max_string: usize,
    /// Deepest function-call nesting.
    pub max_call_levels: usize,
    /// Most frames a script may emit.
    pub max_frames: usize,
    /// Most voxels a script may generate (phantoms), all calls together.
    pub max_voxels: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_operations: 50_000_000,
            max_collection: 100_000,
            max_string: 1 << 20,
            max_call_levels: 64,
            max_frames: 1_000_000,
            max_voxels: 1 << 29,
        }
    }
}

/// Run the script in `path`.
pub fn run_file(path: &Path, limits: &Limits) -> Result<Program, ScriptError> {
    let source = std::fs::read_to_string(path).map_err(|e| ScriptError {
        file: path.to_owned(),
        line: 0,
        col: 0,
        message: format!("cannot read the script: {e}"),
    })?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    run_source(&source, path, &base, limits)
}

/// Run script text; `file` names it in errors, relative data paths resolve against
/// `base_dir`.
pub fn run_source(
    source: &str,
    file: &Path,
    base_dir: &Path,
    limits: &Limits,
) -> Result<Program, ScriptError> {
    api::run(source, file, base_dir, limits)
}
