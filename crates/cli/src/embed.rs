//! `brewster render` inside another program (the Python package). The options are the
//! command line's, parsed by the same parser, and the run goes through the same jobs,
//! render loop and pictures as the binary's; only the last step differs: each picture
//! comes back as the pixels its PNG file would hold, named by the file's stem.

use super::*;
use std::collections::HashMap;
use std::sync::Mutex;

/// The pixels of one picture, row by row, channels interleaved.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Pixels {
    /// 8-bit channels (the default PNG).
    U8(Vec<u8>),
    /// 16-bit channels (`png16`, depth maps).
    U16(Vec<u16>),
}

/// A picture a run produced: what the CLI would have written to `NAME.png`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// The file's stem: the frame's name, with `_left`, `_right` or `_depth` for the
    /// stereo fields and depth maps written beside it.
    pub name: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// 3 (RGB) or 1 (a depth map).
    pub channels: u8,
    /// `width × height × channels` values.
    pub pixels: Pixels,
}

impl Image {
    pub(crate) fn push(
        images: &Mutex<Vec<Image>>,
        file: &Path,
        width: u32,
        height: u32,
        channels: u8,
        pixels: Pixels,
    ) {
        let name = file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let image = Image {
            name,
            width,
            height,
            channels,
            pixels,
        };
        // A poisoned list only means another picture's push panicked; this one is whole.
        images
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .push(image);
    }
}

/// What a run renders.
pub enum Input {
    /// The embedded demo.
    Demo,
    /// A scene script or a volume file, as `brewster render PATH`.
    Path(PathBuf),
    /// Voxels the embedding program holds, rendered as a volume file of the same data
    /// would be (the automatic scene: `preset`, `view`).
    Volume(Arc<dyn SliceSource>),
    /// Frames of a scene built call by call (`brewster_script::Session`), rendered as a
    /// script's frames are.
    Frames(Vec<brewster_script::FrameDesc>),
}

/// An option's value, as a `--config` file gives it: `true` a bare flag, `false`
/// nothing, a list the flag repeated.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// A flag (`true`) or its absence.
    Bool(bool),
    /// A whole number.
    Int(i64),
    /// A number.
    Float(f64),
    /// Text, as on the command line (`"2,2,1"`, `"mr-brain"`, a path).
    Str(String),
    /// The flag repeated with each value.
    List(Vec<Value>),
}

impl Value {
    fn toml(&self) -> toml::Value {
        match self {
            Value::Bool(b) => toml::Value::Boolean(*b),
            Value::Int(i) => toml::Value::Integer(*i),
            Value::Float(f) => toml::Value::Float(*f),
            Value::Str(s) => toml::Value::String(s.clone()),
            Value::List(l) => toml::Value::Array(l.iter().map(Value::toml).collect()),
        }
    }
}

/// The sample loop's copy this processor runs (`x86-64-v3` or `portable`), as
/// `--stats-json` reports it.
pub fn kernels() -> &'static str {
    brewster_render::isa::name()
}

/// The renderers of the runs so far, one per thread count: a later run reuses its thread
/// pool and what Global_Update and Shadow_Calculation prepared (which never changes a
/// pixel: the determinism rule).
#[derive(Default)]
pub struct Renderers {
    by_threads: HashMap<usize, Renderer>,
}

impl Renderers {
    /// Drop every renderer and what it prepared.
    pub fn clear(&mut self) {
        self.by_threads.clear();
    }

    /// Run `brewster render` on `input` with `options` (`("width", Int(320))` is
    /// `--width 320`; `place` names the caller in option errors) and return the pictures
    /// it would write, in order. Errors read as the CLI's (`{e:#}` is its line after
    /// `brewster: error: `).
    pub fn render(
        &mut self,
        input: Input,
        options: &[(String, Value)],
        place: &str,
    ) -> Result<Vec<Image>> {
        let mut argv = vec!["brewster".to_owned(), "render".to_owned()];
        let held = match input {
            Input::Demo => None,
            Input::Path(p) => {
                argv.push("--".to_owned());
                argv.push(p.to_string_lossy().into_owned());
                None
            }
            Input::Volume(v) => Some(Held::Volume(v)),
            Input::Frames(f) => Some(Held::Frames(f)),
        };
        let mut flags = Vec::new();
        for (key, value) in options {
            if key == "input" || key == "scene" {
                bail!("{place}: the input is the first argument, not an option");
            }
            flags.extend(config::flags(key, &value.toml(), &place)?);
        }
        // Options before the positional input's `--`.
        argv.splice(2..2, flags);
        let cli = Cli::try_parse_from(&argv).map_err(|e| {
            let text = e.render().to_string();
            let first = text.lines().next().unwrap_or_default();
            anyhow::anyhow!(
                "{place}: {}",
                first.strip_prefix("error: ").unwrap_or(first)
            )
        })?;
        let Command::Render(args) = cli.command else {
            bail!("{place}: not a render command");
        };
        let renderer = match self.by_threads.entry(args.threads) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(e) => e.insert(Renderer::new(args.threads)?),
        };
        renderer.set_options(scan_options(&args)?);
        let images = Arc::new(Mutex::new(Vec::new()));
        let mode = RunMode {
            resume: false,
            sink: Sink::Memory(images.clone()),
            held,
        };
        run(&args, &mut Local(renderer), mode)?;
        let mut images = images
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        Ok(std::mem::take(&mut *images))
    }
}
