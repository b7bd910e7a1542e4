//! The functions scripts call. Each takes plain values and option maps, checks them, and
//! changes the scene being built; `render(name)` snapshots it as a frame.

use crate::opts::{fail, finite, num, vec3, Fail, Opts};
use crate::{FrameDesc, Limits, Program, ScriptError};
use brewster_geometry::{Csg, CsgOp, Cuboid, Cylinder, Object, Polygon, Sphere, Triangle};
use brewster_math::{Mat4, Vec3};
use brewster_scene::{
    Classification, Encoding, Interpolation, Light, LightKind, Material, Role, Scene, SceneObject,
    Shading, SliceSource, StereoDesc, StereoMode, VolumeLayer,
};
use brewster_volume::load::{self, FileType, LoadOptions, RawSpec};
use brewster_volume::{phantom, Range};
use brewster_volume::{Placement, WorldFrame};
use rhai::{Array, Dynamic, Engine, EvalAltResult, Map};
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::Arc;

/// A geometric object handle in scripts (type name `object`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Obj(usize);

/// A volume handle in scripts (type name `volume`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Vol(usize);

/// An object while the script runs: its shape, material name and role.
#[derive(Clone, Debug)]
struct Entry {
    object: Arc<dyn Object>,
    material: String,
    cutting: Option<(Vec<String>, bool)>,
}

/// Everything a script has built so far.
struct State {
    scene: Scene,
    objects: Vec<Option<Entry>>,
    /// Clip planes (half-spaces removed from volume and geometry), in order.
    clips: Vec<Arc<dyn Object>>,
    volumes: Vec<Arc<dyn SliceSource>>,
    /// Volume handle classified into the scene, if any.
    classified: Option<usize>,
    stereo: Option<StereoDesc>,
    frames: Vec<FrameDesc>,
    base: PathBuf,
    max_frames: usize,
    /// Voxels the script may still make (phantoms), so a loop cannot exhaust memory.
    voxels_left: u64,
    /// The scene's patient frame (`set("world", …)`), into which files are placed.
    world: WorldFrame,
    /// A volume or mesh file was placed (the world frame can no longer change).
    placed: bool,
}

type Shared = Rc<RefCell<State>>;

impl State {
    fn path(&self, p: &str) -> PathBuf {
        let p = Path::new(p);
        if p.is_absolute() {
            p.to_owned()
        } else {
            self.base.join(p)
        }
    }

    /// Make volume `v`, classified by `c`, the scene's volume (keeping the interpolation
    /// chosen so far).
    fn classify(&mut self, v: Vol, c: Classification, what: &str) -> Result<(), Fail> {
        let source = self
            .volumes
            .get(v.0)
            .cloned()
            .ok_or_else(|| fail(format!("{what}: unknown volume")))?;
        let interpolation = self
            .scene
            .volume
            .as_ref()
            .map_or(Interpolation::Trilinear, |l| l.interpolation);
        self.scene.volume = Some(VolumeLayer {
            source,
            labels: None,
            classification: c,
            interpolation,
        });
        self.classified = Some(v.0);
        Ok(())
    }

    fn material_known(&self, name: &str) -> Result<(), Fail> {
        if self.scene.materials.id(name).is_some() && name != "empty" {
            Ok(())
        } else {
            let names: Vec<&str> = self
                .scene
                .materials
                .iter()
                .skip(1)
                .map(|m| m.name.as_str())
                .collect();
            Err(fail(format!(
                "unknown material '{name}' (defined: {})",
                if names.is_empty() {
                    "none yet".into()
                } else {
                    names.join(", ")
                }
            )))
        }
    }

    fn add(&mut self, object: Arc<dyn Object>, material: &str) -> Result<Obj, Fail> {
        self.material_known(material)?;
        self.objects.push(Some(Entry {
            object,
            material: material.to_owned(),
            cutting: None,
        }));
        Ok(Obj(self.objects.len() - 1))
    }

