"""Registries: one per kind of component (worlds, timers, representations).

A :class:`Registry` maps a name (``"ou"``, ``"gp"``, ``"microstimuli"``) to the component's
config dataclass and a one-line help. The config is the factory: its ``build(...)`` makes
the component (each kind's protocol says with which arguments: a world config's
``build()`` makes a world, a timer config's ``build(world, rng)`` a timer). Everything that
offers a choice of component - every command, the sweep options, ``fit`` and
``reproduce`` - asks the registry for the names, validates a name once
(:meth:`Registry.canonical`) and reads the defaults, types and help of the component's
parameters from its dataclass fields (:func:`config_fields`)::

    from chronoception.worlds import WORLDS

    @WORLDS.register("toy")
    @dataclass(frozen=True)
    class ToyWorldConfig:
        n_sensors: int = 3  # a field: an option of every command (-w n_sensors=5)

        def build(self) -> ToyWorld: ...

    WORLDS.make("toy", {"n_sensors": "5"})   # ToyWorldConfig(n_sensors=5)

A component may also be registered by where its config lives, ``"module:Class"`` (as
Gymnasium's ``entry_point``) with its one-line help: the registry then lists, describes and
validates its name without importing the module, which is imported the first time the
config is needed (``make``, ``fields``, building it). This keeps ``chronoception --help``
free of numba, SciPy and MuJoCo. A dataclass field whose default is a registered component
takes :meth:`Registry.default_factory` (``field(default_factory=WORLDS.default_factory("ou"))``),
so that commands read the default's name (:meth:`Registry.default_name`) without making it.

This module is the bottom layer: it imports nothing of the package.
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import functools
import importlib
import inspect
import itertools
import math
import re
import sys
import textwrap
import types
import typing
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

__all__ = [
    "ConfigField",
    "Entry",
    "Registry",
    "config_fields",
    "make_config",
    "parse_assignments",
]

C = TypeVar("C")
FieldValue = bool | int | float | str | tuple[Any, ...] | None

_NULL_WORDS = ("none", "null")
_TRUE_WORDS = ("true", "yes", "on", "1")
_FALSE_WORDS = ("false", "no", "off", "0")


def _did_you_mean(word: str, choices: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


@dataclass(frozen=True)
class ConfigField:
    """One settable parameter of a config dataclass, as read from the field itself.

    ``kind`` is ``bool``, ``int``, ``float``, ``str`` or ``tuple`` (of ``element``);
    ``choices`` lists the allowed strings of a ``Literal`` type; ``nullable`` says that
    ``None`` is allowed. ``help`` is the first sentence of the field's docstring (the
    string literal below the field, as in this package's dataclasses).
    """

    name: str
    kind: type
    default: FieldValue
    help: str = ""
    choices: tuple[str, ...] = ()
    nullable: bool = False
    element: type | None = None
    length: int | None = None

    @property
    def type_name(self) -> str:
        """``int``, ``float``, ``both|long|short``, ``tuple[float, float]``, ... (``|None``)."""
        if self.choices:
            text = "|".join(self.choices)
        elif self.kind is tuple:
            assert self.element is not None
            inner = self.element.__name__
            text = f"tuple[{', '.join([inner] * self.length)}]" if self.length else f"{inner},..."
        else:
            text = self.kind.__name__
        return f"{text}|None" if self.nullable else text

    def check(self, value: Any, where: str) -> FieldValue:
        """``value`` (a typed value, e.g. from TOML) as this field's type, or ``ValueError``."""
        if value is None:
            if self.nullable:
                return None
            raise ValueError(f"{where} cannot be null")
        if self.kind is bool:
            if isinstance(value, bool):
                return value
            raise ValueError(f"{where} must be true or false, got {value!r}")
        if self.kind is int:
            if isinstance(value, int) and not isinstance(value, bool):
                return int(value)
            raise ValueError(f"{where} must be an integer, got {value!r}")
        if self.kind is float:
            if isinstance(value, int | float) and not isinstance(value, bool):
                number = float(value)
                if math.isfinite(number):
                    return number
            raise ValueError(f"{where} must be a finite number, got {value!r}")
        if self.kind is tuple:
            assert self.element is not None
            if not isinstance(value, list | tuple):
                raise ValueError(f"{where} must be a list of {self.element.__name__}s")
            if self.length is not None and len(value) != self.length:
                raise ValueError(f"{where} must have {self.length} values, got {len(value)}")
            item = ConfigField(self.name, self.element, None)
            return tuple(item.check(v, f"{where}[{i}]") for i, v in enumerate(value))
        if not isinstance(value, str):
            raise ValueError(f"{where} must be a string, got {value!r}")
        if self.choices:
            key = value.strip().lower()
            if key not in self.choices:
                raise ValueError(
                    f"{where}: unknown value {value!r}; choose one of: {', '.join(self.choices)}"
                )
            return key
        return value

    def parse(self, text: str, where: str) -> FieldValue:
        """``text`` (a command-line value) as this field's type, or ``ValueError``."""
        word = text.strip()
        if self.nullable and word.lower() in _NULL_WORDS:
            return None
        if self.kind is bool:
            if word.lower() in _TRUE_WORDS:
                return True
            if word.lower() in _FALSE_WORDS:
                return False
            raise ValueError(f"{where} must be true or false, got {text!r}")
        if self.kind is int or self.kind is float:
            try:
                number = int(word) if self.kind is int else float(word)
            except ValueError:
                kind = "an integer" if self.kind is int else "a number"
                raise ValueError(f"{where} must be {kind}, got {text!r}") from None
            return self.check(number, where)
        if self.kind is tuple:
            assert self.element is not None
            item = ConfigField(self.name, self.element, None)
            parts = [p for p in word.split(",") if p.strip()]
            return self.check([item.parse(p, where) for p in parts], where)
        return self.check(text, where)


