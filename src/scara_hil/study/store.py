"""A study's results on disk: one JSON line per finished point, appended and fsynced as each
chunk comes back, so a sweep killed at any moment keeps every point it finished and a rerun
into the same folder does only the rest. The table (CSV, and Parquet with pyarrow) is
written from those lines at the end."""
from __future__ import annotations

import csv
import json
import os
from pathlib import Path

POINTS = "points.jsonl"


class Results:
    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.path = self.folder / POINTS
        self.rows: dict[str, dict] = {}
        if self.path.exists():
            text = self.path.read_text()
            if text and not text.endswith("\n"):      # a line cut by a kill: dropped, its point done again
                text = text[:text.rfind("\n") + 1]
                with open(self.path, "r+") as f:
                    f.truncate(len(text.encode()))
            for line in text.splitlines():
                row = json.loads(line)
                self.rows[row["point"]] = row

    def done(self, point: str, retry_failed: bool = False) -> bool:
        """Finished: ran, or failed (its failure is its result) unless failures are retried."""
        row = self.rows.get(point)
        return row is not None and (row["status"] == "ok" or not retry_failed)

    def add(self, rows: list[dict]) -> None:
        with open(self.path, "a") as f:
            for row in rows:
                f.write(json.dumps(row) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.rows.update((row["point"], row) for row in rows)

    def table(self, points: list[str]) -> list[dict]:
        """The study's rows, in its points' order (a folder may hold other studies' points too)."""
        return [self.rows[p] for p in points if p in self.rows]

    def write_table(self, rows: list[dict]) -> list[Path]:
        columns = list(dict.fromkeys(key for row in rows for key in row))
        written = [self.folder / "points.csv"]
        with open(written[0], "w", newline="") as f:
            writer = csv.DictWriter(f, columns)
            writer.writeheader()
            writer.writerows(rows)
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ModuleNotFoundError:
            return written
        table = pa.Table.from_pylist([{c: row.get(c) for c in columns} for row in rows])
        pq.write_table(table, self.folder / "points.parquet")
        return [*written, self.folder / "points.parquet"]
