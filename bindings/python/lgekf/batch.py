"""Batch tracking of many recordings: ``track_files`` runs the ``lgekf`` command line.

It drives the ``lgekf`` binary (``lgekf track --batch``) through :mod:`subprocess`, not the ctypes
API: the C ABI has no file readers, and the command line already reads C3D/TRC, maps labels,
initialises, tracks and writes the outputs. The trials of one call run in parallel on ``jobs``
threads inside the binary; to spread trials over machines (Dask, Ray), call ``track_files`` on
one file or a few per task, each with its own ``out`` folder::

    import lgekf
    rows = lgekf.track_files(["trials/"], model="builtin", out="out/batch", jobs=2)
    for r in rows:
        print(r["trial"], r["status"], r["residual_mean_mm"], r["gate_rejected_pct"])

Each row is one line of ``OUT/batch_summary.csv`` (numbers as ``int``/``float``, ``trial``,
``file``, ``status`` and ``error`` as text, empty fields as ``None``); the column names are those of the CSV (``trial``, ``status``, ``frames``,
``residual_mean_mm``, ``occluded_pct``, ``gate_rejected_samples``,
``reinit_after_filter_error``, ...). The binary is, in this order: the ``lgekf`` argument, the
``LGEKF_BIN`` environment variable, the newest of ``lgekf`` beside the shared library named by
``LGEKF_LIBRARY`` and in ``target/release`` and ``target/debug`` of the checkout this package
sits in, then ``lgekf`` on ``PATH``.
"""

import csv
import os
import shutil
import subprocess

__all__ = ["TrialsFailed", "find_binary", "track_files"]


class TrialsFailed(RuntimeError):
    """Some trials of a batch failed; ``rows`` holds every trial's row (failed ones included)."""

    def __init__(self, message, rows):
        super().__init__(message)
        self.rows = rows


def find_binary(lgekf=None):
    """Path of the ``lgekf`` command line (see the module docs for the search order)."""

    def usable(c):
        return bool(c) and os.path.isfile(c) and os.access(c, os.X_OK)

    for c in (lgekf, os.environ.get("LGEKF_BIN")):
        if usable(c):
            return c
    # Builds of this checkout: the newest, so that a stale release build does not win.
    builds = []
    lib = os.environ.get("LGEKF_LIBRARY")
    if lib:
        builds.append(os.path.join(os.path.dirname(os.path.abspath(lib)), "lgekf"))
    here = os.path.abspath(__file__)
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(here))))
    builds += [os.path.join(root, "target", p, "lgekf") for p in ("release", "debug")]
    builds = [b for b in builds if usable(b)]
    if builds:
        return max(builds, key=os.path.getmtime)
    on_path = shutil.which("lgekf")
    if on_path:
        return on_path
    raise FileNotFoundError(
        "lgekf: the `lgekf` command line was not found; build it (cargo build --release) or set "
        "LGEKF_BIN to its path"
    )


_TEXT_COLUMNS = ("trial", "file", "status", "error")


def _value(column, text):
    if text == "":
        return None
    if column in _TEXT_COLUMNS:
        return text
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def track_files(files, model="builtin", out="out/batch", jobs=None, *, layout=None, options=(),
                lgekf=None, check=True, timeout=None):
    """Tracks recordings (C3D/TRC files and/or folders of them) with one model.

    ``model`` and ``layout`` are ``--model`` and ``--layout`` of ``lgekf track``; ``options`` are
    further arguments (e.g. ``["--max-frames", "500", "--filter", "euler"]``); ``jobs`` is the
    number of trials run at once (default: all cores). Returns the summary rows, one per trial
    in input order. With ``check`` (the default) a failed trial raises :class:`TrialsFailed`
    (its message names the failed trials; ``rows`` has the table); a command that fails before
    any trial runs (bad model, no recordings) raises :class:`RuntimeError`.
    """
    if isinstance(files, (str, bytes, os.PathLike)):
        files = [files]
    files = [os.fspath(f) for f in files]
    if not files:
        raise ValueError("track_files: no recordings given")
    if jobs is not None and int(jobs) < 1:
        raise ValueError(f"track_files: jobs must be at least 1, got {jobs}")
    out = os.fspath(out)
    cmd = [find_binary(lgekf), "track", "--batch", "--no-progress", "--model", str(model)]
    if layout is not None:
        cmd += ["--layout", os.fspath(layout)]
    if jobs is not None:
        cmd += ["--jobs", str(int(jobs))]
    cmd += ["--out", out] + [str(o) for o in options] + ["--markers"] + files
    summary = os.path.join(out, "batch_summary.csv")
    if os.path.exists(summary):
        os.remove(summary)
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    message = run.stderr.strip()
    if message.startswith("lgekf: "):
        message = message[len("lgekf: "):]
    if not os.path.exists(summary):
        raise RuntimeError(f"lgekf track failed (exit {run.returncode}): {message}")
    with open(summary, newline="") as f:
        rows = [{k: _value(k, v) for k, v in r.items()} for r in csv.DictReader(f)]
    if run.returncode != 0 and check:
        raise TrialsFailed(message, rows)
    return rows
