"""A cache of the model's compiled programs on disk: a later process loads them instead of
tracing and compiling again.

JAX's persistent compilation cache saves compiling, but to find its entry a process
still traces the model and lowers it to XLA (about 2 s for the population program,
every process). This cache is keyed without tracing: by the package's own source
(every ``.py`` file of ``locad_jax``), JAX's and jaxlib's versions, JAX's configuration,
``XLA_FLAGS``, the package's compiler options, the backend and its devices, the CPU
(model and flags), the program's name, its static arguments and the shapes, types and
shardings of its inputs. Programs of a user's own components are never cached (their
code is not in the key): :func:`call` is told so by its caller. Entries are JAX's
serialized executables (``jax.experimental.serialize_executable``), written atomically;
one that cannot be read is compiled again and replaced. A program is compiled for this
cache outside JAX's persistent one (an executable loaded from there cannot be serialized
again whole), and not stored if JAX's cache served it all the same. The folder holds at
most :data:`MAX_BYTES` (an entry is 2-3 MB); the entries used least recently go first.

Off unless :func:`use` names a folder (the ``locad`` commands do, beside JAX's cache).
"""

import functools
import hashlib
import os
import pickle
import platform

import jax

from . import compiler

_FOLDER = [None]
_LOADED: dict = {}
#: Bytes the cache may hold; beyond, the entries used least recently are removed.
MAX_BYTES = 2 * 2**30


def use(folder: str | None) -> None:
    """Keep compiled programs in ``folder`` (created when needed); None: no cache."""
    _FOLDER[0] = folder


def clear() -> None:
    """Forget the programs loaded in this process (as ``jax.clear_caches`` does JAX's)."""
    _LOADED.clear()


def folder() -> str | None:
    """The cache's folder, or None when it is off."""
    return _FOLDER[0]


