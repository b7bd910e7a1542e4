//! `brewster._brewster`: the native half of the Python package. It renders through the
//! command line's own code (`brewster_cli::embed`: the same option parser, jobs, render
//! loop and pictures as `brewster render`), builds scenes through the scene language's
//! own functions (`brewster_script::Session`), and turns numpy arrays into volumes with
//! the loaders' conversion and placement (`brewster_volume::array`). Rendering releases
//! the GIL. The Python half (`python/brewster`) adds nibabel and SimpleITK, the `Scene`
//! methods, and Jupyter display.

use brewster_cli::embed::{self, Input, Renderers};
use brewster_script::{Limits, Session, Value};
use brewster_volume::array::{array_grid, ArrayGeometry};
use brewster_volume::{Grid, ScalarData, SliceSource, Voxel};
use numpy::ndarray::ArrayViewD;
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyBytes, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use std::path::{Path, PathBuf};
use std::sync::{Arc, LazyLock, Mutex};

pyo3::create_exception!(
    _brewster,
    BrewsterError,
    pyo3::exceptions::PyException,
    "A render failed: the message is the command line's error line."
);
pyo3::create_exception!(
    _brewster,
    ScriptError,
    BrewsterError,
    "A scene script (or a Scene call) failed; `file`, `line` and `column` say where."
);

/// The renderers of this process, one per thread count, shared by every call: their
/// thread pools and prepared volumes are reused (which never changes a pixel).
static RENDERERS: LazyLock<Mutex<Renderers>> = LazyLock::new(Default::default);

/// A Python exception for a failed render: a script error (anywhere in the chain) as
/// `ScriptError` with its place, anything else as `BrewsterError`; the message is the
/// CLI's line (`brewster: error: ` left off).
fn render_error(py: Python<'_>, e: &anyhow::Error) -> PyErr {
    let message = format!("{e:#}");
    match e
        .chain()
        .find_map(|c| c.downcast_ref::<brewster_script::ScriptError>())
    {
        Some(se) => script_error(py, message, se),
        None => BrewsterError::new_err(message),
    }
}

fn script_error(py: Python<'_>, message: String, se: &brewster_script::ScriptError) -> PyErr {
    let err = ScriptError::new_err(message);
    let v = err.value(py);
    let pos = |n: usize| (n > 0).then_some(n);
    // Attributes of a fresh exception object: setting them cannot fail but for memory.
    let _ = v.setattr("file", se.file.to_string_lossy().into_owned());
    let _ = v.setattr("line", pos(se.line));
    let _ = v.setattr("column", pos(se.col));
    err
}

/// A `Scene` call's error: the scene language's message, with the function named.
fn session_error(py: Python<'_>, what: &str, se: &brewster_script::ScriptError) -> PyErr {
    let message = if se.line > 0 {
        se.to_string()
    } else if se.message.starts_with(what) {
        se.message.clone()
    } else {
        format!("{what}: {}", se.message)
    };
    script_error(py, message, se)
}

/// Render options from keyword arguments, as a `--config` file gives them: `None` left
/// out, a list of numbers the comma-separated triple the command line takes (`spacing`,
/// `raw_dims`), other lists the flag repeated.
fn options(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, embed::Value)>> {
    let mut out = Vec::new();
    let Some(kwargs) = kwargs else {
        return Ok(out);
    };
    for (k, v) in kwargs.iter() {
        let key: String = k.extract()?;
        if v.is_none() {
            continue;
        }
        out.push((key.clone(), option_value(&key, &v)?));
    }
    Ok(out)
}

