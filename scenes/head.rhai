// A real head (ITK's KmeansTest T1 MRI, 128 × 128 × 62 voxels of 2 × 2 × 3 mm) with its
// k-means label volume: transparent skin and soft tissue, the brain; a cutting sphere
// removes the skull cap (everything but brain) over the top of the head.
// Needs scripts/fetch-sample-data.sh. Render: brewster render scenes/head.rhai

material("skin", #{ color: [0.95, 0.72, 0.6], opacity: 0.025, specular: 0.05 });
material("fat", #{ color: [1.0, 0.9, 0.6], opacity: 0.05, specular: 0.05 });
material("brain", #{ color: [0.9, 0.55, 0.58], opacity: 0.6, specular: 0.25, shininess: 30 });
material("cut", #{ opacity: 0 });

// The scene is laid out in the scan's index frame (x, y, z = index × spacing), not its
// patient frame.
let t1 = load_volume("../data/itk/KmeansTest_T1UCharRaw.nii.gz", #{ frame: "index" });
let labels = load_volume("../data/itk/KmeansTest_T1KmeansPrelimSegmentation.nii.gz", #{ frame: "index" });
// k-means classes: 1 background and bone (dark in T1), 2 soft tissue, 3 fat and scalp,
// 4–6 brain tissues (CSF, grey and white matter).
classify(t1, labels, #{ "2": "skin", "3": "fat", "4": "brain", "5": "brain", "6": "brain" });

// The head spans 0..254 × 0..254 × 0..183 mm, face towards −y, top +z; open the top.
cutting(sphere([120, 150, 200], 80, "cut"), #{ allow: ["brain"], visible: false });

camera(#{ from: [-170, -260, 330], at: [128, 118, 80], up: [0, 0, 1], fov: 36 });
light(#{ dir: [0.5, 0.6, -0.8], intensity: 0.9 });
image(#{ width: 512, height: 512, background: [0.02, 0.025, 0.04] });
render("head");
