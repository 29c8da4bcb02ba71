"""The fused single-state velocity kernel (``_native/field_kernel.c``), built and loaded on demand.

A single velocity query of a 2×512 ψ with K = 5 needs 15 matrix products and a
few hundred tiny element-wise operations; in a tensor library each of those costs
about a microsecond of dispatch, several times the products themselves. The C
kernel does the same computation as :class:`lieskill.skill.fast.CompiledField`
(thesis eq. 3.9, 3.14, 4.5–4.9; a test checks it to 1e-6) in one call: the
products go through the BLAS ``?gemm_`` that PyTorch itself links (so the floor
of ``bench/query_latency.py`` is the same library), everything else through
tight loops.

The kernel is compiled once per machine with the system C compiler (``$CC`` or
``cc``) into ``$LIESKILL_CACHE/native`` (default ``~/.cache/lieskill/native``),
keyed by the source, the flags and the CPU; building into a temporary file and
renaming keeps concurrent processes safe.

Only a library this user built is ever loaded: the cache folder must be a real
folder owned by the effective user and writable by nobody else (it is created
0700); the library and its ``<library>.sha256`` (written atomically at build
time, next to it) must be regular files of this user, writable by nobody else,
and the library's sha256 is checked on the open file right before ``dlopen``
(through ``/proc/self/fd``, so the checked file is the loaded one). Anything
else is refused with a :class:`NativeKernelWarning` and rebuilt (a foreign
cache folder: the torch path). Without a compiler, or with
``LIESKILL_NATIVE=0``, :func:`kernel` returns ``None`` and callers use the torch
path: the results are the same, only slower. ``LIESKILL_NATIVE_BLAS=0`` makes the
kernel use its own loops for the products instead of PyTorch's BLAS.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import os
import platform
import shutil
import stat
import subprocess
import tempfile
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from numpy.typing import NDArray

from lieskill.digest import file_sha256, sha256_hex

if TYPE_CHECKING:
    from lieskill.skill.fast import CompiledField
    from lieskill.skill.primitives import KernelForm

__all__ = ["ABI", "NativeField", "NativeKernel", "NativeKernelWarning", "kernel"]

#: Version of the flat configuration layout shared with the C source (``LS_ABI``).
ABI = 3
_SOURCE = Path(__file__).with_name("_native") / "field_kernel.c"
_FLAGS = ("-O3", "-march=native", "-shared", "-fPIC", "-fno-math-errno")
_ACT = {"relu": 0, "tanh": 1, "elu": 2, "softplus": 3}
_BLOCK = {"pos": 0, "rot": 1, "lin": 2}
_PRIM = {"linear": 0, "tanh": 1, "limit_cycle": 2}
_REAL = {torch.float32: ("float", np.float32, "sgemm_"), torch.float64: ("double", np.float64, "dgemm_")}
_MAX_LIB_BYTES = 64 << 20  # the kernel is ~100 kB; anything this large is not ours
_OPEN_FDS: list[int] = []


def _cache_dir() -> Path:
    root = os.environ.get("LIESKILL_CACHE")
    if root:
        return Path(root) / "native"
    try:
        return Path.home() / ".cache" / "lieskill" / "native"
    except RuntimeError:  # no $HOME and no passwd entry (containers with an arbitrary uid)
        return Path(tempfile.gettempdir()) / f"lieskill-{os.geteuid()}" / "native"


class NativeKernelWarning(RuntimeWarning):
    """A cached kernel library was refused (then rebuilt), or no private cache could be used."""


def _warn(msg: str) -> None:
    warnings.warn(msg, NativeKernelWarning, stacklevel=3)


def _euid() -> int:
    return os.geteuid()


def _unsafe(st: os.stat_result, directory: bool) -> str | None:
    """Why a cache entry (``lstat`` result) is not this user's private file or folder, or None."""
    if stat.S_ISLNK(st.st_mode):
        return "is a symbolic link"
    if directory and not stat.S_ISDIR(st.st_mode):
        return "is not a folder"
    if not directory and not stat.S_ISREG(st.st_mode):
        return "is not a regular file"
    if st.st_uid != _euid():
        return f"belongs to uid {st.st_uid}, not to this user (uid {_euid()})"
    if st.st_mode & 0o022:
        who = "others" if st.st_mode & 0o002 else "its group"
        return f"is writable by {who} (mode {st.st_mode & 0o777:o})"
    return None


