"""The one guard for optional extras (``pyproject.toml``'s ``[project.optional-dependencies]``).

``require_extra(module, extra, what)`` imports a third-party ``module`` and returns it;
``with needs_extra(extra, what): from edge.train.export import ...`` guards imports of our
own modules that need the extra (written as import statements, so the layering rules see
them). An import that fails raises ``MissingExtraError`` saying what needs which extra and
how to install it::

    hrc export needs the train extra: pip install -e '.[train]' (No module named 'torch')

Standard library only, like ``shared.errors``: commands call it before anything heavy loads.
"""

from __future__ import annotations

import contextlib
import importlib
from collections.abc import Iterator
from types import ModuleType

from shared.errors import MissingExtraError

__all__ = ["install_command", "needs_extra", "require_extra"]


def install_command(extra: str) -> str:
    """The command that installs ``extra`` into a checkout: ``pip install -e '.[extra]'``."""
    return f"pip install -e '.[{extra}]'"


@contextlib.contextmanager
def needs_extra(extra: str, what: str, *, hint: str = "") -> Iterator[None]:
    """Around imports that need ``extra``: an ``ImportError`` comes out as
    ``MissingExtraError`` (``what`` needs ``extra``: the command; ``hint`` after it)."""
    try:
        yield
    except ImportError as exc:
        more = f"; {hint}" if hint else ""
        raise MissingExtraError(
            f"{what} needs the {extra} extra: {install_command(extra)} ({exc}){more}", extra
        ) from exc


def require_extra(module: str, extra: str, what: str, *, hint: str = "") -> ModuleType:
    """The third-party ``module`` imported, or ``MissingExtraError`` (see ``needs_extra``)."""
    with needs_extra(extra, what, hint=hint):
        return importlib.import_module(module)
