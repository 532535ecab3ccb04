"""Finding a law by the name a scenario gives it (``[controller] kind``).

Four forms, tried in this order:

* a built-in name: ``pndsc``, ``ndsc``, ``dsc-model``, ``cre`` (:data:`BUILTIN`; docs/baselines.md);
* an entry point of the group ``auv_mujoco.controllers`` (an installed package's ``name = "pkg.mod:Class"``);
* an import path ``"pkg.module:Class"`` (importable from ``sys.path``);
* a file ``"laws.py:Class"``, relative to the scenario file's folder (or absolute). The file and its folder
  must belong to you (or root) and not be writable by others, nor may any folder above it, since its code runs in
  this process.

Errors are :class:`controllers.interface.LawError` whose message starts with ``controller.kind`` (or the key
given), in one line.

:data:`BUILTIN` is the one list of the shipped laws. What else a law offers is declared by its class and read
here: :func:`batched_form` (the vectorised fleet implementation the testbed may run instead of one object per
follower: ``fleet_class`` when ``batchable``) and :func:`native_kind` (that fleet implementation's law in the
native core: ``native_kind``, built-in laws only, since the native core is part of the testbed).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib
import importlib.metadata
import importlib.util
import inspect
import os
import stat
import sys
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from controllers.interface import Law, LawError

__all__ = ["BUILTIN", "ENTRY_POINT_GROUP", "LawInfo", "available", "batched_form", "is_file_kind", "load_member",
           "make_params", "native_kind", "normalise_kind", "resolve"]

ENTRY_POINT_GROUP = "auv_mujoco.controllers"

BUILTIN: dict[str, str] = {
    "pndsc": "controllers.dsc_law:PNDSCLaw",
    "ndsc": "controllers.dsc_law:NDSCLaw",
    "pndsc-sat": "controllers.dsc_law:SaturationAwarePNDSCLaw",
    "ndsc-sat": "controllers.dsc_law:SaturationAwareNDSCLaw",
    "dsc-model": "controllers.baselines:DSCModel",
    "cre": "controllers.baselines:CaoRenEgerstedt",
}
"""Built-in laws: name -> import path."""


@dataclass(frozen=True)
class LawInfo:
    """One law ``auv-mujoco controllers`` lists."""

    name: str
    origin: str  # "built-in" or "entry point (dist)"
    target: str  # "module:Class"
    description: str = ""
    error: str | None = None


def is_file_kind(kind: str) -> bool:
    """True for the ``file.py:Class`` form."""
    return ":" in kind and kind.rsplit(":", 1)[0].endswith(".py")


def _entry_points() -> dict[str, Any]:
    from importlib.metadata import entry_points  # only for a kind that is not a built-in (import cost ~20 ms)

    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def _check_class(obj: Any, kind: str, key: str) -> type[Law]:
    if not (inspect.isclass(obj) and issubclass(obj, Law)):
        raise LawError(f"{key}: {kind!r} is not a controllers.interface.Law subclass (got {type(obj).__name__})")
    if inspect.isabstract(obj):
        missing = ", ".join(sorted(obj.__abstractmethods__))
        raise LawError(f"{key}: {kind!r} does not implement {missing}")
    if not (dataclasses.is_dataclass(obj.Params) and isinstance(obj.Params, type)):
        raise LawError(f"{key}: {kind!r}: its Params must be a dataclass")
    return obj


def _member(mod: Any, name: str, where: str, kind: str, key: str, check: Any = _check_class) -> Any:
    """The Law class ``name`` of a loaded module (``where`` names it in the message), or with ``check = None``
    whatever object that name is."""
    try:
        obj = getattr(mod, name)
    except AttributeError:
        raise LawError(f"{key}: {where} has no {name!r}") from None
    return obj if check is None else check(obj, kind, key)


def _import_path(target: str, kind: str, key: str, check: Any = _check_class) -> Any:
    module, _, name = target.partition(":")
    if not module or not name:
        raise LawError(f"{key}: {kind!r} is not a law name: expected a built-in ({', '.join(BUILTIN)}), an "
                       "entry point, 'package.module:Class' or 'file.py:Class'")
    try:
        mod = importlib.import_module(module)
    except Exception as e:  # the user's module: any error in it is reported, in one line
        raise LawError(f"{key}: cannot import {module!r}: {type(e).__name__}: {e}") from e
    return _member(mod, name, f"module {module!r}", kind, key, check)


def _owned_safely(path: Path) -> str | None:
    """Why code at ``path`` must not be run, or None: the file and every folder above it must belong to you or to
    root, and no one else may be able to change them. So none may be writable by every user (a folder with the
    sticky bit, such as /tmp, excepted: others cannot rename or remove what is yours in it) or by a group other
    than your own private one (the group of your user alone)."""
    uid = os.getuid()
    for p in (path, *path.parents):
        st = p.stat()
        if st.st_uid not in (uid, 0):
            return f"{p} belongs to another user"
        if st.st_mode & stat.S_IWOTH and not (p.is_dir() and st.st_mode & stat.S_ISVTX):
            return f"{p} is writable by every user"
        if st.st_mode & stat.S_IWGRP and not _private_group(st.st_gid, uid):
            return f"{p} is writable by its group"
    return None


def _private_group(gid: int, uid: int) -> bool:
    """Whether group ``gid`` is user ``uid``'s own private group: the user's primary group, with no other member."""
    try:
        import grp
        import pwd
    except ImportError:  # not POSIX: no group permissions to weigh
        return True
    try:
        user, group = pwd.getpwuid(uid), grp.getgrgid(gid)
    except KeyError:
        return False
    return user.pw_gid == gid and set(group.gr_mem) <= {user.pw_name}


def _import_file(target: str, kind: str, key: str, base_dir: Path | None, check: Any = _check_class) -> Any:
    file_part, _, name = target.rpartition(":")
    path = Path(file_part).expanduser()
    if not path.is_absolute():
        path = (base_dir or Path.cwd()) / path
    path = path.resolve()
    if not path.is_file():
        raise LawError(f"{key}: {kind!r}: no such file {path}")
    why = _owned_safely(path)
    if why:
        raise LawError(f"{key}: {kind!r}: refusing to run code from {path}: {why}")
    mod_name = "auv_mujoco_user_law_" + hashlib.sha256(str(path).encode()).hexdigest()[:16]
    mod = sys.modules.get(mod_name)
    if mod is None:
        spec = importlib.util.spec_from_file_location(mod_name, path)
        if spec is None or spec.loader is None:
            raise LawError(f"{key}: {kind!r}: cannot load {path}")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[mod_name] = mod  # dataclasses and pickling look the module up by name
        if str(path.parent) not in sys.path:  # its own helper modules, from the folder just checked (last: a
            sys.path.append(str(path.parent))  # module of that name elsewhere on the path comes first)
        try:
            code = path.read_bytes()  # the bytes that run are the bytes hashed (law_source)
            _FILE_SHA256[path] = hashlib.sha256(code).hexdigest()
            exec(compile(code, str(path), "exec"), mod.__dict__)  # noqa: S102 -- the user's law, checked above
        except Exception as e:
            del sys.modules[mod_name]
            raise LawError(f"{key}: cannot import {path.name}: {type(e).__name__}: {e}") from e
    return _member(mod, name, path.name, kind, key, check)


def load_member(kind: str, *, base_dir: Path | None = None, key: str) -> Any:
    """The object a ``"file.py:Name"`` or ``"pkg.module:Name"`` names, loaded as a law's file or import path is
    (the same ownership checks on a file), without the checks of a law (for other plug-ins, e.g. a current
    field). Errors are LawError starting with ``key``."""
    if not isinstance(kind, str) or ":" not in kind:
        raise LawError(f"{key}: {kind!r}: expected 'package.module:Name' or 'file.py:Name'")
    if is_file_kind(kind):
        return _import_file(kind, kind, key, base_dir, None)
    return _import_path(kind, kind, key, None)


def normalise_kind(kind: Any, *, base_dir: Path | None = None, key: str = "controller.kind") -> str:
    """The kind as stored in a resolved scenario: built-in names lower-cased, file paths made absolute.

    Raises:
        LawError: not a non-empty string.
    """
    if not isinstance(kind, str) or not kind.strip():
        raise LawError(f"{key}: must be a non-empty string (a law name), got {kind!r}")
    kind = kind.strip()
    if kind.lower() in BUILTIN:
        return kind.lower()
    if is_file_kind(kind):
        file_part, _, name = kind.rpartition(":")
        path = Path(file_part).expanduser()
        if not path.is_absolute():
            path = (base_dir or Path.cwd()) / path
        return f"{path.resolve()}:{name}"
    return kind


def resolve(kind: Any, *, base_dir: Path | None = None, key: str = "controller.kind") -> type[Law]:
    """The Law class a kind names (see the module docstring for the forms).

    Raises:
        LawError: unknown name, import error, not a Law subclass; one line starting with ``key``.
    """
    kind = normalise_kind(kind, base_dir=base_dir, key=key)
    if kind in BUILTIN:
        return _import_path(BUILTIN[kind], kind, key)
    if is_file_kind(kind):
        return _import_file(kind, kind, key, base_dir)
    if ":" in kind:
        return _import_path(kind, kind, key)
    eps = _entry_points()
    if kind in eps:
        try:
            obj = eps[kind].load()
        except Exception as e:
            raise LawError(f"{key}: cannot load entry point {kind!r} ({eps[kind].value}): "
                           f"{type(e).__name__}: {e}") from e
        return _check_class(obj, kind, key)
    known = sorted(set(BUILTIN) | set(eps))
    raise LawError(f"{key}: unknown controller {kind!r}; expected one of {', '.join(known)}, "
                   "'package.module:Class' or 'file.py:Class'")


_FILE_SHA256: dict[Path, str] = {}
"""sha256 of each file law's bytes as this process executed them (a file is executed once per process)."""


