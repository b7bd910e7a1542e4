// Golden scene: a piecewise-linear transfer function on the phantom, unlit emission and
// absorption beside Phong, with an opaque sphere in the volume.
material("tissue", #{ ambient: 0.25, diffuse: 0.75, specular: 0.3, shininess: 25 });
material("ball", #{ color: [0.35, 0.55, 0.95] });
let head = phantom_head(#{ dims: [72, 88, 92], spacing: 2.5 });
transfer(head, #{
    opacity: [[0, 0.0], [50, 0.0], [70, 0.04], [140, 0.04], [170, 0.5], [256, 0.8]],
    color: [[0, [0.9, 0.6, 0.5]], [120, [0.9, 0.75, 0.6]], [170, [1.0, 0.95, 0.9]], [256, [0.9, 0.5, 0.5]]],
    material: "tissue",
});
sphere([60, -20, 10], 20, "ball");
light(#{ headlight: true });
camera(#{ from: [300, -450, 120], at: [0, -10, 5], up: [0, 0, 1], fov: 34 });
image(#{ width: 96, height: 96, background: [0, 0, 0] });
render("transfer");
