//! The scene language: every function, CSG on rays, errors with their position, sandbox.

use brewster_math::{Ray, Vec3};
use brewster_scene::{LightKind, Role, Shading};
use brewster_script::{run_source, Limits, Program, ScriptError};
use std::path::Path;

fn run(src: &str) -> Result<Program, ScriptError> {
    run_source(
        src,
        Path::new("test.rhai"),
        Path::new(env!("CARGO_MANIFEST_DIR")),
        &Limits::default(),
    )
}

fn ok(src: &str) -> Program {
    run(src).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn materials_shapes_camera_lights_image_and_settings() {
    let p = ok(r#"
        material("skin", #{ color: [0.9, 0.7, 0.6], opacity: 0.2, shading: "none", unit_distance: 2 });
        material("steel", #{ color: vec3(0.7, 0.7, 0.8), opacity: 1, specular: 0.8, shininess: 60 });
        sphere([0, 0, 0], 10, "steel");
        box([-1, -1, -1], [1, 2, 3], "steel");
        cylinder([0, 0, 0], [0, 0, 5], 1.5, "skin");
        triangle([0, 0, 0], [1, 0, 0], [0, 1, 0], "skin");
        polygon([[0, 0, 0], [4, 0, 0], [4, 1, 0], [1, 1, 0], [1, 4, 0], [0, 4, 0]], "skin");
        camera(#{ from: [0, -300, 20], at: [0, 0, 0], up: [0, 0, 1], fov: 40, roll: 5 });
        light(#{ dir: [1, 1, -1], color: [1, 0.9, 0.8], intensity: 2 });
        light(#{ position: [0, -100, 100] });
        light(#{ headlight: true, shadows: true });
        image(#{ width: 64, height: 48, background: [0.1, 0.1, 0.2] });
        set("step", 0.25);
        set("transparency_limit", 0.01);
        set("encoding", "linear");
        render("one");
    "#);
    assert_eq!(p.frames.len(), 1);
    let s = &p.frames[0].scene;
    let skin = s.materials.get(s.materials.id("skin").unwrap());
    assert_eq!(skin.color, Vec3::new(0.9, 0.7, 0.6));
    assert_eq!(
        (skin.opacity, skin.unit_distance, skin.shading),
        (0.2, 2.0, Shading::None)
    );
    assert_eq!(
        s.materials.get(s.materials.id("steel").unwrap()).shininess,
        60.0
    );
    assert_eq!(s.objects.len(), 5);
    assert_eq!(s.camera.fov_deg, 40.0);
    assert_eq!(s.camera.roll_deg, 5.0);
    assert_eq!(s.camera.from, Vec3::new(0.0, -300.0, 20.0));
    assert_eq!(s.lights.len(), 3);
    assert!(matches!(s.lights[0].kind, LightKind::Directional { .. }));
    assert_eq!(s.lights[0].intensity, 2.0);
    assert!(matches!(s.lights[1].kind, LightKind::Point { .. }));
    assert!(s.lights[2].shadows);
    assert_eq!((s.settings.width, s.settings.height), (64, 48));
    assert_eq!(s.settings.step, 0.25);
    assert_eq!(s.settings.min_transmittance, 0.01);
    assert_eq!(s.settings.encoding, brewster_scene::Encoding::Linear);
}

#[test]
fn defaults_a_headlight_when_no_light_is_given() {
    let p = ok(r#"material("m", #{}); sphere([0,0,0], 1, "m"); render("f");"#);
    assert!(matches!(
        p.frames[0].scene.lights[0].kind,
        LightKind::Headlight
    ));
    assert_eq!(p.frames[0].scene.settings.width, 512);
}

fn intervals(p: &Program, ray: Ray) -> Vec<(f32, f32)> {
    let mut out = Vec::new();
    p.frames[0].scene.objects[0]
        .object
        .intervals(&ray, &mut out);
    out
}

#[test]
fn csg_operations_replace_their_operands_and_give_hand_computed_intervals() {
    let along_x = Ray::new(Vec3::new(-20.0, 0.0, 0.0), Vec3::X);
    let base = r#"material("m", #{}); let a = sphere([0, 0, 0], 5, "m"); let b = box([-1, -10, -10], [1, 10, 10], "m");"#;
    for (op, expect) in [
        ("union", vec![(15.0, 25.0)]),
        ("intersection", vec![(19.0, 21.0)]),
        ("difference", vec![(15.0, 19.0), (21.0, 25.0)]),
    ] {
        let p = ok(&format!("{base} {op}(a, b); render(\"f\");"));
        assert_eq!(
            p.frames[0].scene.objects.len(),
            1,
            "{op} replaces its operands"
        );
        assert_eq!(intervals(&p, along_x), expect, "{op}");
    }
    // Cylinder minus sphere, through the axis.
    let p = ok(
        r#"material("m", #{}); let c = cylinder([0,0,-10], [0,0,10], 3, "m"); let s = sphere([0,0,0], 5, "m");
                  difference(c, s); render("f");"#,
    );
    assert_eq!(
        intervals(&p, Ray::new(Vec3::new(0.0, 0.0, -20.0), Vec3::Z)),
        vec![(10.0, 15.0), (25.0, 30.0)]
    );
    // An operand cannot be used twice.
    let e = run(
        r#"material("m", #{}); let a = sphere([0,0,0], 1, "m"); let b = sphere([1,0,0], 1, "m");
                   let c = union(a, b); union(a, c);"#,
    )
    .unwrap_err();
    assert!(e.message.contains("already combined"), "{e}");
    let e = run(r#"material("m", #{}); let a = sphere([0,0,0], 1, "m"); let t = triangle([0,0,0],[1,0,0],[0,1,0],"m"); union(a, t);"#).unwrap_err();
    assert!(e.message.contains("closed solids"), "{e}");
}

#[test]
fn cutting_objects_keep_allowed_materials() {
    let p = ok(r#"
        material("brain", #{}); material("bone", #{}); material("glass", #{ opacity: 0.3 });
        cutting(sphere([0, 0, 0], 20, "glass"), #{ allow: ["brain"], visible: true });
        render("f");
    "#);
    let s = &p.frames[0].scene;
    match &s.objects[0].role {
        Role::Cutting { allow, visible } => {
            assert_eq!(allow, &vec![s.materials.id("brain").unwrap()]);
            assert!(*visible);
        }
        r => panic!("{r:?}"),
    }
}

#[test]
fn volumes_load_classify_by_ranges_and_by_labels() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/itk");
    assert!(data.exists(), "run scripts/fetch-sample-data.sh");
    let p = ok(&format!(
        r#"
        material("tissue", #{{ opacity: 0.05 }}); material("dense", #{{ opacity: 0.5 }});
        let v = load_volume("{0}/KmeansTest_T1UCharRaw.nii.gz");
        classify(v, [#{{ from: 40, to: 90, material: "tissue" }}, #{{ from: 90, material: "dense" }}]);
        set("interpolation", "nearest");
        render("ranges");
        let l = load_volume("{0}/KmeansTest_T1KmeansPrelimSegmentation.nii.gz", #{{ spacing: [2, 2, 3] }});
        classify(v, l, #{{ "5": "tissue", "6": "dense" }});
        render("labels");
        "#,
        data.display()
    ));
    let a = p.frames[0].scene.volume.as_ref().unwrap();
    assert_eq!(a.source.info().dims, [128, 128, 62]);
    assert_eq!(a.classification.material(50.0), 1);
    assert_eq!(a.classification.material(200.0), 2);
    assert_eq!(a.interpolation, brewster_scene::Interpolation::Nearest);
    let b = p.frames[1].scene.volume.as_ref().unwrap();
    assert!(b.labels.is_some());
    assert_eq!(b.classification.material(5.0), 1);
    assert_eq!(b.classification.material(4.0), 0);
}

#[test]
fn phantom_meshes_and_relative_paths() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("tri.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n",
    )
    .unwrap();
    let src = r#"
        material("m", #{});
        let v = phantom_head(#{ dims: [24, 28, 30], spacing: 8 });
        classify(v, [#{ from: 40, to: 256, material: "m" }]);
        load_mesh("tri.obj", "m");
        render("f");
    "#;
    let p = run_source(
        src,
        &dir.path().join("s.rhai"),
        dir.path(),
        &Limits::default(),
    )
    .unwrap();
    let s = &p.frames[0].scene;
    assert_eq!(s.volume.as_ref().unwrap().source.info().dims, [24, 28, 30]);
    assert_eq!(s.objects.len(), 1);
    let e = run_source(
        r#"material("m", #{}); load_mesh("missing.stl", "m");"#,
        &dir.path().join("s.rhai"),
        dir.path(),
        &Limits::default(),
    )
    .unwrap_err();
    assert!(e.message.contains("missing.stl"), "{e}");
}

#[test]
fn loops_emit_animation_frames_with_orbit_and_lerp() {
    let p = ok(r#"
        material("m", #{}); sphere([0,0,0], 10, "m");
        for i in 0..36 {
            camera(#{ from: orbit([0, 0, 0], 300, i * 10, 50), at: [0, 0, 0] });
            image(#{ width: 8 + i, height: 8 });
            render(`frame-${i}`);
        }
        let x = lerp(2, 4, 0.25);
        if x != 2.5 { throw "lerp"; }
        let v = lerp(vec3(0, 0, 0), [10, 20, 30], 0.5);
        if v.y != 10.0 { throw "lerp vec3"; }
    "#);
    assert_eq!(p.frames.len(), 36);
    assert_eq!(p.frames[3].name, "frame-3");
    assert_eq!(p.frames[3].index, 3);
    assert_eq!(p.frames[35].scene.settings.width, 43);
    let f0 = p.frames[0].scene.camera.from;
    assert!((f0 - Vec3::new(0.0, -300.0, 50.0)).length() < 1e-3, "{f0}");
    let f9 = p.frames[9].scene.camera.from;
    assert!((f9 - Vec3::new(300.0, 0.0, 50.0)).length() < 1e-2, "{f9}");
}

#[test]
fn stereo_settings_travel_with_frames() {
    let p = ok(r#"material("m", #{}); sphere([0,0,0], 1, "m");
                  stereo(#{ eye_distance: 6.5, viewing_distance: 60, screen_width: 50, object_distance: 5, mode: "anaglyph-dubois" });
                  render("s"); stereo(false); render("m");"#);
    let st = p.frames[0].stereo.as_ref().unwrap();
    assert_eq!((st.eye_distance, st.mode.name()), (6.5, "anaglyph-dubois"));
    assert!(p.frames[1].stereo.is_none());
}

#[test]
fn errors_report_line_and_column() {
    let e = run("material(\"m\", #{});\n\nsphere([0, 0, 0], 5, \"nope\");\n").unwrap_err();
    assert_eq!((e.line, e.col), (3, 1), "{e}");
    assert!(e.message.contains("unknown material 'nope'"), "{e}");
    assert!(e.to_string().starts_with("test.rhai:3:1: "), "{e}");
    let e = run("let a = 1;\ncamera(#{ form: [0, 0, 1] });").unwrap_err();
    assert_eq!(e.line, 2);
    assert!(e.message.contains("unknown camera option 'form'"), "{e}");
    let e = run("let x = ;").unwrap_err();
    assert_eq!(e.line, 1);
    assert!(e.col > 0);
    let e = run("material(\"m\", #{});\n  render(\"bad/name\");").unwrap_err();
    assert_eq!((e.line, e.col), (2, 3), "{e}");
    let e = run("camera(#{ from: [0, 0, 0], at: [0, 0, 0] });").unwrap_err();
    assert!(e.message.contains("camera"), "{e}");
    let e = run(r#"set("step", -1);"#).unwrap_err();
    assert!(e.message.contains("positive"), "{e}");
}

#[test]
fn sandbox_stops_endless_loops_and_runaway_allocation() {
    let limits = Limits {
        max_operations: 100_000,
        ..Limits::default()
    };
    let e = run_source(
        "let i = 0; loop { i += 1; }",
        Path::new("loop.rhai"),
        Path::new("."),
        &limits,
    )
    .unwrap_err();
    assert!(e.message.contains("operation limit"), "{e}");
    assert_eq!(e.line, 1);
    let e = run("let a = []; loop { a.push(1); a += a; }").unwrap_err();
    assert!(
        e.message.contains("limit") || e.message.contains("too"),
        "{e}"
    );
    let e = run("fn f(n) { f(n + 1) } f(0);").unwrap_err();
    assert!(
        e.message.contains("nested") || e.message.contains("deep"),
        "{e}"
    );
}

#[test]
fn transfer_functions_clip_planes_origins_and_quality_settings() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/itk");
    let p = ok(&format!(
        r#"
        material("tissue", #{{ specular: 0.4, texture: #{{ checker: 4, color: [0, 0, 1] }} }});
        let v = load_volume("{0}/KmeansTest_T1UCharRaw.nii.gz", #{{ origin: [0, 0, 0] }});
        transfer(v, #{{ opacity: [[0, 0], [40, 0], [90, 0.3]], color: [[0, [1, 0, 0]], [255, [0, 0, 1]]],
                       unit_distance: 2, material: "tissue" }});
        clip_plane([0, 0, 50], [0, 0, -1]);
        set("antialias", #{{ method: "adaptive", threshold: 0.05, levels: 3 }});
        set("shadows", #{{ method: "rays" }});
        set("depth_cue", #{{ near: 100, far: 400 }});
        set("gradient", "sobel");
        set("interpolation", "cubic");
        set("boundary", #{{ reference: 8 }});
        render("tf");
        "#,
        data.display()
    ));
    let s = &p.frames[0].scene;
    let v = s.volume.as_ref().unwrap();
    assert_eq!(v.source.info().origin, Vec3::ZERO);
    let tf = v
        .classification
        .transfer_function()
        .expect("a transfer function");
    assert_eq!(tf.unit_distance, 2.0);
    assert!((tf.opacity_at(65.0) - 0.15).abs() < 1e-6);
    assert_eq!(tf.color_at(127.5), [0.5, 0.0, 0.5]);
    // Below 40 the volume is empty; above, the named material gives the shading.
    assert_eq!(v.classification.material(20.0), 0);
    assert_eq!(
        v.classification.material(60.0),
        s.materials.id("tissue").unwrap()
    );
    assert_eq!(v.interpolation, brewster_scene::Interpolation::Cubic);
    // The clip plane removes z > 50 from volume and geometry: nothing is allowed there.
    let clip = s.objects.last().unwrap();
    assert_eq!(
        clip.role,
        Role::Cutting {
            allow: vec![],
            visible: false
        }
    );
    let mut iv = Vec::new();
    clip.object
        .intervals(&Ray::new(Vec3::new(0.0, 0.0, 0.0), Vec3::Z), &mut iv);
    assert_eq!(iv.len(), 1);
    assert!((iv[0].0 - 50.0).abs() < 1e-4 && iv[0].1.is_infinite());
    let st = &s.settings;
    assert_eq!(
        st.antialias,
        brewster_scene::Antialias::Adaptive {
            threshold: 0.05,
            levels: 3
        }
    );
    assert_eq!(st.shadows.method, brewster_scene::ShadowMethod::Rays);
    assert_eq!(st.depth_cue.unwrap().min, 0.2);
    assert_eq!(st.gradient, brewster_scene::Gradient::Sobel);
    assert_eq!(st.boundary.unwrap().reference, 8.0);
    assert!(s
        .materials
        .get(s.materials.id("tissue").unwrap())
        .texture
        .is_some());
    // Bad values name the setting.
    for (src, want) in [
        (
            r#"set("antialias", #{ method: "fancy" });"#,
            "anti-aliasing method \"fancy\" (known: none, jittered, adaptive, subsample)",
        ),
        (
            r#"set("shadows", #{ resolution: 3 });"#,
            "shadows resolution",
        ),
        (r#"set("depth_cue", #{ near: 5, far: 1 });"#, "far"),
        (r#"set("gradient", "best");"#, "set gradient"),
        (
            r#"camera(#{ projection: "orthographic" });"#,
            "orthographic camera needs 'height'",
        ),
        (
            r#"camera(#{ projection: "fisheye" });"#,
            "unknown projection \"fisheye\" (known: perspective, orthographic)",
        ),
        (
            r#"camera(#{ projection: "orthographic", height: -3 });"#,
            "orthographic view height -3 must be a positive number",
        ),
        (r#"clip_plane([0, 0, 0], [0, 0, 0]);"#, "clip_plane normal"),
        (
            r#"let v = phantom_head(#{ dims: [8, 8, 8] }); transfer(v, #{ opacity: [[10, 2]], color: [[0, [1, 1, 1]]] });"#,
            "opacity",
        ),
    ] {
        let e = run(src).unwrap_err();
        assert!(e.message.contains(want), "{src}: {e}");
    }
}

fn coords(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../volume/tests/data/coords")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

#[test]
fn volumes_and_meshes_are_placed_in_the_scenes_world_frame() {
    let f = coords("nifti1-qform.nii");
    let place = |world: &str, frame: &str| {
        let p = ok(&format!(
            r#"set("world", "{world}"); let v = load_volume("{f}"{frame}); preset(v, "mr-default"); render("a");"#
        ));
        p.frames[0].scene.volume.as_ref().unwrap().source.info()
    };
    let (lps, ras, index) = (
        place("lps", ""),
        place("ras", ""),
        place("lps", r#", #{ frame: "index" }"#),
    );
    assert_eq!(ras.origin, lps.origin * Vec3::new(-1.0, -1.0, 1.0));
    assert_eq!(index.origin, Vec3::ZERO);
    assert_eq!(index.direction, brewster_math::Mat3::IDENTITY);
    // A mesh file in RAS lands mirrored in x and y in an LPS scene.
    let mesh = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/assets/screw.obj");
    let bounds = |frame: &str| {
        let p = ok(&format!(
            r#"material("m", #{{}}); load_mesh("{}", "m", #{{ frame: "{frame}" }}); render("a");"#,
            mesh.display()
        ));
        p.frames[0].scene.objects[0].object.bounds()
    };
    let (a, b) = (bounds("lps"), bounds("ras"));
    assert!((a.min.x + b.max.x).abs() < 1e-4 && (a.min.y + b.max.y).abs() < 1e-4);
    assert_eq!(a.min.z, b.min.z);
}

#[test]
fn frames_and_presets_refuse_unknown_names_and_late_world_changes() {
    let f = coords("nifti1-qform.nii");
    for (src, says) in [
        (
            format!(r#"let v = load_volume("{f}"); set("world", "ras");"#),
            "before the first load_volume",
        ),
        (
            format!(r#"let v = load_volume("{f}", #{{ frame: "voxel" }});"#),
            "\"index\"",
        ),
        (
            format!(r#"let v = load_volume("{f}"); preset(v, "bone");"#),
            "ct-bone, ct-soft-tissue",
        ),
        (r#"set("world", "xyz");"#.to_string(), "lps, ras"),
        (
            r#"material("m", #{}); load_mesh("x.obj", "m", #{ frame: "abc" });"#.to_string(),
            "lps, ras",
        ),
    ] {
        let e = run(&src).unwrap_err().to_string();
        assert!(e.contains(says), "{src}: {e}");
        assert!(e.starts_with("test.rhai:1:"), "{e}");
    }
}