def law_source(kind: str, *, base_dir: Path | None = None) -> dict[str, str]:
    """Where a law's code came from, for metrics.json: a file law's path and the sha256 of the bytes this process
    ran; for a built-in, an import path or an entry point, its module and the installed distribution that provides
    it (name and version; "unknown" for a module on sys.path that no distribution owns)."""
    kind = normalise_kind(kind, base_dir=base_dir)
    if is_file_kind(kind):
        path = Path(kind.rpartition(":")[0]).resolve()
        sha = _FILE_SHA256.get(path) or hashlib.sha256(path.read_bytes()).hexdigest()
        return {"kind": kind, "file": str(path), "sha256": sha}
    target = BUILTIN.get(kind) or (kind if ":" in kind else _entry_points()[kind].value)
    module = target.partition(":")[0]
    dist = _distribution_of(module.partition(".")[0])
    return {"kind": kind, "module": module, "package": dist or "unknown", "version": _version_of(dist)}


@functools.cache
def _distribution_of(top_module: str) -> str | None:
    if top_module in ("controllers", "auv_mujoco"):
        return "auv-mujoco"
    dists = importlib.metadata.packages_distributions().get(top_module, [])
    return dists[0] if dists else None


@functools.cache
def _version_of(dist: str | None) -> str:
    try:
        return importlib.metadata.version(dist) if dist else "unknown"
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def batched_form(cls: type[Law]) -> type | None:
    """The vectorised implementation a fleet running law ``cls`` may be batched into (its class attribute
    ``fleet_class``, when ``batchable``), or None: one ``cls`` object per follower."""
    fleet = getattr(cls, "fleet_class", None)
    return fleet if fleet is not None and getattr(cls, "batchable", False) else None