def _private_dir() -> Path | None:
    """The kernel cache folder, created 0700; None (with a warning) when it is not this user's own.

    The folder must be a real folder (not a symbolic link) owned by the effective
    user and writable by nobody else; a folder of ours with a wider but
    read-only mode (an older lieskill made it 0755) is narrowed to 0700.
    """
    d = _cache_dir()
    try:
        d.parent.mkdir(parents=True, exist_ok=True)
        with contextlib.suppress(FileExistsError):
            os.mkdir(d, 0o700)
        st = os.lstat(d)
    except OSError as exc:
        _warn(f"{d}: cannot create the native kernel cache ({exc.strerror}); using the torch path")
        return None
    why = _unsafe(st, directory=True)
    if why is not None:
        _warn(
            f"{d}: refusing this native kernel cache: it {why}; using the (slower) torch path; "
            "remove it or point LIESKILL_CACHE at a folder of your own"
        )
        return None
    if st.st_mode & 0o077:
        try:
            os.chmod(d, 0o700)
        except OSError:
            return None
    return d


def _sidecar(lib: Path) -> Path:
    """The file holding the sha256 recorded when ``lib`` was built."""
    return lib.with_name(lib.name + ".sha256")


def _read_private(path: Path, limit: int) -> tuple[int, bytes]:
    """Open ``path`` without following links, check it is this user's private file; (fd, bytes).

    Raises:
        ValueError: the file is not a private regular file of this user, or larger than ``limit``.
        OSError: it cannot be opened.
    """
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0))
    try:
        st = os.fstat(fd)
        why = _unsafe(st, directory=False)
        if why is None and st.st_size > limit:
            why = f"is larger than {limit} bytes"
        if why is not None:
            raise ValueError(why)
        chunks = []
        while chunk := os.read(fd, 1 << 20):
            chunks.append(chunk)
        return fd, b"".join(chunks)
    except BaseException:
        os.close(fd)
        raise


def _verified_fd(lib: Path) -> int:
    """An open descriptor of ``lib`` once it is this user's private file with its recorded sha256.

    Raises:
        ValueError: the library or its sha256 file is missing, foreign, unsafe or does not match.
    """
    try:
        sfd, recorded = _read_private(_sidecar(lib), 256)
        os.close(sfd)
    except FileNotFoundError:
        raise ValueError(
            f"no sha256 was recorded for it ({_sidecar(lib).name} is missing: an older lieskill built it, "
            "or something else put it there)"
        ) from None
    except OSError as exc:
        raise ValueError(f"its recorded sha256 file is unreadable ({exc.strerror})") from None
    except ValueError as exc:
        raise ValueError(f"its recorded sha256 file {exc}") from None
    try:
        fd, data = _read_private(lib, _MAX_LIB_BYTES)
    except OSError as exc:
        raise ValueError(f"it is unreadable ({exc.strerror})") from None
    digest = sha256_hex(data)
    if recorded.decode(errors="replace").strip() != digest:
        os.close(fd)
        raise ValueError(f"its sha256 {digest[:12]}… is not the one recorded when it was built")
    return fd


def _write_private(path: Path, data: bytes, mode: int) -> None:
    """Write ``data`` to ``path`` atomically (a private temporary sibling, fsync, rename)."""
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _cpu_signature() -> str:
    """What ``-march=native`` depends on: the CPU model and flags (a cache shared by machines stays safe)."""
    try:
        text = Path("/proc/cpuinfo").read_text(errors="replace")
    except OSError:
        return platform.processor()
    keys = ("model name", "flags", "Features", "CPU part")
    lines = {ln.split(":", 1)[0].strip(): ln for ln in text.splitlines() if ":" in ln}
    return "\n".join(lines.get(k, "") for k in keys)


def _compiler() -> str | None:
    cc = os.environ.get("CC", "cc")
    return shutil.which(cc)


