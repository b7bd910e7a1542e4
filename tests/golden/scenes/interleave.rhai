// Golden scene: interleaved scanning with interpolation (the preview mode) and a logo
// insert whose opaque texels are never traced.
material("skin", #{ color: [0.93, 0.62, 0.48], opacity: 0.16 });
material("bone", #{ color: [0.92, 0.88, 0.78], opacity: 0.7, specular: 0.3 });
material("brain", #{ color: [0.85, 0.52, 0.55], opacity: 0.9, specular: 0.25 });
let head = phantom_head(#{ dims: [72, 88, 92], spacing: 2.5 });
classify(head, [
    #{ from: 40, to: 120, material: "skin" },
    #{ from: 120, to: 195, material: "bone" },
    #{ from: 195, to: 256, material: "brain" },
]);
light(#{ dir: [0.5, 0.8, -0.6] });
camera(#{ from: [0, -560, 5], at: [0, -10, 5], up: [0, 0, 1], fov: 32 });
image(#{ width: 96, height: 96, background: [0.02, 0.025, 0.04] });
set("interleave", #{ every: 4, threshold: 0.05 });
logo("logo.png", #{ x: 70, y: 82 });
render("interleave");