    fn take(&mut self, o: Obj, what: &str) -> Result<Entry, Fail> {
        self.objects
            .get_mut(o.0)
            .and_then(Option::take)
            .ok_or_else(|| {
                fail(format!(
                    "{what}: this object was already combined into another one"
                ))
            })
    }

    /// The scene as a frame would see it.
    fn snapshot(&self) -> Result<Scene, Fail> {
        let mut s = self.scene.clone();
        for e in self.objects.iter().flatten() {
            let id = |n: &str| {
                s.materials
                    .id(n)
                    .ok_or_else(|| fail(format!("unknown material '{n}'")))
            };
            let role = match &e.cutting {
                None => Role::Visible,
                Some((allow, visible)) => Role::Cutting {
                    allow: allow.iter().map(|n| id(n)).collect::<Result<_, _>>()?,
                    visible: *visible,
                },
            };
            s.objects.push(SceneObject {
                object: e.object.clone(),
                material: id(&e.material)?,
                role,
            });
        }
        for c in &self.clips {
            // The removed side is the plane's inside; nothing may exist there.
            s.objects.push(SceneObject {
                object: c.clone(),
                material: brewster_scene::EMPTY,
                role: Role::Cutting {
                    allow: Vec::new(),
                    visible: false,
                },
            });
        }
        if s.lights.is_empty() {
            s.lights.push(Light::headlight());
        }
        Ok(s)
    }
}

/// Run a script.
pub(crate) fn run(
    source: &str,
    file: &Path,
    base: &Path,
    limits: &Limits,
) -> Result<Program, ScriptError> {
    let state: Shared = Rc::new(RefCell::new(State {
        scene: Scene::default(),
        objects: Vec::new(),
        clips: Vec::new(),
        volumes: Vec::new(),
        classified: None,
        stereo: None,
        frames: Vec::new(),
        base: base.to_owned(),
        max_frames: limits.max_frames,
        voxels_left: limits.max_voxels,
        world: WorldFrame::Lps,
        placed: false,
    }));
    let mut engine = Engine::new();
    engine
        .set_max_operations(limits.max_operations)
        .set_max_array_size(limits.max_collection)
        .set_max_map_size(limits.max_collection)
        .set_max_string_size(limits.max_string)
        .set_max_call_levels(limits.max_call_levels)
        .set_max_expr_depths(256, 256);
    engine.on_print(move |s| tracing::info!(target: "script", "{s}"));
    engine.on_debug(|s, _, pos| tracing::debug!(target: "script", "{pos:?}: {s}"));
    register_vec3(&mut engine);
    register_scene(&mut engine, &state);
    let err = |e: Box<EvalAltResult>| {
        let pos = e.position();
        let message = describe(&e);
        ScriptError {
            file: file.to_owned(),
            line: pos.line().unwrap_or(0),
            col: pos.position().unwrap_or(0),
            message,
        }
    };
    let ast = engine.compile(source).map_err(|e| {
        let pos = e.position();
        ScriptError {
            file: file.to_owned(),
            line: pos.line().unwrap_or(0),
            col: pos.position().unwrap_or(0),
            message: e.err_type().to_string(),
        }
    })?;
    engine.run_ast(&ast).map_err(err)?;
    drop(engine);
    let st = Rc::try_unwrap(state).map_err(|_| ScriptError {
        file: file.to_owned(),
        line: 0,
        col: 0,
        message: "internal error: script state still shared".into(),
    })?;
    Ok(Program {
        frames: st.into_inner().frames,
    })
}

/// The innermost cause of a runtime error, without Rhai's nesting.
fn describe(e: &EvalAltResult) -> String {
    match e {
        EvalAltResult::ErrorInFunctionCall(f, _, inner, _) => {
            let m = describe(inner);
            if f.is_empty() {
                m
            } else {
                format!("{f}: {m}")
            }
        }
        EvalAltResult::ErrorRuntime(d, _) => d.to_string(),
        EvalAltResult::ErrorTooManyOperations(_) => {
            "the script ran too long (operation limit reached: an endless loop?)".into()
        }
        EvalAltResult::ErrorDataTooLarge(what, _) => {
            format!("{what} grew beyond the sandbox limit")
        }
        EvalAltResult::ErrorStackOverflow(_) => {
            "calls nested too deeply (runaway recursion?)".into()
        }
        other => other
            .to_string()
            .split(" (line ")
            .next()
            .unwrap_or_default()
            .to_string(),
    }
}

