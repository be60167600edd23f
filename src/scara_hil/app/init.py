"""`scara-hil init`: editable copies of the bundled configurations and drive files."""
from __future__ import annotations

import sys

from ..analysis.drawing import Drawing
from ..config.bundled import CONFIGS, DRIVERS, copy_bundled
from ..errors import REFUSED


def command(args, drawing: Drawing) -> int:
    """`scara-hil init DIR`."""
    clashes = [args.dir / source.name / p.name for source in (CONFIGS, DRIVERS) for p in source.iterdir()
               if (args.dir / source.name / p.name).exists()]
    if clashes and not args.overwrite:
        print(f"scara-hil init: {clashes[0]} exists (and {len(clashes) - 1} more); --overwrite to replace them",
              file=sys.stderr)
        return REFUSED
    written = copy_bundled(args.dir)
    print(f"wrote {len(written)} files into {args.dir}/configs and {args.dir}/drivers; try:\n"
          f"  scara-hil simulate {args.dir / 'configs' / 'paper.yaml'}")
    return 0
