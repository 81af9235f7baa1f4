"""The small-body FMU's polyhedron-gravity C module (``fmu/smallbody/polyhedron.c``) through ctypes.

The tests and the benchmark compile the very file the FMU flies into a shared library and call its plain C
API: :func:`compile_library` then :class:`CPolyhedron`.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from ctypes import POINTER, byref, c_double, c_int, c_void_p
from pathlib import Path

import numpy as np

__all__ = ["SOURCE", "compile_library", "CPolyhedron"]

SOURCE = Path(__file__).resolve().parents[1] / "smallbody" / "polyhedron.c"


def compile_library(out_dir: Path, optimisation: str = "-O2") -> Path:
    """Compile ``polyhedron.c`` into ``out_dir/libpolyhedron.so``; raises RuntimeError without a C compiler."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise RuntimeError("no C compiler (cc) on PATH")
    out = Path(out_dir) / "libpolyhedron.so"
    cmd = [compiler, "-std=c99", optimisation, "-fPIC", "-shared", "-Wall", "-Wextra", str(SOURCE), "-o", str(out)]
    done = subprocess.run([*cmd, "-lm"], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"compiling {SOURCE} failed:\n{done.stderr}")
    return out


def _signatures(lib: ctypes.CDLL) -> ctypes.CDLL:
    dbl_p = POINTER(c_double)
    lib.polyhedron_new.restype = c_void_p
    lib.polyhedron_new.argtypes = [c_int, dbl_p, c_int, POINTER(c_int), c_double, POINTER(c_int)]
    lib.polyhedron_free.argtypes = [c_void_p]
    lib.polyhedron_free.restype = None
    lib.polyhedron_error_text.argtypes = [c_int]
    lib.polyhedron_error_text.restype = ctypes.c_char_p
    lib.polyhedron_gravity.argtypes = [c_void_p, dbl_p, dbl_p, dbl_p, dbl_p]
    lib.polyhedron_gravity.restype = c_double
    lib.polyhedron_solid_angle.argtypes = [c_void_p, dbl_p]
    lib.polyhedron_solid_angle.restype = c_double
    lib.polyhedron_contains.argtypes = [c_void_p, dbl_p]
    lib.polyhedron_contains.restype = c_int
    lib.polyhedron_ray_hits.argtypes = [c_void_p, dbl_p, dbl_p]
    lib.polyhedron_ray_hits.restype = c_int
    lib.polyhedron_surface_distance.argtypes = [c_void_p, dbl_p]
    lib.polyhedron_surface_distance.restype = c_double
    lib.polyhedron_volume.argtypes = [c_void_p]
    lib.polyhedron_volume.restype = c_double
    return lib


class CPolyhedron:
    """One ``Polyhedron`` of the C module (closed mesh, faces counter-clockwise from outside)."""

    def __init__(self, library: Path, vertices: np.ndarray, faces: np.ndarray, g_rho: float):
        self._lib = _signatures(ctypes.CDLL(str(library)))
        self._v = np.ascontiguousarray(vertices, dtype=float)
        self._f = np.ascontiguousarray(faces, dtype=np.int32)
        error = c_int()
        self._ptr = self._lib.polyhedron_new(
            len(self._v),
            self._v.ctypes.data_as(POINTER(c_double)),
            len(self._f),
            self._f.ctypes.data_as(POINTER(c_int)),
            float(g_rho),
            byref(error),
        )
        if not self._ptr:
            text = self._lib.polyhedron_error_text(error.value).decode()
            raise ValueError(f"polyhedron_new failed ({error.value}): {text}")
        self._x = (c_double * 3)()
        self._d = (c_double * 3)()
        self._a = (c_double * 3)()
        self._u = c_double()
        self._lap = c_double()

    def _point(self, x) -> ctypes.Array:
        self._x[0], self._x[1], self._x[2] = (float(c) for c in x)
        return self._x

    def gravity(self, x) -> tuple[np.ndarray, float, float, float]:
        """(acceleration [m/s^2], potential [m^2/s^2], Laplacian [1/s^2], solid-angle sum) at x [m]."""
        omega = self._lib.polyhedron_gravity(self._ptr, self._point(x), self._a, byref(self._u), byref(self._lap))
        return np.array(self._a[:]), self._u.value, self._lap.value, omega

    def potential(self, x) -> float:
        return self.gravity(x)[1]

    def solid_angle(self, x) -> float:
        return self._lib.polyhedron_solid_angle(self._ptr, self._point(x))

    def contains(self, x) -> bool:
        return bool(self._lib.polyhedron_contains(self._ptr, self._point(x)))

    def ray_hits(self, origin, direction) -> bool:
        self._d[0], self._d[1], self._d[2] = (float(c) for c in direction)
        return bool(self._lib.polyhedron_ray_hits(self._ptr, self._point(origin), self._d))

    def surface_distance(self, x) -> float:
        return self._lib.polyhedron_surface_distance(self._ptr, self._point(x))

    @property
    def volume(self) -> float:
        return self._lib.polyhedron_volume(self._ptr)

    def close(self) -> None:
        if self._ptr:
            self._lib.polyhedron_free(self._ptr)
            self._ptr = None

    def __enter__(self) -> CPolyhedron:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # never raise from a finalizer
            pass
