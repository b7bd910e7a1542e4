// Golden scene: jittered sampling (set("jitter")) with a shadow map and a sphere; the farm
// case renders it on two slaves to the same bits.
material("skin", #{ color: [0.93, 0.62, 0.48], opacity: 0.16 });
material("bone", #{ color: [0.92, 0.88, 0.78], opacity: 0.7, specular: 0.3 });
material("brain", #{ color: [0.85, 0.52, 0.55], opacity: 0.9, specular: 0.25 });
material("tool", #{ color: [0.6, 0.75, 0.95], opacity: 1.0, specular: 0.5 });
let head = phantom_head(#{ dims: [72, 88, 92], spacing: 2.5 });
classify(head, [
    #{ from: 40, to: 120, material: "skin" },
    #{ from: 120, to: 195, material: "bone" },
    #{ from: 195, to: 256, material: "brain" },
]);
sphere([70, -60, 40], 25, "tool");
clip_plane([0, 0, -40], [0, 0, 1]);
light(#{ dir: [0.4, 0.7, -0.6], shadows: true });
camera(#{ from: orbit([0, -10, 5], 560, 60, 110), at: [0, -10, 5], up: [0, 0, 1], fov: 30 });
image(#{ width: 128, height: 128, background: [0.02, 0.025, 0.04] });
set("jitter", true);
set("seed", 5);
render("jitter");