def _build(real: str, rebuild: bool = False) -> Path | None:
    """Compile the kernel for ``real`` (float|double) into the private cache; its path, or None.

    The library is compiled to a private temporary file, its sha256 is written
    atomically to ``<library>.sha256`` and the library renamed into place; an
    existing library is returned as it is (:func:`_load` checks it before loading).
    """
    cc = _compiler()
    if cc is None or not _SOURCE.is_file():
        return None
    try:
        version = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    flags = (*_FLAGS, f"-DLS_REAL={real}")
    key = hashlib.sha256(
        b"\0".join(s.encode() for s in (_SOURCE.read_text(), version, " ".join(flags), _cpu_signature(), cc))
    ).hexdigest()[:20]
    cache = _private_dir()
    if cache is None:
        return None
    out = cache / f"field_kernel_{real}_{key}.so"
    if os.path.lexists(out) and not rebuild:
        return out
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=".build-", suffix=".so", dir=cache)
        os.close(fd)
        res = subprocess.run(
            [cc, *flags, "-o", tmp, str(_SOURCE), "-lm"], capture_output=True, text=True, timeout=120
        )
        if res.returncode != 0:
            return None
        os.chmod(tmp, 0o700)
        digest = file_sha256(Path(tmp))
        _write_private(_sidecar(out), f"{digest}\n".encode(), 0o600)
        os.replace(tmp, out)
        tmp = None
    except (OSError, subprocess.SubprocessError):
        return None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    return out


def _torch_symbol(symbol: str) -> int | None:
    """Address of ``symbol`` in PyTorch's CPU library (its BLAS: MKL in the x86 wheels), or None."""
    lib_dir = Path(torch.__file__).parent / "lib"
    for name in ("libtorch_cpu.so", "libtorch_cpu.dylib"):
        path = lib_dir / name
        if not path.is_file():
            continue
        try:
            fn = getattr(ctypes.CDLL(str(path)), symbol)
        except (OSError, AttributeError):
            continue
        addr = ctypes.cast(fn, ctypes.c_void_p).value
        return int(addr) if addr else None
    return None


@dataclass(frozen=True)
class NativeKernel:
    """The loaded kernel for one floating-point type.

    Attributes:
        lib: the shared library.
        dtype: its torch dtype.
        np_dtype: its NumPy dtype.
        gemm: address of the BLAS ``?gemm_`` it calls (None: its own loops).
        path: the shared library's file.
    """

    lib: ctypes.CDLL
    dtype: torch.dtype
    np_dtype: np.dtype[Any]
    gemm: int | None
    path: Path

    @property
    def blas(self) -> str:
        """``"torch-blas"`` when the products use PyTorch's BLAS, else ``"loops"``."""
        return "torch-blas" if self.gemm else "loops"


def _open_library(fd: int, path: Path) -> ctypes.CDLL:
    """``dlopen`` the very file behind ``fd`` (``/proc/self/fd``: no swap after the check), else ``path``."""
    proc = Path(f"/proc/self/fd/{fd}")
    return ctypes.CDLL(str(proc) if proc.exists() else str(path))


