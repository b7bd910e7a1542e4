// Golden scene: the phantom with Levoy's boundary emphasis, depth cueing, a visible
// cutting sphere and a clip plane.
material("skin", #{ color: [0.93, 0.62, 0.48], opacity: 0.16 });
material("bone", #{ color: [0.92, 0.88, 0.78], opacity: 0.7, specular: 0.3 });
material("brain", #{ color: [0.85, 0.52, 0.55], opacity: 0.9, specular: 0.25 });
material("lens", #{ color: [0.5, 0.7, 1.0], opacity: 0.3 });
let head = phantom_head(#{ dims: [72, 88, 92], spacing: 2.5 });
classify(head, [
    #{ from: 40, to: 120, material: "skin" },
    #{ from: 120, to: 195, material: "bone" },
    #{ from: 195, to: 256, material: "brain" },
]);
cutting(sphere([-40, -60, 50], 50, "lens"), #{ allow: ["brain"], visible: true });
clip_plane([0, 0, -60], [0, 0, 1]);
set("boundary", #{ strength: 0.8, reference: 20 });
set("depth_cue", #{ near: 420, far: 640, min: 0.3 });
light(#{ dir: [0.5, 0.8, -0.6] });
camera(#{ from: orbit([0, -10, 5], 560, 30, 150), at: [0, -10, 5], up: [0, 0, 1], fov: 32 });
image(#{ width: 96, height: 96, background: [0.02, 0.025, 0.04] });
render("effects");
