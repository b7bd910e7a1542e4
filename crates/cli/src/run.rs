//! The render loop: each frame (and stereo field) rendered locally or on the farm, the
//! start condition of stereo animations, frames handed to the writer thread.

use super::*;

/// Whatever renders the fields of a frame: this process, or the farm.
pub(crate) trait Fields {
    /// Render the views `views(scene)` gives, named `names`.
    fn render(
        &mut self,
        scene: &Scene,
        views: &dyn Fn(&Scene) -> Result<Vec<View>, String>,
        names: &[String],
    ) -> Result<Vec<Frame>>;

    /// A line about the farm for the progress display (nothing when stand-alone).
    fn progress_note(&self) -> Option<String> {
        None
    }

    /// Render within `bytes` of resident voxels and z-buffer from now on (a volume is
    /// streamed that would not fit in memory; a farm's slaves have their own budgets).
    fn stream_within(&mut self, _bytes: u64) {}

    /// How many frames of `pixels` pixels the run loop may hand over at once (one
    /// unless the frames are rendered side by side).
    fn batch(&self, _pixels: u64) -> usize {
        1
    }

    /// Render a batch of frames, handing each to `deliver` in order as soon as it is
    /// done (by default one after another); the error that stopped it, if one did.
    fn render_batch(
        &mut self,
        items: &[brewster_farm::FrameItem<'_>],
        deliver: &mut dyn FnMut(usize, Vec<Frame>),
    ) -> Result<()> {
        for (i, it) in items.iter().enumerate() {
            deliver(i, self.render(it.scene, it.views, it.names)?);
        }
        Ok(())
    }

    /// Extra `--stats-json` content.
    fn stats(&self) -> Option<serde_json::Value> {
        None
    }

    /// What the preview calls this run.
    fn mode(&self) -> &'static str {
        "render"
    }

    /// Hand the preview to whatever shows regions as they arrive (the farm).
    fn set_preview(&mut self, _p: Arc<brewster_preview::Preview>) {}

    /// Keep only the last `keep` frames' records (for a viewer's endless frames).
    fn forget_frames(&mut self, _keep: usize) {}
}

/// Rendering in this process.
pub(super) struct Local<'a>(pub(super) &'a mut Renderer);

impl Fields for Local<'_> {
    fn stream_within(&mut self, bytes: u64) {
        let o = self.0.options();
        self.0.set_options(brewster_render::ScanOptions {
            memory_budget: Some(bytes),
            ..o
        });
    }

    fn render(
        &mut self,
        scene: &Scene,
        views: &dyn Fn(&Scene) -> Result<Vec<View>, String>,
        names: &[String],
    ) -> Result<Vec<Frame>> {
        let views = views(scene).map_err(anyhow::Error::msg)?;
        views
            .iter()
            .zip(names)
            .map(|(v, n)| Ok(self.0.render_view(scene, v, n)?))
            .collect()
    }
}

/// A frame's field cameras for a scene, as a batch hands them over.
type FieldViews<'a> = Box<dyn Fn(&Scene) -> Result<Vec<View>, String> + 'a>;

/// How a run treats its input and output.
#[derive(Default)]
pub(crate) struct RunMode {
    /// Keep a manifest of finished frames in `--out-dir` and skip them on a restart.
    pub resume: bool,
    /// Where the pictures go: files, or memory for a program embedding the renderer.
    pub sink: Sink,
    /// What the embedding program hands over instead of an input file.
    pub held: Option<Held>,
}

/// Which fields a frame has and how they become pictures.
#[derive(Clone)]
pub(super) enum Plan {
    /// One field through the scene's camera.
    Mono,
    /// One field, turned into a single-image stereogram from its depth.
    Auto {
        system: StereoSystem,
        pattern: Pattern,
    },
    /// Left and right fields, combined as `mode` says.
    Pair {
        system: StereoSystem,
        start: Option<StartCondition>,
        mode: StereoMode,
    },
}

/// Bytes of a rendered field a pixel: colour, coverage, depth and cost
/// (`brewster_render::Frame`).
const WRITTEN_BYTES_PER_PIXEL: u64 = 24;

impl Plan {
    /// The fields a frame of this plan renders.
    fn fields(&self) -> usize {
        match self {
            Plan::Pair { .. } => 2,
            Plan::Mono | Plan::Auto { .. } => 1,
        }
    }

    pub(super) fn new(stereo: Option<&StereoDesc>) -> Result<Plan> {
        let Some(st) = stereo else {
            return Ok(Plan::Mono);
        };
        let system = StereoSystem {
            eye_distance: st.eye_distance,
            viewing_distance: st.viewing_distance,
            screen_width: st.screen_width,
            object_distance: st.object_distance,
        };
        if system.check()? == Limit::BeyondFusion {
            tracing::warn!(
                object_distance = system.object_distance,
                limit = system.viewing_distance / 3.0,
                "|object distance| exceeds viewing distance / 3 (eq. 10): the fields may not fuse"
            );
        }
        Ok(match st.mode {
            StereoMode::Autostereogram => Plan::Auto {
                system,
                pattern: Pattern::RandomDot,
            },
            StereoMode::AutostereogramTexture => Plan::Auto {
                system,
                pattern: Pattern::Texture,
            },
            mode => Plan::Pair {
                system,
                start: st
                    .start
                    .map(|(distance, fov_deg, readjust)| StartCondition {
                        distance,
                        fov_deg,
                        readjust,
                    }),
                mode,
            },
        })
    }

