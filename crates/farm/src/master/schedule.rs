//! Choosing work: speeds planned from what slaves measured, the partition of a field
//! into regions, dispatching tasks (and shipping the data they need) to idle slaves,
//! cancelling copies no longer needed.

use super::*;

impl Master {
    /// The connected slaves and the speed each is planned with: its measured (damped)
    /// speed, else the mean of those measured, else 1; all equal for a calibration.
    pub(super) fn planned_speeds(&self, calibration: bool) -> (Vec<u32>, Vec<f64>) {
        let ids: Vec<u32> = self.slaves.keys().copied().collect();
        let known: Vec<f64> = ids.iter().filter_map(|i| self.slaves[i].speed).collect();
        let mean = if known.is_empty() {
            1.0
        } else {
            known.iter().sum::<f64>() / known.len() as f64
        };
        let speeds = ids
            .iter()
            .map(|i| match calibration {
                true => 1.0,
                false => self.slaves[i].speed.unwrap_or(mean),
            })
            .collect();
        (ids, speeds)
    }

    /// Cancel the other copies of a task whose result was taken.
    pub(super) fn cancel_copies(&self, task: usize, attempts: &mut HashMap<u64, Attempt>) {
        let others: Vec<(u64, u32)> = attempts
            .iter_mut()
            .filter(|(_, x)| x.task == task && !x.cancelled)
            .map(|(&id, x)| {
                x.cancelled = true;
                (id, x.slave)
            })
            .collect();
        for (id, slave) in others {
            self.cancel(slave, id);
        }
    }

