"""Brewster from Python: render scene scripts, numpy arrays, nibabel and SimpleITK images,
and scenes built step by step, through the same code as the ``brewster`` command line.

- :func:`render_script` runs a scene script as ``brewster render`` does and returns each
  frame as a numpy array equal, pixel for pixel, to the PNG the command line writes.
- :func:`render_volume` renders a volume (a nibabel image, a SimpleITK image, a numpy
  array with its geometry, or a :class:`Volume`) as ``brewster render FILE`` renders the
  same data in a file.
- :class:`Scene` has the scene language's functions as methods; ``Scene.render()``
  returns an :class:`Image` that Jupyter shows inline.

Keyword options of the render functions are the command line's options of
``brewster render`` (``width=320`` is ``--width 320``, ``no_jitter=True`` is
``--no-jitter``, ``spacing=(1, 1, 2)`` is ``--spacing 1,1,2``). Rendering releases the GIL
and runs on the renderer's own threads (``threads=N``; the picture does not depend on it).

World coordinates are LPS (DICOM, ITK) unless a scene says ``set("world", "ras")``;
a numpy array is indexed ``[i, j, k]`` (x first, as nibabel's arrays).
"""

from __future__ import annotations

import base64
import os
import tempfile
from typing import Any, Dict, Iterable, List, Optional, Sequence, Union

import numpy as np

from . import _brewster
from ._brewster import BrewsterError, Handle, ScriptError, Volume, clear_cache

__all__ = [
    "BrewsterError",
    "Frames",
    "Handle",
    "Image",
    "Scene",
    "ScriptError",
    "Volume",
    "as_volume",
    "clear_cache",
    "kernels",
    "render_script",
    "render_volume",
]

#: The sample loop this processor runs: ``"x86-64-v3"`` or ``"portable"``.
kernels: str = _brewster.kernels

PathLike = Union[str, "os.PathLike[str]"]

# Keywords of render_volume that describe a plain array's geometry, not render options.
_GEOMETRY = ("affine", "spacing", "origin", "direction", "scale")


class Image:
    """A rendered picture: ``array`` is ``(H, W, 3)`` RGB (or ``(H, W)`` for a depth map),
    ``uint8`` or ``uint16`` as the PNG would hold it. Jupyter shows it inline;
    ``numpy.asarray(image)`` is the array."""

    __slots__ = ("name", "array")

    def __init__(self, name: str, array: np.ndarray) -> None:
        self.name = name
        self.array = array

    def __array__(self, dtype: Any = None, copy: Optional[bool] = None) -> np.ndarray:
        if dtype is None or np.dtype(dtype) == self.array.dtype:
            return self.array.copy() if copy else self.array
        return self.array.astype(dtype)

    @property
    def shape(self) -> tuple:
        return self.array.shape

    @property
    def dtype(self) -> np.dtype:
        return self.array.dtype

    def png(self) -> bytes:
        """The picture as PNG bytes (8- or 16-bit, as its array)."""
        return _brewster.png_bytes(np.ascontiguousarray(self.array))

    def _repr_png_(self) -> bytes:
        return self.png()

    def save(self, path: PathLike) -> None:
        """Write the picture as a PNG: to a temporary file beside ``path``, then renamed,
        so an existing file is never left half-written."""
        path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(path))
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".brewster-", suffix=".png")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(self.png())
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    def __repr__(self) -> str:
        return f"brewster.Image({self.name!r}, shape={self.array.shape}, dtype={self.array.dtype})"


class Frames(list):
    """Frames of an animation (a list of :class:`Image`), shown in a row by Jupyter."""

    def _repr_html_(self) -> str:
        tags = []
        for im in self:
            data = base64.b64encode(im.png()).decode("ascii")
            tags.append(
                f'<figure style="display:inline-block;margin:2px">'
                f'<img src="data:image/png;base64,{data}" title="{im.name}"/>'
                f"<figcaption style='text-align:center'>{im.name}</figcaption></figure>"
            )
        return "<div>" + "".join(tags) + "</div>"

    def arrays(self) -> Dict[str, np.ndarray]:
        """The frames by name, as arrays."""
        return {im.name: im.array for im in self}


