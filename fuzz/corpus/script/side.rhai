// The head phantom seen from the front, as a radiologist looks at it: slices stacked
// up the screen. The farm's shipping figures (docs/farm.md) are measured on it.
// Render: brewster render scenes/side.rhai -o side.png

material("skin", #{ color: [0.93, 0.62, 0.48], opacity: 0.16 });
material("bone", #{ color: [0.92, 0.88, 0.78], opacity: 0.7, specular: 0.3 });
material("brain", #{ color: [0.85, 0.52, 0.55], opacity: 0.9, specular: 0.25 });
let head = phantom_head(#{ dims: [96, 118, 124], spacing: 1.9 });
classify(head, [
    #{ from: 40, to: 120, material: "skin" },
    #{ from: 120, to: 195, material: "bone" },
    #{ from: 195, to: 256, material: "brain" },
]);
light(#{ dir: [0.5, 0.8, -0.6] });
image(#{ width: 320, height: 320, background: [0.02, 0.025, 0.04] });
camera(#{ from: [0, -560, 5], at: [0, -10, 5], up: [0, 0, 1], fov: 32 });
render("side");
