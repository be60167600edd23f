"""Names the command line offers before any configuration is read (kept free of imports, so that
`scara-hil --help` does not load the numerical stack)."""

COMPILED_CONTROLLERS = ("pd", "learning", "adaptive")     # control/spec.py's COMPILED_KINDS, import-free
ILC_CONTROLLERS = ("ilc-p", "ilc-pd", "ilc-q", "noilc", "rc")   # the classic learning laws (control/ilc.py)
CONTROLLERS = COMPILED_CONTROLLERS + ILC_CONTROLLERS
COMPARED = ("pd", "learning", "adaptive", "ilc-pd", "ilc-q", "noilc")     # what `compare` runs by default