    /// The field cameras for `scene` (at the scene's image size).
    pub(super) fn views(&self, scene: &Scene) -> Result<Vec<View>, String> {
        let s = &scene.settings;
        let mono = scene
            .camera
            .view(s.width, s.height)
            .map_err(|e| format!("camera: {e}"))?;
        if mono.orthographic && matches!(self, Plan::Pair { .. }) {
            return Err(
                "stereo pairs need a perspective camera: an orthographic view's \
                        parallel rays have no eye to move (camera projection \"orthographic\"; \
                        autostereograms work)"
                    .into(),
            );
        }
        Ok(match self {
            Plan::Mono | Plan::Auto { .. } => vec![mono],
            Plan::Pair { system, start, .. } => [Field::Left, Field::Right]
                .into_iter()
                .map(|f| match start {
                    Some(st) => system.animated_field_view(&mono, scene.camera.fov_deg, st, f),
                    None => system.field_view(&mono, f),
                })
                .collect(),
        })
    }

    pub(super) fn names(&self, name: &str) -> Vec<String> {
        match self {
            Plan::Mono | Plan::Auto { .. } => vec![name.to_owned()],
            Plan::Pair { .. } => vec![format!("{name}_left"), format!("{name}_right")],
        }
    }
}

/// What the writer needs to know of a frame.
pub(super) struct Written {
    pub(super) name: String,
    pub(super) output: PathBuf,
    pub(super) encoding: Encoding,
    pub(super) plan: Plan,
    pub(super) frames: Vec<Frame>,
}

