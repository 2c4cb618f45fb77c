"""A fresh process that runs fTetWild with its random source seeded (run as a script).

fTetWild draws from ``std::random_device`` (and keeps a static generator and ``rand()`` state
from call to call), so the same surface gives another mesh in every process. This worker makes
its calls reproducible: it points the wrapper library's import of
``std::random_device::_M_getval`` at a fixed sequence, and before every request it reseeds that
sequence, ``rand()`` and fTetWild's static generator. Started afresh for each mesh search, its
state then depends on the requests alone. It imports nothing of the library (it starts in a
fraction of a second), reads pickled requests ``(vertices, faces, edge_m, envelope_rel, seed)`` on
stdin and writes pickled ``("ok", vertices, tets)`` or ``("error", message)`` answers. Its first
answer says whether the seeding took: ``("ready", seeded)``.

Linux on x86-64 only (it reads the library's ELF relocations); elsewhere it runs unseeded and
says so.
"""

from __future__ import annotations

import ctypes
import os
import pickle
import struct
import sys
from pathlib import Path
from typing import Any

GETVAL_SYMBOL = "_ZNSt13random_device9_M_getvalEv"
"""libstdc++'s ``std::random_device::_M_getval()``: every draw of a ``std::random_device``."""
GENERATOR_GUARD_SYMBOL = "_ZGVZN12floatTetWild6Random4nextEiiE3gen"
"""The guard of fTetWild's static ``std::mt19937`` (seeded 42 on first use): zeroed, the
generator is built afresh on its next use."""
SEED = 0x7AC7
_R_X86_64_JUMP_SLOT = 7


def jump_slot_offset(path: str, symbol: str) -> int | None:
    """The address (relative to the library's load base) of the PLT slot through which the
    ELF64 little-endian shared library ``path`` calls ``symbol``, or None."""
    data = Path(path).read_bytes()
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        return None
    (shoff,) = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [
        struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)
    ]
    for sec in sections:
        if sec[1] != 4:  # SHT_RELA
            continue
        symtab, rela_off, rela_size = sections[sec[6]], sec[4], sec[5]
        strtab = sections[symtab[6]]
        for off in range(rela_off, rela_off + rela_size, 24):
            r_offset, r_info, _ = struct.unpack_from("<QQq", data, off)
            if r_info & 0xFFFFFFFF != _R_X86_64_JUMP_SLOT:
                continue
            (name_off,) = struct.unpack_from("<I", data, symtab[4] + (r_info >> 32) * 24)
            start = strtab[4] + name_off
            if data[start : data.index(b"\0", start)] == symbol.encode():
                return int(r_offset)
    return None


class _DlInfo(ctypes.Structure):
    _fields_ = [  # ctypes' declared layout
        ("dli_fname", ctypes.c_char_p),
        ("dli_fbase", ctypes.c_void_p),
        ("dli_sname", ctypes.c_char_p),
        ("dli_saddr", ctypes.c_void_p),
    ]


class _Seeder:
    """The seeding of one loaded wrapper library (see the module docstring)."""

    def __init__(self, path: str) -> None:
        self.state = SEED
        self.seeded = False
        self._libc: Any = None
        self._guard: Any = None
        if not sys.platform.startswith("linux"):
            return
        slot = jump_slot_offset(path, GETVAL_SYMBOL)
        if slot is None:
            return
        lib = ctypes.CDLL(path)  # the handle of the already loaded library
        self._libc = ctypes.CDLL(None)
        info = _DlInfo()
        init = ctypes.cast(lib.PyInit_PyfTetWildWrapper, ctypes.c_void_p).value
        if not self._libc.dladdr(ctypes.c_void_p(init), ctypes.byref(info)):
            return
        try:
            self._guard = ctypes.c_uint64.in_dll(lib, GENERATOR_GUARD_SYMBOL)
        except ValueError:
            self._guard = None  # another fTetWild build: its static generator stays as it is
        # Kept referenced: the library calls it for as long as this process lives.
        self._getval = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_void_p)(self._draw)
        target = ctypes.cast(self._getval, ctypes.c_void_p).value
        ctypes.c_void_p.from_address(int(info.dli_fbase) + slot).value = target
        self.seeded = True

    def _draw(self, _device: int) -> int:
        # A 64-bit linear congruential generator (Knuth's MMIX constants), top 32 bits.
        self.state = (self.state * 6364136223846793005 + 1442695040888963407) % 2**64
        return self.state >> 32

    def reseed(self, seed: int) -> None:
        self.state = SEED + seed
        if self._libc is not None:
            self._libc.srand(1 + seed)
        if self._guard is not None:
            self._guard.value = 0


def _load(path: str) -> Any:
    import importlib.util

    spec = importlib.util.spec_from_file_location("pytetwild.PyfTetWildWrapper", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(path: str) -> None:
    import numpy as np

    module = _load(path)
    seeder = _Seeder(path)
    # Answers go out on a copy of stdout; the library's own prints go nowhere.
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
    inp = sys.stdin.buffer
    pickle.dump(("ready", seeder.seeded), out)
    out.flush()
    empty = np.zeros((0, 3)), np.zeros((0, 4), dtype=np.int32), np.zeros(0)
    while True:
        try:
            vertices, faces, edge_m, envelope_rel, seed = pickle.load(inp)
        except EOFError:
            return
        seeder.reseed(seed)
        try:
            v, t = module.tetrahedralize_mesh(
                np.ascontiguousarray(vertices, dtype=np.float64),
                np.ascontiguousarray(faces, dtype=np.uint32),
                True,  # optimize: without it the mesh is full of slivers
                False,  # skip_simplify
                -1.0,  # edge_length_r: unused when edge_length_abs is given
                float(edge_m),  # edge_length_abs (m)
                float(envelope_rel),  # epsilon: envelope relative to the bounding-box diagonal
                10.0,  # stop_energy (AMIPS), fTetWild's default
                True,  # coarsen: as few elements as the quality allows
                1,  # num_threads: one, so that the seeded run is reproducible
                20,  # num_opt_iter
                6,  # loglevel (quietest)
                True,  # quiet
                False,  # vtk_ordering
                False,  # disable_filtering
                *empty,  # no background sizing field
            )
            answer: tuple[Any, ...] = (
                "ok",
                np.asarray(v, dtype=np.float64),
                np.asarray(t, dtype=np.int64),
            )
        except Exception as err:  # the wrapper raises RuntimeError and others: all reported
            answer = ("error", f"{type(err).__name__}: {err}")
        pickle.dump(answer, out, protocol=pickle.HIGHEST_PROTOCOL)
        out.flush()


if __name__ == "__main__":
    main(sys.argv[1])
