//! The functions scripts call. Each takes plain values and option maps, checks them, and
//! changes the scene being built; `render(name)` snapshots it as a frame.

mod frames;
mod geometry;
mod materials;
pub(crate) mod session;
mod view;
mod volumes;

use crate::opts::{fail, finite, num, vec3, Fail, Opts};
use crate::{FrameDesc, Limits, Program, ScriptError};
use brewster_geometry::{Csg, CsgOp, Cuboid, Cylinder, Object, Polygon, Sphere, Triangle};
use brewster_math::{Mat4, Projection, Vec3};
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
    /// The sandbox's bounds (for the scripts `render_view` loads).
    limits: Limits,
    /// The frames `render_view` started from so far, by input.
    view_bases: Vec<(crate::ViewInput, FrameDesc)>,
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
        s.world = self.world;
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

/// A fresh script state: an empty scene, relative paths against `base`.
fn new_state(base: &Path, limits: &Limits) -> Shared {
    Rc::new(RefCell::new(State {
        scene: Scene::default(),
        objects: Vec::new(),
        clips: Vec::new(),
        volumes: Vec::new(),
        classified: None,
        stereo: None,
        frames: Vec::new(),
        base: base.to_owned(),
        max_frames: limits.max_frames,
        limits: *limits,
        view_bases: Vec::new(),
        voxels_left: limits.max_voxels,
        world: WorldFrame::Lps,
        placed: false,
    }))
}

/// The sandboxed engine with the scene language's functions, working on `state`.
fn new_engine(state: &Shared, limits: &Limits) -> Engine {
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
    register_scene(&mut engine, state);
    engine
}

/// Run a script.
pub(crate) fn run(
    source: &str,
    file: &Path,
    base: &Path,
    limits: &Limits,
) -> Result<Program, ScriptError> {
    let state = new_state(base, limits);
    let engine = new_engine(&state, limits);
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

fn register_scene(e: &mut Engine, st: &Shared) {
    e.register_type_with_name::<Obj>("object")
        .register_type_with_name::<Vol>("volume");
    materials::register_materials(e, st);
    volumes::register_volumes(e, st);
    volumes::register_classification(e, st);
    geometry::register_geometry(e, st);
    view::register_view(e, st);
    frames::register_frames(e, st);
}