def render_script(
    path: PathLike, frames: Optional[str] = None, **overrides: Any
) -> Dict[str, np.ndarray]:
    """Run the scene script ``path`` as ``brewster render PATH`` does and return every
    picture it writes, by file stem (``"orbit-00"``; stereo fields and depth maps as
    ``"NAME_left"``, ``"NAME_right"``, ``"NAME_depth"``).

    ``frames="A..B"`` (or ``"N"``) is ``--frames``; other keywords are the command
    line's options (``width``, ``height``, ``step``, ``png16``, ``linear``, ``stereo``, …).
    Arrays are ``(H, W, 3)`` ``uint8`` (``uint16`` with ``png16=True``), equal to the
    PNG files the command line writes. A script error raises :class:`ScriptError` with
    the command line's message (file, line, column)."""
    if isinstance(frames, int):
        frames = str(frames)
    pictures = _brewster.render_path(os.fspath(path), frames=frames, **overrides)
    return dict(pictures)


def _native(array: np.ndarray) -> np.ndarray:
    # Voxels in the other byte order (a big-endian file's) are converted once.
    if not array.dtype.isnative:
        return array.astype(array.dtype.newbyteorder("="))
    return array


def _first_volume(array: np.ndarray) -> np.ndarray:
    # As the loaders do: the first volume of a 4-D (or higher) series.
    if array.ndim > 3:
        return array[(slice(None),) * 3 + (0,) * (array.ndim - 3)]
    return array


def _is_nibabel(obj: Any) -> bool:
    return all(hasattr(obj, a) for a in ("affine", "dataobj", "header"))


def _is_simpleitk(obj: Any) -> bool:
    return all(hasattr(obj, a) for a in ("GetSpacing", "GetOrigin", "GetDirection"))


def _from_nibabel(img: Any) -> Volume:
    import nibabel

    header = img.header
    data = img.dataobj
    scale = None
    if nibabel.is_proxy(data):
        raw = data.get_unscaled()
        if "scl_slope" in header:
            scale = (float(header["scl_slope"]), float(header["scl_inter"]))
        else:
            scale = (float(getattr(data, "slope", 1.0)), float(getattr(data, "inter", 0.0)))
    else:
        raw = np.asanyarray(data)
    affine = img.affine
    if affine is None:
        raise BrewsterError("volume: the nibabel image has no affine")
    name = img.get_filename() or "nibabel image"
    return Volume(
        _native(_first_volume(np.asanyarray(raw))),
        affine=np.asarray(affine, dtype=np.float64),
        scale=scale,
        name=os.fspath(name),
    )


def _from_simpleitk(img: Any) -> Volume:
    import SimpleITK as sitk

    if img.GetNumberOfComponentsPerPixel() != 1:
        raise BrewsterError(
            "volume: the SimpleITK image has "
            f"{img.GetNumberOfComponentsPerPixel()} components per pixel; scalar images only"
        )
    d = img.GetDimension()
    if d not in (2, 3):
        raise BrewsterError(f"volume: a {d}-D SimpleITK image; 2-D and 3-D images only")
    # A view of the image's buffer, indexed [k, j, i]; its transpose is [i, j, k].
    view = sitk.GetArrayViewFromImage(img)
    spacing = list(img.GetSpacing()) + [1.0] * (3 - d)
    origin = list(img.GetOrigin()) + [0.0] * (3 - d)
    direction = np.eye(3)
    direction[:d, :d] = np.asarray(img.GetDirection(), dtype=np.float64).reshape(d, d)
    return Volume(
        _native(view.T),
        spacing=spacing,
        origin=origin,
        direction=direction,
        name="SimpleITK image",
    )


