// A scene on which Brewster is compared with VTK (scripts/bench-vtk.sh), written by
// scripts/vtk/brewster_scene.py from
// scripts/vtk/reference-scene.json: regenerate rather than edit.
// Reference scene for comparing Brewster with VTK's vtkFixedPointVolumeRayCastMapper.
// Units: mm. Frame: voxel (i,j,k) centre sits at (i,j,k) mm (spacing 1, origin 0; i = x
// fastest in the file). The file's NIfTI sform would add (-90,-125,-71); this frame
// ignores it, so apply the same convention on both sides.
// Needs the volume (scripts/fetch-sample-data.sh for the sample data).

material("tissue", #{ ambient: 0.2, diffuse: 0.8, specular: 0.2, shininess: 20.0 });
material("ball", #{ color: [0.35, 0.55, 0.95], ambient: 0.2, diffuse: 0.8, specular: 0.2, shininess: 20.0 });

let head = load_volume("../data/mricron/ch2.nii.gz", #{ frame: "index", origin: [0, 0, 0], spacing: [1.0, 1.0, 1.0] });
transfer(head, #{
    opacity: [[0, 0.0], [40, 0.0], [45, 0.05], [80, 0.05], [90, 0.3], [255, 0.3]],
    color: [[0, [0.9, 0.75, 0.6]], [80, [0.9, 0.75, 0.6]], [90, [1.0, 0.88, 0.86]], [255, [1.0, 0.88, 0.86]]],
    unit_distance: 1.0,
    material: "tissue",
});
// The half-space the normal points into is kept.
clip_plane([90.0, 108.0, 120.0], [0.0, 0.0, -1.0]);
sphere([210.0, 108.0, 90.0], 30.0, "ball");

camera(#{ from: [90.0, -492.0, 90.0], at: [90.0, 108.0, 90.0], up: [0.0, 0.0, 1.0], fov: 30.0 });
light(#{ headlight: true, intensity: 1.0 });
image(#{ width: 512, height: 512, background: [0.0, 0.0, 0.0] });
set("step", 0.5);
// Early ray termination as VTK's fixed-point mapper has it: a ray stops once its
// remaining transmittance falls below 255/32768 (VTKKWRCHelper's 0xff in 15-bit
// fixed point). Brewster's default is 1/512.
set("min_transmittance", 255.0 / 32768.0);
// VTK writes its framebuffer as it is: compare in linear values.
set("encoding", "linear");
render("bench-head");
