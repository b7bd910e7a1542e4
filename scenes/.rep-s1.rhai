// The reference scene on which Brewster is compared with VTK (shared/bench/reference-scene.json,
// scripts/bench-vtk.sh): the Colin27 head (MNI ch2, 181 × 217 × 181 voxels of 1 mm), a
// piecewise-linear transfer function, Phong shading, an opaque sphere, a clip plane removing
// the top of the head, a 30° camera at 600 mm, a headlight, 512 × 512, 0.5 mm samples.
// Voxel (i, j, k) sits at (i, j, k) mm (the file's sform is ignored on both sides).
// Needs scripts/fetch-sample-data.sh. Render: brewster render scenes/bench-head.rhai

material("tissue", #{ ambient: 0.2, diffuse: 0.8, specular: 0.2, shininess: 20 });
material("ball", #{ color: [0.35, 0.55, 0.95], ambient: 0.2, diffuse: 0.8, specular: 0.2, shininess: 20 });

let head = load_volume("../data/mricron/ch2.nii.gz", #{ origin: [0, 0, 0], spacing: [1, 1, 1] });
transfer(head, #{
    opacity: [[0, 0.0], [40, 0.0], [45, 0.05], [80, 0.05], [90, 0.3], [255, 0.3]],
    color: [[0, [0.9, 0.75, 0.6]], [80, [0.9, 0.75, 0.6]], [90, [1.0, 0.88, 0.86]], [255, [1.0, 0.88, 0.86]]],
    unit_distance: 1.0,
    material: "tissue",
});
// Keep z ≤ 120: the top of the head is removed.
clip_plane([90, 108, 120], [0, 0, -1]);
sphere([210, 108, 90], 30, "ball");

camera(#{ from: [90, -492, 90], at: [90, 108, 90], up: [0, 0, 1], fov: 30 });
light(#{ headlight: true, intensity: 1.0 });
image(#{ width: 512, height: 512, background: [0, 0, 0] });
set("step", 1.0);
// Early ray termination as VTK's fixed-point mapper has it: a ray stops once its
// remaining transmittance falls below 255/32768 (VTKKWRCHelper's 0xff in 15-bit
// fixed point). Brewster's default is 1/512.
set("min_transmittance", 255.0 / 32768.0);
// VTK writes its framebuffer as it is: compare in linear values.
set("encoding", "linear");
for i in 0..8 { render(`bench-head-${i}`); }
