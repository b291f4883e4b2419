"""Where windcli's shipped files are (the packages ``windcli.data`` and ``windcli.studydefs``).

:func:`files` is ``importlib.resources.files`` without importing importlib.resources for a
package installed as files (a wheel, an editable install): there it is the package's directory,
the same ``pathlib.Path`` that ``importlib.resources.files`` returns for it. The import of
importlib.resources (tempfile, shutil, zipfile and their imports) cost ~0.015 s of CPU of every
``windcli dispatch`` (docs/startup.md, "Round 3"). A package that is not on the file system (in
a zip archive) is handed to importlib.resources as before.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable


def files(package: str) -> Traversable:
    """The directory of ``package`` (a ``Path``), or ``importlib.resources.files(package)``
    where the package has no directory on the file system."""
    module = importlib.import_module(package)
    origin = getattr(module, "__file__", None)
    if isinstance(origin, str) and Path(origin).name == "__init__.py" and Path(origin).is_file():
        return Path(origin).parent
    from importlib import resources

    return resources.files(package)
