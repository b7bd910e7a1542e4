//! The render worker: one frame at a time, always the newest request; frames made as
//! `brewster render` makes them, locally or on the viewer's farm.

use super::*;

impl Viewer {
    /// The render worker: one frame at a time, always the newest request.
    pub(super) fn work(&self, started: std::sync::mpsc::Sender<Result<()>>) {
        let render_args = match default_render_args() {
            Ok(a) => a,
            Err(e) => {
                let _ = started.send(Err(e));
                return;
            }
        };
        let streamed = self
            .base
            .scene
            .volume
            .as_ref()
            .is_some_and(|v| !v.source.in_memory());
        let (mut renderer, mut local);
        let (mut farm_fields, _farm_parts) = match self.farm(&render_args) {
            Ok(Some((f, parts))) => (Some(f), parts),
            Ok(None) => (None, None),
            Err(e) => {
                let _ = started.send(Err(e));
                return;
            }
        };
        let fields: &mut dyn Fields = match farm_fields.as_mut() {
            Some(f) => f,
            None => {
                renderer = match Renderer::new(self.args.threads) {
                    Ok(r) => r,
                    Err(e) => {
                        let _ = started.send(Err(e.into()));
                        return;
                    }
                };
                renderer.set_cancel(Some(self.cancel.clone()));
                local = Local(&mut renderer);
                &mut local
            }
        };
        if let (true, Some(available)) = (streamed, brewster_volume::load::memory_available()) {
            fields.stream_within(available / 2);
        }
        let _ = started.send(Ok(()));
        loop {
            let job = {
                let mut slot = lock(&self.slot);
                loop {
                    if self.stop.load(Ordering::SeqCst) {
                        break None;
                    }
                    if let Some(j) = slot.pending.take() {
                        // Under the lock: a request arriving after this sets it again.
                        self.cancel.store(false, Ordering::SeqCst);
                        *lock(&self.cancelled_at) = None;
                        break Some(j);
                    }
                    slot = self
                        .ready
                        .wait(slot)
                        .unwrap_or_else(std::sync::PoisonError::into_inner);
                }
            };
            let Some(job) = job else {
                break;
            };
            let c = &self.counters;
            let now = c.rendering.fetch_add(1, Ordering::SeqCst) + 1;
            c.max_rendering.fetch_max(now, Ordering::SeqCst);
            let start = Instant::now();
            let result = self.render(
                fields,
                &render_args,
                job.quality.frame(job.frame, job.scale),
                job.quality,
            );
            // The farm's report (slaves, their speeds, the last frames' splits), for the
            // status; its history bounded.
            fields.forget_frames(8);
            if let Some(r) = fields.stats() {
                *lock(&self.farm_report) = Some(r);
            }
            c.rendering.fetch_sub(1, Ordering::SeqCst);
            let answer = match result {
                Ok((rendered, shown)) => {
                    c.rendered.fetch_add(1, Ordering::Relaxed);
                    *lock(&self.last) = Some((
                        rendered.width,
                        rendered.height,
                        start.elapsed().as_secs_f64(),
                        job.quality,
                    ));
                    if let Some(s) = shown {
                        *lock(&self.shown) = Some(s);
                    }
                    Ok(Rendered {
                        seconds: start.elapsed().as_secs_f64(),
                        ..rendered
                    })
                }
                Err(e) if is_cancelled(&e) => {
                    c.cancelled.fetch_add(1, Ordering::Relaxed);
                    if let Some(t) = *lock(&self.cancelled_at) {
                        let us = t.elapsed().as_micros() as u64;
                        c.cancel_us_last.store(us, Ordering::Relaxed);
                        c.cancel_us_max.fetch_max(us, Ordering::Relaxed);
                    }
                    Err(Refused::Superseded)
                }
                Err(e) => {
                    c.failed.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(seq = job.seq, "frame failed: {e:#}");
                    Err(Refused::Failed(format!("{e:#}")))
                }
            };
            // The page may have gone; nothing to do then.
            let _ = job.reply.send(answer);
        }
        // The farm's slaves are told to stop (then its children are reaped).
        if let Some(farm::Farm(master)) = farm_fields.take() {
            master.shutdown();
        }
    }

