//! "Render animation": a turntable or a camera path of the current view, rendered by a
//! `brewster render` (or `cluster`) process, its progress followed for the page.

use super::*;

/// Progress of "Render animation".
#[derive(Clone, Debug, Default, Serialize)]
pub(crate) struct Animation {
    pub(crate) running: bool,
    pub(crate) frames: usize,
    pub(crate) done: usize,
    pub(crate) dir: Option<PathBuf>,
    pub(crate) error: Option<String>,
    pub(crate) seconds: f64,
}

impl Viewer {
    /// Start "Render animation": `frames` frames — a turntable about the view's look-at
    /// point, or along `path`, the cameras given (at least two), linearly between them —
    /// rendered by a `brewster render` (or `cluster`) process into `--out-dir`.
    pub(crate) fn animate(
        self: &Arc<Self>,
        frames: usize,
        path: Option<Vec<brewster_script::ViewCamera>>,
    ) -> Result<Animation, String> {
        if !(1..=3600).contains(&frames) {
            return Err(format!("frames {frames}: 1 to 3600"));
        }
        if let Some(p) = &path {
            if p.len() < 2 {
                return Err(format!("path: {} camera(s); give at least two", p.len()));
            }
            if p.iter()
                .any(|c| c.height.is_some() != p[0].height.is_some())
            {
                return Err("path: every camera perspective, or every one orthographic".into());
            }
        }
        let mut anim = lock(&self.animation);
        if anim.running {
            return Err("an animation is already rendering".into());
        }
        let view = lock(&self.view).clone();
        let dir = std::path::absolute(&self.args.out_dir).map_err(|e| e.to_string())?;
        std::fs::create_dir_all(&dir)
            .map_err(|e| format!("{}: cannot create it: {e}", dir.display()))?;
        let mut text = String::new();
        let c = view.camera;
        let axis = c.up.normalize_or_zero();
        for i in 0..frames {
            let mut v = view.clone();
            v.name = format!("turn_{i:04}");
            match &path {
                None => {
                    let a = std::f32::consts::TAU * i as f32 / frames as f32;
                    let turn = brewster_math::Mat3::from_axis_angle(axis, a);
                    v.camera.from = c.at + turn * (c.from - c.at);
                }
                Some(p) => {
                    // Evenly over the keys, the first and the last included.
                    let t = if frames > 1 {
                        i as f32 * (p.len() - 1) as f32 / (frames - 1) as f32
                    } else {
                        0.0
                    };
                    let k = (t.floor() as usize).min(p.len() - 2);
                    let f = t - k as f32;
                    let (a, b) = (&p[k], &p[k + 1]);
                    v.camera = brewster_script::ViewCamera {
                        from: a.from.lerp(b.from, f),
                        at: a.at.lerp(b.at, f),
                        up: a.up.lerp(b.up, f).normalize_or(a.up),
                        fov: a.fov + (b.fov - a.fov) * f,
                        roll: a.roll + (b.roll - a.roll) * f,
                        height: a.height.zip(b.height).map(|(x, y)| x + (y - x) * f),
                    };
                }
            }
            v.apply(&self.base).map_err(|e| format!("frame {i}: {e}"))?;
            let note = match (i, &path) {
                (0, None) => "A turntable saved by `brewster view`.",
                (0, Some(_)) => "A camera path saved by `brewster view`.",
                _ => "",
            };
            text.push_str(&v.to_script(note));
        }
        let script = dir.join("turntable.rhai");
        brewster_output::write_atomic(&script, text.as_bytes()).map_err(|e| e.to_string())?;
        for i in 0..frames {
            let _ = std::fs::remove_file(dir.join(format!("turn_{i:04}.png")));
        }
        let exe = std::env::current_exe().map_err(|e| e.to_string())?;
        let mut cmd = std::process::Command::new(exe);
        if self.args.slaves > 0 {
            cmd.arg("cluster")
                .arg("--slaves")
                .arg(self.args.slaves.to_string())
                .arg("--slave-threads")
                .arg(self.args.slave_threads.to_string());
        } else {
            cmd.arg("render")
                .arg("--threads")
                .arg(self.args.threads.to_string());
        }
        cmd.arg("--out-dir")
            .arg(&dir)
            .arg(&script)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped());
        let child = cmd
            .spawn()
            .map_err(|e| format!("cannot start the render: {e}"))?;
        *anim = Animation {
            running: true,
            frames,
            done: 0,
            dir: Some(dir.clone()),
            error: None,
            seconds: 0.0,
        };
        let me = self.clone();
        std::thread::spawn(move || me.watch_animation(child, dir, frames));
        Ok(anim.clone())
    }

    /// Follow the animation's process: frames written so far, then its end.
    fn watch_animation(&self, mut child: std::process::Child, dir: PathBuf, frames: usize) {
        let start = Instant::now();
        let count = || {
            (0..frames)
                .filter(|i| dir.join(format!("turn_{i:04}.png")).exists())
                .count()
        };
        let status = loop {
            match child.try_wait() {
                Ok(Some(s)) => break Ok(s),
                Ok(None) => {}
                Err(e) => break Err(e.to_string()),
            }
            {
                let mut a = lock(&self.animation);
                a.done = count();
                a.seconds = start.elapsed().as_secs_f64();
            }
            // Polling a child process and its files for the progress bar.
            std::thread::sleep(std::time::Duration::from_millis(200));
        };
        let mut err = String::new();
        if let Some(mut e) = child.stderr.take() {
            use std::io::Read;
            let _ = e.read_to_string(&mut err);
        }
        let mut a = lock(&self.animation);
        a.running = false;
        a.done = count();
        a.seconds = start.elapsed().as_secs_f64();
        a.error = match status {
            Ok(s) if s.success() => None,
            Ok(s) => Some(format!("the render ended with {s}: {}", err.trim())),
            Err(e) => Some(e),
        };
    }
}
