//! Geometry: shapes, meshes, CSG, cutting objects and clip planes.

use super::*;

/// Registers this domain's functions on `e`; they read and write the script's state `st`.
#[allow(clippy::too_many_lines)]
pub(super) fn register_geometry(e: &mut Engine, st: &Shared) {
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
        let p = s.borrow().path(path);
        place_mesh(&s, "load_mesh", o, m, &p.display().to_string(), |_| {
            brewster_geometry::load_mesh(&p).map_err(|e| fail(e.to_string()))
        })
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
}

/// Add a triangle mesh to the scene as `load_mesh` places one: its coordinates in the
/// option `frame` (`"lps"` or `"ras"`, default the world's), converted into the world
/// frame, then scaled, rotated about x, y, z (degrees) and translated. `make` builds the
/// mesh once the options have been checked; `what` names the function and `source` the
/// mesh in errors.
pub(super) fn place_mesh(
    s: &Shared,
    what: &'static str,
    o: Map,
    material: &str,
    source: &str,
    make: impl FnOnce(&Shared) -> Result<brewster_geometry::Mesh, Fail>,
) -> Result<Obj, Fail> {
    let mut o = Opts::new(o, what);
    let world = s.borrow().world;
    let frame = match o.string("frame")? {
        None => world,
        Some(f) => f
            .parse::<WorldFrame>()
            .map_err(|e| fail(format!("{what} frame: {e}")))?,
    };
    let scale = o.num("scale")?.unwrap_or(1.0);
    let rot = o.vec("rotate")?.unwrap_or(Vec3::ZERO);
    let tr = o.vec("translate")?.unwrap_or(Vec3::ZERO);
    o.finish()?;
    if scale <= 0.0 {
        return Err(fail(format!("{what} option 'scale' must be positive")));
    }
    let mesh = make(s)?;
    let t = Mat4::from_translation(tr)
        * Mat4::from_rotation_z(rot.z.to_radians())
        * Mat4::from_rotation_y(rot.y.to_radians())
        * Mat4::from_rotation_x(rot.x.to_radians())
        * Mat4::from_scale(Vec3::splat(scale))
        * world.from_frame(frame).matrix();
    s.borrow_mut().placed = true;
    let mesh = mesh
        .transformed(t)
        .map_err(|e| fail(format!("{source}: {e}")))?;
    s.borrow_mut().add(Arc::new(mesh), material)
}
