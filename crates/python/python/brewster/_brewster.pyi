"""Type stubs of the native module `brewster._brewster` (Rust, PyO3)."""

from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

class BrewsterError(Exception):
    """A render failed: the message is the command line's error line."""

class ScriptError(BrewsterError):
    """A scene script (or a Scene call) failed."""

    file: str
    line: Optional[int]
    column: Optional[int]

kernels: str

class Volume:
    """Voxels with their place in the world (LPS), copied once from an array indexed
    ``[i, j, k]``."""

    def __init__(
        self,
        array: np.ndarray,
        *,
        affine: Optional[Any] = ...,
        spacing: Optional[Sequence[float]] = ...,
        origin: Optional[Sequence[float]] = ...,
        direction: Optional[Any] = ...,
        scale: Optional[Tuple[float, float]] = ...,
        name: str = ...,
    ) -> None: ...
    @property
    def dims(self) -> Tuple[int, int, int]: ...
    @property
    def spacing(self) -> Tuple[float, float, float]: ...
    @property
    def origin(self) -> Tuple[float, float, float]: ...
    @property
    def direction(self) -> List[List[float]]: ...
    def index_to_world(self, index: Tuple[float, float, float]) -> Tuple[float, float, float]: ...

class Handle:
    """An object or volume of a Scene, as the scene language returns it."""

    @property
    def kind(self) -> str: ...

class _Session:
    def __init__(self, name: str = ..., base_dir: Optional[str] = ...) -> None: ...
    def call(self, function: str, args: List[Any]) -> Any: ...
    def run(self, source: str) -> None: ...
    def add_volume(self, volume: Volume, **options: Any) -> Handle: ...
    def add_mesh(
        self, vertices: np.ndarray, faces: np.ndarray, material: str, **options: Any
    ) -> Handle: ...
    def render_frames(self, **options: Any) -> List[Tuple[str, np.ndarray]]: ...

def render_path(path: Optional[str] = ..., **options: Any) -> List[Tuple[str, np.ndarray]]: ...
def render_volume(volume: Volume, **options: Any) -> List[Tuple[str, np.ndarray]]: ...
def png_bytes(array: np.ndarray) -> bytes: ...
def clear_cache() -> None: ...
