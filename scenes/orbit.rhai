// A 36-frame orbit around the head phantom, 10° a frame, the camera rising slowly.
// Render: brewster render scenes/orbit.rhai --out-dir out/orbit   (frames orbit-00..orbit-35)
// Any sub-range gives the same frames: --frames 10..12

material("skin", #{ color: [0.93, 0.62, 0.48], opacity: 0.16 });
material("bone", #{ color: [0.92, 0.88, 0.78], opacity: 0.7, specular: 0.3 });
material("brain", #{ color: [0.85, 0.52, 0.55], opacity: 0.9, specular: 0.25, shininess: 30 });
material("cut", #{ opacity: 0 });

let head = phantom_head(#{ dims: [96, 118, 124], spacing: 1.9 });
classify(head, [
    #{ from: 40, to: 120, material: "skin" },
    #{ from: 120, to: 195, material: "bone" },
    #{ from: 195, to: 256, material: "brain" },
]);
cutting(sphere([-48, -52, 62], 55, "cut"), #{ allow: ["brain"] });
light(#{ dir: [0.5, 0.8, -0.6], shadows: true });
light(#{ headlight: true, intensity: 0.3 });
image(#{ width: 320, height: 320, background: [0.02, 0.025, 0.04] });

for i in 0..36 {
    let angle = 10 * i;
    camera(#{ from: orbit([0, -10, 5], 560, angle, 120 + 3 * i), at: [0, -10, 5], up: [0, 0, 1], fov: 32 });
    let n = if i < 10 { `0${i}` } else { `${i}` };
    render(`orbit-${n}`);
}
