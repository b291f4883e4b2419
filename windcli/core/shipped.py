"""Where windcli's shipped files are: the packages ``windcli.data`` (parks, turbine models, grid
codes) and ``windcli.studydefs`` (study files), read with ``importlib.resources.files``, so they
are found however windcli is installed (wheel, editable install, zip archive).
"""

from __future__ import annotations

from importlib.resources import files

__all__ = ["files"]
