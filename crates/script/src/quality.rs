//! The scene language's image-quality settings (`set("antialias", …)`, `set("shadows",
//! …)`, …), textures and logo pictures. Values are checked here, with messages that name
//! the setting and what it accepts.

use crate::opts::{fail, Fail, Opts};
use brewster_scene::{
    Antialias, AntialiasMethod, Blend, BoundaryEmphasis, DepthCue, Gradient, Interleave, Picture,
    Settings, ShadowMethod, Texture,
};
use rhai::{Dynamic, Map};
use std::path::Path;
use std::sync::Arc;

/// The settings this module handles.
pub const NAMES: [&str; 10] = [
    "antialias",
    "blend",
    "seed",
    "jitter",
    "preintegration",
    "shadows",
    "depth_cue",
    "interleave",
    "gradient",
    "boundary",
];

/// `false` / `()` turn an optional effect off; a map sets it.
fn map_or_off(v: &Dynamic, what: &str) -> Result<Option<Map>, Fail> {
    if v.is_unit() || v.as_bool() == Ok(false) {
        return Ok(None);
    }
    v.clone().try_cast::<Map>().map(Some).ok_or_else(|| {
        fail(format!(
            "set {what}: expected an option map or false, got {}",
            v.type_name()
        ))
    })
}

/// Apply `set(name, v)` for the quality settings; `Ok(false)` when `name` is not one.
pub fn set(s: &mut Settings, name: &str, v: &Dynamic) -> Result<bool, Fail> {
    match name {
        "antialias" => s.antialias = antialias(v)?,
        "jitter" => {
            s.jitter = v
                .as_bool()
                .map_err(|t| fail(format!("set jitter: expected true or false, got {t}")))?;
        }
        "blend" => {
            let name = v.clone().into_string().map_err(|t| {
                fail(format!(
                    "set blend: expected one of {}, got {t}",
                    Blend::NAMES.join(", ")
                ))
            })?;
            s.blend = name
                .parse::<Blend>()
                .map_err(|e| fail(format!("set blend: {e}")))?;
        }
        "preintegration" => {
            s.preintegration = v.as_bool().map_err(|t| {
                fail(format!(
                    "set preintegration: expected true or false, got {t}"
                ))
            })?;
        }
        "seed" => {
            let x = v
                .as_int()
                .map_err(|t| fail(format!("set seed: expected a whole number, got {t}")))?;
            s.seed = x as u64;
        }
        "shadows" => {
            let mut o = Opts::new(
                map_or_off(v, "shadows")?.ok_or_else(|| {
                    fail("set shadows: expected #{ method, resolution, depth_bins } (lights choose whether they cast shadows)")
                })?,
                "shadows",
            );
            if let Some(m) = o.string("method")? {
                s.shadows.method = m
                    .parse::<ShadowMethod>()
                    .map_err(|e| fail(format!("set shadows: {e}")))?;
            }
            if let Some(r) = o.count("resolution")? {
                if !(8..=8192).contains(&r) {
                    return Err(fail(format!(
                        "shadows resolution {r}: 8 to 8192 texels a side"
                    )));
                }
                s.shadows.resolution = r;
            }
            if let Some(b) = o.count("depth_bins")? {
                if !(2..=4096).contains(&b) {
                    return Err(fail(format!("shadows depth_bins {b}: 2 to 4096")));
                }
                s.shadows.depth_bins = b;
            }
            o.finish()?;
        }
        "depth_cue" => {
            s.depth_cue = match map_or_off(v, "depth_cue")? {
                None => None,
                Some(m) => {
                    let mut o = Opts::new(m, "depth_cue");
                    let near = o
                        .num("near")?
                        .ok_or_else(|| fail("depth_cue needs 'near'"))?;
                    let far = o.num("far")?.ok_or_else(|| fail("depth_cue needs 'far'"))?;
                    let min = o.num("min")?.unwrap_or(0.2);
                    o.finish()?;
                    if far <= near {
                        return Err(fail(format!(
                            "depth_cue: far {far} must exceed near {near}"
                        )));
                    }
                    if !(0.0..=1.0).contains(&min) {
                        return Err(fail(format!("depth_cue min {min}: must be in [0, 1]")));
                    }
                    Some(DepthCue { near, far, min })
                }
            }
        }
        "interleave" => {
            s.interleave = match map_or_off(v, "interleave")? {
                None => None,
                Some(m) => {
                    let mut o = Opts::new(m, "interleave");
                    let every = o.count("every")?.unwrap_or(4);
                    let threshold = o.num("threshold")?.unwrap_or(0.05);
                    o.finish()?;
                    if !(2..=64).contains(&every) {
                        return Err(fail(format!("interleave every {every}: 2 to 64 pixels")));
                    }
                    if threshold.is_nan() || threshold < 0.0 {
                        return Err(fail(format!(
                            "interleave threshold {threshold}: must be ≥ 0"
                        )));
                    }
                    Some(Interleave { every, threshold })
                }
            }
        }
        "gradient" => {
            let g = v
                .clone()
                .into_string()
                .map_err(|t| fail(format!("set gradient: expected a name, got {t}")))?;
            s.gradient = g
                .parse::<Gradient>()
                .map_err(|e| fail(format!("set gradient: {e}")))?;
        }
        "boundary" => {
            s.boundary = match map_or_off(v, "boundary")? {
                None => None,
                Some(m) => {
                    let mut o = Opts::new(m, "boundary");
                    let strength = o.num("strength")?.unwrap_or(1.0);
                    let reference = o
                        .num("reference")?
                        .ok_or_else(|| fail("boundary needs 'reference': the gradient (value change per voxel) that keeps full opacity"))?;
                    o.finish()?;
                    if !(0.0..=1.0).contains(&strength) {
                        return Err(fail(format!(
                            "boundary strength {strength}: must be in [0, 1]"
                        )));
                    }
                    if !(reference > 0.0 && reference.is_finite()) {
                        return Err(fail(format!("boundary reference {reference}: must be > 0")));
                    }
                    Some(BoundaryEmphasis {
                        strength,
                        reference,
                    })
                }
            }
        }
        _ => return Ok(false),
    }
    Ok(true)
}

