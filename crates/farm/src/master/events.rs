//! What slaves say and what happens to them: joins, results, failures, lost
//! connections, heartbeats; orphaned work goes back to the queue.

use super::*;

impl Master {
    /// Events between frames: joins, losses, heartbeats, reports of cancelled jobs.
    pub(super) fn handle_outside(&mut self, ev: Event) {
        match ev {
            Event::Joined { id, info, tx, peer } => self.join(id, info, tx, peer),
            Event::Lost { id, reason } => self.lose(id, &reason),
            Event::Msg { id, msg } => {
                let Some(s) = self.slaves.get_mut(&id) else {
                    return;
                };
                s.last_seen = Instant::now();
                match msg {
                    Message::Heartbeat => {}
                    // The report of a copy cancelled when its region finished elsewhere.
                    Message::Done { job, .. } | Message::Failed { job, .. } if s.has(job) => {
                        let _ = s.finished(job);
                    }
                    Message::Rows { job, .. } if s.has(job) => {}
                    Message::Rows { job, .. }
                    | Message::Done { job, .. }
                    | Message::Failed { job, .. } => {
                        self.violation(id, &format!("results for job {job}, which it is not doing"))
                    }
                    m => self.violation(id, &format!("unexpected {} between frames", m.kind())),
                }
            }
        }
    }

    fn join(
        &mut self,
        id: u32,
        info: SlaveInfo,
        tx: tmpsc::Sender<bytes::Bytes>,
        peer: SocketAddr,
    ) {
        tracing::info!(slave = id, %peer, host = %info.host, threads = info.threads, memory_mib = info.memory_bytes >> 20, "slave joined");
        self.slaves.insert(
            id,
            SlaveState {
                report: SlaveReport {
                    id,
                    host: info.host.clone(),
                    connected: true,
                    ..SlaveReport::default()
                },
                info,
                tx,
                last_seen: Instant::now(),
                speed: None,
                held: HashMap::new(),
                held_bytes: 0,
                slice_bytes: HashMap::new(),
                ever: HashSet::new(),
                volumes: HashSet::new(),
                shapes: HashSet::new(),
                busy: None,
                queued: None,
                own_maps: None,
                maps: None,
                map_tiles: HashSet::new(),
            },
        );
    }

    pub(super) fn lose(&mut self, id: u32, reason: &str) {
        if let Some(s) = self.slaves.remove(&id) {
            tracing::warn!(slave = id, reason, "slave lost");
            let mut r = s.report;
            r.connected = false;
            r.distinct_slices = s.ever.len() as u64;
            self.gone.push(r);
        }
    }

    /// A slave broke the protocol: log why and drop it (its work is re-issued).
    pub(super) fn violation(&mut self, id: u32, why: &str) {
        tracing::warn!(slave = id, why, "protocol violation; dropping the slave");
        self.lose(id, why);
    }

