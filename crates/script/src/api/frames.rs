//! Settings and frames: `set`, `stereo`, `render`.

use super::*;

/// Registers this domain's functions on `e`; they read and write the script's state `st`.
#[allow(clippy::too_many_lines)]
pub(super) fn register_frames(e: &mut Engine, st: &Shared) {
    // set(name, value)
    let s = st.clone();
    e.register_fn("set", move |name: &str, v: Dynamic| -> Result<(), Fail> {
        let mut st = s.borrow_mut();
        let set = &mut st.scene.settings;
        match name {
            "world" => {
                let w = string(&v, "set world")?
                    .parse::<WorldFrame>()
                    .map_err(|e| fail(format!("set world: {e}")))?;
                if st.placed && w != st.world {
                    return Err(fail(
                        "set world: the world frame must be chosen before the first load_volume or load_mesh",
                    ));
                }
                st.world = w;
            }
            "step" => {
                let x = finite(&v, "set step")?;
                if x <= 0.0 {
                    return Err(fail(format!("set step {x}: must be a positive number of voxels")));
                }
                set.step = x;
            }
            "transparency_limit" | "min_transmittance" => {
                let x = finite(&v, "set transparency_limit")?;
                if !(0.0..1.0).contains(&x) {
                    return Err(fail(format!("set {name} {x}: must be in [0, 1)")));
                }
                set.min_transmittance = x;
            }
            "background" => set.background = vec3(&v, "set background")?,
            "encoding" => {
                set.encoding = match string(&v, "set encoding")?.as_str() {
                    "srgb" => Encoding::Srgb,
                    "linear" => Encoding::Linear,
                    o => return Err(fail(format!("set encoding '{o}': use \"srgb\" or \"linear\""))),
                }
            }
            "interpolation" => {
                let i = string(&v, "set interpolation")?
                    .parse::<Interpolation>()
                    .map_err(|e| fail(format!("set interpolation: {e}")))?;
                match st.scene.volume.as_mut() {
                    Some(l) => l.interpolation = i,
                    None => return Err(fail("set interpolation: classify a volume first")),
                }
            }
            other => {
                if !crate::quality::set(set, other, &v)? {
                    return Err(fail(format!(
                        "unknown setting '{other}' (known: step, transparency_limit, background, encoding, interpolation, {})",
                        crate::quality::NAMES.join(", ")
                    )));
                }
            }
        }
        Ok(())
    });

    // stereo(#{ eye_distance, viewing_distance, screen_width, object_distance, mode }) / stereo(false)
    let s = st.clone();
    e.register_fn("stereo", move |o: Map| -> Result<(), Fail> {
        let mut o = Opts::new(o, "stereo");
        let mut d = s.borrow().stereo.clone().unwrap_or_default();
        for (k, slot) in [
            ("eye_distance", &mut d.eye_distance),
            ("viewing_distance", &mut d.viewing_distance),
            ("screen_width", &mut d.screen_width),
            ("object_distance", &mut d.object_distance),
        ] {
            if let Some(v) = o.num(k)? {
                *slot = v;
            }
        }
        if let Some(m) = o.string("mode")? {
            d.mode = m
                .parse::<StereoMode>()
                .map_err(|e| fail(format!("stereo: {e}")))?;
        }
        if let Some(r) = o.bool("readjust")? {
            // The start condition of eqs. 12–14 is the camera now.
            let c = s.borrow().scene.camera;
            d.start = Some(((c.at - c.from).length(), c.fov_deg, r));
        }
        o.finish()?;
        s.borrow_mut().stereo = Some(d);
        Ok(())
    });
    let s = st.clone();
    e.register_fn("stereo", move |on: bool| -> Result<(), Fail> {
        let mut st = s.borrow_mut();
        st.stereo = if on {
            Some(st.stereo.clone().unwrap_or_default())
        } else {
            None
        };
        Ok(())
    });

    // render(name)
    let s = st.clone();
    e.register_fn("render", move |name: &str| -> Result<(), Fail> {
        let mut st = s.borrow_mut();
        let scene = st.snapshot()?;
        let stereo = st.stereo.clone();
        emit(&mut st, name, scene, stereo, "render")
    });

    // render_view(#{ input, camera, … }): a view saved by `brewster view`, rendered as
    // the viewer showed it.
    let s = st.clone();
    e.register_fn("render_view", move |o: Map| -> Result<(), Fail> {
        // Through JSON, whose numbers become the `f32`s and integers the view holds
        // (Rhai's own deserialiser gives only `f64` and `i64`).
        let view: crate::SavedView = serde_json::to_value(Dynamic::from_map(o))
            .and_then(serde_json::from_value)
            .map_err(|e| fail(format!("render_view: {e}")))?;
        let mut input = view.input.clone();
        let (limits, known) = {
            let st = s.borrow();
            input.path = input.path.map(|p| st.path(&p.to_string_lossy()));
            let known = st
                .view_bases
                .iter()
                .find(|(i, _)| *i == input)
                .map(|(_, b)| b.clone());
            (st.limits, known)
        };
        // A script of many views (a turntable) loads their base once.
        let base = match known {
            Some(b) => b,
            None => {
                if VIEW_DEPTH.with(|d| d.get()) >= 8 {
                    return Err(fail("render_view: views nested more than 8 deep"));
                }
                VIEW_DEPTH.with(|d| d.set(d.get() + 1));
                let base = crate::SavedView::base(&input, &limits);
                VIEW_DEPTH.with(|d| d.set(d.get() - 1));
                let base = base.map_err(|e| fail(format!("render_view: {e}")))?;
                s.borrow_mut().view_bases.push((input, base.clone()));
                base
            }
        };
        let frame = view
            .apply(&base)
            .map_err(|e| fail(format!("render_view: {e}")))?;
        let mut st = s.borrow_mut();
        emit(
            &mut st,
            &view.name,
            frame.scene,
            frame.stereo,
            "render_view",
        )
    });
}

thread_local! {
    /// How many `render_view` bases are being loaded on this thread (a view of a script
    /// that renders a view of …), so a view of itself ends with an error.
    static VIEW_DEPTH: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// Emit a frame named `name` (a file name, not used before) of `scene`.
fn emit(
    st: &mut State,
    name: &str,
    scene: Scene,
    stereo: Option<StereoDesc>,
    what: &str,
) -> Result<(), Fail> {
    let ok = !name.is_empty()
        && name.len() <= 200
        && name != "."
        && name != ".."
        && name
            .chars()
            .all(|c| c.is_alphanumeric() || "-_.".contains(c));
    if !ok {
        return Err(fail(format!(
            "{what}('{name}'): a frame name is a file name: letters, digits, '-', '_', '.'"
        )));
    }
    if st.frames.iter().any(|f| f.name == name) {
        return Err(fail(format!(
            "{what}('{name}'): a frame of that name was already rendered"
        )));
    }
    if st.frames.len() >= st.max_frames {
        return Err(fail(format!("{what}: more than {} frames", st.max_frames)));
    }
    scene
        .validate()
        .map_err(|e| fail(format!("{what}('{name}'): {e}")))?;
    let index = st.frames.len();
    st.frames.push(FrameDesc {
        name: name.to_owned(),
        index,
        scene,
        stereo,
    });
    Ok(())
}