/// `set("antialias", "none" | #{ method: "jittered", samples } | #{ method: "adaptive",
/// threshold, levels } | #{ method: "subsample", n })`.
fn antialias(v: &Dynamic) -> Result<Antialias, Fail> {
    if v.is_unit() || v.as_bool() == Ok(false) || v.clone().into_string().is_ok_and(|s| s == "none")
    {
        return Ok(Antialias::None);
    }
    let m = v.clone().try_cast::<Map>().ok_or_else(|| {
        fail("set antialias: expected \"none\" or #{ method: \"jittered\" | \"adaptive\" | \"subsample\", … }")
    })?;
    let mut o = Opts::new(m, "antialias");
    let method = match o.string("method")? {
        None => AntialiasMethod::Jittered,
        Some(m) => m
            .parse::<AntialiasMethod>()
            .map_err(|e| fail(format!("set antialias: {e}")))?,
    };
    let aa = match method {
        AntialiasMethod::Jittered => {
            let samples = o.count("samples")?.unwrap_or(16);
            if samples > 1024 {
                return Err(fail(format!("antialias samples {samples}: at most 1024")));
            }
            Antialias::Jittered { samples }
        }
        AntialiasMethod::Adaptive => {
            let threshold = o.num("threshold")?.unwrap_or(0.03);
            let levels = o.count("levels")?.unwrap_or(2);
            if !(threshold >= 0.0 && threshold.is_finite()) {
                return Err(fail(format!(
                    "antialias threshold {threshold}: must be ≥ 0"
                )));
            }
            if levels > 4 {
                return Err(fail(format!("antialias levels {levels}: 1 to 4")));
            }
            Antialias::Adaptive { threshold, levels }
        }
        AntialiasMethod::Subsample => {
            let n = o.count("n")?.unwrap_or(3);
            if n > 32 {
                return Err(fail(format!("antialias n {n}: 1 to 32")));
            }
            Antialias::Subsample { n }
        }
        AntialiasMethod::None => Antialias::None,
    };
    o.finish()?;
    Ok(aa)
}

/// sRGB-encoded channel → linear.
fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Read an image file (PNG, JPEG, TIFF, GIF) into linear RGBA: colour is decoded from
/// sRGB, alpha kept as it is.
pub fn picture(path: &Path) -> Result<Picture, Fail> {
    let img = image::open(path).map_err(|e| fail(format!("{}: {e}", path.display())))?;
    let rgba = img.to_rgba32f();
    let (w, h) = rgba.dimensions();
    if w == 0 || h == 0 {
        return Err(fail(format!("{}: the image is empty", path.display())));
    }
    let texels = rgba
        .pixels()
        .map(|p| {
            [
                srgb_to_linear(p[0]),
                srgb_to_linear(p[1]),
                srgb_to_linear(p[2]),
                p[3].clamp(0.0, 1.0),
            ]
        })
        .collect();
    Ok(Picture {
        name: path.display().to_string(),
        width: w,
        height: h,
        texels,
    })
}

/// A material's `texture` option: an image path, or `#{ checker: squares_per_unit,
/// color }`.
pub fn texture(v: &Dynamic, base: &dyn Fn(&str) -> std::path::PathBuf) -> Result<Texture, Fail> {
    if let Ok(path) = v.clone().into_string() {
        return Ok(Texture::Image(Arc::new(picture(&base(&path))?)));
    }
    let m = v.clone().try_cast::<Map>().ok_or_else(|| {
        fail("material option 'texture': an image path or #{ checker: squares, color: [r, g, b] }")
    })?;
    let mut o = Opts::new(m, "texture");
    let scale = o
        .num("checker")?
        .ok_or_else(|| fail("texture needs 'checker' (squares per unit of u and v)"))?;
    let color = o.vec("color")?.unwrap_or(brewster_math::Vec3::ZERO);
    o.finish()?;
    if !(scale > 0.0 && scale.is_finite()) {
        return Err(fail(format!("texture checker {scale}: must be > 0")));
    }
    Ok(Texture::Checker { scale, color })
}
