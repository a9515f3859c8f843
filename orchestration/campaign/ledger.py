"""The campaign ledger: results.jsonl, one JSON row per finished case, appended as it arrives.

A row is written with one os.write of the whole line (newline included), then fsync, so an
interruption (Ctrl-C, SIGTERM) leaves either the whole row or none of it. Only a hard stop in the
middle of that write (SIGKILL, power loss) can leave a half line; opening the ledger again moves
such a fragment aside into `results.jsonl.fragments` (logged) and truncates the ledger to its last
complete line, so the next row starts on a line of its own and the cut case simply runs again.
Reading skips, and logs, any line that is not a JSON object.
"""
from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Iterator

log = logging.getLogger(__name__)

RESULTS = "results.jsonl"
FRAGMENTS = RESULTS + ".fragments"


def repair(path: Path) -> bytes:
    """Cut a half-written last line off the ledger at path; returns the fragment (b"" if none)."""
    path = Path(path)
    if not path.exists():
        return b""
    with open(path, "rb+") as fh:
        size = fh.seek(0, os.SEEK_END)
        if size == 0:
            return b""
        fh.seek(size - 1)
        if fh.read(1) == b"\n":
            return b""
        # find the last newline, reading backwards in blocks
        pos, block, cut = size, 1 << 16, 0
        while pos > 0:
            start = max(0, pos - block)
            fh.seek(start)
            chunk = fh.read(pos - start)
            i = chunk.rfind(b"\n")
            if i >= 0:
                cut = start + i + 1
                break
            pos = start
        fh.seek(cut)
        fragment = fh.read()
        with open(path.with_name(FRAGMENTS), "ab") as aside:
            aside.write(fragment + b"\n")
            aside.flush()
            os.fsync(aside.fileno())
        fh.truncate(cut)
        fh.flush()
        os.fsync(fh.fileno())
    log.warning("%s ended in a half-written line (%d bytes, an interrupted write); moved it to %s, "
                "its case runs again", path, len(fragment), path.with_name(FRAGMENTS))
    return fragment


def read_rows(path: Path) -> list[dict]:
    """Every valid row of the ledger at path, in order; invalid lines are skipped and logged."""
    return list(_rows(Path(path)))


def _rows(path: Path) -> Iterator[dict]:
    if not path.exists():
        return
    with open(path, "rb") as fh:
        data = fh.read()
    lines = data.split(b"\n")
    for k, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except (json.JSONDecodeError, UnicodeDecodeError):
            row = None
        if not isinstance(row, dict) or "case_id" not in row:
            what = "a half-written last line" if k == len(lines) else "not a result row"
            log.warning("%s line %d is %s (%r...); skipped, its case runs again", path, k, what, line[:60])
            continue
        yield row


class LedgerBusy(ValueError):
    """Another process holds the ledger (two campaigns into one folder would run cases twice)."""


class Ledger:
    """Append-only, durable writer of results.jsonl: locked against a second writer (flock,
    where the platform has it), then repaired of a half-written last line."""

    def __init__(self, out_dir: Path):
        self.path = Path(out_dir) / RESULTS
        self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            import fcntl
        except ImportError:  # Windows: no lock
            fcntl = None
        if fcntl is not None:
            try:
                fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(self.fd)
                self.fd = None
                raise LedgerBusy(f"{self.path} is in use by another campaign run; wait for it to end, "
                                 "or give another folder (-o)") from None
        repair(self.path)

    def append(self, row: dict) -> None:
        data = (json.dumps(row, default=str) + "\n").encode()
        view = memoryview(data)
        while view:  # one write in practice; a short write (disk full) is continued
            n = os.write(self.fd, view)
            view = view[n:]
        os.fsync(self.fd)

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
