"""Where the MJCF models and the expertise POMDP live: the package's ``data`` folder.

In the checkout ``rover_mj/data`` is a link to the top-level ``assets/`` (the design's
layout); a wheel carries the files themselves (pyproject.toml's package-data). Either way
they are found through ``importlib.resources``, never by a path relative to the checkout.
MuJoCo reads them by path, so the package must be installed as files (not zipped).
"""

from importlib.resources import files
from pathlib import Path

ASSETS_DIR = Path(str(files("rover_mj") / "data"))