fn register_vec3(e: &mut Engine) {
    e.register_type_with_name::<Vec3>("vec3")
        .register_fn(
            "vec3",
            |x: Dynamic, y: Dynamic, z: Dynamic| -> Result<Vec3, Fail> {
                Ok(Vec3::new(
                    finite(&x, "vec3 x")?,
                    finite(&y, "vec3 y")?,
                    finite(&z, "vec3 z")?,
                ))
            },
        )
        .register_fn("vec3", |a: Array| vec3(&Dynamic::from_array(a), "vec3"))
        .register_get("x", |v: &mut Vec3| v.x as f64)
        .register_get("y", |v: &mut Vec3| v.y as f64)
        .register_get("z", |v: &mut Vec3| v.z as f64)
        .register_fn("+", |a: Vec3, b: Vec3| a + b)
        .register_fn("-", |a: Vec3, b: Vec3| a - b)
        .register_fn("-", |a: Vec3| -a)
        .register_fn("*", |a: Vec3, s: f64| a * s as f32)
        .register_fn("*", |s: f64, a: Vec3| a * s as f32)
        .register_fn("*", |a: Vec3, s: i64| a * s as f32)
        .register_fn("*", |s: i64, a: Vec3| a * s as f32)
        .register_fn("/", |a: Vec3, s: f64| a / s as f32)
        .register_fn("/", |a: Vec3, s: i64| a / s as f32)
        .register_fn("length", |a: Vec3| a.length() as f64)
        .register_fn("normalize", |a: Vec3| a.normalize_or_zero())
        .register_fn("dot", |a: Vec3, b: Vec3| a.dot(b) as f64)
        .register_fn("cross", |a: Vec3, b: Vec3| a.cross(b))
        .register_fn("to_string", |a: &mut Vec3| {
            format!("vec3({}, {}, {})", a.x, a.y, a.z)
        })
        .register_fn("to_debug", |a: &mut Vec3| {
            format!("vec3({}, {}, {})", a.x, a.y, a.z)
        })
        .register_fn("radians", |d: Dynamic| -> Result<f64, Fail> {
            Ok(num(&d, "radians")?.to_radians())
        })
        .register_fn(
            "lerp",
            |a: Dynamic, b: Dynamic, t: Dynamic| -> Result<Dynamic, Fail> {
                let t = num(&t, "lerp t")?;
                if let (Ok(x), Ok(y)) = (num(&a, "lerp"), num(&b, "lerp")) {
                    return Ok(Dynamic::from_float(x + (y - x) * t));
                }
                let (x, y) = (vec3(&a, "lerp a")?, vec3(&b, "lerp b")?);
                Ok(Dynamic::from(x + (y - x) * t as f32))
            },
        )
        .register_fn(
            "orbit",
            |c: Dynamic, r: Dynamic, deg: Dynamic| -> Result<Vec3, Fail> {
                orbit(c, r, deg, Dynamic::from_float(0.0))
            },
        )
        .register_fn("orbit", orbit);
}

/// A point on a circle of radius `r` around `c` in the horizontal plane, `h` above it, at
/// `deg` degrees from the −y axis (the default camera's side), counter-clockwise.
fn orbit(c: Dynamic, r: Dynamic, deg: Dynamic, h: Dynamic) -> Result<Vec3, Fail> {
    let c = vec3(&c, "orbit centre")?;
    let (r, a, h) = (
        finite(&r, "orbit radius")?,
        finite(&deg, "orbit angle")?.to_radians(),
        finite(&h, "orbit height")?,
    );
    Ok(c + Vec3::new(r * a.sin(), -r * a.cos(), h))
}

