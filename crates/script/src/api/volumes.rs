//! Volumes and their classification: `phantom_head`, `load_volume`, `transfer`,
//! `preset`, `classify`.

use super::*;

/// Registers `phantom_head` and `load_volume` on `e`; they read and write the script's
/// state `st`.
#[allow(clippy::too_many_lines)]
pub(super) fn register_volumes(e: &mut Engine, st: &Shared) {
    // phantom_head([#{ dims, spacing }])
    let s = st.clone();
    let phantom_fn = move |o: Map| -> Result<Vol, Fail> {
        let mut o = Opts::new(o, "phantom_head");
        let dims = match o.any("dims") {
            None => [144, 176, 184],
            Some(d) => {
                let v = vec3(&d, "phantom_head option 'dims'")?;
                let ok = |x: f32| (2.0..=1024.0).contains(&x) && x.fract() == 0.0;
                if !(ok(v.x) && ok(v.y) && ok(v.z)) {
                    return Err(fail(
                        "phantom_head option 'dims': three whole numbers from 2 to 1024",
                    ));
                }
                [v.x as usize, v.y as usize, v.z as usize]
            }
        };
        let spacing = o.num("spacing")?.unwrap_or(1.25);
        if !(spacing > 0.0 && spacing.is_finite()) {
            return Err(fail(
                "phantom_head option 'spacing' must be a positive number",
            ));
        }
        o.finish()?;
        let n = (dims[0] * dims[1] * dims[2]) as u64;
        {
            let mut st = s.borrow_mut();
            if n > st.voxels_left {
                return Err(fail(format!(
                    "phantom_head: {n} more voxels exceed the script's voxel budget \
                     ({} left of the limit)",
                    st.voxels_left
                )));
            }
            st.voxels_left -= n;
        }
        let g = phantom::head(dims, spacing);
        let mut st = s.borrow_mut();
        st.volumes.push(Arc::new(g));
        Ok(Vol(st.volumes.len() - 1))
    };
    let p2 = phantom_fn.clone();
    e.register_fn("phantom_head", move || p2(Map::new()));
    e.register_fn("phantom_head", phantom_fn);

    // load_volume(path[, #{ frame, spacing, origin, slice_spacing, raw: #{ dims, type, big_endian, header }, stream }])
    let s = st.clone();
    let load_fn = move |path: &str, o: Map| -> Result<Vol, Fail> {
        let mut o = Opts::new(o, "load_volume");
        let index_frame = index_frame(&mut o, "load_volume")?;
        let spacing = o.vec("spacing")?;
        let origin = o.vec("origin")?;
        let slice_spacing = o.num("slice_spacing")?;
        let stream = o.bool("stream")?.unwrap_or(false);
        let raw = match o.any("raw") {
            None => None,
            Some(r) => {
                let m = r
                    .try_cast::<Map>()
                    .ok_or_else(|| fail("load_volume option 'raw' must be a map"))?;
                let mut r = Opts::new(m, "load_volume raw");
                let d = r
                    .vec("dims")?
                    .ok_or_else(|| fail("load_volume raw needs 'dims'"))?;
                let ty = r.string("type")?.unwrap_or_else(|| "u8".into());
                let ty = FileType::parse(&ty).ok_or_else(|| {
                    fail(format!(
                        "load_volume raw 'type' = '{ty}' is not a known element type"
                    ))
                })?;
                let big = r.bool("big_endian")?.unwrap_or(false);
                let header = r.num("header")?.unwrap_or(0.0);
                r.finish()?;
                if d.min_element() < 1.0
                    || d.x.fract() != 0.0
                    || d.y.fract() != 0.0
                    || d.z.fract() != 0.0
                {
                    return Err(fail(
                        "load_volume raw 'dims' must be three whole numbers ≥ 1",
                    ));
                }
                Some(RawSpec {
                    dims: [d.x as usize, d.y as usize, d.z as usize],
                    ty,
                    big_endian: big,
                    spacing: spacing.unwrap_or(Vec3::ONE),
                    header_bytes: header.max(0.0) as u64,
                })
            }
        };
        o.finish()?;
        let mut st = s.borrow_mut();
        let p = st.path(path);
        let opts = LoadOptions {
            spacing,
            raw,
            slice_spacing,
            origin,
            frame: if index_frame {
                Placement::Index
            } else {
                Placement::Header(st.world)
            },
        };
        st.placed = true;
        // A volume that would not fit in half the available memory stays in its file
        // too (the command line then streams it within that budget).
        let too_big = match stream {
            true => None,
            false => load::peek(&p, &opts)
                .map_err(|e| fail(e.to_string()))?
                .and_then(|info| {
                    load::streaming_budget(&info, load::memory_available()).map(|b| (info, b))
                }),
        };
        if let Some((info, budget)) = too_big {
            tracing::warn!(
                "{}: {}×{}×{} voxels would take {:.1} GiB in memory, more than half of what is available: streamed from the file within {:.1} GiB (--memory-mb sets the budget)",
                p.display(),
                info.dims[0],
                info.dims[1],
                info.dims[2],
                load::resident_bytes(&info) as f64 / (1u64 << 30) as f64,
                budget as f64 / (1u64 << 30) as f64
            );
        }
        let src: Arc<dyn SliceSource> = if stream || too_big.is_some() {
            load::open(&p, &opts, &load::InflateCache::default())
                .map_err(|e| fail(e.to_string()))?
        } else {
            Arc::new(load::load(&p, &opts).map_err(|e| fail(e.to_string()))?)
        };
        st.volumes.push(src);
        Ok(Vol(st.volumes.len() - 1))
    };
    let l2 = load_fn.clone();
    e.register_fn("load_volume", move |path: &str| l2(path, Map::new()));
    e.register_fn("load_volume", load_fn);
}

