"""Reading a Rerun recording back for the tests: each entity's temporal rows."""

from __future__ import annotations

from pathlib import Path

import rerun.chunk as rc


def temporal_rows(path: Path | str) -> dict[str, list[tuple[float, dict]]]:
    """Entity path -> its temporal rows as (sim time s, {column: value}) in time order (None values left out)."""
    out: dict[str, list[tuple[float, dict]]] = {}
    for chunk in rc.RrdReader(path).store().stream():
        batch = chunk.to_record_batch()
        if "sim_time" not in batch.schema.names:
            continue
        names = [n for n in batch.schema.names if n not in ("sim_time", "log_time", "rerun.controls.RowId")]
        for i in range(batch.num_rows):
            values = {n: batch.column(n)[i].as_py() for n in names}
            t = batch.column("sim_time")[i].as_py().total_seconds()
            out.setdefault(chunk.entity_path, []).append((t, {n: v for n, v in values.items() if v is not None}))
    for entity in out.values():
        entity.sort(key=lambda r: r[0])
    return out