@functools.cache
def _load(dtype: torch.dtype, use_blas: bool) -> NativeKernel | None:
    real, np_dtype, symbol = _REAL[dtype]
    lib, path = None, None
    for rebuild in (False, True):  # a refused, corrupt or foreign file in the cache: build it once more
        path = _build(real, rebuild)
        if path is None:
            return None
        try:
            fd = _verified_fd(path)
        except ValueError as why:
            _warn(f"{path}: refusing to load this native kernel library: {why}; "
                  + ("rebuilding it" if not rebuild else "using the (slower) torch path"))  # fmt: skip
            continue
        try:
            cand = _open_library(fd, path)
            if cand.lieskill_abi() == ABI and cand.lieskill_real_size() == np.dtype(np_dtype).itemsize:
                lib = cand
                _OPEN_FDS.append(fd)  # kept open: the /proc/self/fd name must never be reused
                break
        except (OSError, AttributeError):
            pass
        os.close(fd)
    if lib is None or path is None:
        return None
    vp = ctypes.c_void_p
    lib.lieskill_velocity.argtypes = [vp, vp, vp, vp, vp, vp]
    lib.lieskill_velocity.restype = ctypes.c_int
    lib.lieskill_velocity_batch.argtypes = [vp, vp, vp, vp, ctypes.c_int, vp, vp]
    lib.lieskill_velocity_batch.restype = ctypes.c_int
    lib.lieskill_work_size.argtypes = [vp]
    lib.lieskill_work_size.restype = ctypes.c_int
    lib.lieskill_param_count.argtypes = [vp]
    lib.lieskill_param_count.restype = ctypes.c_longlong
    gemm = _torch_symbol(symbol) if use_blas else None
    threads = _torch_symbol("MKL_SET_NUM_THREADS_LOCAL") if gemm else None
    lib.lieskill_set_blas_threads_fn.argtypes = [vp]
    lib.lieskill_set_blas_threads_fn.restype = None
    if threads:  # the library is one per process: a loops-only load must not clear it for the BLAS one
        lib.lieskill_set_blas_threads_fn(threads)
    return NativeKernel(lib, dtype, np.dtype(np_dtype), gemm, path)


def kernel(dtype: torch.dtype = torch.float32) -> NativeKernel | None:
    """The native kernel for ``dtype`` (float32 or float64), building it on first use; None if unavailable."""
    if os.environ.get("LIESKILL_NATIVE", "1") == "0" or dtype not in _REAL:
        return None
    return _load(dtype, os.environ.get("LIESKILL_NATIVE_BLAS", "1") != "0")


