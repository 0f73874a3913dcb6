"""Start-up checks of a composed run config: unknown keys and wrong types fail before any work,
with the key named.

Hydra already rejects command-line overrides of keys that do not exist (struct mode). What it does
not catch: keys added in YAML files or with ``+key=...`` that the target does not take, and values
of the wrong type, which would otherwise fail minutes later (after the data are read) or not at
all. The schema is the code itself: every ``_target_`` node that training instantiates (``data``,
``model``, ``task`` with its optimizer and scheduler, ``trainer``, ``callbacks``, ``logger``) is
checked against the signature and type hints of the callable it names, and the run-level keys
against :class:`RunSchema`. Scalars are checked strictly (``int`` takes no ``2.5``, ``float`` takes
ints, ``bool`` takes only booleans, ``Literal`` its values); lists and mappings by kind; nested
``_target_`` nodes are accepted wherever an object is expected and checked themselves.
"""
from __future__ import annotations

import collections.abc as cabc
import dataclasses
import difflib
import enum
import inspect
import os
import types
import typing
from pathlib import PurePath
from typing import Any, Literal, Optional, Union

import hydra
from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import MissingMandatoryValue, OmegaConfBaseException

#: The groups whose ``_target_`` nodes training and evaluation instantiate.
CHECKED_GROUPS = ("data", "orientation", "model", "task", "trainer", "callbacks", "logger")
_HYDRA_KEYS = {"_target_", "_partial_", "_recursive_", "_convert_", "_args_"}
_SEQUENCES = (list, tuple, set, frozenset, cabc.Sequence, cabc.MutableSequence, cabc.Iterable, cabc.Collection,
              cabc.Set)
_MAPPINGS = (dict, cabc.Mapping, cabc.MutableMapping)


class ConfigError(ValueError):
    """A config that cannot run; the message names every offending key."""


@dataclasses.dataclass
class RunSchema:
    """Run-level keys of ``train.yaml`` / ``eval.yaml``."""

    task_name: str
    seed: int
    tags: list
    ckpt_path: Optional[str] = None
    resume: bool = False
    train: bool = True
    test: bool = True
    optimized_metric: Optional[str] = None


#: The run-level keys a command accepts beside its config groups.
RUN_KEYS = frozenset(f.name for f in dataclasses.fields(RunSchema))


def _describe(tp: Any) -> str:
    """A short readable name of an annotation."""
    return str(tp).replace("typing.", "").replace("collections.abc.", "") if not isinstance(tp, type) else tp.__name__


def accepts(tp: Any, value: Any) -> bool:
    """Whether config ``value`` (a plain container from ``OmegaConf.to_container``) fits annotation ``tp``."""
    if tp in (Any, object, inspect.Parameter.empty) or isinstance(tp, (typing.TypeVar, typing.ForwardRef, str)):
        return True
    if isinstance(value, dict) and "_target_" in value:
        return True  # instantiated separately, checked as its own node
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is Union or origin is types.UnionType:
        return any(accepts(a, value) for a in args)
    if origin is Literal:
        return any(value == a and type(value) is type(a) for a in args)
    if tp is type(None):
        return value is None
    if value is None:
        return False
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if tp is str:
        return isinstance(value, str)
    base = origin if origin is not None else tp
    if base in _SEQUENCES:
        return isinstance(value, list)
    if base in _MAPPINGS:
        return isinstance(value, dict)
    if base is cabc.Callable:
        return False  # a plain value where a callable is expected (callables come from _target_ nodes)
    if isinstance(base, type):
        if issubclass(base, (PurePath, os.PathLike)):
            return isinstance(value, str)
        if issubclass(base, enum.Enum):
            return any(value in (m.name, m.value) for m in base)
        return isinstance(value, base)
    return True  # an annotation form this check does not know: do not block the run


def _parameters(target: Any) -> tuple[dict[str, inspect.Parameter], bool, dict[str, Any]]:
    """``(parameters, takes any **kwargs, type hints)`` of a class's ``__init__`` or a function.

    A class whose ``__init__`` takes ``**kwargs`` is taken to pass them on to its parent (``super().__init__(...,
    **kwargs)``): the parent's parameters are accepted too, checked against the parent's hints.
    """
    func = target.__init__ if isinstance(target, type) else target
    signature = inspect.signature(func if isinstance(target, type) else target)
    params = {n: p for n, p in signature.parameters.items()
              if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD) and n != "self"}
    var_kw = any(p.kind is p.VAR_KEYWORD for p in signature.parameters.values())
    try:
        hints = typing.get_type_hints(func)
    except Exception:  # forward references that only exist for type checkers: check what resolves
        hints = {}
        for name, param in params.items():
            annotation = param.annotation
            if isinstance(annotation, str):
                try:
                    annotation = eval(annotation, getattr(inspect.unwrap(func), "__globals__", {}))
                except Exception:
                    annotation = Any
            hints[name] = annotation
    parent = next((c for c in target.__mro__[1:] if "__init__" in vars(c)), None) if isinstance(target, type) else None
    if var_kw and parent is not None and parent is not object:
        parent_params, var_kw, parent_hints = _parameters(parent)
        params = {**parent_params, **params}
        hints = {**parent_hints, **hints}
    return params, var_kw, hints