    pub(super) fn handle(
        &mut self,
        ev: Event,
        work: &mut [FieldWork],
        tasks: &mut [Task],
        attempts: &mut HashMap<u64, Attempt>,
    ) -> Result<(), FarmError> {
        let (id, msg) = match ev {
            Event::Msg { id, msg } => (id, msg),
            Event::Lost { id, reason } => {
                self.lose(id, &reason);
                self.orphan(id, tasks, attempts);
                return Ok(());
            }
            other => {
                self.handle_outside(other);
                return Ok(());
            }
        };
        let Some(s) = self.slaves.get_mut(&id) else {
            return Ok(());
        };
        s.last_seen = Instant::now();
        match msg {
            Message::Heartbeat => {}
            Message::Rows {
                job,
                y0,
                rows,
                data,
            } => {
                let Some(a) = attempts.get_mut(&job).filter(|a| a.slave == id) else {
                    if s.has(job) {
                        return Ok(()); // a cancelled copy still reporting
                    }
                    self.violation(id, &format!("rows for job {job}, which it was never given"));
                    self.orphan(id, tasks, attempts);
                    return Ok(());
                };
                if a.cancelled {
                    return Ok(());
                }
                let r = tasks[a.task].region;
                let wpx = r.width() as usize;
                let (y0, rows) = (y0 as usize, rows as usize);
                let fits = rows > 0
                    && y0 + rows <= r.height() as usize
                    && a.rows[y0..y0 + rows].iter().all(|x| !x);
                let n = rows * wpx;
                let unpacked = if fits {
                    brewster_protocol::rows::unpack_rows(&data, n).ok()
                } else {
                    None
                };
                let Some(brewster_protocol::rows::Rows {
                    color,
                    alpha,
                    depth,
                    cost,
                }) = unpacked
                else {
                    self.fail(job, "malformed rows", tasks, attempts);
                    return Ok(());
                };
                if a.color.is_empty() {
                    let all = r.pixels() as usize;
                    a.color = vec![Vec3::ZERO; all];
                    a.alpha = vec![0.0; all];
                    a.depth = vec![0.0; all];
                    a.cost = vec![0; all];
                }
                let at = y0 * wpx;
                for (i, c) in color.iter().enumerate() {
                    a.color[at + i] = Vec3::from_array(*c);
                }
                a.alpha[at..at + n].copy_from_slice(&alpha);
                a.depth[at..at + n].copy_from_slice(&depth);
                a.cost[at..at + n].copy_from_slice(&cost);
                a.rows[y0..y0 + rows].iter_mut().for_each(|x| *x = true);
            }
            Message::ShadowPart { job, data } => {
                let Some(a) = attempts.get_mut(&job).filter(|a| a.slave == id) else {
                    if s.has(job) {
                        return Ok(());
                    }
                    self.violation(
                        id,
                        &format!("shadow texels for job {job}, which it was never given"),
                    );
                    self.orphan(id, tasks, attempts);
                    return Ok(());
                };
                if a.cancelled {
                    return Ok(());
                }
                let task = &tasks[a.task];
                let layout = work[task.field].shadow.as_ref();
                let parsed = match (layout, &a.part) {
                    (Some(l), None) => brewster_protocol::shadows::unpack(
                        &data,
                        task.region.pixels() as usize,
                        l.bins.n,
                    )
                    .ok()
                    .map(|(offsets, knots)| ShadowPart {
                        light: l.light,
                        region: task.region,
                        offsets,
                        knots,
                    }),
                    _ => None,
                };
                match parsed {
                    Some(p) => a.part = Some(p),
                    None => self.fail(job, "malformed shadow texels", tasks, attempts),
                }
            }
            Message::Done { job, stats } => {
                let was_busy = s.has(job);
                started(s.finished(job), attempts);
                let Some(a) = attempts.get(&job).filter(|a| a.slave == id) else {
                    if was_busy {
                        return Ok(()); // a copy cancelled in an earlier field
                    }
                    self.violation(
                        id,
                        &format!("result for job {job}, which it was never given"),
                    );
                    self.orphan(id, tasks, attempts);
                    return Ok(());
                };
                if a.cancelled {
                    attempts.remove(&job);
                    return Ok(());
                }
                if let Err(why) = validate(a) {
                    self.fail(job, &why, tasks, attempts);
                    return Ok(());
                }
                let Some(a) = attempts.remove(&job) else {
                    return Ok(());
                };
                self.complete(a, stats, work, tasks, attempts);
            }
            Message::Failed { job, message } => {
                let was_busy = s.has(job);
                started(s.finished(job), attempts);
                match attempts.get(&job) {
                    Some(a) if a.slave == id && a.cancelled => {
                        attempts.remove(&job);
                    }
                    Some(a) if a.slave == id => self.fail(job, &message, tasks, attempts),
                    _ if was_busy => {}
                    _ => {
                        self.violation(
                            id,
                            &format!("a failure of job {job}, which it was never given"),
                        );
                        self.orphan(id, tasks, attempts);
                    }
                }
            }
            m => {
                self.violation(id, &format!("unexpected {} from a slave", m.kind()));
                self.orphan(id, tasks, attempts);
            }
        }
        Ok(())
    }

    /// A valid result: paste it, learn from it, cancel other copies.
    fn complete(
        &mut self,
        a: Attempt,
        stats: TileStats,
        work: &mut [FieldWork],
        tasks: &mut [Task],
        attempts: &mut HashMap<u64, Attempt>,
    ) {
        let task = &mut tasks[a.task];
        if task.done {
            return;
        }
        task.done = true;
        self.pace.0 += task.units;
        self.pace.1 += a.started.elapsed().as_secs_f64();
        let fw = &mut work[task.field];
        if fw.shadow.is_some() {
            if let Some(p) = a.part {
                fw.parts.push(p);
            }
            if let Some(s) = self.slaves.get_mut(&a.slave) {
                s.report.busy_s += stats.wall_s;
            }
            self.cancel_copies(a.task, attempts);
            return;
        }
        let r = task.region;
        if let (Some(p), 0) = (&self.preview, task.field) {
            let rgb = brewster_output::rgb8(&a.color, fw.wire.settings.encoding);
            p.paste(
                brewster_preview::Rect {
                    x0: r.x0,
                    y0: r.y0,
                    x1: r.x1,
                    y1: r.y1,
                },
                &rgb,
            );
        }
        let f = &mut fw.frame;
        ensure_pixels(f);
        let w = r.width() as usize;
        for y in 0..r.height() as usize {
            let src = y * w;
            let dst = (r.y0 as usize + y) * f.width as usize + r.x0 as usize;
            f.color[dst..dst + w].copy_from_slice(&a.color[src..src + w]);
            f.alpha[dst..dst + w].copy_from_slice(&a.alpha[src..src + w]);
            f.depth[dst..dst + w].copy_from_slice(&a.depth[src..src + w]);
            f.cost[dst..dst + w].copy_from_slice(&a.cost[src..src + w]);
        }
        f.stats.rays += stats.rays;
        f.stats.volume_samples += stats.volume_samples;
        f.stats.samples_skipped += stats.samples_skipped;
        f.stats.geometry_tests += stats.geometry_tests;
        f.stats.blocks_loaded += stats.blocks_loaded;
        f.stats.slices_read += stats.slices_read;
        let units: f64 = a.cost.iter().map(|&c| c as f64 + BASE_COST as f64).sum();
        self.tiles.push((task.field, a.slave, units, stats.wall_s));
        if let Some(s) = self.slaves.get_mut(&a.slave) {
            s.report.tiles += 1;
            s.report.busy_s += stats.wall_s;
            if stats.wall_s > 1e-4 {
                let v = units / stats.wall_s;
                s.speed = Some(match s.speed {
                    Some(old) => 0.5 * old + 0.5 * v,
                    None => v,
                });
            }
        }
        self.cancel_copies(a.task, attempts);
    }