fn option_value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<embed::Value> {
    if v.is_instance_of::<PyBool>() {
        return Ok(embed::Value::Bool(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(embed::Value::Int(v.extract()?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(embed::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(embed::Value::Str(v.extract()?));
    }
    if let Ok(p) = v.extract::<PathBuf>() {
        return Ok(embed::Value::Str(p.to_string_lossy().into_owned()));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<Bound<'_, PyAny>> = v.extract()?;
        let numbers: Option<Vec<String>> = items
            .iter()
            .map(|i| {
                if i.is_instance_of::<PyBool>() {
                    None
                } else if let Ok(n) = i.extract::<i64>() {
                    Some(n.to_string())
                } else {
                    i.extract::<f64>().ok().map(|f| f.to_string())
                }
            })
            .collect();
        return Ok(match numbers {
            Some(n) if !n.is_empty() => embed::Value::Str(n.join(",")),
            _ => embed::Value::List(
                items
                    .iter()
                    .map(|i| option_value(key, i))
                    .collect::<PyResult<_>>()?,
            ),
        });
    }
    if let Ok(f) = v.extract::<f64>() {
        return Ok(embed::Value::Float(f));
    }
    Err(PyTypeError::new_err(format!(
        "option {key}: expected a bool, number, string, path or list, got {}",
        v.get_type().name()?
    )))
}

/// Pictures as `(name, array)` pairs: `(H, W, 3)` RGB or `(H, W)` depth, `uint8` or
/// `uint16` as the PNG would hold them; the pixel buffers move into numpy uncopied.
fn pictures<'py>(py: Python<'py>, images: Vec<embed::Image>) -> PyResult<Bound<'py, PyList>> {
    let list = PyList::empty(py);
    for im in images {
        let (h, w, c) = (im.height as usize, im.width as usize, im.channels as usize);
        let shape: Vec<usize> = if c == 1 { vec![h, w] } else { vec![h, w, c] };
        let array = match im.pixels {
            embed::Pixels::U8(p) => PyArray1::from_vec(py, p).reshape(shape)?.into_any(),
            embed::Pixels::U16(p) => PyArray1::from_vec(py, p).reshape(shape)?.into_any(),
        };
        list.append((im.name, array))?;
    }
    Ok(list)
}

/// Render through the shared renderers with the GIL released.
fn render_images(
    py: Python<'_>,
    input: Input,
    options: Vec<(String, embed::Value)>,
    place: &'static str,
) -> PyResult<Vec<embed::Image>> {
    let result = py.detach(move || {
        let mut r = RENDERERS
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        r.render(input, &options, place)
    });
    result.map_err(|e| render_error(py, &e))
}

/// `brewster render [PATH] [options]` → the pictures it would write, as `(name, array)`.
#[pyfunction]
#[pyo3(signature = (path=None, **kwargs))]
fn render_path<'py>(
    py: Python<'py>,
    path: Option<PathBuf>,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyList>> {
    let input = match path {
        Some(p) => Input::Path(p),
        None => Input::Demo,
    };
    let images = render_images(py, input, options(kwargs)?, "render")?;
    pictures(py, images)
}

/// `brewster render FILE [options]` of a volume file holding `volume`'s voxels.
#[pyfunction]
#[pyo3(signature = (volume, **kwargs))]
fn render_volume<'py>(
    py: Python<'py>,
    volume: &Bound<'py, Volume>,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyList>> {
    let source: Arc<dyn SliceSource> = volume.get().grid.clone();
    let images = render_images(py, Input::Volume(source), options(kwargs)?, "render_volume")?;
    pictures(py, images)
}

/// Drop the renderers kept between calls, with the prepared volumes (blocks, BSP trees,
/// shadow maps) they hold: memory back after a large volume; the next render starts cold.
#[pyfunction]
fn clear_cache(py: Python<'_>) {
    py.detach(|| {
        RENDERERS
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clear();
    });
}

/// An 8- or 16-bit RGB or grey array as PNG bytes (Jupyter's `_repr_png_`).
#[pyfunction]
fn png_bytes<'py>(py: Python<'py>, array: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyBytes>> {
    let shape_err = |s: &[usize]| {
        PyValueError::new_err(format!(
            "png: expected an (H, W, 3) or (H, W) array of uint8 or uint16, got shape {s:?}"
        ))
    };
    let img = if let Ok(a) = array.cast::<PyArrayDyn<u8>>() {
        let a = a.readonly();
        let s = a.shape().to_vec();
        let data: Vec<u8> = a.as_array().iter().copied().collect();
        match s.as_slice() {
            [h, w, 3] => image::RgbImage::from_raw(*w as u32, *h as u32, data).map(Into::into),
            [h, w] => image::GrayImage::from_raw(*w as u32, *h as u32, data).map(Into::into),
            _ => None,
        }
        .ok_or_else(|| shape_err(&s))?
    } else if let Ok(a) = array.cast::<PyArrayDyn<u16>>() {
        let a = a.readonly();
        let s = a.shape().to_vec();
        let data: Vec<u16> = a.as_array().iter().copied().collect();
        match s.as_slice() {
            [h, w, 3] => {
                image::ImageBuffer::<image::Rgb<u16>, _>::from_raw(*w as u32, *h as u32, data)
                    .map(image::DynamicImage::ImageRgb16)
            }
            [h, w] => {
                image::ImageBuffer::<image::Luma<u16>, _>::from_raw(*w as u32, *h as u32, data)
                    .map(image::DynamicImage::ImageLuma16)
            }
            _ => None,
        }
        .ok_or_else(|| shape_err(&s))?
    } else {
        return Err(PyTypeError::new_err(
            "png: expected a uint8 or uint16 numpy array",
        ));
    };
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| BrewsterError::new_err(format!("png: {e}")))?;
    Ok(PyBytes::new(py, &out.into_inner()))
}

/// Voxels with their place in the world: a numpy array indexed `[i, j, k]` (x first)
/// copied once into the renderer's storage, placed by a RAS affine (nibabel's) or by
/// LPS spacing, origin and direction (ITK's).
#[pyclass(module = "brewster", frozen)]
struct Volume {
    grid: Arc<Grid>,
}

/// The grid storage of an array indexed `[i, j, k]`, x fastest, in one pass over it: a
/// Fortran-ordered array (nibabel's, a SimpleITK view's transpose) is read straight
/// through, a C-ordered one (numpy's default) transposed in tiles that stay in cache,
/// anything else element by element.
fn storage<T: Voxel + numpy::Element>(
    a: ArrayViewD<'_, T>,
    scale: Option<(f32, f32)>,
) -> ScalarData {
    let scale = scale.filter(|&s| s != (1.0, 0.0));
    let r = a.view().reversed_axes();
    if let Some(s) = r.as_slice() {
        return ScalarData::from_values(s.iter().copied(), scale);
    }
    if let (Some(c), &[x, y, z]) = (a.as_slice(), a.shape()) {
        return match scale {
            Some(sc) => ScalarData::F32(transpose_c(c, [x, y, z], |v| {
                brewster_volume::rescaled(v, sc)
            })),
            None => T::wrap(transpose_c(c, [x, y, z], Voxel::stored)),
        };
    }
    ScalarData::from_values(r.iter().copied(), scale)
}

/// `src` in C order (index `[i, j, k]`, k fastest) rewritten x fastest through `f`, in
/// 32 × 32 tiles of (i, k) per j, so both sides stay in cache (no crate transposes a
/// strided 3-D array into a converted buffer in one pass).
fn transpose_c<T: Copy, S: Copy + Default>(
    src: &[T],
    [x, y, z]: [usize; 3],
    f: impl Fn(T) -> S,
) -> Vec<S> {
    const TILE: usize = 32;
    let mut out = vec![S::default(); x * y * z];
    for j in 0..y {
        for k0 in (0..z).step_by(TILE) {
            for i0 in (0..x).step_by(TILE) {
                for k in k0..(k0 + TILE).min(z) {
                    let row = &mut out[x * (j + y * k)..][..x];
                    for i in i0..(i0 + TILE).min(x) {
                        row[i] = f(src[k + z * (j + y * i)]);
                    }
                }
            }
        }
    }
    out
}

fn array_storage(
    array: &Bound<'_, PyAny>,
    scale: Option<(f32, f32)>,
) -> PyResult<(Vec<usize>, ScalarData)> {
    macro_rules! try_types {
        ($($t:ty),*) => {$(
            if let Ok(a) = array.cast::<PyArrayDyn<$t>>() {
                let a = a.readonly();
                let shape = a.shape().to_vec();
                return Ok((shape, storage(a.as_array(), scale)));
            }
        )*};
    }
    try_types!(u8, i16, u16, f32, i8, i32, u32, i64, u64, f64, bool);
    let dtype = array
        .getattr("dtype")
        .map(|d| d.to_string())
        .unwrap_or_else(|_| "not an array".into());
    Err(PyTypeError::new_err(format!(
        "volume: expected a numpy array of uint8, int8, int16, uint16, int32, uint32, int64, uint64, float32, float64 or bool in native byte order, got {dtype}"
    )))
}

fn matrix<const R: usize, const C: usize>(
    what: &str,
    v: &Bound<'_, PyAny>,
) -> PyResult<[[f64; C]; R]> {
    let rows: Vec<Vec<f64>> = v
        .call_method0("tolist")
        .unwrap_or_else(|_| v.clone())
        .extract()
        .map_err(|_| PyValueError::new_err(format!("volume: {what} must be numbers")))?;
    let mut m = [[0.0; C]; R];
    if rows.len() < R || rows.iter().take(R).any(|r| r.len() != C) {
        return Err(PyValueError::new_err(format!(
            "volume: {what} must be {R}×{C} (got {} rows)",
            rows.len()
        )));
    }
    for (r, row) in rows.iter().take(R).enumerate() {
        m[r].copy_from_slice(row);
    }
    Ok(m)
}

fn triple(what: &str, v: Option<&Bound<'_, PyAny>>, default: f64) -> PyResult<[f64; 3]> {
    match v {
        None => Ok([default; 3]),
        Some(v) => {
            let t: Vec<f64> = v
                .call_method0("tolist")
                .unwrap_or_else(|_| v.clone())
                .extract()
                .map_err(|_| {
                    PyValueError::new_err(format!("volume: {what} must be three numbers"))
                })?;
            t.try_into().map_err(|t: Vec<f64>| {
                PyValueError::new_err(format!(
                    "volume: {what} must be three numbers, got {}",
                    t.len()
                ))
            })
        }
    }
}

#[pymethods]
impl Volume {
    /// `Volume(array, *, affine=None, spacing=None, origin=None, direction=None,
    /// scale=None, name="array")`: `array` indexed `[i, j, k]`; `affine` a 4×4 (or 3×4)
    /// voxel-to-RAS matrix, or else `spacing`, `origin` (LPS) and a row-major 3×3
    /// `direction` (defaults 1, 0 and the identity); `scale` a `(slope, inter)` pair
    /// applied as a NIfTI file's `scl_slope` and `scl_inter` are.
    #[new]
    #[pyo3(signature = (array, *, affine=None, spacing=None, origin=None, direction=None, scale=None, name="array"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        array: &Bound<'_, PyAny>,
        affine: Option<&Bound<'_, PyAny>>,
        spacing: Option<&Bound<'_, PyAny>>,
        origin: Option<&Bound<'_, PyAny>>,
        direction: Option<&Bound<'_, PyAny>>,
        scale: Option<(f64, f64)>,
        name: &str,
    ) -> PyResult<Volume> {
        let geometry = match affine {
            Some(a) => {
                if spacing.is_some() || origin.is_some() || direction.is_some() {
                    return Err(PyValueError::new_err(
                        "volume: give an affine or spacing/origin/direction, not both",
                    ));
                }
                ArrayGeometry::RasAffine(matrix::<3, 4>("affine", a)?)
            }
            None => ArrayGeometry::Lps {
                spacing: triple("spacing", spacing, 1.0)?,
                origin: triple("origin", origin, 0.0)?,
                direction: match direction {
                    Some(d) => matrix::<3, 3>("direction", d)?,
                    None => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                },
            },
        };
        let scale = scale.and_then(|(s, i)| brewster_volume::load::nifti_scale(s, i));
        let (shape, data) = array_storage(array, scale)?;
        let dims = match shape.as_slice() {
            [x, y, z] => [*x, *y, *z],
            [x, y] => [*x, *y, 1],
            s => {
                return Err(PyValueError::new_err(format!(
                    "volume: expected a 3-D array indexed [i, j, k] (or one 2-D slice), got shape {s:?}"
                )))
            }
        };
        let grid: Grid = py
            .detach(|| array_grid(dims, data, &geometry, Path::new(name)))
            .map_err(|e| BrewsterError::new_err(e.to_string()))?;
        Ok(Volume {
            grid: Arc::new(grid),
        })
    }

    /// Voxel counts along i, j, k.
    #[getter]
    fn dims(&self) -> (usize, usize, usize) {
        let d = self.grid.info().dims;
        (d[0], d[1], d[2])
    }

    /// Voxel spacing along i, j, k.
    #[getter]
    fn spacing(&self) -> (f32, f32, f32) {
        self.grid.info().spacing.into()
    }

    /// World (LPS) position of voxel (0, 0, 0).
    #[getter]
    fn origin(&self) -> (f32, f32, f32) {
        self.grid.info().origin.into()
    }

    /// Row-major direction matrix (its columns the index axes' LPS directions).
    #[getter]
    fn direction(&self) -> [[f32; 3]; 3] {
        self.grid.info().direction.transpose().to_cols_array_2d()
    }

    /// World (LPS) position of a continuous voxel index `(i, j, k)`.
    fn index_to_world(&self, index: (f32, f32, f32)) -> (f32, f32, f32) {
        let i = brewster_math::Vec3::new(index.0, index.1, index.2);
        self.grid.info().index_to_world(i).into()
    }

    fn __repr__(&self) -> String {
        let i = self.grid.info();
        format!(
            "brewster.Volume(dims={:?}, spacing={:?}, origin={:?})",
            i.dims,
            i.spacing.to_array(),
            i.origin.to_array()
        )
    }
}