def _check_node(key: str, node: dict, errors: list[str]) -> None:
    target_path = node["_target_"]
    try:
        target = hydra.utils.get_object(target_path)
    except Exception as err:
        errors.append(f"{key}._target_: cannot import '{target_path}' ({err})")
        return
    params, var_kw, hints = _parameters(target)
    for name, value in node.items():
        if name in _HYDRA_KEYS:
            continue
        full = f"{key}.{name}" if key else name
        if name not in params:
            if not var_kw:
                close = difflib.get_close_matches(name, list(params), n=1)
                hint = f"; did you mean '{key}.{close[0]}'?" if close else f"; it takes {sorted(params)}"
                errors.append(f"{full}: unknown key, not a parameter of {target_path}{hint}")
            continue
        tp = hints.get(name, Any)
        if not accepts(tp, value):
            errors.append(f"{full}: expected {_describe(tp)}, got {type(value).__name__} {value!r} "
                          f"(parameter '{name}' of {target_path})")


def _interpolations(node: Any, key: str = "") -> set[str]:
    """Full keys of the nodes of ``node`` that are interpolations (e.g. ``task.net: ${model}``)."""
    found: set[str] = set()
    if isinstance(node, (DictConfig, ListConfig)):
        names = list(node.keys()) if isinstance(node, DictConfig) else range(len(node))
        for name in names:
            full = (f"{key}.{name}" if key else str(name)) if isinstance(node, DictConfig) else f"{key}[{name}]"
            child = node._get_node(name)
            if child is not None and child._is_interpolation():
                found.add(full)
            elif isinstance(child, (DictConfig, ListConfig)):
                found |= _interpolations(child, full)
    return found


def _walk(key: str, value: Any, errors: list[str], skip: set[str]) -> None:
    """Check every ``_target_`` node under ``value``; nodes that interpolate another node are
    checked where that node lives."""
    if key in skip:
        return
    if isinstance(value, dict):
        if "_target_" in value:
            _check_node(key, value, errors)
        for name, child in value.items():
            if name not in _HYDRA_KEYS:
                _walk(f"{key}.{name}" if key else str(name), child, errors, skip)
    elif isinstance(value, list):
        for i, child in enumerate(value):
            _walk(f"{key}[{i}]", child, errors, skip)


def _check_run_keys(container: dict, errors: list[str]) -> None:
    hints = typing.get_type_hints(RunSchema)
    for field in dataclasses.fields(RunSchema):
        value = container.get(field.name)
        if field.name in container and not accepts(hints[field.name], value):
            errors.append(f"{field.name}: expected {_describe(hints[field.name])}, "
                          f"got {type(value).__name__} {value!r}")


def validate_config(cfg: DictConfig) -> None:
    """Raise :class:`ConfigError` naming every unknown key, wrong-typed value or missing value."""
    try:
        container = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
    except OmegaConfBaseException as err:
        key = getattr(err, "full_key", None) or "?"
        if isinstance(err, MissingMandatoryValue):
            message = f"{key}: no value given (???); set it on the command line, e.g. {key}=..."
        else:
            message = f"{key}: cannot be resolved: {str(err).splitlines()[0]}"
        if key == "data.root":
            from idol_lightning.data.idol_reader import NO_DATA_HINT

            message += f"\n  data.root is a folder in the IDOL layout: {NO_DATA_HINT}"
        raise ConfigError(message) from None
    errors: list[str] = []
    _check_run_keys(container, errors)
    if isinstance(container.get("data"), dict) and container["data"].get("root") is None:
        from idol_lightning.data.idol_reader import NO_DATA_HINT

        errors.append(f"data.root: no value given; it is a folder in the IDOL layout: {NO_DATA_HINT}")
    skip = _interpolations(cfg)
    for group in CHECKED_GROUPS:
        if group in container:
            _walk(group, container[group], errors, skip)
    if errors:
        raise ConfigError("invalid config:\n  " + "\n  ".join(errors))