/// The option `frame` of a volume: `"world"` (where its header or geometry puts it, the
/// default: false) or `"index"` (true).
pub(super) fn index_frame(o: &mut Opts, what: &str) -> Result<bool, Fail> {
    match o.string("frame")?.as_deref() {
        None | Some("world") => Ok(false),
        Some("index") => Ok(true),
        Some(f) => Err(fail(format!(
            "{what} frame '{f}': use \"world\" (the header's placement, the default) or \"index\""
        ))),
    }
}

/// Registers the classification functions `transfer`, `preset` and `classify` on `e`.
#[allow(clippy::too_many_lines)]
pub(super) fn register_classification(e: &mut Engine, st: &Shared) {
    // transfer(volume, #{ opacity: [[v, a], …], color: [[v, [r, g, b]], …], unit_distance, material })
    let s = st.clone();
    e.register_fn("transfer", move |v: Vol, o: Map| -> Result<(), Fail> {
        let mut st = s.borrow_mut();
        let mut o = Opts::new(o, "transfer");
        let pairs = |d: Option<Dynamic>, what: &str| -> Result<Vec<(f32, Dynamic)>, Fail> {
            let arr = d
                .ok_or_else(|| {
                    fail(format!(
                        "transfer needs '{what}': a list of [value, …] points"
                    ))
                })?
                .try_cast::<Array>()
                .ok_or_else(|| {
                    fail(format!(
                        "transfer '{what}' must be a list of [value, …] points"
                    ))
                })?;
            arr.into_iter()
                .enumerate()
                .map(|(i, p)| {
                    let p = p
                        .try_cast::<Array>()
                        .filter(|p| p.len() == 2)
                        .ok_or_else(|| {
                            fail(format!(
                                "transfer '{what}' point {i}: expected [value, {what}]"
                            ))
                        })?;
                    Ok((
                        finite(&p[0], &format!("transfer '{what}' point {i} value"))?,
                        p[1].clone(),
                    ))
                })
                .collect()
        };
        let opacity = pairs(o.any("opacity"), "opacity")?
            .into_iter()
            .enumerate()
            .map(|(i, (x, a))| Ok((x, finite(&a, &format!("transfer opacity point {i}"))?)))
            .collect::<Result<Vec<_>, Fail>>()?;
        let color = pairs(o.any("color"), "color")?
            .into_iter()
            .enumerate()
            .map(|(i, (x, c))| {
                Ok((
                    x,
                    vec3(&c, &format!("transfer color point {i}"))?.to_array(),
                ))
            })
            .collect::<Result<Vec<_>, Fail>>()?;
        let unit = o.num("unit_distance")?.unwrap_or(1.0);
        let material = o.string("material")?;
        o.finish()?;
        let tf = brewster_volume::Transfer::new(opacity, color, unit)
            .map_err(|e| fail(format!("transfer: {e}")))?;
        // The shading coefficients come from a named material, else Phong defaults.
        let id = match material {
            Some(name) => {
                st.material_known(&name)?;
                st.scene.materials.id(&name).expect("known")
            }
            None => st
                .scene
                .materials
                .add(Material::new("transfer", Vec3::ONE, 1.0)),
        };
        st.classify(v, Classification::transfer(tf, id), "transfer")
    });

    // preset(volume, name): a transfer function after 3D Slicer's presets.
    let s = st.clone();
    e.register_fn("preset", move |v: Vol, name: &str| -> Result<(), Fail> {
        let preset = name
            .parse::<brewster_scene::Preset>()
            .map_err(|e| fail(format!("preset: {e}")))?;
        let mut st = s.borrow_mut();
        let source = st
            .volumes
            .get(v.0)
            .cloned()
            .ok_or_else(|| fail("preset: unknown volume"))?;
        let c =
            brewster_scene::classify_by_preset(source.as_ref(), preset, &mut st.scene.materials)
                .map_err(|e| fail(e.to_string()))?;
        st.classify(v, c, "preset")
    });

    // classify(volume, [#{ from, to, material }, ...]) and classify(volume, labels, #{ 1: "skin" })
    let s = st.clone();
    e.register_fn(
        "classify",
        move |v: Vol, ranges: Array| -> Result<(), Fail> {
            let mut st = s.borrow_mut();
            let mut rs = Vec::new();
            for (i, r) in ranges.into_iter().enumerate() {
                let m = r.try_cast::<Map>().ok_or_else(|| {
                    fail(format!(
                        "classify range {i}: expected #{{ from, to, material }}"
                    ))
                })?;
                let mut o = Opts::new(m, "classify range");
                let from = o.num("from")?.unwrap_or(f32::NEG_INFINITY);
                let to = o.num("to")?.unwrap_or(f32::INFINITY);
                let mat = o
                    .string("material")?
                    .ok_or_else(|| fail(format!("classify range {i} needs a 'material'")))?;
                o.finish()?;
                if from >= to {
                    return Err(fail(format!(
                        "classify range {i}: from {from} must be below to {to}"
                    )));
                }
                st.material_known(&mat)?;
                let id = st.scene.materials.id(&mat).expect("known");
                rs.push(Range {
                    from,
                    to,
                    material: id,
                });
            }
            st.classify(v, Classification::ranges(&rs), "classify")
        },
    );
    let s = st.clone();
    e.register_fn(
        "classify",
        move |v: Vol, labels: Vol, table: Map| -> Result<(), Fail> {
            let mut st = s.borrow_mut();
            let mut cells = Vec::new();
            for (k, name) in table {
                let label: usize = k
                    .parse()
                    .map_err(|_| fail(format!("classify label '{k}' is not a whole number")))?;
                if label > 65535 {
                    return Err(fail(format!("classify label {label} is above 65535")));
                }
                let name = string(&name, "classify label material")?;
                st.material_known(&name)?;
                if cells.len() <= label {
                    cells.resize(label + 1, 0);
                }
                cells[label] = st.scene.materials.id(&name).expect("known");
            }
            let src = st
                .volumes
                .get(v.0)
                .cloned()
                .ok_or_else(|| fail("classify: unknown volume"))?;
            let lab = st
                .volumes
                .get(labels.0)
                .cloned()
                .ok_or_else(|| fail("classify: unknown label volume"))?;
            if src.info().dims != lab.info().dims {
                return Err(fail(format!(
                    "classify: label volume is {:?} voxels, the volume {:?}",
                    lab.info().dims,
                    src.info().dims
                )));
            }
            st.scene.volume = Some(VolumeLayer {
                source: src,
                labels: Some(lab),
                classification: Classification::labels(cells),
                interpolation: Interpolation::Nearest,
            });
            st.classified = Some(v.0);
            Ok(())
        },
    );
}