def _attribute_docs(cls: type) -> dict[str, str]:
    """Field name -> docstring (the string literal just below each field) of ``cls``."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass is object:
            continue
        docs.update(_class_attribute_docs(klass))
    return docs


@functools.cache
def _module_tree(filename: str) -> ast.Module | None:
    """The parsed source of a module file (each file parsed once; None if unreadable)."""
    try:
        with open(filename, encoding="utf-8") as handle:
            return ast.parse(handle.read())
    except (OSError, SyntaxError, UnicodeDecodeError):
        return None


def _class_node(klass: type) -> ast.ClassDef | None:
    """The ``class`` statement of ``klass``: found by its qualified name in its module's
    parsed file (cheap: ``inspect.getsource`` tokenizes the block again for every class),
    or, for a class defined inside a function, through ``inspect``."""
    parts = klass.__qualname__.split(".")
    module = sys.modules.get(klass.__module__)
    filename = getattr(module, "__file__", None)
    if "<locals>" not in parts and isinstance(filename, str):
        tree = _module_tree(filename)
        body: list[ast.stmt] = tree.body if tree is not None else []
        node: ast.ClassDef | None = None
        for part in parts:
            node = next((n for n in body if isinstance(n, ast.ClassDef) and n.name == part), None)
            if node is None:
                break
            body = node.body
        if node is not None:
            return node
    try:
        source = textwrap.dedent(inspect.getsource(klass))
    except (OSError, TypeError):
        return None
    tree = ast.parse(source)
    first = tree.body[0] if tree.body else None
    return first if isinstance(first, ast.ClassDef) else None


@functools.cache
def _class_attribute_docs(klass: type) -> dict[str, str]:
    node_class = _class_node(klass)
    if node_class is None:
        return {}
    docs: dict[str, str] = {}
    body = node_class.body
    for node, after in itertools.pairwise(body):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
            and isinstance(after.value.value, str)
        ):
            docs[node.target.id] = after.value.value
    return docs


def _first_sentence(doc: str) -> str:
    """Up to the first full stop that ends a sentence ("eq. (5)", "e.g. x" do not)."""
    text = " ".join(doc.replace("``", "").split())
    end = re.search(r"\.\s+(?=[A-Z])", text)
    return text if end is None else text[: end.start() + 1]


def _describe_type(hint: Any) -> dict[str, Any] | None:
    """kind/choices/nullable/element/length of a type hint, or None if no option can set it."""
    origin = typing.get_origin(hint)
    if origin is typing.Union or origin is types.UnionType:
        members = typing.get_args(hint)
        nullable = type(None) in members
        parts = [_describe_type(m) for m in members if m is not type(None)]
        usable = [p for p in parts if p is not None]
        if not usable:
            return None
        # a Literal among other types (e.g. Literal["fit", "known"] | Calibration): the
        # strings are what an option can give
        literal = [p for p in usable if p["choices"]]
        described = literal[0] if literal else usable[0]
        return {**described, "nullable": nullable or described["nullable"]}
    if origin is typing.Literal:
        values = typing.get_args(hint)
        if not all(isinstance(v, str) for v in values):
            return None
        return {"kind": str, "choices": tuple(values), "nullable": False}
    if origin is tuple:
        args = typing.get_args(hint)
        variadic = len(args) == 2 and args[1] is Ellipsis
        items = set(args[:1] if variadic else args)
        if len(items) != 1 or next(iter(items)) not in (int, float, str, bool):
            return None
        length = None if variadic else len(args)
        return {
            "kind": tuple,
            "choices": (),
            "nullable": False,
            "element": next(iter(items)),
            "length": length,
        }
    if hint in (bool, int, float, str):
        return {"kind": hint, "choices": (), "nullable": False}
    return None


def config_fields(cls: type[Any]) -> tuple[ConfigField, ...]:
    """The settable fields of config dataclass ``cls``: type, default and help from the
    dataclass itself (fields of other types, e.g. a nested config, are left out)."""
    if cls not in _FIELDS:
        _FIELDS[cls] = _read_fields(cls)
    return _FIELDS[cls]


_FIELDS: dict[type[Any], tuple[ConfigField, ...]] = {}


def _read_fields(cls: type[Any]) -> tuple[ConfigField, ...]:
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls.__name__} is not a dataclass")
    try:
        hints = typing.get_type_hints(cls)
    except NameError as error:  # an annotation names a type its module does not define
        raise TypeError(f"cannot read the field types of {cls.__name__}: {error}") from None
    docs = _attribute_docs(cls)
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        described = _describe_type(hints[f.name])
        if described is None:
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            raise TypeError(f"{cls.__name__}.{f.name} needs a default to be a config field")
        out.append(
            ConfigField(
                name=f.name,
                default=tuple(default) if isinstance(default, list) else default,
                help=f.metadata.get("help", _first_sentence(docs.get(f.name, ""))),
                **described,
            )
        )
    return tuple(out)


def parse_assignments(items: Sequence[str], flag: str) -> dict[str, str]:
    """``["key=value", ...]`` (a repeatable command-line option) as a dict; ``ValueError``
    naming ``flag`` for an item without ``=`` or a key given twice."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not key:
            raise ValueError(f"{flag}: expected KEY=VALUE, got {item!r}")
        if key in out:
            raise ValueError(f"{flag}: {key!r} given twice")
        out[key] = value
    return out