def as_volume(data: Any, **geometry: Any) -> Volume:
    """A :class:`Volume` from a nibabel image (its best affine, ``scl_slope`` and
    ``scl_inter`` applied as a NIfTI file's, the first volume of a series), a SimpleITK
    image (its spacing, origin and direction, LPS), a numpy array indexed ``[i, j, k]``
    with ``affine=`` (voxel to RAS, as nibabel) or ``spacing=``, ``origin=``,
    ``direction=`` (LPS, as ITK; default unit spacing at the origin), or a
    :class:`Volume` (returned as it is). The voxels are copied once."""
    if isinstance(data, Volume):
        if geometry:
            raise BrewsterError("volume: a Volume already has its geometry")
        return data
    if _is_nibabel(data) or _is_simpleitk(data):
        if geometry:
            raise BrewsterError(
                "volume: an image brings its own geometry; "
                f"{', '.join(sorted(geometry))} apply to numpy arrays"
            )
        return _from_nibabel(data) if _is_nibabel(data) else _from_simpleitk(data)
    if isinstance(data, np.ndarray) or hasattr(data, "__array__"):
        unknown = set(geometry) - set(_GEOMETRY)
        if unknown:
            raise BrewsterError(f"volume: unknown geometry {', '.join(sorted(unknown))}")
        return Volume(_native(np.asarray(data)), **geometry)
    raise TypeError(
        "volume: expected a nibabel image, a SimpleITK image, a numpy array or a "
        f"brewster.Volume, got {type(data).__name__}"
    )


def render_volume(volume: Any, **options: Any) -> Union[np.ndarray, Dict[str, np.ndarray]]:
    """Render a volume as ``brewster render FILE`` renders a file of the same data: the
    automatic scene (``preset=``, ``view=``), with the command line's options (``width``,
    ``height``, ``step``, ``threads``, …). ``volume`` is anything :func:`as_volume`
    takes; for a numpy array, ``affine``, ``spacing``, ``origin``, ``direction`` and
    ``scale`` are its geometry. Returns the picture as an ``(H, W, 3)`` array, or a dict
    of pictures by name when the options ask for several (``stereo="separate"``,
    ``depth_maps=True``)."""
    geometry = {k: options.pop(k) for k in _GEOMETRY if k in options}
    vol = as_volume(volume, **geometry)
    pictures = _brewster.render_volume(vol, **options)
    if len(pictures) == 1:
        return pictures[0][1]
    return dict(pictures)


def _options(options: Dict[str, Any]) -> Dict[str, Any]:
    # Python keywords cannot be `from`: `from_=` stands for it.
    return {k[:-1] if k.endswith("_") else k: v for k, v in options.items() if v is not None}