    /// The farm behind the viewer, if it has one: a master for slaves that connect to
    /// `--listen-farm`, or one with `--slaves` local processes (whose children and token
    /// come along, to live as long as the worker).
    #[allow(clippy::type_complexity)]
    fn farm(
        &self,
        render: &RenderArgs,
    ) -> Result<Option<(farm::Farm, Option<(farm::Children, tempfile::TempDir)>)>> {
        let (mut master, parts) = if let Some(addr) = self.args.listen_farm {
            let master =
                brewster_farm::Master::start(farm::master_config(addr, &self.args.farm, render)?)?;
            eprintln!(
                "brewster: view's master listening on {}",
                master.local_addr()
            );
            (master, None)
        } else if self.args.slaves > 0 {
            let cli = Cli::try_parse_from(["brewster", "cluster"])?;
            let Command::Cluster(mut cluster) = cli.command else {
                bail!("internal error: not a cluster command");
            };
            cluster.slaves = self.args.slaves;
            cluster.slave_threads = self.args.slave_threads;
            cluster.farm = self.args.farm.clone();
            let farm::LocalFarm {
                master,
                children,
                token_dir,
            } = farm::LocalFarm::start(&cluster, render)?;
            (master, Some((children, token_dir)))
        } else {
            return Ok(None);
        };
        // Frame after frame of the same data: shipped whole once, each region rendered
        // in core.
        master.set_whole_data_regions(true);
        Ok(Some((farm::Farm(master), parts)))
    }

    /// One frame through `fields` and the picture `brewster render` would write of it.
    fn render(
        &self,
        fields: &mut dyn Fields,
        args: &RenderArgs,
        frame: FrameDesc,
        quality: Quality,
    ) -> Result<(Rendered, Option<Shown>)> {
        let scene = &frame.scene;
        let plan = Plan::new(frame.stereo.as_ref())?;
        let names = plan.names(&frame.name);
        let views = plan.views(scene).map_err(anyhow::Error::msg)?;
        let start = Instant::now();
        let frames = fields.render(scene, &|s| plan.views(s), &names)?;
        let render_seconds = start.elapsed().as_secs_f64();
        let shown = (quality != Quality::Preview).then(|| Shown {
            view: views[0],
            depth: frames[0].depth.clone(),
        });
        let images = Arc::new(Mutex::new(Vec::new()));
        let output = PathBuf::from(format!("{}.png", frame.name));
        let written = Written {
            name: frame.name.clone(),
            output: output.clone(),
            encoding: scene.settings.encoding,
            plan,
            frames,
        };
        write_frame(args, &written, Depth::Eight, &Sink::Memory(images.clone()))?;
        let image = lock(&images)
            .drain(..)
            .next()
            .context("the frame made no picture")?;
        let embed::Pixels::U8(rgb) = image.pixels else {
            bail!("internal error: a 16-bit picture");
        };
        let png = brewster_output::png_rgb8(&output, image.width, image.height, rgb)?;
        Ok((
            Rendered {
                png,
                width: image.width,
                height: image.height,
                seconds: 0.0,
                render_seconds,
            },
            shown,
        ))
    }

    /// Queue `frame` as the newest request (cancelling the frame in flight and
    /// replacing any waiting one) and wait for its picture.
    pub(crate) async fn request(
        &self,
        order: Option<(String, u64)>,
        frame: FrameDesc,
        quality: Quality,
        scale: u32,
    ) -> Result<Rendered, Refused> {
        let (tx, rx) = tokio::sync::oneshot::channel();
        {
            let mut slot = lock(&self.slot);
            self.counters.requests.fetch_add(1, Ordering::Relaxed);
            slot.arrived += 1;
            let seq = match order {
                Some((client, seq)) => {
                    let newest = slot.latest.get(&client).copied().unwrap_or(0);
                    if seq < newest {
                        self.counters.superseded.fetch_add(1, Ordering::Relaxed);
                        return Err(Refused::Superseded);
                    }
                    // A bounded memory of clients: the oldest forgotten first.
                    if slot.latest.len() >= 256 && !slot.latest.contains_key(&client) {
                        slot.latest.clear();
                    }
                    slot.latest.insert(client, seq);
                    seq
                }
                None => slot.arrived,
            };
            if let Some(old) = slot.pending.replace(Job {
                seq,
                frame,
                quality,
                scale,
                reply: tx,
            }) {
                self.counters.superseded.fetch_add(1, Ordering::Relaxed);
                let _ = old.reply.send(Err(Refused::Superseded));
            }
            // From the first request that cancels the frame in flight.
            lock(&self.cancelled_at).get_or_insert_with(Instant::now);
            self.cancel.store(true, Ordering::SeqCst);
            self.ready.notify_one();
        }
        rx.await
            .unwrap_or(Err(Refused::Failed("the render worker stopped".into())))
    }
}

/// True when `e` is a frame abandoned for a newer one.
fn is_cancelled(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        matches!(
            c.downcast_ref::<brewster_render::RenderError>(),
            Some(brewster_render::RenderError::Cancelled)
        )
    })
}

/// `brewster render`'s options with nothing given: what a saved view is rendered with.
fn default_render_args() -> Result<RenderArgs> {
    let cli = Cli::try_parse_from(["brewster", "render"])?;
    match cli.command {
        Command::Render(a) => Ok(a),
        _ => bail!("internal error: not a render command"),
    }
}
