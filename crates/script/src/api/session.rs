//! The scene language driven call by call from another program (the Python package's
//! `Scene`): the same engine, functions and sandbox as a script, one state kept between
//! calls, and the host's own voxels and meshes added beside what files give.

use super::*;
use brewster_volume::Grid;

/// A value passed to or returned by a scene-language function, without Rhai's types.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// Nothing (what most functions return).
    Unit,
    /// `true` or `false`.
    Bool(bool),
    /// A whole number.
    Int(i64),
    /// A number.
    Float(f64),
    /// Text: names, paths, modes.
    Str(String),
    /// A `vec3`.
    Vec3([f32; 3]),
    /// An array (`[x, y, z]`, lists of points).
    List(Vec<Value>),
    /// An option map (`#{ … }`), in the caller's order.
    Map(Vec<(String, Value)>),
    /// A geometric object handle.
    Object(Obj),
    /// A volume handle.
    Volume(Vol),
}

impl Value {
    fn dynamic(self) -> Dynamic {
        match self {
            Value::Unit => Dynamic::UNIT,
            Value::Bool(b) => Dynamic::from_bool(b),
            Value::Int(i) => Dynamic::from_int(i),
            Value::Float(f) => Dynamic::from_float(f),
            Value::Str(s) => Dynamic::from(s),
            Value::Vec3(v) => Dynamic::from(Vec3::from(v)),
            Value::List(l) => Dynamic::from_array(l.into_iter().map(Value::dynamic).collect()),
            Value::Map(m) => Dynamic::from_map(Value::map(m)),
            Value::Object(o) => Dynamic::from(o),
            Value::Volume(v) => Dynamic::from(v),
        }
    }

    /// An option map of `(key, value)` pairs.
    fn map(options: Vec<(String, Value)>) -> Map {
        options
            .into_iter()
            .map(|(k, v)| (k.into(), v.dynamic()))
            .collect()
    }

    fn of(d: Dynamic) -> Value {
        if d.is_unit() {
            return Value::Unit;
        }
        if let Some(b) = d.clone().try_cast::<bool>() {
            return Value::Bool(b);
        }
        if let Ok(i) = d.as_int() {
            return Value::Int(i);
        }
        if let Ok(f) = d.as_float() {
            return Value::Float(f);
        }
        if let Some(v) = d.clone().try_cast::<Vec3>() {
            return Value::Vec3(v.to_array());
        }
        if let Some(o) = d.clone().try_cast::<Obj>() {
            return Value::Object(o);
        }
        if let Some(v) = d.clone().try_cast::<Vol>() {
            return Value::Volume(v);
        }
        if d.is_array() {
            let a = d.cast::<Array>();
            return Value::List(a.into_iter().map(Value::of).collect());
        }
        if d.is_map() {
            let m = d.cast::<Map>();
            return Value::Map(
                m.into_iter()
                    .map(|(k, v)| (k.to_string(), Value::of(v)))
                    .collect(),
            );
        }
        Value::Str(d.to_string())
    }
}

/// A scene built call by call. Not `Send`: it lives on the thread that made it.
pub struct Session {
    engine: Engine,
    state: Shared,
    name: PathBuf,
}

impl Session {
    /// An empty scene; `name` stands for the script in errors, relative data paths
    /// resolve against `base_dir`.
    pub fn new(name: &Path, base_dir: &Path, limits: &Limits) -> Session {
        let state = new_state(base_dir, limits);
        let engine = new_engine(&state, limits);
        Session {
            engine,
            state,
            name: name.to_owned(),
        }
    }

    /// An error of this scene without a place in a script.
    fn here(&self, message: String) -> ScriptError {
        ScriptError {
            file: self.name.clone(),
            line: 0,
            col: 0,
            message,
        }
    }

    fn error(&self, e: &EvalAltResult, located: bool) -> ScriptError {
        let pos = e.position();
        ScriptError {
            file: self.name.clone(),
            line: if located { pos.line().unwrap_or(0) } else { 0 },
            col: if located {
                pos.position().unwrap_or(0)
            } else {
                0
            },
            message: describe(e),
        }
    }

