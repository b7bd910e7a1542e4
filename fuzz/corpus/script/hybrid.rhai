// Volume and geometry interpenetrating: the head phantom, a bone screw (a triangle mesh
// loaded from OBJ) driven through the skull, a CSG implant (a cylinder minus a sphere)
// half inside the brain, and a translucent box the skin shows through.
// Render: brewster render scenes/hybrid.rhai

material("skin", #{ color: [0.93, 0.62, 0.48], opacity: 0.16 });
material("bone", #{ color: [0.92, 0.88, 0.78], opacity: 0.7, specular: 0.3 });
material("brain", #{ color: [0.85, 0.52, 0.55], opacity: 0.9, specular: 0.25, shininess: 30 });
material("titanium", #{ color: [0.62, 0.64, 0.7], opacity: 1, specular: 0.8, shininess: 80 });
material("ceramic", #{ color: [0.25, 0.45, 0.9], opacity: 1, specular: 0.5, shininess: 40 });
material("glass", #{ color: [0.6, 0.9, 0.7], opacity: 0.35 });
material("cut", #{ opacity: 0 });

let head = phantom_head();
classify(head, [
    #{ from: 40, to: 120, material: "skin" },
    #{ from: 120, to: 195, material: "bone" },
    #{ from: 195, to: 256, material: "brain" },
]);

// Open the left side so the screw and the implant can be seen inside (the cut keeps the
// brain and the two implants: cutting objects act on geometry too).
cutting(box([-100, -120, 0], [0, 20, 120], "cut"), #{ allow: ["brain", "titanium", "ceramic"] });

// The screw: 41 mm along +z in its file, tip at the origin; turned to point along +x and
// driven in from the left, through the skin and skull into the opening.
load_mesh("assets/screw.obj", "titanium", #{ scale: 1.2, rotate: [0, 90, 0], translate: [-110, -50, 25] });

// A cup-shaped implant: a cylinder with a spherical bite out of it.
let cup = cylinder([-75, 0, 40], [-35, 0, 40], 16, "ceramic");
difference(cup, sphere([-77, 0, 40], 14, "ceramic"));

box([30, -130, -40], [90, -60, 20], "glass");

camera(#{ from: [-420, -330, 200], at: [-10, -10, 10], up: [0, 0, 1], fov: 34 });
light(#{ dir: [0.5, 0.8, -0.6] });
image(#{ width: 512, height: 512, background: [0.02, 0.025, 0.04] });
render("hybrid");