def _primitive_parts(
    form: KernelForm,
) -> tuple[list[int], list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """The primitive's part of the flat arrays, from its kernel form.

    Returns:
        The config ints ``[primitive, n_nets, (layers, dims…, act)…]``, the networks' reals
        ``(bound, (W, b)…)…`` and the trailing reals (the limit cycle's ``A``, ``A⁻¹``).

    Raises:
        ValueError: the kernel has no formula of that name.
    """
    code = _PRIM.get(form.kind)
    if code is None:
        raise ValueError(f"no native kernel for primitive {form.kind!r}")
    cfg = [code, len(form.nets)]
    nets: list[NDArray[np.float64]] = []
    for net in form.nets:
        c, arrs = net.packed(_ACT)
        cfg += c
        nets += arrs
    extras = [t.detach().double().numpy().ravel() for t in form.extras]
    return cfg, nets, extras


def pack(cf: CompiledField) -> tuple[NDArray[np.int32], NDArray[np.float64]]:
    """The flat configuration and parameters of ``cf`` in the kernel's reading order.

    The layout (ABI 3): ints ``[ABI, m, L, dims(L+1), act, K, n_bound, bound idx…,
    has_origin, n_blocks, (start, size, kind, pinned, identity)…, δ, has_box,
    primitive, n_nets, (layers, dims…, act)…, −ABI]`` and reals ``[h, (Wᵀ_l, b_l)…,
    B…, ψ(0)?, box (c, w)?, scale, 1/scale, ε, s, (bound, (W, b)…)…, A?, A⁻¹?]``.
    The primitive supplies its part through :meth:`~lieskill.skill.primitives.Primitive.kernel_form`,
    each speed network through :meth:`~lieskill.skill.networks.MLP.packed`.

    Raises:
        ValueError: the kernel has no form for the primitive, or a parameter is not finite.
    """
    wt = [w.double().numpy() for w in cf.wt]
    dims = [wt[0].shape[0], *[w.shape[1] for w in wt]]
    m = cf.m
    bound_idx: list[int] = []
    bound_b: list[float] = []
    if cf.bound is not None:
        idx, B = cf.bound
        bound_idx = list(range(m))[idx] if isinstance(idx, slice) else [int(i) for i in idx]
        bound_b = [float(v) for v in B.flatten()]
    constraint = cf.constraint
    box = constraint.box
    cfg: list[int] = [ABI, m, len(wt), *dims, _ACT[cf.act], cf.steps, len(bound_idx), *bound_idx]
    cfg += [int(cf.origin is not None), len(cf.blocks)]
    for b in cf.blocks:
        cfg += [b.start, b.size, _BLOCK[b.kind], int(constraint.pinned(b)), int(constraint.is_identity(b))]
    form = cf.primitive.kernel_form()
    prim_cfg, net_arrays, extras = _primitive_parts(form)
    cfg += [int(constraint.delta), int(box is not None), *prim_cfg, -ABI]
    reals: list[NDArray[np.float64]] = [np.array([float(cf.h)])]
    for w, bias in zip(wt, cf.b, strict=True):
        reals += [w.ravel(), bias.double().numpy().ravel()]
    reals.append(np.array(bound_b, dtype=np.float64))
    if cf.origin is not None:
        reals.append(cf.origin.double().numpy().ravel())
    if box is not None:
        reals.append(np.array([*box.center, *box.half_width], dtype=np.float64))
    # the primitive's constant rate commutes with J⁻¹: it is folded into the output scale
    reals += [(cf.scale.double() * form.rate).numpy().ravel(), cf.inv_scale.double().numpy().ravel()]
    reals.append(np.array([form.eps, form.direction]))
    reals += net_arrays + extras
    par = np.concatenate(reals)
    if not np.all(np.isfinite(par)):
        raise ValueError("non-finite model parameters")
    return np.asarray(cfg, dtype=np.int32), par


class NativeField:
    """``ẏ̂ = scale ⊙ J⁻¹ g(f(ŷ/scale))`` for one chart point through the C kernel.

    Args:
        cf: the compiled field to mirror (weights, constraint, primitive).
        k: the loaded kernel (its dtype is the evaluation dtype).
    """

    def __init__(self, cf: CompiledField, k: NativeKernel) -> None:
        cfg, par = pack(cf)
        self.kernel = k
        self.m = cf.m
        self._cfg = np.ascontiguousarray(cfg)
        self._par = np.ascontiguousarray(par.astype(k.np_dtype))
        size = int(k.lib.lieskill_work_size(self._cfg.ctypes.data))
        if size <= 0:
            raise ValueError(f"native kernel refused the configuration (code {size})")
        want = int(k.lib.lieskill_param_count(self._cfg.ctypes.data))
        if want != self._par.size:  # the packer and the kernel disagree on the layout
            raise ValueError(f"native kernel expects {want} parameters, the packer wrote {self._par.size}")
        self._work = np.zeros(size, dtype=k.np_dtype)
        self._y = np.zeros(cf.m, dtype=k.np_dtype)
        self._ydot = np.zeros(cf.m, dtype=k.np_dtype)
        self._args = (
            self._cfg.ctypes.data,
            self._par.ctypes.data,
            self._work.ctypes.data,
            k.gemm,
            self._y.ctypes.data,
            self._ydot.ctypes.data,
        )
        self._fn = k.lib.lieskill_velocity
        # one work buffer (and y/ydot) per field: ctypes releases the GIL during the call
        self._lock = threading.Lock()

    @staticmethod
    def _check(code: int) -> None:
        if code != 0:
            raise FloatingPointError(
                "singular flow Jacobian" if code == -10 else f"native kernel failed (code {code})"
            )

    def batch(self, y: NDArray[Any]) -> NDArray[Any]:
        """Chart velocities (N, m) at chart points (N, m), in the kernel's dtype."""
        yc = np.ascontiguousarray(y, dtype=self.kernel.np_dtype)
        if yc.ndim != 2 or yc.shape[1] != self.m:
            raise ValueError(f"expected (N, {self.m}) chart points, got {yc.shape}")
        out = np.empty_like(yc)
        a = self._args
        with self._lock:
            code = self.kernel.lib.lieskill_velocity_batch(
                a[0], a[1], a[2], a[3], yc.shape[0], yc.ctypes.data, out.ctypes.data
            )
        self._check(code)
        return out

    def __call__(self, y: NDArray[np.float64] | list[float]) -> NDArray[np.float64]:
        """Chart velocity (m,) at one chart point (m,)."""
        with self._lock:
            self._y[:] = y
            code = self._fn(*self._args)
            out: NDArray[np.float64] = self._ydot.astype(np.float64)
        self._check(code)
        return out
