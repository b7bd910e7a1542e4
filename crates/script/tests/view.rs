//! Saved views (`render_view`): the script `SavedView::to_script` writes gives back the
//! frame `SavedView::apply` made, to the bit, and bad views fail with their place.

use brewster_math::Vec3;
use brewster_scene::{Antialias, Transfer};
use brewster_script::{run_source, Limits, MaterialEdit, SavedView, ViewClip, ViewInput};
use proptest::prelude::*;
use std::path::Path;

/// The demo's view and frame (made once: the phantom takes a while).
fn demo_view() -> (SavedView, brewster_script::FrameDesc) {
    static BASE: std::sync::OnceLock<brewster_script::FrameDesc> = std::sync::OnceLock::new();
    let input = ViewInput {
        path: None,
        frame: 0,
        preset: None,
        side: None,
    };
    let base = BASE
        .get_or_init(|| SavedView::base(&input, &Limits::default()).expect("the demo loads"))
        .clone();
    (SavedView::of(input, &base), base)
}

fn run(text: &str) -> Result<brewster_script::Program, brewster_script::ScriptError> {
    run_source(
        text,
        Path::new("saved.rhai"),
        Path::new("."),
        &Limits::default(),
    )
}

/// The parts of a frame a view changes, for comparison (a scene holds shapes as trait
/// objects, which do not compare).
fn summary(f: &brewster_script::FrameDesc) -> String {
    let s = &f.scene;
    format!(
        "{} {:?} {:?} {:?} {:?} {:?} {:?}",
        f.name,
        s.settings,
        s.camera,
        s.lights,
        s.volume.as_ref().map(|v| v.classification.clone()),
        s.materials
            .iter()
            .map(|m| (m.name.clone(), m.opacity))
            .collect::<Vec<_>>(),
        (s.objects.len(), f.stereo.as_ref().map(|d| d.mode))
    )
}

#[test]
fn an_unchanged_view_of_the_demo_is_the_demo() {
    let (view, base) = demo_view();
    let frame = view.apply(&base).unwrap();
    let mut expected = base.clone();
    expected.name = "view".into();
    assert_eq!(summary(&frame), summary(&expected));
    let program = run(&view.to_script("saved")).unwrap();
    assert_eq!(program.frames.len(), 1);
    assert_eq!(summary(&program.frames[0]), summary(&expected));
}

fn finite() -> impl Strategy<Value = f32> {
    prop_oneof![
        -1.0e4f32..1.0e4,
        -1.0f32..1.0,
        Just(0.1f32),
        Just(1.0 / 3.0)
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]

    #[test]
    fn every_change_comes_back_from_the_saved_script_exactly(
        from in (finite(), finite(), finite()),
        fov in 1.0f32..120.0,
        step in 0.01f32..4.0,
        w in 1u32..2000,
        h in 1u32..2000,
        ortho in proptest::option::of(1.0f32..1000.0),
        light in proptest::option::of((finite(), finite(), -1.0f32..-0.01)),
        tf in proptest::option::of((finite(), 0.0f32..1.0, 0.0f32..1.0)),
        clip in proptest::option::of((finite(), finite(), finite())),
        flags in any::<(bool, bool, bool, bool, bool)>(),
        opacity in 0.0f32..1.0,
        blend in prop_oneof![Just("composite"), Just("mip"), Just("minip"), Just("average")],
    ) {
        let (mut view, base) = demo_view();
        view.camera.from = Vec3::new(from.0, from.1 - 3000.0, from.2);
        view.camera.fov = fov;
        view.camera.height = ortho;
        view.step = step;
        view.width = w;
        view.height = h;
        view.light = light.map(|(x, y, z)| Vec3::new(x, y, z));
        view.transfer = tf.map(|(v, o, c)| Transfer {
            opacity: vec![(v, 0.0), (v + 100.0, o)],
            color: vec![(v, [c, 0.5, 1.0 - c])],
            unit_distance: 1.0 + c,
        });
        view.clip = clip.map(|(x, y, z)| ViewClip { point: Vec3::new(x, y, z), normal: Vec3::new(0.3, -0.2, 1.0) });
        (view.jitter, view.preintegration, view.shadows, view.stereo) = (flags.0, flags.1, flags.2, flags.3);
        view.antialias = if flags.4 { Antialias::Jittered { samples: 4 } } else { Antialias::Subsample { n: 2 } };
        view.blend = blend.to_owned();
        view.materials = vec![
            MaterialEdit { name: "skin".into(), visible: flags.4, opacity: Some(opacity) },
            MaterialEdit { name: "probe".into(), visible: false, opacity: None },
        ];
        let direct = view.apply(&base).unwrap();
        let text = view.to_script("a view");
        let saved = run(&text).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        prop_assert_eq!(summary(&saved.frames[0]), summary(&direct));
    }
}

#[test]
fn a_bad_view_names_the_script_line_and_the_cause() {
    let (view, _) = demo_view();
    let text = view.to_script("x").replace("jitter:", "jiter:");
    let e = run(&text).unwrap_err();
    assert!(e.line > 0, "{e}");
    assert!(e.message.contains("jiter"), "{e}");

    let text = view.to_script("x").replace("step: 0.5", "step: -1.0");
    let e = run(&text).unwrap_err();
    assert!(e.message.contains("step -1"), "{e}");

    let mut missing = view.clone();
    missing.input.path = Some("/nonexistent/scene.rhai".into());
    let e = run(&missing.to_script("x")).unwrap_err();
    assert!(e.message.contains("/nonexistent/scene.rhai"), "{e}");

    let mut unknown = view.clone();
    unknown.materials = vec![MaterialEdit {
        name: "marble".into(),
        visible: false,
        opacity: None,
    }];
    let e = run(&unknown.to_script("x")).unwrap_err();
    assert!(e.message.contains("unknown material 'marble'"), "{e}");
}

#[test]
fn a_view_of_a_script_frame_takes_that_frame() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("two.rhai");
    std::fs::write(
        &script,
        "let v = phantom_head(#{ dims: [24, 24, 24], spacing: 8 });\n\
         material(\"skin\", #{ color: [1, 0.8, 0.7], opacity: 0.2 });\n\
         classify(v, [#{ from: 20, to: 255, material: \"skin\" }]);\n\
         image(#{ width: 32, height: 24 });\n\
         camera(#{ from: [0, -500, 0], at: [0, 0, 0] }); render(\"a\");\n\
         camera(#{ from: [500, 0, 0], at: [0, 0, 0] }); render(\"b\");\n",
    )
    .unwrap();
    let input = ViewInput {
        path: Some(script.clone()),
        frame: 1,
        preset: None,
        side: None,
    };
    let base = SavedView::base(&input, &Limits::default()).unwrap();
    assert_eq!(base.name, "b");
    assert_eq!(base.scene.camera.from, Vec3::new(500.0, 0.0, 0.0));
    let view = SavedView::of(input, &base);
    let saved = run(&view.to_script("x")).unwrap();
    assert_eq!(
        saved.frames[0].scene.camera.from,
        Vec3::new(500.0, 0.0, 0.0)
    );
    assert_eq!(saved.frames[0].scene.settings.width, 32);
    // A view of a script that renders a view of itself ends.
    let selfish = dir.path().join("self.rhai");
    let mut me = view.clone();
    me.input.path = Some(selfish.clone());
    me.input.frame = 0;
    std::fs::write(&selfish, me.to_script("x")).unwrap();
    let e = brewster_script::run_file(&selfish, &Limits::default()).unwrap_err();
    assert!(e.to_string().contains("nested more than 8 deep"), "{e}");
}