/// Render every job of the run through `fields` and write the outputs; the files are
/// written on a thread of their own, so the next frame starts while the last is encoded.
pub(crate) fn run(args: &RenderArgs, fields: &mut dyn Fields, mode: RunMode) -> Result<()> {
    if let Some(v) = &args.video {
        let gif = v.extension().is_some_and(|e| e.eq_ignore_ascii_case("gif"));
        let ffmpeg = || {
            std::process::Command::new("ffmpeg")
                .arg("-version")
                .output()
                .is_ok_and(|o| o.status.success())
        };
        if !gif && !ffmpeg() {
            bail!(
                "{}: ffmpeg is not on PATH: install it, or write an animated .gif instead",
                v.display()
            );
        }
    }
    let RunMode { resume, sink, held } = mode;
    let mut jobs = jobs(args, held)?;
    // A volume left in its file (a script's `stream: true`, or one too big for memory)
    // is streamed within half the available memory unless `--memory-mb` says otherwise.
    let streamed = jobs.iter().any(|j| {
        j.scene
            .volume
            .as_ref()
            .is_some_and(|v| !v.source.in_memory())
    });
    if let (None, true, Some(available)) = (
        args.memory_mb,
        streamed,
        brewster_volume::load::memory_available(),
    ) {
        fields.stream_within(available / 2);
    }
    if let Some(d) = &args.out_dir {
        std::fs::create_dir_all(d)
            .with_context(|| format!("{}: cannot create the output directory", d.display()))?;
    }
    let manifest = match (&args.out_dir, resume) {
        (Some(d), true) => Some(Manifest::load(d)?),
        _ => None,
    };
    if let Some(m) = &manifest {
        let before = jobs.len();
        jobs.retain(|j| !m.is_done(&j.name));
        if jobs.len() < before {
            tracing::info!(
                skipped = before - jobs.len(),
                manifest = %m.path.display(),
                "frames already complete are skipped"
            );
        }
    }
    let depth = if args.png16 {
        Depth::Sixteen
    } else {
        Depth::Eight
    };
    let progress = Progress::new(jobs.len() as u64);
    let preview = match args.preview {
        Some(addr) => {
            let p = Arc::new(brewster_preview::Preview::start(addr, fields.mode())?);
            eprintln!("preview: http://{}/", p.addr());
            fields.set_preview(p.clone());
            Some(p)
        }
        None => None,
    };
    let total = jobs.len() as u64;
    let mut stats = Vec::new();
    let mut failed = None;
    let mut stopped: Option<anyhow::Error> = None;
    let mut plans = Vec::with_capacity(jobs.len());
    for job in &mut jobs {
        apply_overrides(args, &mut job.scene);
        let stereo = match (&args.stereo, &job.stereo) {
            (Some(mode), _) => Some(StereoDesc {
                eye_distance: args.eye_distance,
                viewing_distance: args.viewing_distance,
                screen_width: args.screen_width,
                object_distance: args.object_distance,
                mode: *mode,
                start: None,
            }),
            (None, s) => s.clone(),
        };
        plans.push(Plan::new(stereo.as_ref())?);
    }
    // Frames waiting for the writer: as many as fit in 256 MiB (at least two), so that a
    // farm handing over several finished frames at once is not held up by their files.
    let frame_bytes = jobs
        .iter()
        .zip(&plans)
        .map(|(j, p)| {
            let s = &j.scene.settings;
            s.width as u64 * s.height as u64 * WRITTEN_BYTES_PER_PIXEL * p.fields() as u64
        })
        .max()
        .unwrap_or(0)
        .max(1);
    let queue = ((256u64 << 20) / frame_bytes).clamp(2, 32) as usize;
    let (tx, rx) = std::sync::mpsc::sync_channel::<Written>(queue);
    let wargs = args.clone();
    let writer = std::thread::Builder::new()
        .name("brewster-write".into())
        .spawn(move || write_loop(&wargs, rx, depth, manifest, &sink))
        .context("cannot start the writer thread")?;
    // Frames go to `fields` in batches as large as it takes (the farm renders a batch's
    // frames side by side; this process one after another), each batch's pictures to
    // the writer in order.
    let mut next = 0;
    while next < jobs.len() {
        let s = &jobs[next].scene.settings;
        let n = fields
            .batch(s.width as u64 * s.height as u64)
            .clamp(1, jobs.len() - next);
        let batch = next..next + n;
        next += n;
        let names: Vec<Vec<String>> = batch
            .clone()
            .map(|j| plans[j].names(&jobs[j].name))
            .collect();
        let views: Vec<FieldViews> = batch
            .clone()
            .map(|j| {
                let plan = &plans[j];
                Box::new(move |s: &Scene| plan.views(s)) as Box<dyn Fn(&Scene) -> _>
            })
            .collect();
        let items: Vec<brewster_farm::FrameItem> = batch
            .clone()
            .zip(views.iter().zip(&names))
            .map(|(j, (v, n))| brewster_farm::FrameItem {
                scene: &jobs[j].scene,
                views: &**v,
                names: n,
            })
            .collect();
        let begin = |p: &brewster_preview::Preview, job: &Job| {
            let s = &job.scene.settings;
            p.begin_frame(&job.name, total, s.width, s.height);
        };
        if let Some(p) = &preview {
            begin(p, &jobs[batch.start]);
        }
        let note = fields.progress_note();
        let mut deliver = |i: usize, mut frames: Vec<Frame>| {
            let j = batch.start + i;
            let job = &jobs[j];
            if failed.is_some() {
                return;
            }
            if let Some(p) = &preview {
                if j > batch.start {
                    begin(p, job);
                }
                if let Some(f) = frames.first() {
                    let rgb = brewster_output::rgb8(&f.color, job.scene.settings.encoding);
                    p.paste(
                        brewster_preview::Rect {
                            x0: 0,
                            y0: 0,
                            x1: f.width,
                            y1: f.height,
                        },
                        &rgb,
                    );
                }
            }
            for f in &mut frames {
                f.stats.stage("write_image", StageState::Ran);
                stats.push(f.stats.clone());
            }
            let w = Written {
                name: job.name.clone(),
                output: job.output.clone(),
                encoding: job.scene.settings.encoding,
                plan: plans[j].clone(),
                frames,
            };
            if tx.send(w).is_err() {
                failed = Some(());
                return;
            }
            progress.frame_done(&job.output, note.clone());
            if let Some(p) = &preview {
                p.frame_done();
            }
        };
        let result = fields.render_batch(&items, &mut deliver);
        drop(items);
        if let Err(e) = result {
            // The frames finished before it are written first.
            stopped = Some(e);
            break;
        }
        if failed.is_some() {
            break;
        }
    }
    if let Some(p) = &preview {
        p.finish();
        if args.preview_linger > 0 {
            eprintln!(
                "preview: finished; the page stays up for {} s (Ctrl-C ends it)",
                args.preview_linger
            );
            // Not a synchronisation: the user asked to keep the page up this long.
            std::thread::sleep(std::time::Duration::from_secs(args.preview_linger));
        }
    }
    drop(tx);
    let video = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))??;
    if let Some(e) = stopped {
        return Err(e);
    }
    if failed.is_some() {
        bail!("writing stopped early");
    }
    progress.finish();
    if let Some(v) = &args.video {
        write_video(v, &video, args.fps)?;
        tracing::info!(file = %v.display(), frames = video.len(), "video written");
    }
    if let Some(p) = &args.stats_json {
        write_stats(p, &stats, fields.stats())?;
    }
    Ok(())
}

/// The writer thread: files of each frame, the manifest after them; returns the video
/// pictures in order.
fn write_loop(
    args: &RenderArgs,
    rx: std::sync::mpsc::Receiver<Written>,
    depth: Depth,
    mut manifest: Option<Manifest>,
    sink: &Sink,
) -> Result<Vec<VideoFrame>> {
    let mut video = Vec::new();
    while let Ok(w) = rx.recv() {
        let (pics, files) = write_frame(args, &w, depth, sink)?;
        if args.video.is_some() {
            video.extend(pics.iter().map(|p| video_frame(p, w.encoding)));
        }
        if let Some(m) = &mut manifest {
            m.record(&w.name, &files)?;
        }
    }
    Ok(video)
}