def make_config(cls: type[C], values: Mapping[str, Any], where: str, *, text: bool = False) -> C:
    """``cls(**values)`` with every key and value checked against ``cls``'s fields first.

    ``text=True`` parses string values (command line); otherwise values must already have
    the field's type (TOML, JSON, Python). Errors are one-line ``ValueError``\\ s that name
    ``where`` (e.g. "world 'ou'") and the field.
    """
    fields = {f.name: f for f in config_fields(cls)}
    checked: dict[str, Any] = {}
    for key, value in values.items():
        if key not in fields:
            known = ", ".join(fields) or "none"
            raise ValueError(
                f"unknown option {key!r} of {where}{_did_you_mean(key, list(fields))}; "
                f"its options: {known}"
            )
        label = f"{where}: {key}"
        field = fields[key]
        checked[key] = field.parse(value, label) if text else field.check(value, label)
    try:
        return cls(**checked)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{where}: {error}") from None


def _check_defaults(cls: type[Any], kind: str) -> None:
    """Every init field of dataclass ``cls`` has a default (no type hints read: cheap)."""
    if not isinstance(cls, type) or not dataclasses.is_dataclass(cls):
        raise TypeError(f"a {kind} config must be a dataclass, got {cls!r}")
    for f in dataclasses.fields(cls):
        missing = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if f.init and missing:
            raise TypeError(f"{cls.__name__}.{f.name} needs a default to be a config field")


@functools.cache
def _import_config(location: str, kind: str) -> type[Any]:
    """The class at ``"module:Class"`` (imported now), checked as a registered config."""
    module, _, attribute = location.partition(":")
    config: type[Any] = getattr(importlib.import_module(module), attribute)
    _check_defaults(config, kind)
    return config


@dataclass(frozen=True)
class Entry(Generic[C]):
    """A registered component: its name, config dataclass and one-line help.

    ``source`` is the config class itself, or where it lives (``"module:Class"``): then
    the module is imported the first time :attr:`config` is read.
    """

    name: str
    source: type[C] | str
    help: str
    kind: str = "component"

    @property
    def config(self) -> type[C]:
        """The config dataclass (importing its module if it was registered by location)."""
        if isinstance(self.source, str):
            return _import_config(self.source, self.kind)
        return self.source

    @property
    def imported(self) -> bool:
        """Whether the config class exists yet (given, or its module already imported)."""
        if not isinstance(self.source, str):
            return True
        return self.source.partition(":")[0] in sys.modules

    @property
    def fields(self) -> tuple[ConfigField, ...]:
        """The config's settable fields (:func:`config_fields`)."""
        return config_fields(self.config)


