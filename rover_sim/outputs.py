"""Writing a run's files (SPEC section 7), each atomically: a failed run loses nothing."""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from rover_sim import scenario as scenario_mod
from rover_sim.runner import RunResult


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def write_json(path: Path, obj: dict) -> None:
    write_atomic(path, (json.dumps(obj, indent=2, allow_nan=False) + "\n").encode())


def write_run(result: RunResult, out_dir: Path) -> None:
    """summary.json, log.npz and the resolved scenario.toml into ``out_dir``."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **result.log)
    write_atomic(out_dir / "log.npz", buf.getvalue())
    write_atomic(out_dir / "scenario.toml", scenario_mod.dumps(result.scenario).encode())
    write_json(out_dir / "summary.json", result.summary)


def read_log(run_dir: Path) -> dict[str, np.ndarray]:
    with np.load(Path(run_dir) / "log.npz") as f:
        return dict(f)
