"""Trial logs: one MCAP file per trial (writer), read back and recovered (reader).

files.py writes a trial's MCAP file, child.py is the writer process, writer.py the RunLog the loop
puts records into, metadata.py what a file says about its run. Names load from their module on
first use: the writer's child process imports the files alone (mcap, the schemas), not
python-can and the reader it never uses."""
from importlib import import_module

_HOMES = {"ECHOING_INTERFACES": "frame_tap", "FrameTap": "frame_tap",
          "TrialLog": "reader", "read_trial": "reader", "run_paths": "reader", "trial_files": "reader",
          "LogError": "files", "trial_path": "files", "RunLog": "writer", "run_metadata": "metadata"}
__all__ = ["schemas", *_HOMES]


def __getattr__(name: str):
    if name == "schemas":
        return import_module(".schemas", __name__)
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f".{_HOMES[name]}", __name__), name)
    globals()[name] = value
    return value
