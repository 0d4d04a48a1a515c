"""rover_mj: introspective multi-rover exploration on MuJoCo physics.

A reproduction, on real physics, of Chung, Milliken, Hollinger and Tumer, "When to Ask
for Help: Introspection in Multi-Robot Teams". See README.md and docs/design.md.

Importing it imports nothing else of the project (``import rover_mj.domain`` loads
neither Gymnasium nor torch); ``import rover_mj.envs`` registers the Gymnasium envs.
"""

__version__ = "0.1.0"

import sys as _sys  # noqa: E402


def _interrupted_hook(kind, value, tb, _default=_sys.excepthook):
    if issubclass(kind, KeyboardInterrupt):
        print("rover-mj: interrupted", file=_sys.stderr)
    else:
        _default(kind, value, tb)


# Started as the command line (``rover-mj`` or ``python -m rover_mj...``): a Ctrl-C while
# the imports below still run is one line, not a traceback (rover_mj.cli.main handles it
# from then on).
if _sys.argv[:1] == ["-m"] or (_sys.argv[:1] and _sys.argv[0].endswith("rover-mj")):
    _sys.excepthook = _interrupted_hook