    /// Call the scene-language function `function` with `args`, as a script's
    /// `function(args…)` would; errors carry the function's message and no position.
    pub fn call(&mut self, function: &str, args: Vec<Value>) -> Result<Value, ScriptError> {
        let ident = function
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && function
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ident {
            return Err(self.here(format!("'{function}' is not a function name")));
        }
        let mut scope = rhai::Scope::new();
        let mut names = Vec::with_capacity(args.len());
        for (i, a) in args.into_iter().enumerate() {
            let n = format!("arg_{i}");
            scope.push_dynamic(n.clone(), a.dynamic());
            names.push(n);
        }
        let call = format!("{function}({})", names.join(", "));
        self.engine
            .eval_expression_with_scope::<Dynamic>(&mut scope, &call)
            .map(Value::of)
            .map_err(|e| self.error(&e, false))
    }

    /// Run script text in this scene's state (variables do not outlive it; the scene
    /// does); errors name `name`'s line and column within `source`.
    pub fn run(&mut self, source: &str) -> Result<(), ScriptError> {
        self.engine.run(source).map_err(|e| self.error(&e, true))
    }

    /// Add voxels the host holds as a volume, placed as `load_volume` places a file's
    /// (options `frame`: `"world"` | `"index"`, `origin`, `spacing`); `name` stands for
    /// the data in errors. The grid is shared, not copied, unless the placement moves it.
    pub fn add_source(
        &mut self,
        grid: Arc<Grid>,
        options: Vec<(String, Value)>,
        name: &str,
    ) -> Result<Value, ScriptError> {
        let map = Value::map(options);
        let opts = (|| -> Result<LoadOptions, Fail> {
            let mut o = Opts::new(map, "volume");
            let index_frame = volumes::index_frame(&mut o, "volume")?;
            let spacing = o.vec("spacing")?;
            let origin = o.vec("origin")?;
            o.finish()?;
            Ok(LoadOptions {
                spacing,
                raw: None,
                slice_spacing: None,
                origin,
                frame: if index_frame {
                    Placement::Index
                } else {
                    Placement::Header(self.state.borrow().world)
                },
            })
        })()
        .map_err(|e| self.here(describe(&e)))?;
        let source: Arc<dyn SliceSource> = if load::place(grid.info(), &opts) == grid.info() {
            grid
        } else {
            let moved = load::place_grid(Arc::unwrap_or_clone(grid), &opts, Path::new(name))
                .map_err(|e| self.here(e.to_string()))?;
            Arc::new(moved)
        };
        let mut st = self.state.borrow_mut();
        st.placed = true;
        st.volumes.push(source);
        Ok(Value::Volume(Vol(st.volumes.len() - 1)))
    }

    /// Add a triangle mesh the host holds (`positions`, `triangles` as vertex indices),
    /// placed as `load_mesh` places a file's (options `frame`, `scale`, `rotate`,
    /// `translate`), of `material`.
    pub fn add_mesh(
        &mut self,
        positions: Vec<Vec3>,
        triangles: Vec<[u32; 3]>,
        material: &str,
        options: Vec<(String, Value)>,
        name: &str,
    ) -> Result<Value, ScriptError> {
        let map = Value::map(options);
        geometry::place_mesh(&self.state, "mesh", map, material, name, |_| {
            brewster_geometry::Mesh::new(positions, triangles, None, None)
                .map_err(|e| fail(format!("{name}: {e}")))
        })
        .map(Value::Object)
        .map_err(|e| self.here(describe(&e)))
    }

    /// The frames `render(name)` emitted since the last call, in order.
    pub fn take_frames(&mut self) -> Vec<FrameDesc> {
        std::mem::take(&mut self.state.borrow_mut().frames)
    }

    /// The scene as a frame would see it now (lights defaulted, objects resolved).
    pub fn snapshot(&self) -> Result<Scene, ScriptError> {
        self.state
            .borrow()
            .snapshot()
            .map_err(|e| self.here(describe(&e)))
    }
}
