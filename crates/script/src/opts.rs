//! Reading Rhai values: numbers (integers or floats), vectors (`[x, y, z]` or `vec3`),
//! and option maps that reject keys they do not know (a typo is an error, not a silent
//! default).

use brewster_math::Vec3;
use rhai::{Dynamic, EvalAltResult, Map};

/// A script-level error.
pub type Fail = Box<EvalAltResult>;

/// An error with a message.
pub fn fail(msg: impl Into<String>) -> Fail {
    msg.into().into()
}

/// A number from an integer or a float.
pub fn num(d: &Dynamic, what: &str) -> Result<f64, Fail> {
    if let Ok(f) = d.as_float() {
        return Ok(f);
    }
    if let Ok(i) = d.as_int() {
        return Ok(i as f64);
    }
    Err(fail(format!(
        "{what}: expected a number, got {}",
        d.type_name()
    )))
}

/// A finite number.
pub fn finite(d: &Dynamic, what: &str) -> Result<f32, Fail> {
    let v = num(d, what)?;
    if v.is_finite() {
        Ok(v as f32)
    } else {
        Err(fail(format!("{what}: {v} is not a finite number")))
    }
}

/// A vector from `[x, y, z]` or a `vec3`.
pub fn vec3(d: &Dynamic, what: &str) -> Result<Vec3, Fail> {
    if let Some(v) = d.clone().try_cast::<Vec3>() {
        return Ok(v);
    }
    if let Some(a) = d.read_lock::<rhai::Array>() {
        if a.len() == 3 {
            let x = finite(&a[0], what)?;
            let y = finite(&a[1], what)?;
            let z = finite(&a[2], what)?;
            return Ok(Vec3::new(x, y, z));
        }
        return Err(fail(format!(
            "{what}: expected three numbers, got {}",
            a.len()
        )));
    }
    Err(fail(format!(
        "{what}: expected [x, y, z] or vec3(x, y, z), got {}",
        d.type_name()
    )))
}

/// An option map being read; `finish` rejects keys nobody asked for.
pub struct Opts {
    map: Map,
    what: &'static str,
    known: Vec<&'static str>,
}

impl Opts {
    /// Wrap `map`, the options of `what`.
    pub fn new(map: Map, what: &'static str) -> Opts {
        Opts {
            map,
            what,
            known: Vec::new(),
        }
    }

    fn take(&mut self, key: &'static str) -> Option<Dynamic> {
        self.known.push(key);
        self.map.remove(key)
    }

    fn name(&self, key: &str) -> String {
        format!("{} option '{key}'", self.what)
    }

    /// A number option.
    pub fn num(&mut self, key: &'static str) -> Result<Option<f32>, Fail> {
        let n = self.name(key);
        self.take(key).map(|d| finite(&d, &n)).transpose()
    }

    /// A vector option.
    pub fn vec(&mut self, key: &'static str) -> Result<Option<Vec3>, Fail> {
        let n = self.name(key);
        self.take(key).map(|d| vec3(&d, &n)).transpose()
    }

    /// A string option.
    pub fn string(&mut self, key: &'static str) -> Result<Option<String>, Fail> {
        let n = self.name(key);
        self.take(key)
            .map(|d| {
                d.into_string()
                    .map_err(|t| fail(format!("{n}: expected a string, got {t}")))
            })
            .transpose()
    }

    /// A boolean option.
    pub fn bool(&mut self, key: &'static str) -> Result<Option<bool>, Fail> {
        let n = self.name(key);
        self.take(key)
            .map(|d| {
                d.as_bool()
                    .map_err(|t| fail(format!("{n}: expected true or false, got {t}")))
            })
            .transpose()
    }

    /// A positive whole number option.
    pub fn count(&mut self, key: &'static str) -> Result<Option<u32>, Fail> {
        let n = self.name(key);
        match self.take(key) {
            None => Ok(None),
            Some(d) => {
                let v = num(&d, &n)?;
                if v >= 1.0 && v <= u32::MAX as f64 && v.fract() == 0.0 {
                    Ok(Some(v as u32))
                } else {
                    Err(fail(format!(
                        "{n}: expected a whole number of at least 1, got {v}"
                    )))
                }
            }
        }
    }

    /// A raw value.
    pub fn any(&mut self, key: &'static str) -> Option<Dynamic> {
        self.take(key)
    }

    /// Reject unknown keys.
    pub fn finish(self) -> Result<(), Fail> {
        if let Some(k) = self.map.keys().next() {
            let mut known = self.known.clone();
            known.sort_unstable();
            known.dedup();
            return Err(fail(format!(
                "unknown {} option '{k}' (known: {})",
                self.what,
                known.join(", ")
            )));
        }
        Ok(())
    }
}
