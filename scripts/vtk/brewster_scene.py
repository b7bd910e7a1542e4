"""Write the Brewster scene script (.rhai) for a reference-scene JSON of the kind in
shared/bench/reference-scene.json, so that scripts/bench-vtk.sh renders the same scene on
both sides for any such file, not only the committed one (scenes/bench-head.rhai is this
script's output for that file).

Usage: brewster_scene.py SCENE.json VOLUME [NAME] > scene.rhai

VOLUME is written into the script as given (relative paths resolve against the script's
folder, so give it relative to where the .rhai will live). NAME is the frame's name
(default "bench-head"). Errors name the JSON file and the field.
"""
import json
import sys
import textwrap


class SceneError(Exception):
    pass


def main():
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__.strip().split("\n\n")[1])
    path, volume = sys.argv[1], sys.argv[2]
    name = sys.argv[3] if len(sys.argv) == 4 else "bench-head"
    try:
        sc = json.load(open(path))
        sys.stdout.write(scene(sc, volume, name, path))
    except (OSError, ValueError) as e:
        sys.exit(f"{path}: {e}")
    except SceneError as e:
        sys.exit(f"{path}: {e}")


def field(d, key, where):
    if key not in d:
        raise SceneError(f"missing field {where}{key}")
    return d[key]


def num(x, where):
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise SceneError(f"{where}: expected a number, found {json.dumps(x)}")
    # As the JSON writes it: 40 stays 40, 0.0 stays 0.0 (Python's repr is the shortest
    # text that reads back as the same double).
    return str(x) if isinstance(x, int) else repr(float(x))


def vec(x, n, where):
    if not isinstance(x, list) or len(x) != n:
        raise SceneError(f"{where}: expected {n} numbers, found {json.dumps(x)}")
    return "[" + ", ".join(num(v, f"{where}[{i}]") for i, v in enumerate(x)) + "]"


def scene(sc, volume, name, source):
    spacing = vec(field(sc, "spacing", ""), 3, "spacing")
    tf = field(sc, "tf", "")
    opacity = field(tf, "opacity", "tf.")
    color = field(tf, "color", "tf.")
    if not opacity or not color:
        raise SceneError("tf.opacity and tf.color need at least one point each")
    op = ", ".join(
        f"[{num(field_at(p, 0, 'tf.opacity', i), f'tf.opacity[{i}][0]')}, "
        f"{num(field_at(p, 1, 'tf.opacity', i), f'tf.opacity[{i}][1]')}]"
        for i, p in enumerate(opacity)
    )
    co = ", ".join(
        f"[{num(field_at(p, 0, 'tf.color', i), f'tf.color[{i}][0]')}, "
        f"{vec(field_at(p, 1, 'tf.color', i), 3, f'tf.color[{i}][1]')}]"
        for i, p in enumerate(color)
    )
    unit = num(field(tf, "opacity_unit_distance_mm", "tf."), "tf.opacity_unit_distance_mm")
    sh = field(sc, "shading", "")
    phong = ", ".join(
        f"{k}: {num(field(sh, j, 'shading.'), 'shading.' + j)}"
        for k, j in [("ambient", "ambient"), ("diffuse", "diffuse"),
                     ("specular", "specular"), ("shininess", "specular_power")]
    )
    cam = field(sc, "camera", "")
    light = field(sc, "light", "")
    if "headlight" not in str(light.get("type", "headlight")):
        raise SceneError(f"light.type: only a headlight is supported, found {json.dumps(light['type'])}")
    image = field(sc, "image", "")
    if not (isinstance(image, list) and len(image) == 2 and all(isinstance(v, int) and v > 0 for v in image)):
        raise SceneError(f"image: expected [width, height] in pixels, found {json.dumps(image)}")

    out = [
        "// A scene on which Brewster is compared with VTK (scripts/bench-vtk.sh), written by",
        "// scripts/vtk/brewster_scene.py from",
        f"// {source}: regenerate rather than edit.",
    ]
    doc = sc.get("_doc")
    if not (isinstance(doc, str) and doc):
        doc = "Voxel (i, j, k) sits at (i, j, k) · spacing mm; the file's sform is ignored on both sides."
    out += ["// " + line for line in textwrap.wrap(doc, 88)]
    out += [
        "// Needs the volume (scripts/fetch-sample-data.sh for the sample data).",
        "",
        f'material("tissue", #{{ {phong} }});',
    ]
    sphere = sc.get("sphere")
    if sphere is not None:
        out.append(
            f'material("ball", #{{ color: {vec(field(sphere, "color", "sphere."), 3, "sphere.color")}, {phong} }});'
        )
    out += [
        "",
        f'let head = load_volume("{volume}", #{{ frame: "index", origin: [0, 0, 0], spacing: {spacing} }});',
        "transfer(head, #{",
        f"    opacity: [{op}],",
        f"    color: [{co}],",
        f"    unit_distance: {unit},",
        '    material: "tissue",',
        "});",
    ]
    cp = sc.get("clip_plane")
    if cp is not None:
        out.append("// The half-space the normal points into is kept.")
        out.append(
            f"clip_plane({vec(field(cp, 'point', 'clip_plane.'), 3, 'clip_plane.point')}, "
            f"{vec(field(cp, 'normal_kept', 'clip_plane.'), 3, 'clip_plane.normal_kept')});"
        )
    if sphere is not None:
        out.append(
            f"sphere({vec(field(sphere, 'center', 'sphere.'), 3, 'sphere.center')}, "
            f"{num(field(sphere, 'radius', 'sphere.'), 'sphere.radius')}, \"ball\");"
        )
    out += [
        "",
        f"camera(#{{ from: {vec(field(cam, 'eye', 'camera.'), 3, 'camera.eye')}, "
        f"at: {vec(field(cam, 'look_at', 'camera.'), 3, 'camera.look_at')}, "
        f"up: {vec(field(cam, 'up', 'camera.'), 3, 'camera.up')}, "
        f"fov: {num(field(cam, 'vfov_deg', 'camera.'), 'camera.vfov_deg')} }});",
        f"light(#{{ headlight: true, intensity: {num(light.get('intensity', 1.0), 'light.intensity')} }});",
        f"image(#{{ width: {image[0]}, height: {image[1]}, "
        f"background: {vec(sc.get('background', [0, 0, 0]), 3, 'background')} }});",
        f"set(\"step\", {num(field(sc, 'sample_distance_mm', ''), 'sample_distance_mm')});",
        "// Early ray termination as VTK's fixed-point mapper has it: a ray stops once its",
        "// remaining transmittance falls below 255/32768 (VTKKWRCHelper's 0xff in 15-bit",
        "// fixed point). Brewster's default is 1/512.",
        'set("min_transmittance", 255.0 / 32768.0);',
        "// VTK writes its framebuffer as it is: compare in linear values.",
        'set("encoding", "linear");',
        f'render("{name}");',
        "",
    ]
    return "\n".join(out)


def field_at(p, i, where, k):
    if not isinstance(p, list) or len(p) != 2:
        raise SceneError(f"{where}[{k}]: expected [value, ...], found {json.dumps(p)}")
    return p[i]


if __name__ == "__main__":
    main()
