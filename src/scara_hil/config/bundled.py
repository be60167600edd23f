"""The configurations and drive descriptions that ship inside the package: found by name
(`scara-hil simulate paper`, `load_experiment("paper")`), copied out by `scara-hil init DIR`."""
from __future__ import annotations

import shutil
from importlib import resources
from pathlib import Path

PACKAGE = Path(str(resources.files("scara_hil")))
CONFIGS, DRIVERS = PACKAGE / "configs", PACKAGE / "drivers"


def bundled_names() -> list[str]:
    return sorted(p.stem for p in CONFIGS.glob("*.yaml"))


def bundled_config(name: str) -> Path | None:
    """configs/NAME.yaml of the package for a bare name (no folder, no .yaml), else None."""
    if "/" in name or name.endswith((".yaml", ".yml")):
        return None
    path = CONFIGS / f"{name}.yaml"
    return path if path.exists() else None


def bundled_drive(missing: Path) -> Path | None:
    """The package's drive file of the same name, for a configuration copied away from drivers/."""
    path = DRIVERS / missing.name
    return path if path.exists() else None


def copy_bundled(folder: Path) -> list[Path]:
    """FOLDER/configs and FOLDER/drivers as editable copies (the configurations' ../drivers/
    paths then point at the copies); returns the files written."""
    written = []
    for source in (CONFIGS, DRIVERS):
        target = folder / source.name
        target.mkdir(parents=True, exist_ok=True)
        for path in sorted(source.iterdir()):
            if path.is_file() and path.suffix in (".yaml", ".eds"):
                written.append(Path(shutil.copy2(path, target / path.name)))
    return written
