//! The view: `camera`, `light`, `image`, `logo`.

use super::*;

/// Registers this domain's functions on `e`; they read and write the script's state `st`.
#[allow(clippy::too_many_lines)]
pub(super) fn register_view(e: &mut Engine, st: &Shared) {
    // camera(#{ from, at, up, fov, roll, right, projection: "perspective" | "orthographic", height })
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
        // The projection named, else the one in force; its height given, else kept.
        let ortho = match o.string("projection")?.as_deref() {
            None => matches!(next.projection, Projection::Orthographic { .. }),
            Some("orthographic") => true,
            Some("perspective") => false,
            Some(other) => {
                return Err(fail(format!(
                    "camera: unknown projection {other:?} (known: perspective, orthographic)"
                )))
            }
        };
        next.projection = match (ortho, o.num("height")?, next.projection) {
            (true, Some(height), _) | (true, None, Projection::Orthographic { height }) => {
                Projection::Orthographic { height }
            }
            (true, None, Projection::Perspective) => {
                return Err(fail(
                    "camera: an orthographic camera needs 'height', the world height of the view",
                ))
            }
            (false, None, _) => Projection::Perspective,
            (false, Some(_), _) => {
                return Err(fail(
                    "camera: 'height' is for projection \"orthographic\"; a perspective camera has 'fov'",
                ))
            }
        };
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
}
