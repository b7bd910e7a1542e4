// Golden scene: geometry alone — CSG, polygon, triangle, cylinder, a checker texture, a
// point light casting shadows (exact rays through geometry) and a parallel fill light.
material("floor", #{ color: [0.8, 0.8, 0.75], texture: #{ checker: 0.05, color: [0.3, 0.3, 0.35] } });
material("red", #{ color: [0.85, 0.2, 0.15], specular: 0.5, shininess: 40 });
material("blue", #{ color: [0.2, 0.35, 0.9], specular: 0.3 });
material("glass", #{ color: [0.6, 0.9, 0.7], opacity: 0.4 });
material("gold", #{ color: [0.9, 0.7, 0.2], specular: 0.8, shininess: 80 });

box([-60, -60, -22], [60, 60, -20], "floor");
// A cube with a spherical bite, a lens (two spheres' intersection), a union of two cylinders.
difference(box([-45, -15, -20], [-15, 15, 10], "red"), sphere([-15, -15, 10], 18, "red"));
intersection(sphere([0, 0, 5], 22, "blue"), sphere([18, 0, 5], 22, "blue"));
union(cylinder([25, -30, -20], [25, -30, 20], 6, "gold"), cylinder([15, -30, 10], [35, -30, 10], 4, "gold"));
polygon([[-40, 30, -19], [-10, 30, -19], [-20, 30, 15], [-28, 30, 0], [-36, 30, 12]], "glass");
triangle([10, 30, -19], [40, 30, -19], [25, 40, 20], "glass");

light(#{ position: [-60, -80, 120], shadows: true, intensity: 0.9 });
light(#{ dir: [0.3, 0.5, -0.8], intensity: 0.3 });
camera(#{ from: [40, -160, 90], at: [0, 0, -5], up: [0, 0, 1], fov: 40 });
image(#{ width: 96, height: 72, background: [0.05, 0.05, 0.08] });
set("shadows", #{ method: "rays" });
render("geometry");
