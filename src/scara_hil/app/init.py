"""`scara-hil init`: editable copies of the bundled configurations and drive files."""
from __future__ import annotations

from ..analysis.drawing import Drawing
from ..config.bundled import CONFIGS, DRIVERS, copy_bundled
from ..errors import UsageError


def command(args, drawing: Drawing) -> int:
    """`scara-hil init DIR`."""
    clashes = [args.dir / source.name / p.name for source in (CONFIGS, DRIVERS) for p in source.iterdir()
               if (args.dir / source.name / p.name).exists()]
    if clashes and not args.overwrite:
        raise UsageError(f"init: {clashes[0]} exists (and {len(clashes) - 1} more); --overwrite to replace them")
    written = copy_bundled(args.dir)
    print(f"wrote {len(written)} files into {args.dir}/configs and {args.dir}/drivers; try:\n"
          f"  scara-hil simulate {args.dir / 'configs' / 'paper.yaml'}")
    return 0
