// Colin27 in its own frame, MNI space (RAS, millimetres), with geometry placed by MNI
// coordinates: the anterior commissure at the origin, the right hand knob of the motor
// cortex, and a probe aimed at the right thalamus. The left half is cut away at the
// midline. Needs scripts/fetch-sample-data.sh. Render: brewster render scenes/mni.rhai

set("world", "ras");  // coordinates below are MNI's; before any load
material("tissue", #{ ambient: 0.25, diffuse: 0.75, specular: 0.15, shininess: 20 });
material("marker", #{ color: [1.0, 0.75, 0.1], specular: 0.6, shininess: 50 });
material("cortex", #{ color: [0.2, 0.8, 0.35], specular: 0.5, shininess: 40 });
material("titanium", #{ color: [0.62, 0.64, 0.7], specular: 0.8, shininess: 80 });

let head = load_volume("../data/mricron/ch2.nii.gz");
transfer(head, #{
    opacity: [[0, 0.0], [30, 0.0], [45, 0.03], [70, 0.03], [85, 0.6], [255, 0.9]],
    color: [[0, [0.9, 0.7, 0.6]], [70, [0.85, 0.65, 0.55]], [90, [0.95, 0.9, 0.85]], [255, [1.0, 1.0, 1.0]]],
    material: "tissue",
});
clip_plane([0, 0, 0], [1, 0, 0]);  // keep x ≥ 0: the right hemisphere

sphere([0, 0, 0], 3.5, "marker");        // anterior commissure, MNI (0, 0, 0)
sphere([38, -22, 56], 5, "cortex");      // right precentral hand knob
// A probe from above the right frontal lobe to the right thalamus, MNI (12, -18, 8).
cylinder([30, 40, 95], [12, -18, 8], 1.5, "titanium");

camera(#{ from: [-420, 60, 130], at: [10, -15, 15], up: [0, 0, 1], fov: 30 });
light(#{ dir: [0.6, -0.3, -0.7], intensity: 0.8 });
light(#{ headlight: true, intensity: 0.4 });
image(#{ width: 512, height: 512, background: [0.02, 0.025, 0.04] });
render("mni");