def native_kind(fleet_class: type) -> int | None:
    """The native core's law (``auv_ctrl.kind``) that computes what ``fleet_class`` objects compute, or None.

    Only a built-in law's batched form can have one: the first :data:`BUILTIN` law whose :func:`batched_form`
    is exactly ``fleet_class`` and that declares a ``native_kind``.
    """
    for name, target in BUILTIN.items():
        law = _import_path(target, name, "controller.kind")
        kind = getattr(law, "native_kind", None)
        if kind is not None and batched_form(law) is fleet_class:
            return int(kind)
    return None


def make_params(cls: type[Law], table: Mapping[str, Any] | None, *, key: str = "controller.params",
                params_cls: type | None = None) -> Any:
    """``cls.Params(**table)`` (or ``params_cls``, e.g. a DSC variant's ``Extra``), with unknown keys and refused
    values reported as ``key.<name>: ...``.

    TOML arrays become tuples. A ValueError/TypeError whose message starts with ``<field>:`` is prefixed with
    ``key.``; any other message with ``key: ``.
    """
    table = dict(table or {})
    params_cls = cls.Params if params_cls is None else params_cls
    fields = {f.name: f for f in dataclasses.fields(params_cls)}
    for name in table:
        if name not in fields:
            known = ", ".join(fields) or "none"
            raise LawError(f"{key}.{name}: unknown parameter of {cls.__name__} (its parameters: {known})")
    args = {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}
    hints = _field_types(params_cls)
    for name, value in args.items():
        want = hints.get(name)
        if want is not None and not _is_a(value, want):
            raise LawError(f"{key}.{name}: expected {_describe(want)}, got {value!r}")
    try:
        return params_cls(**args)
    except (ValueError, TypeError) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        head = msg.split(":", 1)[0].strip()
        raise LawError(f"{key}.{msg}" if head in fields else f"{key}: {msg}") from e