/// A handle the scene language returns: an object or a volume of a `Scene`.
#[pyclass(module = "brewster", frozen, name = "Handle")]
struct Handle {
    value: Value,
}

#[pymethods]
impl Handle {
    /// `"object"` or `"volume"`.
    #[getter]
    fn kind(&self) -> &'static str {
        match self.value {
            Value::Volume(_) => "volume",
            _ => "object",
        }
    }

    fn __repr__(&self) -> String {
        format!("brewster.Handle({:?})", self.value)
    }
}

fn to_value(v: &Bound<'_, PyAny>) -> PyResult<Value> {
    if v.is_none() {
        return Ok(Value::Unit);
    }
    if let Ok(h) = v.cast::<Handle>() {
        return Ok(h.get().value.clone());
    }
    if v.is_instance_of::<PyBool>() {
        return Ok(Value::Bool(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(Value::Int(v.extract()?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(Value::Str(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        return d
            .iter()
            .map(|(k, v)| Ok((k.extract::<String>()?, to_value(&v)?)))
            .collect::<PyResult<_>>()
            .map(Value::Map);
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<Bound<'_, PyAny>> = v.extract()?;
        return items
            .iter()
            .map(to_value)
            .collect::<PyResult<_>>()
            .map(Value::List);
    }
    if let Ok(p) = v.extract::<PathBuf>() {
        return Ok(Value::Str(p.to_string_lossy().into_owned()));
    }
    // numpy arrays and scalars: as the lists and numbers they hold.
    if let Ok(l) = v.call_method0("tolist") {
        if !l.is(v) {
            return to_value(&l);
        }
    }
    Err(PyTypeError::new_err(format!(
        "expected a number, string, bool, list, dict, path or Handle, got {}",
        v.get_type().name()?
    )))
}

fn from_value<'py>(py: Python<'py>, v: Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Unit => py.None().into_bound(py),
        Value::Bool(b) => PyBool::new(py, b).to_owned().into_any(),
        Value::Int(i) => i.into_pyobject(py)?.into_any(),
        Value::Float(f) => f.into_pyobject(py)?.into_any(),
        Value::Str(s) => s.into_pyobject(py)?.into_any(),
        Value::Vec3(v) => PyTuple::new(py, v)?.into_any(),
        Value::List(l) => {
            let list = PyList::empty(py);
            for x in l {
                list.append(from_value(py, x)?)?;
            }
            list.into_any()
        }
        Value::Map(m) => {
            let d = PyDict::new(py);
            for (k, x) in m {
                d.set_item(k, from_value(py, x)?)?;
            }
            d.into_any()
        }
        h @ (Value::Object(_) | Value::Volume(_)) => {
            Bound::new(py, Handle { value: h })?.into_any()
        }
    })
}

/// The scene language call by call (the `Scene` class's engine). It stays on the thread
/// that made it (the script engine is not thread-safe).
#[pyclass(module = "brewster", unsendable, name = "_Session")]
struct PySession {
    session: Session,
}

#[pymethods]
impl PySession {
    #[new]
    #[pyo3(signature = (name="<scene>", base_dir=None))]
    fn new(name: &str, base_dir: Option<PathBuf>) -> PyResult<PySession> {
        let base = match base_dir {
            Some(b) => b,
            None => std::env::current_dir()
                .map_err(|e| BrewsterError::new_err(format!("the current directory: {e}")))?,
        };
        Ok(PySession {
            session: Session::new(Path::new(name), &base, &Limits::default()),
        })
    }

    /// Call the scene-language function `function` with `args`.
    fn call<'py>(
        &mut self,
        py: Python<'py>,
        function: &str,
        args: Vec<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let args = args.iter().map(to_value).collect::<PyResult<_>>()?;
        let v = self
            .session
            .call(function, args)
            .map_err(|e| session_error(py, function, &e))?;
        from_value(py, v)
    }

    /// Run script text on this scene.
    fn run(&mut self, py: Python<'_>, source: &str) -> PyResult<()> {
        self.session
            .run(source)
            .map_err(|e| script_error(py, e.to_string(), &e))
    }

    /// Add a `Volume`'s voxels to the scene, placed as `load_volume` places a file's.
    #[pyo3(signature = (volume, **kwargs))]
    fn add_volume<'py>(
        &mut self,
        py: Python<'py>,
        volume: &Bound<'py, Volume>,
        kwargs: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let opts = kwargs_values(kwargs)?;
        // The grid is shared with the Volume object, not copied.
        let grid = volume.get().grid.clone();
        let v = self
            .session
            .add_source(grid, opts, "volume")
            .map_err(|e| session_error(py, "volume", &e))?;
        from_value(py, v)
    }

    /// Add a triangle mesh: `vertices` (N, 3) float32, `faces` (M, 3) int64 vertex indices.
    #[pyo3(signature = (vertices, faces, material, **kwargs))]
    fn add_mesh<'py>(
        &mut self,
        py: Python<'py>,
        vertices: numpy::PyReadonlyArray2<'py, f32>,
        faces: numpy::PyReadonlyArray2<'py, i64>,
        material: &str,
        kwargs: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (v, f) = (vertices.as_array(), faces.as_array());
        if v.ncols() != 3 || f.ncols() != 3 {
            return Err(PyValueError::new_err(format!(
                "mesh: vertices must be (N, 3) and faces (M, 3), got {:?} and {:?}",
                v.shape(),
                f.shape()
            )));
        }
        let n = v.nrows() as i64;
        let tris = f
            .rows()
            .into_iter()
            .enumerate()
            .map(|(t, row)| {
                let mut tri = [0u32; 3];
                for (c, &i) in tri.iter_mut().zip(row.iter()) {
                    if !(0..n).contains(&i) {
                        return Err(PyValueError::new_err(format!(
                            "mesh: face {t} names vertex {i}, but there are {n} vertices"
                        )));
                    }
                    *c = i as u32;
                }
                Ok(tri)
            })
            .collect::<PyResult<Vec<_>>>()?;
        let positions = v
            .rows()
            .into_iter()
            .map(|r| brewster_math::Vec3::new(r[0], r[1], r[2]))
            .collect();
        let v = self
            .session
            .add_mesh(positions, tris, material, kwargs_values(kwargs)?, "mesh")
            .map_err(|e| session_error(py, "mesh", &e))?;
        from_value(py, v)
    }

    /// Render the frames `render(name)` emitted since the last call, with `brewster
    /// render`'s options.
    #[pyo3(signature = (**kwargs))]
    fn render_frames<'py>(
        &mut self,
        py: Python<'py>,
        kwargs: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyList>> {
        let frames = self.session.take_frames();
        let images = render_images(py, Input::Frames(frames), options(kwargs)?, "Scene.render")?;
        pictures(py, images)
    }
}

fn kwargs_values(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, Value)>> {
    let mut out = Vec::new();
    if let Some(k) = kwargs {
        for (key, v) in k.iter() {
            if !v.is_none() {
                out.push((key.extract()?, to_value(&v)?));
            }
        }
    }
    Ok(out)
}

/// The module: logging as the binary's (`BREWSTER_LOG`, default warnings, to stderr).
#[pymodule]
fn _brewster(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("BREWSTER_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
    m.add("BrewsterError", m.py().get_type::<BrewsterError>())?;
    m.add("ScriptError", m.py().get_type::<ScriptError>())?;
    m.add("kernels", embed::kernels())?;
    m.add_class::<Volume>()?;
    m.add_class::<Handle>()?;
    m.add_class::<PySession>()?;
    m.add_function(wrap_pyfunction!(render_path, m)?)?;
    m.add_function(wrap_pyfunction!(render_volume, m)?)?;
    m.add_function(wrap_pyfunction!(png_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(clear_cache, m)?)?;
    Ok(())
}
