"""Package namespaces that import their modules on first use (PEP 562).

A package's ``__init__.py`` lists its public names as imports inside an
``if TYPE_CHECKING:`` block (what type checkers and readers see) and, at run time, hands
that same file to :func:`lazy_exports`, which returns the module's ``__getattr__``,
``__dir__`` and ``__all__``: ``from chronoception.learning import train`` then imports
``chronoception.learning.training`` the first time ``train`` is asked for, not when the
package is. Importing one light module of a package (a config, a registry) so costs only
that module - the reason ``chronoception --help`` does not load numba, SciPy or MuJoCo.
The ``if TYPE_CHECKING:`` imports are the one list of what the package exports (like
scientific-python's ``lazy_loader`` stubs): ``from module import name as name`` (the
explicit re-export type checkers honour) for some of a module's names, ``from module
import *`` for all of its ``__all__`` (read from the module's source, which is not run).

This module is the bottom layer: it imports nothing of the package.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["lazy_exports"]


def _module_all(module: str, package: str) -> list[str]:
    """The literal ``__all__`` of ``module``, read from its source without running it."""
    spec = importlib.util.find_spec(module)
    origin = None if spec is None else spec.origin
    if origin is None or not origin.endswith(".py"):
        raise TypeError(f"{package}: cannot read the source of {module!r} for its __all__")
    for node in ast.parse(Path(origin).read_text(encoding="utf-8")).body:
        if (
            isinstance(node, ast.Assign)
            and [ast.unparse(t) for t in node.targets] == ["__all__"]
            and isinstance(node.value, ast.List | ast.Tuple)
        ):
            return [ast.literal_eval(item) for item in node.value.elts]
    raise TypeError(f"{package}: 'from {module} import *' needs a literal __all__ in {module}")


def _type_checking_imports(source: str, package: str) -> dict[str, tuple[str, str]]:
    """Exported name -> (module, attribute) of the ``from ... import`` statements in the
    top-level ``if TYPE_CHECKING:`` block of ``source`` (``*``: the module's ``__all__``)."""
    out: dict[str, tuple[str, str]] = {}
    for node in ast.parse(source).body:
        if not (isinstance(node, ast.If) and ast.unparse(node.test).endswith("TYPE_CHECKING")):
            continue
        for statement in node.body:
            if not isinstance(statement, ast.ImportFrom):
                raise TypeError(
                    f"{package}: only 'from module import name' belongs in the TYPE_CHECKING "
                    f"block of a lazy package, got {ast.unparse(statement)!r}"
                )
            relative = "." * statement.level + (statement.module or "")
            module = importlib.util.resolve_name(relative, package)
            for alias in statement.names:
                if alias.name == "*":
                    out.update((name, (module, name)) for name in _module_all(module, package))
                else:
                    out[alias.asname or alias.name] = (module, alias.name)
    return out


def lazy_exports(
    package: str, init_file: str
) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """``(__getattr__, __dir__, __all__)`` for package ``package`` whose ``__init__.py`` is
    ``init_file``.

    Use at the end of the package's ``__init__.py``::

        if TYPE_CHECKING:
            from .training import train as train
            from .config import *
        else:
            __getattr__, __dir__, __all__ = lazy_exports(__name__, __file__)

    Each name imported in the ``if TYPE_CHECKING:`` block is imported from its module on
    first access and then kept as an ordinary attribute of the package; ``__all__`` lists
    them all, sorted.
    """
    origins = _type_checking_imports(Path(init_file).read_text(encoding="utf-8"), package)
    namespace = sys.modules[package]

    def __getattr__(name: str) -> Any:
        try:
            module, attribute = origins[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(module), attribute)
        setattr(namespace, name, value)
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(namespace), *origins})

    return __getattr__, __dir__, sorted(origins)