    /// Dispatch, collect and re-issue until every task is done; `finished(k, frame)`
    /// hears of each field the moment its last task is done.
    pub(super) fn schedule(
        &mut self,
        work: &mut [FieldWork],
        tasks: &mut [Task],
        finished: &mut dyn FnMut(usize, &Frame),
        release: bool,
    ) -> Result<(), FarmError> {
        let mut attempts: HashMap<u64, Attempt> = HashMap::new();
        self.pace = (0.0, 0.0);
        let mut waiting_since: Option<Instant> = None;
        let deadline_check = Duration::from_millis(50);
        let mut told = vec![false; work.len()];
        loop {
            for (k, fw) in work.iter().enumerate() {
                let mut of_k = tasks.iter().filter(|t| t.field == k).peekable();
                if !told[k] && of_k.peek().is_some() && of_k.all(|t| t.done) {
                    told[k] = true;
                    finished(k, &fw.frame);
                }
            }
            if release {
                // Frames handed over: their pixels go, their costs stay as the next
                // prediction (the latest finished wins), and the group frames not yet
                // started are cut again by them.
                let mut measured = false;
                for (k, fw) in work.iter_mut().enumerate() {
                    if told[k] && !fw.frame.color.is_empty() {
                        let (w, h) = (fw.frame.width, fw.frame.height);
                        let mut m = CostMap::uniform(w, h);
                        m.paste(&Region::full(w, h), &fw.frame.cost);
                        self.costs.insert(fw.key, m);
                        release_pixels(&mut fw.frame);
                        measured = true;
                    }
                }
                if measured {
                    self.recut_unstarted(work, tasks, &attempts);
                }
            }
            if tasks.iter().all(|t| t.done) {
                self.publish(tasks, &attempts, false);
                // Copies still running were cancelled when their task completed; each
                // slave stays busy until it reports them, and then gets new work.
                return Ok(());
            }
            self.dispatch_idle(work, tasks, &mut attempts)?;
            if self.slaves.is_empty() {
                let since = *waiting_since.get_or_insert_with(Instant::now);
                if since.elapsed() > self.cfg.slave_wait {
                    return Err(FarmError::NoSlaves(self.cfg.slave_wait));
                }
            } else {
                waiting_since = None;
            }
            self.publish(tasks, &attempts, false);
            match self.events.recv_timeout(deadline_check) {
                Ok(ev) => self.handle(ev, work, tasks, &mut attempts)?,
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(FarmError::Internal("network runtime stopped".into()))
                }
            }
            self.check_heartbeats(tasks, &mut attempts);
            self.give_up_on_failed(work, tasks)?;
        }
    }

    /// Cut every group frame none of whose regions has started again, by the latest
    /// measured cost map of its size and the slaves' latest speeds: the plan was made
    /// from the costs before the batch, and an orbit's frames change as it turns. Only
    /// where the new cut has as many regions as the old (each stays with its slave).
    fn recut_unstarted(
        &self,
        work: &[FieldWork],
        tasks: &mut [Task],
        attempts: &HashMap<u64, Attempt>,
    ) {
        let (ids, speeds) = self.planned_speeds(false);
        let speed_of = |s: u32| speeds[ids.iter().position(|&i| i == s).unwrap_or(0)];
        let mut started = vec![false; work.len()];
        for a in attempts.values() {
            started[tasks[a.task].field] = true;
        }
        for (k, fw) in work.iter().enumerate() {
            let Some(group) = &fw.group else {
                continue;
            };
            let (w, h) = (fw.frame.width, fw.frame.height);
            let Some(map) = self
                .costs
                .get(&fw.key)
                .filter(|m| (m.width, m.height) == (w, h))
            else {
                continue;
            };
            let mine: Vec<usize> = (0..tasks.len()).filter(|&t| tasks[t].field == k).collect();
            if started[k] || mine.iter().any(|&t| tasks[t].done) {
                continue;
            }
            let v: Vec<f64> = group.iter().map(|&s| speed_of(s)).collect();
            let live = live_regions(group, &partition(map, &v, fw.axis));
            if live.len() != mine.len() {
                continue;
            }
            for (&t, (slave, region)) in mine.iter().zip(live) {
                let task = &mut tasks[t];
                task.region = region;
                task.units = map.sum(&region);
                task.predicted = task.units / speed_of(slave).max(1e-9);
                // (A task given up by its slave stays open to any.)
                if task.planned.is_some() {
                    task.planned = Some(slave);
                }
            }
        }
    }

    /// Give every idle slave work: its planned region, else an unstarted one, else a
    /// copy of the straggler expected to finish last.
    fn dispatch_idle(
        &mut self,
        work: &mut [FieldWork],
        tasks: &mut [Task],
        attempts: &mut HashMap<u64, Attempt>,
    ) -> Result<(), FarmError> {
        // Idle slaves, and those rendering a whole frame with none queued behind it
        // (they get their next frame now, to start on it the moment this one is done).
        let idle: Vec<(u32, bool)> = self
            .slaves
            .iter()
            .filter_map(|(&i, s)| match s.busy {
                None => Some((i, false)),
                Some(b)
                    if s.queued.is_none()
                        && attempts.get(&b).is_some_and(|a| tasks[a.task].queueable) =>
                {
                    Some((i, true))
                }
                Some(_) => None,
            })
            .collect();
        for (slave, behind) in idle {
            let running = |t: usize, a: &HashMap<u64, Attempt>| {
                a.values().filter(|x| x.task == t && !x.cancelled).count()
            };
            let open: Vec<usize> = (0..tasks.len())
                .filter(|&t| !tasks[t].done && running(t, attempts) == 0)
                .filter(|&t| !tasks[t].excluded.contains(&slave))
                .collect();
            // Regions: the largest first (the long ones start early). Whole frames: in
            // order (frames are written as they finish), but a frame taken from another
            // slave's run is its last (that slave goes on in order with the rest).
            let first = |f: &dyn Fn(&Task) -> bool, from_end: bool| {
                open.iter()
                    .copied()
                    .filter(|&t| f(&tasks[t]))
                    .max_by(
                        |&a, &b| match (tasks[a].queueable && tasks[b].queueable, from_end) {
                            (true, false) => b.cmp(&a),
                            (true, true) => a.cmp(&b),
                            (false, _) => tasks[a].predicted.total_cmp(&tasks[b].predicted),
                        },
                    )
            };
            let slaves = &self.slaves;
            // Its own region first; then one nobody is planned for (its slave was lost
            // or failed it); then one planned for a slave still busy with other work.
            let own = first(&|t| t.planned == Some(slave), false);
            let orphan = || {
                first(
                    &|t| t.planned.is_none_or(|p| !slaves.contains_key(&p)),
                    false,
                )
            };
            let steal = || {
                first(
                    &|t| {
                        t.planned
                            .is_some_and(|p| slaves.get(&p).is_some_and(|s| s.busy.is_some()))
                    },
                    true,
                )
            };
            // What a region should take on a slave, from what is known now: its own
            // measured speed, else the mean of those measured (the plan's guess for an
            // unmeasured slave can be far off), else the plan's prediction.
            // A shadow map's share is counted in texels, not work units: only the pace of
            // this pass's finished shares tells what it should take.
            let measured: Vec<f64> = slaves.values().filter_map(|s| s.speed).collect();
            let mean = (!measured.is_empty())
                .then(|| measured.iter().sum::<f64>() / measured.len() as f64);
            let (done_units, done_s) = self.pace;
            let pace = (done_s > 0.0).then(|| done_units / done_s);
            let expected = |t: usize, on: u32| {
                let speed = match work[tasks[t].field].shadow {
                    Some(_) => pace,
                    None => slaves.get(&on).and_then(|s| s.speed).or(mean).or(pace),
                };
                match speed {
                    Some(v) if v > 0.0 => tasks[t].units / v,
                    _ => tasks[t].predicted,
                }
            };
            let duplicate = || {
                // Near the end of the field: copy the running region whose expected
                // finish is latest, once it runs well past what it should take; the
                // first result wins.
                // (A frame queued behind another has not started: it is not late.)
                attempts
                    .iter()
                    .filter(|(&id, a)| slaves.get(&a.slave).is_some_and(|s| s.busy == Some(id)))
                    .map(|(_, a)| a)
                    .filter(|a| !a.cancelled && !tasks[a.task].done && a.slave != slave)
                    .filter(|a| !tasks[a.task].excluded.contains(&slave))
                    .filter(|a| running(a.task, attempts) < 2)
                    .map(|a| {
                        let el = a.started.elapsed().as_secs_f64();
                        let due = expected(a.task, a.slave);
                        (a.task, due - el, el, due)
                    })
                    .filter(|&(_, _, el, due)| el > 1.5 * due + 0.05)
                    .max_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|(t, _, _, _)| t)
            };
            let (pick, dup) = match (behind, own.or_else(orphan)) {
                // Behind a frame: its own next frame or an orphan, nothing taken from
                // others (they may yet get to it first).
                (true, next) => (next.filter(|&t| tasks[t].queueable), false),
                (false, Some(t)) => (Some(t), false),
                (false, None) => match steal() {
                    Some(t) => (Some(t), false),
                    None => (duplicate(), true),
                },
            };
            if dup && pick.is_some() {
                self.report.duplicated += 1;
            }
            if let Some(t) = pick {
                self.dispatch(slave, t, work, tasks, attempts)?;
            }
        }
        Ok(())
    }

    /// Ship what task `t` needs to `slave` and send the job.
    pub(super) fn dispatch(
        &mut self,
        slave: u32,
        t: usize,
        work: &mut [FieldWork],
        tasks: &mut [Task],
        attempts: &mut HashMap<u64, Attempt>,
    ) -> Result<(), FarmError> {
        let task = &tasks[t];
        let fw = &work[task.field];
        let id = self.next_job;
        self.next_job += 1;
        self.stamp += 1;
        let stamp = self.stamp;
        let mut out: Vec<(Message, bool)> = Vec::new();
        // Volume: announce, evict to stay in budget, ship missing slices.
        if let Some(v) = &fw.wire.volume {
            let s = self
                .slaves
                .get_mut(&slave)
                .ok_or(FarmError::Internal("slave gone".into()))?;
            if s.volumes.insert(v.id) {
                out.push((
                    Message::Volume {
                        id: v.id,
                        info: v.info,
                    },
                    false,
                ));
            }
            let need: HashSet<u32> = task.needs.slices.iter().map(|&z| z as u32).collect();
            let missing: Vec<u32> = task
                .needs
                .slices
                .iter()
                .map(|&z| z as u32)
                .filter(|z| !s.held.contains_key(&(v.id, *z)))
                .collect();
            for z in &need {
                if let Some(u) = s.held.get_mut(&(v.id, *z)) {
                    *u = stamp;
                }
            }
            let layers: Vec<u8> = if v.labels { vec![0, 1] } else { vec![0] };
            let mut packed = Vec::new();
            let mut add = 0u64;
            for &z in &missing {
                let mut bytes = 0;
                for &l in &layers {
                    let p = self.registry.slice(v.id, l, z)?;
                    bytes += p.held;
                    packed.push((l, z, p));
                }
                add += bytes;
                s.slice_bytes.insert((v.id, z), bytes);
            }
            // Evict least recently used slices not needed now.
            let budget = s.info.memory_bytes.max(1);
            if s.held_bytes + add > budget {
                let mut old: Vec<((u64, u32), u64)> = s
                    .held
                    .iter()
                    .filter(|((vid, z), _)| !(*vid == v.id && need.contains(z)))
                    .map(|(k, &u)| (*k, u))
                    .collect();
                old.sort_by_key(|&(k, u)| (u, k));
                let mut drop: HashMap<u64, Vec<u32>> = HashMap::new();
                for (k, _) in old {
                    if s.held_bytes + add <= budget {
                        break;
                    }
                    s.held.remove(&k);
                    s.held_bytes -= s.slice_bytes.get(&k).copied().unwrap_or(0);
                    drop.entry(k.0).or_default().push(k.1);
                }
                for (volume, slices) in drop {
                    out.push((Message::Drop { volume, slices }, false));
                }
                if s.held_bytes + add > budget {
                    tracing::warn!(
                        slave,
                        need_mib = (s.held_bytes + add) >> 20,
                        budget_mib = budget >> 20,
                        "a region needs more voxels than the slave's memory budget"
                    );
                }
            }
            for &z in &missing {
                s.held.insert((v.id, z), stamp);
                s.ever.insert((v.id, z));
            }
            s.held_bytes += add;
            s.report.slice_sends += missing.len() as u64;
            // Chunks of about CHUNK_BYTES per layer.
            for &l in &layers {
                let items = packed
                    .iter()
                    .filter(|(pl, _, _)| *pl == l)
                    .map(|(_, z, p)| ((*z, p.wire.clone()), p.wire.data.len()));
                for m in chunked(items, |slices| Message::Slices {
                    volume: v.id,
                    layer: l,
                    slices,
                }) {
                    out.push((m, true));
                }
            }
        }
        // Shapes the region sees and the slave lacks.
        {
            let s = self
                .slaves
                .get_mut(&slave)
                .ok_or(FarmError::Internal("slave gone".into()))?;
            for &i in &task.needs.objects {
                let sid = fw.wire.objects[i].shape;
                if s.shapes.insert(sid) {
                    if let Some(shape) = self.registry.shapes.get(&sid) {
                        out.push((
                            Message::Shape {
                                id: sid,
                                shape: (**shape).clone(),
                            },
                            false,
                        ));
                    }
                }
            }
        }
        // Shadow maps: announce them once per change, then the tiles the region looks
        // up and the slave lacks.
        let maps = match (&self.shadow, &fw.shadow) {
            (Some(st), None) => {
                let s = self
                    .slaves
                    .get_mut(&slave)
                    .ok_or(FarmError::Internal("slave gone".into()))?;
                if s.maps != Some(st.id) {
                    s.maps = Some(st.id);
                    s.map_tiles.clear();
                    out.push((
                        Message::ShadowMaps {
                            id: st.id,
                            layouts: st.maps.iter().map(|(l, _)| l.clone()).collect(),
                        },
                        false,
                    ));
                }
                for (light, tiles) in &task.tiles {
                    let Some((_, map)) = st.maps.iter().find(|(l, _)| l.light as u32 == *light)
                    else {
                        continue;
                    };
                    let mut items = Vec::new();
                    for &t in tiles {
                        if !s.map_tiles.insert((*light, t)) {
                            continue;
                        }
                        let Some(tile) = map.tiles.get(t as usize).and_then(|x| x.as_ref()) else {
                            continue;
                        };
                        let data = brewster_protocol::shadows::pack(&tile.offsets, &tile.knots);
                        s.report.shadow_tiles += 1;
                        s.report.shadow_bytes += data.len() as u64;
                        let n = data.len();
                        items.push(((t, data), n));
                    }
                    for m in chunked(items, |tiles| Message::ShadowTiles {
                        id: st.id,
                        light: *light,
                        tiles,
                    }) {
                        out.push((m, false));
                    }
                }
                Some(st.id)
            }
            _ => None,
        };
        out.push((
            Message::Job(Box::new(Job {
                id,
                name: fw.name.clone(),
                scene: fw.wire.clone(),
                view: fw.view,
                region: task.region,
                options: self.cfg.options,
                shadow: fw.shadow.clone(),
                maps,
                whole: task.whole || task.in_core,
            })),
            false,
        ));
        for (m, voxels) in out {
            let b = encode(&m)?;
            let n = b.len() as u64 + 4;
            if !self.send_to(slave, b) {
                // Gone, or it stopped reading: its work goes back to the queue.
                self.lose(
                    slave,
                    "its send queue stayed full for the heartbeat timeout",
                );
                self.orphan(slave, tasks, attempts);
                return Ok(());
            }
            let s = self
                .slaves
                .get_mut(&slave)
                .ok_or(FarmError::Internal("slave gone".into()))?;
            s.report.bytes_received += n;
            if voxels {
                s.report.volume_bytes += n;
            }
        }
        let s = self
            .slaves
            .get_mut(&slave)
            .ok_or(FarmError::Internal("slave gone".into()))?;
        if s.busy.is_none() {
            s.busy = Some(id);
        } else {
            s.queued = Some(id);
        }
        let shadow = fw.shadow.is_some();
        // In core, a slave builds its shadow maps itself, or keeps those of its last job;
        // the field records what its first dispatch found (a late copy or another member
        // of its group does not change the record).
        if task.whole || task.in_core {
            let state = match &work[task.field].shadow_inputs {
                None => StageState::Skipped,
                Some(i) if s.own_maps.as_ref().is_some_and(|o| o.same(i)) => StageState::Reused,
                Some(i) => {
                    s.own_maps = Some(i.clone());
                    StageState::Ran
                }
            };
            if !work[task.field].shadow_told {
                work[task.field].shadow_told = true;
                work[task.field]
                    .frame
                    .stats
                    .stage("shadow_calculation", state);
            }
        } else if maps.is_some() {
            s.own_maps = None;
        }
        attempts.insert(
            id,
            Attempt {
                task: t,
                slave,
                started: Instant::now(),
                cancelled: false,
                rows: vec![
                    false;
                    if shadow {
                        0
                    } else {
                        task.region.height() as usize
                    }
                ],
                // Pixels are allocated when the first rows arrive: a job queued behind
                // another holds no result memory while it waits.
                color: Vec::new(),
                alpha: Vec::new(),
                depth: Vec::new(),
                cost: Vec::new(),
                part: None,
                shadow,
            },
        );
        tracing::debug!(slave, job = id, region = ?task.region, field = task.field, "dispatched");
        Ok(())
    }

    /// Tell `slave` to drop `job`. Never waits: with its queue full the copy just runs
    /// to its end and its result is ignored.
    pub(super) fn cancel(&self, slave: u32, job: u64) {
        if let (Some(s), Ok(b)) = (self.slaves.get(&slave), encode(&Message::Cancel { job })) {
            let _ = s.tx.try_send(b);
        }
    }

    /// Queue `b` for `slave`, waiting while its queue is full (back-pressure) for at
    /// most the heartbeat timeout. False when the slave is gone or took nothing in that
    /// time.
    pub(super) fn send_to(&self, slave: u32, b: bytes::Bytes) -> bool {
        let Some(s) = self.slaves.get(&slave) else {
            return false;
        };
        match s.tx.try_send(b) {
            Ok(()) => true,
            Err(tmpsc::error::TrySendError::Closed(_)) => false,
            Err(tmpsc::error::TrySendError::Full(b)) => {
                let limit = self.cfg.heartbeat_timeout;
                self.rt.block_on(s.tx.send_timeout(b, limit)).is_ok()
            }
        }
    }
}
