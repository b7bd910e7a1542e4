//! What to render: the frames of a scene script, a volume file or the demo, with the
//! command line's overrides applied.

use super::*;

/// One frame to render: its name, scene, stereo request and output file.
pub(super) struct Job {
    pub(super) name: String,
    pub(super) scene: Scene,
    pub(super) stereo: Option<StereoDesc>,
    pub(super) output: PathBuf,
}

/// What an embedding program hands over instead of an input file.
pub(crate) enum Held {
    /// Voxels, rendered as a volume file of the same data would be.
    Volume(Arc<dyn SliceSource>),
    /// Frames of a scene it built (`brewster_script::Session`), rendered as a script's.
    Frames(Vec<brewster_script::FrameDesc>),
}

/// Turn the input (nothing, a volume file or a scene script, or what the embedding
/// program holds) into frames to render.
pub(super) fn jobs(args: &RenderArgs, held: Option<Held>) -> Result<Vec<Job>> {
    load::InflateCache::set_default_max_bytes(args.cache_mb.saturating_mul(1 << 20));
    let single = |scene: Scene| -> Vec<Job> {
        let output = args
            .output
            .clone()
            .unwrap_or_else(|| PathBuf::from("brewster.png"));
        let output = match &args.out_dir {
            Some(d) if args.output.is_none() => d.join(output),
            _ => output,
        };
        let name = output
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "frame".into());
        vec![Job {
            name,
            scene,
            stereo: None,
            output,
        }]
    };
    let input = match (&args.input, held) {
        (_, Some(Held::Volume(source))) => {
            return Ok(single(brewster_scene::auto_scene(
                source,
                args.view,
                args.preset,
            )?))
        }
        (_, Some(Held::Frames(frames))) => return script_jobs(args, frames),
        (None, None) => return Ok(single(brewster_scene::demo())),
        (Some(input), None) => input,
    };
    if input.extension().is_some_and(|e| e == "rhai") {
        let program = brewster_script::run_file(input, &brewster_script::Limits::default())?;
        if program.frames.is_empty() {
            bail!(
                "{}: the script renders no frame (call render(\"name\"))",
                input.display()
            );
        }
        return script_jobs(args, program.frames);
    }
    let raw = match args.raw_dims {
        Some(dims) => Some(RawSpec {
            dims,
            ty: FileType::parse(&args.raw_type).with_context(|| {
                format!("--raw-type {:?} is not a known element type", args.raw_type)
            })?,
            big_endian: args.raw_big_endian,
            spacing: args.spacing.unwrap_or(Vec3::ONE),
            header_bytes: args.raw_header,
        }),
        None => None,
    };
    let load_opts = LoadOptions {
        spacing: args.spacing,
        raw,
        slice_spacing: args.slice_spacing,
        origin: None,
        frame: brewster_volume::Placement::default(),
    };
    // With a memory budget the voxels stay in their file and are streamed slice by slice;
    // so they do without one where they would not fit in half the available memory.
    let cache = load::InflateCache::default();
    let budget = match args.memory_mb {
        Some(_) => None,
        None => load::peek(input, &load_opts)?.and_then(|info| {
            Some((
                info,
                load::streaming_budget(&info, load::memory_available())?,
            ))
        }),
    };
    let source: Arc<dyn SliceSource> = match (args.memory_mb, budget) {
        (Some(_), _) => load::open(input, &load_opts, &cache)?,
        (None, Some((info, budget))) => {
            notice_streaming(input, &info, budget);
            load::open(input, &load_opts, &cache)?
        }
        (None, None) => Arc::new(load::load(input, &load_opts)?),
    };
    let info = source.info();
    tracing::info!(file = %input.display(), dims = ?info.dims, spacing = ?info.spacing, "volume opened");
    Ok(single(brewster_scene::auto_scene(
        source,
        args.view,
        args.preset,
    )?))
}

/// The jobs of a script's frames: those `--frames` selects, each to `DIR/NAME.png` (or
/// `--output` when only one is selected).
fn script_jobs(args: &RenderArgs, frames: Vec<brewster_script::FrameDesc>) -> Result<Vec<Job>> {
    if frames.is_empty() {
        bail!("the scene renders no frame (call render(\"name\"))");
    }
    let total = frames.len();
    let (first, last) = match &args.frames {
        Some(r) => parse_frames(r, total)?,
        None => (0, total - 1),
    };
    let dir = args.out_dir.clone().unwrap_or_else(|| PathBuf::from("."));
    let only_one = first == last;
    Ok(frames
        .into_iter()
        .filter(|f| (first..=last).contains(&f.index))
        .map(|f| {
            let output = match (&args.output, only_one) {
                (Some(o), true) => o.clone(),
                _ => dir.join(format!("{}.png", f.name)),
            };
            Job {
                name: f.name,
                scene: f.scene,
                stereo: f.stereo,
                output,
            }
        })
        .collect())
}

/// The one-line notice of a volume streamed because it would not fit in memory.
pub(super) fn notice_streaming(file: &Path, info: &brewster_scene::VolumeInfo, budget: u64) {
    let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
    eprintln!(
        "brewster: {}: {}×{}×{} voxels would take {:.1} GiB in memory, more than half of what is available: streamed from the file within {:.1} GiB (--memory-mb sets the budget)",
        file.display(),
        info.dims[0],
        info.dims[1],
        info.dims[2],
        gib(load::resident_bytes(info)),
        gib(budget)
    );
}

/// Command-line overrides of a job's scene.
pub(super) fn apply_overrides(args: &RenderArgs, scene: &mut Scene) {
    if let Some(w) = args.width {
        scene.settings.width = w;
    }
    if let Some(h) = args.height {
        scene.settings.height = h;
    }
    if let Some(s) = args.step {
        scene.settings.step = s;
    }
    if args.no_jitter {
        scene.settings.jitter = false;
    }
    if let Some(b) = args.blend {
        scene.settings.blend = b;
    }
    if args.no_preintegration {
        scene.settings.preintegration = false;
    }
    if args.linear {
        scene.settings.encoding = Encoding::Linear;
    }
    if let (Some(i), Some(v)) = (args.interpolation, scene.volume.as_mut()) {
        v.interpolation = i;
    }
    if let Some(g) = args.gradient {
        scene.settings.gradient = g;
    }
    if let Some(a) = args.antialias {
        scene.settings.antialias = a;
    }
    match args.shadows {
        Some(ShadowFlag::Off) => scene.lights.iter_mut().for_each(|l| l.shadows = false),
        Some(ShadowFlag::Rays) => {
            scene.settings.shadows.method = brewster_scene::ShadowMethod::Rays
        }
        Some(ShadowFlag::Map(res, bins)) => {
            let sh = &mut scene.settings.shadows;
            sh.method = brewster_scene::ShadowMethod::Map;
            sh.resolution = res;
            sh.depth_bins = bins;
        }
        None => {}
    }
}
