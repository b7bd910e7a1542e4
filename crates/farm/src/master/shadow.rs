//! The distributed Shadow_Calculation: deep shadow map tiles rendered by the slaves and
//! assembled here before the frame's regions go out.

use super::*;

impl Master {
    /// The distributed Shadow_Calculation: when the scene's lights or data changed since
    /// the maps were built (or there are none), split each shadow-casting light's map
    /// among the slaves like a frame — each renders its texels from the blocks its part
    /// of the light's view needs — and assemble the maps here. Frames then ship each
    /// slave the tiles its regions look up.
    /// The distributed Shadow_Calculation for `frame` (its name, for errors): every
    /// shadow-casting light's map cut among the slaves, or those of the last frame reused.
    pub(super) fn shadow_pass(
        &mut self,
        scene: &Scene,
        frame: &str,
    ) -> Result<StageState, FarmError> {
        let casting = scene.lights.iter().filter(|l| l.casts_shadows()).count();
        if casting == 0 {
            self.shadow = None;
            return Ok(StageState::Skipped);
        }
        if scene.settings.shadows.method == brewster_scene::ShadowMethod::Rays {
            return Err(FarmError::Config(
                "exact shadow rays need the whole volume on every slave; a farm renders shadows from maps (set shadows method \"map\")".into(),
            ));
        }
        let layouts = shadow_layouts(scene);
        if layouts.len() != casting {
            return Err(FarmError::Config(
                "a shadow-casting point light sits inside the data: no single shadow map sees it all, and a farm cannot trace exact shadow rays; move the light out of the data's bounds".into(),
            ));
        }
        let inputs = ShadowInputs::of(scene);
        if let Some(st) = &self.shadow {
            let same_layouts = st.maps.len() == layouts.len()
                && st.maps.iter().zip(&layouts).all(|((l, _), m)| l == m);
            if same_layouts && st.inputs.same(&inputs) {
                return Ok(StageState::Reused);
            }
        }
        let _s = tracing::info_span!("shadow_calculation").entered();
        let start = Instant::now();
        let wire = self.registry.wire(scene)?;
        let mut work: Vec<FieldWork> = layouts
            .iter()
            .map(|l| {
                // Named after the frame it lights (the job's name, in errors and logs).
                FieldWork {
                    wire: wire.clone(),
                    view: l.view,
                    frame: empty_frame(frame, 0, 0),
                    name: frame.to_owned(),
                    key: 0,
                    shadow: Some(l.clone()),
                    parts: Vec::new(),
                    shadow_inputs: None,
                    shadow_told: false,
                    group: None,
                    axis: Axis::Rows,
                }
            })
            .collect();
        let (ids, speeds) = self.planned_speeds(false);
        let mut tasks = Vec::new();
        let mut reports = Vec::new();
        for (k, l) in layouts.iter().enumerate() {
            let res = l.view.width;
            let map = CostMap::uniform(res, res);
            let live = live_regions(&ids, &partition(&map, &speeds, cut_axis(scene, &l.view)));
            let rs: Vec<Region> = live.iter().map(|x| x.1).collect();
            let needs = shadow_region_needs(scene, l, &rs, &self.cfg.options.into())?;
            for ((slave, region), needs) in live.iter().zip(needs) {
                let sp = speeds[ids.iter().position(|i| i == slave).unwrap_or(0)];
                tasks.push(Task::planned(
                    k,
                    *region,
                    needs,
                    *slave,
                    map.sum(region),
                    sp,
                    Vec::new(),
                ));
            }
            reports.push((l.light, res, live));
        }
        self.schedule(&mut work, &mut tasks, &mut |_, _| {}, false)?;
        let mut maps = Vec::new();
        for ((l, fw), (light, res, regions)) in layouts.iter().zip(work).zip(reports) {
            let map = ShadowMap::assemble(l, &fw.parts)
                .map_err(|e| FarmError::Internal(format!("shadow map of light {light}: {e}")))?;
            self.report.shadow_maps.push(ShadowReport {
                name: format!("shadow_map_{light}"),
                resolution: res,
                regions,
                wall_s: start.elapsed().as_secs_f64(),
                bytes: map.bytes() as u64,
            });
            maps.push((l.clone(), Arc::new(map)));
        }
        tracing::info!(
            maps = maps.len(),
            seconds = start.elapsed().as_secs_f64(),
            "shadow maps built by the farm"
        );
        self.shadow = Some(ShadowState {
            id: self.next_maps,
            inputs,
            maps,
        });
        self.next_maps += 1;
        Ok(StageState::Ran)
    }
}