class Scene:
    """A scene built step by step with the scene language's functions (see
    ``docs/scene-language.md``; option maps become keyword arguments, ``from_`` for
    ``from``), rendered with :meth:`render`. Relative paths resolve against
    ``base_dir`` (default: the current directory).

    >>> s = brewster.Scene()
    >>> head = s.phantom_head()
    >>> s.preset(head, "ct-bone")
    >>> s.sphere([0, -80, 0], 10, s.material("steel", color=[0.8, 0.8, 0.9]))
    >>> s.camera(from_=[0, -500, 0], at=[0, 0, 0])
    >>> img = s.render(width=256, height=256)
    """

    def __init__(self, base_dir: Optional[PathLike] = None, name: str = "<scene>") -> None:
        self._session = _brewster._Session(
            name, os.fspath(base_dir) if base_dir is not None else None
        )

    # -- the scene language, function by function -------------------------------------

    def call(self, function: str, *args: Any, **options: Any) -> Any:
        """Call any scene-language function: ``args`` in order, then the keyword
        options as its option map (when there are any)."""
        args_list = list(args)
        if options:
            args_list.append(_options(options))
        return self._session.call(function, args_list)

    def run(self, source: str) -> None:
        """Run scene-script text on this scene (its variables do not outlive the call;
        what it adds to the scene does)."""
        self._session.run(source)

    def _map(self, function: str, *args: Any, **options: Any) -> Any:
        return self._session.call(function, [*args, _options(options)])

    def material(self, name: str, **options: Any) -> str:
        """``material(name, #{ color, opacity, unit_distance, shading, ambient, diffuse,
        specular, shininess, texture })``: define (or redefine) a material; returns its name."""
        return self._map("material", name, **options)

    def load_volume(self, path: PathLike, **options: Any) -> Handle:
        """``load_volume(path, #{ frame, origin, spacing, slice_spacing, raw, stream })``."""
        return self.call("load_volume", os.fspath(path), **options)

    def volume(self, data: Any, *, frame: Optional[str] = None, **geometry: Any) -> Handle:
        """A volume from data in memory (anything :func:`as_volume` takes; for a numpy
        array, ``affine``/``spacing``/``origin``/``direction`` are its geometry), placed
        as ``load_volume`` places a file's (``frame="world"`` or ``"index"``). A
        :class:`Volume` is shared, not copied."""
        vol = as_volume(data, **geometry)
        return self._session.add_volume(vol, frame=frame)

    def phantom_head(self, **options: Any) -> Handle:
        """``phantom_head(#{ dims, spacing })``: the procedural head of the demo."""
        return self.call("phantom_head", **options)

    def classify(self, volume: Handle, ranges_or_labels: Any, materials: Any = None) -> None:
        """``classify(volume, [#{ from, to, material }, …])`` (value ranges), or
        ``classify(volume, labels, #{ "1": "skin", … })`` (a label volume)."""
        if materials is None:
            self._session.call("classify", [volume, ranges_or_labels])
        else:
            self._session.call("classify", [volume, ranges_or_labels, materials])

    def transfer(self, volume: Handle, **options: Any) -> None:
        """``transfer(volume, #{ opacity, color, unit_distance, material })``: a
        piecewise-linear transfer function."""
        self._map("transfer", volume, **options)

    def preset(self, volume: Handle, name: str) -> None:
        """``preset(volume, name)``: a Slicer-style transfer function (``ct-bone``, ``mr-brain``, …)."""
        self._session.call("preset", [volume, name])

    def clip_plane(self, point: Sequence[float], normal: Sequence[float]) -> None:
        """``clip_plane(point, normal)``: keep the half-space the normal points into (volume
        and geometry alike; planes add up)."""
        self._session.call("clip_plane", [point, normal])

    def sphere(self, centre: Sequence[float], radius: float, material: str) -> Handle:
        """``sphere(centre, radius, material)``."""
        return self._session.call("sphere", [centre, radius, material])

    def box(self, lo: Sequence[float], hi: Sequence[float], material: str) -> Handle:
        """``box(min, max, material)``: an axis-aligned box."""
        return self._session.call("box", [lo, hi, material])

    def cylinder(
        self, a: Sequence[float], b: Sequence[float], radius: float, material: str
    ) -> Handle:
        """``cylinder(a, b, radius, material)``: a capped cylinder from ``a`` to ``b``."""
        return self._session.call("cylinder", [a, b, radius, material])

    def triangle(
        self, a: Sequence[float], b: Sequence[float], c: Sequence[float], material: str
    ) -> Handle:
        """``triangle(a, b, c, material)``."""
        return self._session.call("triangle", [a, b, c, material])

    def polygon(self, points: Iterable[Sequence[float]], material: str) -> Handle:
        """``polygon([p0, p1, …], material)``: a planar polygon (even–odd rule)."""
        return self._session.call("polygon", [list(points), material])

    def load_mesh(self, path: PathLike, material: str, **options: Any) -> Handle:
        """``load_mesh(path, material, #{ frame, scale, rotate, translate })``: OBJ, PLY or STL."""
        return self.call("load_mesh", os.fspath(path), material, **options)

    def mesh(self, vertices: Any, faces: Any, material: str, **options: Any) -> Handle:
        """A triangle mesh from arrays: ``vertices`` ``(N, 3)``, ``faces`` ``(M, 3)``
        vertex indices; placed as ``load_mesh`` places a file's (``frame``, ``scale``,
        ``rotate``, ``translate``)."""
        v = np.ascontiguousarray(vertices, dtype=np.float32)
        f = np.ascontiguousarray(faces, dtype=np.int64)
        if v.ndim != 2 or f.ndim != 2:
            raise ValueError(
                f"mesh: vertices must be (N, 3) and faces (M, 3), got {v.shape} and {f.shape}"
            )
        return self._session.add_mesh(v, f, material, **_options(options))

    def union(self, a: Handle, b: Handle) -> Handle:
        """``union(a, b)``: CSG of two closed solids (they are replaced by the result)."""
        return self._session.call("union", [a, b])

    def intersection(self, a: Handle, b: Handle) -> Handle:
        """``intersection(a, b)``."""
        return self._session.call("intersection", [a, b])

    def difference(self, a: Handle, b: Handle) -> Handle:
        """``difference(a, b)``."""
        return self._session.call("difference", [a, b])

    def cutting(self, obj: Handle, **options: Any) -> Handle:
        """``cutting(object, #{ allow, visible })``: the object removes what it encloses,
        except the materials in ``allow``."""
        return self._map("cutting", obj, **options)

    def camera(self, **options: Any) -> None:
        """``camera(#{ from, at, up, fov, roll, right, projection, height })`` (``from_=``)."""
        self._map("camera", **options)

    def light(self, **options: Any) -> None:
        """``light(#{ dir | position | headlight, color, intensity, shadows })``."""
        self._map("light", **options)

    def clear_lights(self) -> None:
        """``clear_lights()``."""
        self._session.call("clear_lights", [])

    def image(self, **options: Any) -> None:
        """``image(#{ width, height, background })``."""
        self._map("image", **options)

    def set(self, name: str, value: Any) -> None:
        """``set(name, value)``: ``step``, ``jitter``, ``preintegration``, ``blend``,
        ``shadows``, ``antialias``, ``world``, … (see the scene language)."""
        self._session.call("set", [name, value])

    def logo(self, path: Union[PathLike, bool], **options: Any) -> None:
        """``logo(path, #{ x, y })`` or ``logo(False)``."""
        if path is False:
            self._session.call("logo", [False])
        else:
            self.call("logo", os.fspath(path), **options)

    def stereo(self, on: Optional[bool] = None, **options: Any) -> None:
        """``stereo(#{ eye_distance, viewing_distance, screen_width, object_distance,
        mode })``, or ``stereo(False)``."""
        if on is not None:
            self._session.call("stereo", [on])
        else:
            self._map("stereo", **options)

    # -- frames -----------------------------------------------------------------------

    def frame(self, name: str) -> None:
        """``render(name)`` of the scene language: record the scene as it is now as a
        frame, rendered by the next :meth:`render_frames`."""
        self._session.call("render", [name])

    def render_frames(self, **options: Any) -> Frames:
        """Render the frames recorded by :meth:`frame`, in order, with ``brewster
        render``'s options; each picture as an :class:`Image`."""
        return Frames(Image(n, a) for n, a in self._session.render_frames(**options))

    def render(self, name: str = "frame", **options: Any) -> Union[Image, Frames]:
        """Render the scene as it is now (``render(name)`` and the command line's
        options: ``width``, ``height``, ``step``, ``stereo``, ``png16``, …). Returns an
        :class:`Image`, or :class:`Frames` when the options ask for several pictures
        (``stereo="separate"``, ``depth_maps=True``)."""
        self.frame(name)
        frames = self.render_frames(**options)
        return frames[0] if len(frames) == 1 else frames