    /// An attempt failed: count it against the slave, re-issue the task.
    fn fail(
        &mut self,
        job: u64,
        why: &str,
        tasks: &mut [Task],
        attempts: &mut HashMap<u64, Attempt>,
    ) {
        let Some(a) = attempts.remove(&job) else {
            return;
        };
        let t = &mut tasks[a.task];
        let n = t.failures.entry(a.slave).or_default();
        *n += 1;
        t.last_error = why.to_owned();
        self.report.reissued += 1;
        tracing::warn!(slave = a.slave, job, region = ?t.region, why, failures = *n, "job failed; re-issuing");
        if *n >= 3 {
            t.excluded.insert(a.slave);
            tracing::warn!(slave = a.slave, region = ?t.region, "slave excluded from the job after three failures");
        }
        if let Some(s) = self.slaves.get_mut(&a.slave) {
            s.report.failures += 1;
            started(s.finished(job), attempts);
        }
        t.planned = None;
    }

    /// A slave is gone: its attempts are re-issued (a loss is not a failure).
    pub(super) fn orphan(
        &mut self,
        slave: u32,
        tasks: &mut [Task],
        attempts: &mut HashMap<u64, Attempt>,
    ) {
        let ids: Vec<u64> = attempts
            .iter()
            .filter(|(_, a)| a.slave == slave)
            .map(|(&i, _)| i)
            .collect();
        for id in ids {
            if let Some(a) = attempts.remove(&id) {
                if !a.cancelled && !tasks[a.task].done {
                    self.report.reissued += 1;
                }
            }
        }
        for t in tasks.iter_mut() {
            if t.planned == Some(slave) {
                t.planned = None;
            }
        }
    }

    pub(super) fn check_heartbeats(
        &mut self,
        tasks: &mut [Task],
        attempts: &mut HashMap<u64, Attempt>,
    ) {
        let limit = self.cfg.heartbeat_timeout;
        let silent: Vec<u32> = self
            .slaves
            .iter()
            .filter(|(_, s)| s.last_seen.elapsed() > limit)
            .map(|(&i, _)| i)
            .collect();
        for id in silent {
            self.lose(id, &format!("no heartbeat for {limit:?}"));
            self.orphan(id, tasks, attempts);
        }
    }

    /// A task every connected slave is excluded from (three failures each) cannot be
    /// finished: the run stops, naming the frame, the region and the failures.
    pub(super) fn give_up_on_failed(
        &self,
        work: &[FieldWork],
        tasks: &[Task],
    ) -> Result<(), FarmError> {
        let failed = tasks.iter().find(|t| {
            !t.done && !self.slaves.is_empty() && self.slaves.keys().all(|k| t.excluded.contains(k))
        });
        let Some(t) = failed else {
            return Ok(());
        };
        let mut failures: Vec<String> = t
            .failures
            .iter()
            .map(|(slave, n)| format!("slave {slave}: {n}"))
            .collect();
        failures.sort();
        let r = t.region;
        let fw = &work[t.field];
        let what = match &fw.shadow {
            Some(l) => format!("the shadow map of light {}", l.light),
            None => "region".to_owned(),
        };
        let job = format!(
            "frame {} ({what} x {}..{}, y {}..{})",
            fw.name, r.x0, r.x1, r.y0, r.y1
        );
        tracing::error!(%job, last = %t.last_error, "every slave failed the job; stopping");
        Err(FarmError::JobFailed {
            job,
            failures: failures.join(", "),
            last: t.last_error.clone(),
        })
    }
}

/// A job that was queued behind another starts now: what it takes is measured from here
/// (a straggler is one late against its own start, not its dispatch).
fn started(job: Option<u64>, attempts: &mut HashMap<u64, Attempt>) {
    if let Some(a) = job.and_then(|j| attempts.get_mut(&j)) {
        a.started = Instant::now();
    }
}