@dataclass(frozen=True)
class _DefaultFactory(Generic[C]):
    """Makes a registered component's config with its own defaults (a dataclass
    ``default_factory``); ``name`` says which component without making it."""

    registry: Registry[C]
    name: str

    def __call__(self) -> C:
        return self.registry[self.name].config()


class Registry(Generic[C]):
    """Names -> config dataclasses of one kind of component (``kind``: "world", "timer", ...).

    Lookups are case-insensitive and ignore surrounding spaces; an unknown name is a
    one-line ``ValueError`` that lists the names and suggests the nearest.
    """

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._entries: dict[str, Entry[C]] = {}

    def register(
        self, name: str, config: type[C] | str | None = None, help: str | None = None
    ) -> Any:
        """Register ``config`` under ``name``; with ``config`` omitted, a class decorator.

        ``config`` is the config dataclass, or where it lives (``"module:Class"``, imported
        when first needed; ``help`` is then required, so that listing the names imports
        nothing). ``help`` defaults to the first sentence of the config's docstring. The
        config must be a dataclass whose fields all have defaults (every command can then
        build it from the name alone). Registering a name again replaces the entry.
        """
        if config is None:

            def decorate(cls: type[C]) -> type[C]:
                self.register(name, cls, help)
                return cls

            return decorate
        key = name.strip().lower()
        if not key or not key.replace("_", "").replace("-", "").isalnum():
            raise ValueError(f"a {self.kind} name must be a word, got {name!r}")
        if isinstance(config, str):
            module, colon, attribute = config.partition(":")
            if not (module and colon and attribute.isidentifier()):
                raise ValueError(f"a {self.kind} location must be 'module:Class', got {config!r}")
            if help is None:
                raise ValueError(
                    f"{self.kind} {key!r}: a component registered by location needs help"
                )
            self._entries[key] = Entry(key, config, help, self.kind)
            return config
        _check_defaults(config, self.kind)  # fails here, not in a command
        line = help if help is not None else _first_sentence(inspect.getdoc(config) or "")
        self._entries[key] = Entry(key, config, line, self.kind)
        return config

    def unregister(self, name: str) -> None:
        """Remove ``name`` (for tests that register a component of their own)."""
        del self._entries[self.canonical(name)]

    def canonical(self, name: str) -> str:
        """The registered name for ``name`` (case-insensitive), or a one-line ``ValueError``."""
        key = name.strip().lower() if isinstance(name, str) else repr(name)
        if key in self._entries:
            return key
        raise ValueError(
            f"unknown {self.kind} {name!r}; choose one of: {', '.join(self._entries)}"
            f"{_did_you_mean(str(key), list(self._entries))}"
        )

    def __getitem__(self, name: str) -> Entry[C]:
        return self._entries[self.canonical(name)]

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name.strip().lower() in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def names(self) -> tuple[str, ...]:
        """Registered names, in registration order."""
        return tuple(self._entries)

    def entries(self) -> tuple[Entry[C], ...]:
        """Registered entries, in registration order."""
        return tuple(self._entries.values())

    def name_of(self, config: object) -> str:
        """The name ``config``'s class is registered under (``ValueError`` if none)."""
        for entry in self._entries.values():
            # a config of a class whose module was never imported cannot exist
            if entry.imported and type(config) is entry.config:
                return entry.name
        raise ValueError(f"{type(config).__name__} is not a registered {self.kind}")

    def default_factory(self, name: str) -> Callable[[], C]:
        """A dataclass ``default_factory``: ``name``'s config with its own defaults, made when
        the dataclass is (``name`` is checked now, its module imported then)."""
        return _DefaultFactory(self, self.canonical(name))

    def default_name(self, cls: type[Any], attribute: str) -> str:
        """The name of the component that field ``attribute`` of dataclass ``cls`` defaults
        to, read without making it when the default is a :meth:`default_factory`."""
        field = next(f for f in dataclasses.fields(cls) if f.name == attribute)
        factory = field.default_factory
        if isinstance(factory, _DefaultFactory) and factory.registry is self:
            return factory.name
        default = field.default if factory is dataclasses.MISSING else factory()
        return self.name_of(default)

    def make(self, name: str, values: Mapping[str, Any] | None = None, *, text: bool = False) -> C:
        """The config of ``name`` with ``values`` set (see :func:`make_config`)."""
        entry = self[name]
        return make_config(entry.config, values or {}, f"{self.kind} {entry.name!r}", text=text)

    def describe(self) -> str:
        """``"ou: synthetic ...; robot: ..."``: names and help, for command help texts."""
        return "; ".join(
            f"{e.name}: {e.help.rstrip('.')}" if e.help else e.name for e in self._entries.values()
        )

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {list(self._entries)})"
