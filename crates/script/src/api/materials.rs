//! The scene language's materials: `material(name, #{ … })`, and `material(name)` to
//! name one already made.

use super::*;

/// Registers this domain's functions on `e`; they read and write the script's state `st`.
pub(super) fn register_materials(e: &mut Engine, st: &Shared) {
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
}