@functools.lru_cache(maxsize=None)
def _source() -> str:
    """Digest of the package's source: every ``.py`` file under ``locad_jax``, in order."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    h = hashlib.sha256()
    for path, dirs, files in os.walk(root):
        dirs.sort()
        for name in sorted(f for f in files if f.endswith(".py")):
            full = os.path.join(path, name)
            h.update(os.path.relpath(full, root).encode() + b"\0")
            with open(full, "rb") as f:
                h.update(f.read())
    return h.hexdigest()


def key(name: str, args, static: dict) -> str:
    """The cache key of program ``name`` called with ``args`` and static arguments ``static``."""
    import jaxlib

    leaves, tree = jax.tree_util.tree_flatten(args)
    inputs = [(str(jax.typeof(x)), repr(x.sharding) if isinstance(x, jax.Array) else None)
              for x in leaves]
    devices = [(d.platform, d.device_kind, d.id) for d in jax.local_devices()]
    parts = (_source(), jax.__version__, jaxlib.__version__, os.environ.get("XLA_FLAGS", ""),
             sorted((k, repr(v)) for k, v in jax.config.values.items()), compiler.options(),
             jax.default_backend(), jax.devices()[0].client.platform_version, devices,
             compiler.cpu_info() or platform.processor() or platform.machine(),
             name, sorted((k, repr(v)) for k, v in static.items()), str(tree), inputs)
    return hashlib.sha256(repr(parts).encode()).hexdigest()


def call(jitted, name: str, args: tuple, static: dict, cacheable: bool = True):
    """``jitted(*args, **static)``, its compiled program loaded from the cache when there
    (else compiled and stored). Not cached: the cache off, ``cacheable`` False (a user's
    component), or traced arguments (inside another transformation)."""
    where = _FOLDER[0]
    if where is None or not cacheable or any(
            isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(args)):
        return jitted(*args, **static)
    from jax.experimental import serialize_executable

    k = key(name, args, static)
    program = _LOADED.get(k)
    if program is None:
        path = os.path.join(where, f"{name}-{k[:32]}.pkl")
        try:
            early = _EARLY[:]
            if early[0] is not None and os.path.basename(early[0]).startswith(f"{name}-"):
                _EARLY[:] = [None, None]          # taken, or not the one this call needs
            program = early[1].result() if early[0] == path else _load(path)
            os.utime(path)                    # used now (the trim keeps it)
        except Exception:    # absent, partly written by a killed process, another jaxlib's
            program, fresh = _compile(jitted, args, static)
            if fresh:
                _store(path, serialize_executable.serialize(program))
                trim(where)
        _LOADED[k] = program
    return program(*args)


def _load(path: str):
    """The program stored at ``path``."""
    from jax.experimental import serialize_executable

    with open(path, "rb") as f:
        return serialize_executable.deserialize_and_load(*pickle.load(f))


#: The program being loaded ahead of its call (:func:`load_recent`): ``[path, Future]``.
_EARLY: list = [None, None]


def load_recent(name: str) -> None:
    """Start loading, in a thread of its own, the entry named ``name`` used most recently
    (a command run again calls the same program), while the caller prepares the call;
    :func:`call` takes it if its key matches and forgets it otherwise. The loading
    (about half a second for the population program) runs mostly outside the GIL."""
    from concurrent.futures import ThreadPoolExecutor

    where = _FOLDER[0]
    if where is None:
        return
    try:
        entries = [os.path.join(where, f) for f in os.listdir(where)
                   if f.startswith(f"{name}-") and f.endswith(".pkl")]
    except OSError:
        return
    if not entries:
        return
    path = max(entries, key=os.path.getmtime)
    if path == _EARLY[0] or path in {os.path.join(where, f"{name}-{k[:32]}.pkl") for k in _LOADED}:
        return
    pool = ThreadPoolExecutor(1)
    _EARLY[:] = [path, pool.submit(_load, path)]
    pool.shutdown(wait=False)


#: A compile option that changes no code (a GPU option, on any backend): the program gets a
#: key of its own in JAX's persistent cache, so it is compiled, not loaded from there.
_OWN_KEY = {"xla_gpu_enable_command_buffer": ""}
#: Programs JAX loaded from its persistent cache since :func:`_compile` began listening.
_HITS = {"count": 0, "listening": False}


def _count_hits(event: str, **kwargs) -> None:
    if event == "/jax/compilation_cache/cache_hits":
        _HITS["count"] += 1


def _compile(jitted, args, static):
    """``(program, fresh)``: the program compiled anew, outside JAX's persistent cache
    (neither loaded from nor written to it). An executable JAX loaded from its cache and
    serialized again lacks kernels (jaxlib 0.10: "Function wrapped_negate not found" when
    run); ``fresh`` is False if JAX's cache served it all the same (then it is not stored)."""
    if not _HITS["listening"]:
        jax.monitoring.register_event_listener(_count_hits)
        _HITS["listening"] = True
    hits = _HITS["count"]
    was = jax.config.values["jax_persistent_cache_min_compile_time_secs"]
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1e9)
    try:
        program = jitted.lower(*args, **static).compile(
            compiler_options={**dict(compiler.options()), **_OWN_KEY})
    finally:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", was)
    return program, _HITS["count"] == hits


def _store(path: str, entry) -> None:
    """Write ``entry`` to ``path`` atomically; a cache that cannot be written is skipped."""
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, "wb") as f:
            pickle.dump(entry, f)
        os.replace(tmp, path)
    except OSError:
        pass


def trim(where: str, max_bytes: int | None = None) -> None:
    """Remove the entries of ``where`` used least recently until it holds at most
    ``max_bytes`` (default :data:`MAX_BYTES`)."""
    limit = MAX_BYTES if max_bytes is None else max_bytes
    try:
        entries = [os.path.join(where, f) for f in os.listdir(where) if f.endswith(".pkl")]
        stats = sorted(((os.stat(p).st_mtime, os.path.getsize(p), p) for p in entries),
                       reverse=True)
    except OSError:
        return
    total = 0
    for _, size, p in stats:
        total += size
        if total > limit:
            try:
                os.remove(p)
            except OSError:
                pass