fn string(d: &Dynamic, what: &str) -> Result<String, Fail> {
    d.clone()
        .into_string()
        .map_err(|t| fail(format!("{what}: expected a name (string), got {t}")))
}

#[allow(clippy::too_many_lines)]
fn register_scene(e: &mut Engine, st: &Shared) {
    e.register_type_with_name::<Obj>("object")
        .register_type_with_name::<Vol>("volume");

    // material(name, #{ color, opacity, unit_distance, shading, ambient, diffuse, specular, shininess })
    let s = st.clone();
    e.register_fn(
        "material",
        move |name: &str, o: Map| -> Result<String, Fail> {
            if name.is_empty() || name == "empty" {
                return Err(fail(format!("material name '{name}' is reserved or empty")));
            }
            let mut o = Opts::new(o, "material");
            let mut m = Material::new(name, Vec3::ONE, 1.0);
            if let Some(c) = o.vec("color")? {
                m.color = c;
            }
            if let Some(a) = o.num("opacity")? {
                if !(0.0..=1.0).contains(&a) {
                    return Err(fail(format!(
                        "material option 'opacity' = {a}: must be in [0, 1]"
                    )));
                }
                m.opacity = a;
            }
            if let Some(u) = o.num("unit_distance")? {
                if u <= 0.0 {
                    return Err(fail(format!(
                        "material option 'unit_distance' = {u}: must be positive"
                    )));
                }
                m.unit_distance = u;
            }
            if let Some(sh) = o.string("shading")? {
                m.shading = match sh.as_str() {
                    "none" => Shading::None,
                    "phong" => Shading::Phong,
                    other => {
                        return Err(fail(format!(
                            "material option 'shading' = '{other}': use \"none\" or \"phong\""
                        )))
                    }
                };
            }
            for (k, slot) in [
                ("ambient", &mut m.ambient),
                ("diffuse", &mut m.diffuse),
                ("specular", &mut m.specular),
                ("shininess", &mut m.shininess),
            ] {
                if let Some(v) = o.num(k)? {
                    if v < 0.0 {
                        return Err(fail(format!(
                            "material option '{k}' = {v}: must not be negative"
                        )));
                    }
                    *slot = v;
                }
            }
            if let Some(t) = o.any("texture") {
                let st = s.borrow();
                m.texture = Some(crate::quality::texture(&t, &|p| st.path(p))?);
            }
            o.finish()?;
            s.borrow_mut().scene.materials.add(m);
            Ok(name.to_owned())
        },
    );
    let s = st.clone();
    e.register_fn("material", move |name: &str| -> Result<String, Fail> {
        s.borrow().material_known(name)?;
        Ok(name.to_owned())
    });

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
        let index_frame = match o.string("frame")?.as_deref() {
            None | Some("world") => false,
            Some("index") => true,
            Some(f) => {
                return Err(fail(format!(
                    "load_volume frame '{f}': use \"world\" (the header's placement, the default) or \"index\""
                )))
            }
        };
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
        let src: Arc<dyn SliceSource> = if stream {
            load::open(&p, &opts, &load::cache_dir()).map_err(|e| fail(e.to_string()))?
        } else {
            Arc::new(load::load(&p, &opts).map_err(|e| fail(e.to_string()))?)
        };
        st.volumes.push(src);
        Ok(Vol(st.volumes.len() - 1))
    };
    let l2 = load_fn.clone();
    e.register_fn("load_volume", move |path: &str| l2(path, Map::new()));
    e.register_fn("load_volume", load_fn);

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

    // clip_plane(point, normal): keep the half-space the normal points into, for volume
    // and geometry alike.
    let s = st.clone();
    e.register_fn(
        "clip_plane",
        move |point: Dynamic, normal: Dynamic| -> Result<(), Fail> {
            let p = vec3(&point, "clip_plane point")?;
            let n = vec3(&normal, "clip_plane normal")?
                .try_normalize()
                .ok_or_else(|| fail("clip_plane normal must not be zero"))?;
            let mut st = s.borrow_mut();
            st.clips.push(Arc::new(brewster_geometry::Plane {
                point: p,
                normal: n,
            }));
            Ok(())
        },
    );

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

    // Shapes.
    let s = st.clone();
    e.register_fn(
        "sphere",
        move |c: Dynamic, r: Dynamic, m: &str| -> Result<Obj, Fail> {
            let (c, r) = (vec3(&c, "sphere centre")?, finite(&r, "sphere radius")?);
            if r <= 0.0 {
                return Err(fail(format!("sphere radius {r} must be positive")));
            }
            s.borrow_mut().add(
                Arc::new(Sphere {
                    center: c,
                    radius: r,
                }),
                m,
            )
        },
    );
    let s = st.clone();
    e.register_fn(
        "box",
        move |a: Dynamic, b: Dynamic, m: &str| -> Result<Obj, Fail> {
            let (a, b) = (vec3(&a, "box min")?, vec3(&b, "box max")?);
            if a.cmpge(b).any() {
                return Err(fail(format!(
                    "box min {a} must be below max {b} on every axis"
                )));
            }
            s.borrow_mut().add(
                Arc::new(Cuboid {
                    aabb: brewster_math::Aabb::new(a, b),
                }),
                m,
            )
        },
    );
    let s = st.clone();
    e.register_fn(
        "cylinder",
        move |a: Dynamic, b: Dynamic, r: Dynamic, m: &str| -> Result<Obj, Fail> {
            let (a, b, r) = (
                vec3(&a, "cylinder a")?,
                vec3(&b, "cylinder b")?,
                finite(&r, "cylinder radius")?,
            );
            if r <= 0.0 || a == b {
                return Err(fail(
                    "cylinder needs a positive radius and two different end points",
                ));
            }
            s.borrow_mut()
                .add(Arc::new(Cylinder { a, b, radius: r }), m)
        },
    );
    let s = st.clone();
    e.register_fn(
        "triangle",
        move |a: Dynamic, b: Dynamic, c: Dynamic, m: &str| -> Result<Obj, Fail> {
            let v = [
                vec3(&a, "triangle a")?,
                vec3(&b, "triangle b")?,
                vec3(&c, "triangle c")?,
            ];
            s.borrow_mut().add(Arc::new(Triangle { v }), m)
        },
    );
    let s = st.clone();
    e.register_fn("polygon", move |pts: Array, m: &str| -> Result<Obj, Fail> {
        let p: Vec<Vec3> = pts
            .iter()
            .enumerate()
            .map(|(i, d)| vec3(d, &format!("polygon point {i}")))
            .collect::<Result<_, _>>()?;
        let poly = Polygon::new(p).map_err(|e| fail(format!("polygon: {e}")))?;
        s.borrow_mut().add(Arc::new(poly), m)
    });
    // load_mesh(path, material[, #{ frame, scale, rotate: [x°, y°, z°], translate }])
    let s = st.clone();
    let mesh_fn = move |path: &str, m: &str, o: Map| -> Result<Obj, Fail> {
        let mut o = Opts::new(o, "load_mesh");
        let world = s.borrow().world;
        let frame = match o.string("frame")? {
            None => world,
            Some(f) => f
                .parse::<WorldFrame>()
                .map_err(|e| fail(format!("load_mesh frame: {e}")))?,
        };
        let scale = o.num("scale")?.unwrap_or(1.0);
        let rot = o.vec("rotate")?.unwrap_or(Vec3::ZERO);
        let tr = o.vec("translate")?.unwrap_or(Vec3::ZERO);
        o.finish()?;
        if scale <= 0.0 {
            return Err(fail("load_mesh option 'scale' must be positive"));
        }
        let p = s.borrow().path(path);
        let mesh = brewster_geometry::load_mesh(&p).map_err(|e| fail(e.to_string()))?;
        // From the file's frame into the world's, then scale, rotate about x, y, z
        // (degrees) and translate in the world frame.
        let t = Mat4::from_translation(tr)
            * Mat4::from_rotation_z(rot.z.to_radians())
            * Mat4::from_rotation_y(rot.y.to_radians())
            * Mat4::from_rotation_x(rot.x.to_radians())
            * Mat4::from_scale(Vec3::splat(scale))
            * world.from_frame(frame).matrix();
        s.borrow_mut().placed = true;
        let mesh = mesh
            .transformed(t)
            .map_err(|e| fail(format!("{}: {e}", p.display())))?;
        s.borrow_mut().add(Arc::new(mesh), m)
    };
    let m2 = mesh_fn.clone();
    e.register_fn("load_mesh", move |path: &str, m: &str| {
        m2(path, m, Map::new())
    });
    e.register_fn("load_mesh", mesh_fn);

    // CSG: the result replaces its operands and takes the first operand's material.
    for (name, op) in [
        ("union", CsgOp::Union),
        ("intersection", CsgOp::Intersection),
        ("difference", CsgOp::Difference),
    ] {
        let s = st.clone();
        e.register_fn(name, move |a: Obj, b: Obj| -> Result<Obj, Fail> {
            let mut st = s.borrow_mut();
            if a == b {
                return Err(fail(format!("{name}: both operands are the same object")));
            }
            for o in [a, b] {
                match st.objects.get(o.0) {
                    Some(Some(e)) if e.object.is_solid() => {}
                    Some(Some(_)) => return Err(fail(format!("{name}: operands must be closed solids (spheres, boxes, cylinders, closed meshes)"))),
                    _ => return Err(fail(format!("{name}: an operand was already combined into another object"))),
                }
            }
            let ea = st.take(a, name)?;
            let eb = st.take(b, name)?;
            let csg = Csg { op, a: ea.object, b: eb.object };
            st.objects.push(Some(Entry { object: Arc::new(csg), material: ea.material, cutting: ea.cutting }));
            Ok(Obj(st.objects.len() - 1))
        });
    }

    // cutting(object, #{ allow: [materials], visible })
    let s = st.clone();
    e.register_fn("cutting", move |o: Obj, opts: Map| -> Result<Obj, Fail> {
        let mut st = s.borrow_mut();
        let mut op = Opts::new(opts, "cutting");
        let allow = match op.any("allow") {
            None => Vec::new(),
            Some(a) => {
                let arr = a.try_cast::<Array>().ok_or_else(|| {
                    fail("cutting option 'allow' must be a list of material names")
                })?;
                arr.iter()
                    .map(|d| string(d, "cutting allow"))
                    .collect::<Result<Vec<_>, _>>()?
            }
        };
        let visible = op.bool("visible")?.unwrap_or(false);
        op.finish()?;
        for m in &allow {
            st.material_known(m)?;
        }
        let e = st
            .objects
            .get_mut(o.0)
            .and_then(Option::as_mut)
            .ok_or_else(|| fail("cutting: this object was already combined into another one"))?;
        if !e.object.is_solid() {
            return Err(fail("cutting: a cutting object must be a closed solid"));
        }
        e.cutting = Some((allow, visible));
        Ok(o)
    });

    // camera(#{ from, at, up, fov, roll, right })
    let s = st.clone();
    e.register_fn("camera", move |o: Map| -> Result<(), Fail> {
        let mut st = s.borrow_mut();
        let mut o = Opts::new(o, "camera");
        let c = &mut st.scene.camera;
        let mut next = *c;
        if let Some(v) = o.vec("from")? {
            next.from = v;
        }
        if let Some(v) = o.vec("at")? {
            next.at = v;
        }
        if let Some(v) = o.vec("up")? {
            next.up = v;
        }
        if let Some(v) = o.vec("right")? {
            next.right = Some(v);
        }
        if let Some(v) = o.num("fov")? {
            next.fov_deg = v;
        }
        if let Some(v) = o.num("roll")? {
            next.roll_deg = v;
        }
        o.finish()?;
        next.view(2, 2).map_err(|e| fail(format!("camera: {e}")))?;
        *c = next;
        Ok(())
    });

    // light(#{ dir | position | headlight, color, intensity, shadows })
    let s = st.clone();
    e.register_fn("light", move |o: Map| -> Result<(), Fail> {
        let mut o = Opts::new(o, "light");
        let dir = o.vec("dir")?;
        let pos = o.vec("position")?;
        let head = o.bool("headlight")?.unwrap_or(false);
        let kind = match (dir, pos, head) {
            (Some(d), None, false) => LightKind::Directional {
                dir: d
                    .try_normalize()
                    .ok_or_else(|| fail("light option 'dir' must not be zero"))?,
            },
            (None, Some(p), false) => LightKind::Point { position: p },
            (None, None, _) => LightKind::Headlight,
            _ => return Err(fail("light: give one of 'dir', 'position' or 'headlight'")),
        };
        let color = o.vec("color")?.unwrap_or(Vec3::ONE);
        let intensity = o.num("intensity")?.unwrap_or(1.0);
        let shadows = o.bool("shadows")?.unwrap_or(false);
        o.finish()?;
        s.borrow_mut().scene.lights.push(Light {
            kind,
            color,
            intensity,
            shadows,
        });
        Ok(())
    });
    let s = st.clone();
    e.register_fn("clear_lights", move || s.borrow_mut().scene.lights.clear());

    // image(#{ width, height, background })
    let s = st.clone();
    e.register_fn("image", move |o: Map| -> Result<(), Fail> {
        let mut st = s.borrow_mut();
        let mut o = Opts::new(o, "image");
        if let Some(w) = o.count("width")? {
            st.scene.settings.width = w;
        }
        if let Some(h) = o.count("height")? {
            st.scene.settings.height = h;
        }
        if let Some(b) = o.vec("background")? {
            st.scene.settings.background = b;
        }
        o.finish()?;
        Ok(())
    });

    // logo(path[, #{ x, y }]) / logo(false): an opaque logo insert, top-left at (x, y).
    let s = st.clone();
    let logo_fn = move |path: &str, o: Map| -> Result<(), Fail> {
        let mut o = Opts::new(o, "logo");
        let x = o.num("x")?.unwrap_or(0.0);
        let y = o.num("y")?.unwrap_or(0.0);
        o.finish()?;
        let mut st = s.borrow_mut();
        let picture = crate::quality::picture(&st.path(path))?;
        st.scene.settings.logo = Some(brewster_scene::Logo {
            picture: Arc::new(picture),
            x: x.round() as i32,
            y: y.round() as i32,
        });
        Ok(())
    };
    let l2 = logo_fn.clone();
    e.register_fn("logo", move |path: &str| l2(path, Map::new()));
    e.register_fn("logo", logo_fn);
    let s = st.clone();
    e.register_fn("logo", move |off: bool| -> Result<(), Fail> {
        if off {
            return Err(fail("logo(true): give the picture's path"));
        }
        s.borrow_mut().scene.settings.logo = None;
        Ok(())
    });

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
        let ok = !name.is_empty()
            && name.len() <= 200
            && name != "."
            && name != ".."
            && name
                .chars()
                .all(|c| c.is_alphanumeric() || "-_.".contains(c));
        if !ok {
            return Err(fail(format!(
                "render('{name}'): a frame name is a file name: letters, digits, '-', '_', '.'"
            )));
        }
        if st.frames.iter().any(|f| f.name == name) {
            return Err(fail(format!(
                "render('{name}'): a frame of that name was already rendered"
            )));
        }
        if st.frames.len() >= st.max_frames {
            return Err(fail(format!("render: more than {} frames", st.max_frames)));
        }
        let scene = st.snapshot()?;
        scene
            .validate()
            .map_err(|e| fail(format!("render('{name}'): {e}")))?;
        let index = st.frames.len();
        let stereo = st.stereo.clone();
        st.frames.push(FrameDesc {
            name: name.to_owned(),
            index,
            scene,
            stereo,
        });
        Ok(())
    });
}