def _field_types(params_cls: type) -> dict[str, Any]:
    """The parameter dataclass's field annotations, resolved (empty where they cannot be: nothing is checked)."""
    try:
        return typing.get_type_hints(params_cls)
    except Exception:  # noqa: BLE001 -- an annotation this module cannot evaluate: the dataclass checks alone
        return {}


def _is_a(value: Any, want: Any) -> bool:
    """Whether a TOML value (lists already tuples) fits the annotation ``want``: a bool is not a number, an int
    is a float; tuples are checked element by element; an annotation not listed here accepts anything."""
    origin, args = typing.get_origin(want), typing.get_args(want)
    if want is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if want is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if want in (bool, str):
        return isinstance(value, want)
    if origin in (typing.Union, types.UnionType):
        return any(_is_a(value, a) for a in args)
    if want is type(None):
        return value is None
    if origin is tuple:
        if not isinstance(value, tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_is_a(v, args[0]) for v in value)
        return len(value) == len(args) and all(_is_a(v, a) for v, a in zip(value, args, strict=True))
    return True


def _describe(want: Any) -> str:
    origin, args = typing.get_origin(want), typing.get_args(want)
    if want is float:
        return "a number"
    if want is int:
        return "an integer"
    if want is bool:
        return "true or false"
    if want is str:
        return "a string"
    if want is type(None):
        return "nothing"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_describe(args[0]).removeprefix('a ').removeprefix('an ')}s"
        if len(set(args)) == 1:
            return f"a list of {len(args)} {_describe(args[0]).removeprefix('a ').removeprefix('an ')}s"
        return "a list of " + ", ".join(_describe(a) for a in args)
    return str(want)


def available() -> list[LawInfo]:
    """Every built-in and installed (entry point) law, with its description, for ``auv-mujoco controllers``."""
    out: list[LawInfo] = []
    for name, target in BUILTIN.items():
        try:
            cls = _import_path(target, name, "controller.kind")
            out.append(LawInfo(name, "built-in", target, cls.description or _first_line(cls)))
        except LawError as e:
            out.append(LawInfo(name, "built-in", target, error=str(e)))
    for name, ep in sorted(_entry_points().items()):
        dist = getattr(getattr(ep, "dist", None), "name", None)
        origin = f"entry point ({dist})" if dist else "entry point"
        try:
            cls = _check_class(ep.load(), name, "controller.kind")
            out.append(LawInfo(name, origin, ep.value, cls.description or _first_line(cls)))
        except Exception as e:
            out.append(LawInfo(name, origin, ep.value, error=f"{type(e).__name__}: {e}"))
    return out


def _first_line(cls: type) -> str:
    doc = inspect.getdoc(cls) or ""
    return doc.splitlines()[0] if doc else ""
