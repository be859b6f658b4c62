"""elegant_mj: a physics-based reproduction of Lewis & Simo (1999), Elegant Stepping.

The Gymnasium environments `GYM_ENV_ID` and `GYM_BL_ENV_ID` are registered by
`import elegant_mj.env` (docs/ENV.md), not here: the command line imports this package for
every call, and importing Gymnasium would cost each call more than the rest of its start-up.
"""

from __future__ import annotations

__version__ = "0.1.0"

GYM_ENV_ID = "elegant_mj/Stepping-v0"
GYM_BL_ENV_ID = "elegant_mj/SteppingBL-v0"
