"""Shared machinery of the reliability campaign: running bpmcal under a
deadline and an address-space cap, sentinel files, store snapshots and the
per-case result record that the counts table is made of.

Python 3.11 standard library only.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import resource
import shutil
import signal
import subprocess
import time
from pathlib import Path

# Every bpmcal the campaign starts may map at most this much (RLIMIT_AS), so
# an input that escapes the size limits aborts instead of OOM-killing the
# shared machine.
ADDRESS_SPACE = 8 << 30

# Variables the campaign controls per case; inherited values would change
# what a case tests.
CONTROLLED_ENV = ("BPMCAL_STORE", "BPMCAL_MEMORY_LIMIT", "BPMCAL_MAX_INPUT_BYTES")


@dataclasses.dataclass
class Proc:
    """One finished (or killed) bpmcal process."""

    args: list[str]
    code: int | None  # exit code; None when a signal ended it
    signal: int | None
    out: str
    err: str
    secs: float
    hang: bool  # killed by the campaign's deadline
    max_rss_mb: float

    @property
    def panicked(self) -> bool:
        return "panicked" in self.err or self.code == 101

    @property
    def exit(self) -> str:
        """The exit as a shell would show it: `0`, `2`, `SIGKILL`, `hang`."""
        if self.hang:
            return "hang"
        if self.signal is not None:
            return signal.Signals(self.signal).name
        return str(self.code)


def _limits(uid: int | None):
    def pre():
        # A shell starts background jobs with SIGINT ignored, and an ignored
        # signal stays ignored across exec: give bpmcal the default
        # dispositions, as an interactive shell would.
        for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT):
            signal.signal(s, signal.SIG_DFL)
        resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))
        if uid is not None:
            os.setgid(uid)
            os.setuid(uid)

    return pre


def base_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in CONTROLLED_ENV}
    env["RUST_BACKTRACE"] = "1"
    env.update(extra or {})
    return env


def start(
    bin_: str,
    args: list[str],
    cwd: Path,
    env: dict[str, str] | None = None,
    uid: int | None = None,
    stdout=subprocess.PIPE,
) -> subprocess.Popen:
    """Starts bpmcal in its own process group with the address-space cap."""
    return subprocess.Popen(
        [bin_, *args],
        cwd=cwd,
        env=base_env(env),
        stdin=subprocess.DEVNULL,
        stdout=stdout,
        stderr=subprocess.PIPE,
        preexec_fn=_limits(uid),
        start_new_session=True,
    )


def finish(p: subprocess.Popen, args: list[str], timeout: float, t0: float) -> Proc:
    """Waits for `p` until `timeout` s after `t0`; kills its group at the
    deadline. Collects the exit, the output and the peak RSS (wait4)."""
    import threading

    bufs: dict[str, bytes] = {"out": b"", "err": b""}

    def drain(name, f):
        if f is not None:
            bufs[name] = f.read()

    ts = [
        threading.Thread(target=drain, args=("out", p.stdout)),
        threading.Thread(target=drain, args=("err", p.stderr)),
    ]
    for t in ts:
        t.start()
    hang = False
    status = rusage = None
    while True:
        pid, st, ru = os.wait4(p.pid, os.WNOHANG)
        if pid == p.pid:
            status, rusage = st, ru
            break
        if time.monotonic() - t0 > timeout:
            hang = True
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            _, status, rusage = os.wait4(p.pid, 0)
            break
        time.sleep(0.01)
    p.returncode = 0  # reaped by wait4; keep Popen from waiting again
    for t in ts:
        t.join()
    secs = time.monotonic() - t0
    code = os.WEXITSTATUS(status) if os.WIFEXITED(status) else None
    sig = os.WTERMSIG(status) if os.WIFSIGNALED(status) else None
    return Proc(
        args=args,
        code=code,
        signal=sig,
        out=bufs["out"].decode("utf-8", "replace"),
        err=bufs["err"].decode("utf-8", "replace"),
        secs=secs,
        hang=hang,
        max_rss_mb=rusage.ru_maxrss / 1024 if rusage else 0.0,
    )


def run(
    bin_: str,
    args: list[str],
    cwd: Path,
    env: dict[str, str] | None = None,
    timeout: float = 60,
    uid: int | None = None,
) -> Proc:
    t0 = time.monotonic()
    p = start(bin_, args, cwd, env, uid)
    return finish(p, args, timeout, t0)


# --- sentinels ------------------------------------------------------------


def plant_sentinel(d: Path) -> Path:
    """A directory of files that nothing bpmcal does may touch: a plain file,
    a nested project and a file named like a store object."""
    d.mkdir(parents=True, exist_ok=True)
    (d / "thesis.tex").write_text("important\n")
    (d / "project").mkdir(exist_ok=True)
    (d / "project" / "results.csv").write_text("x,y\n1,2\n")
    (d / "project" / "deep").mkdir(exist_ok=True)
    (d / "project" / "deep" / "paper.pdf").write_bytes(b"%PDF-1.4 sentinel\n")
    (d / ("ab" * 32 + ".parquet")).write_bytes(b"not an object\n")
    return d


def tree(root: Path, skip: tuple[Path, ...] = ()) -> dict[str, str]:
    """Every path under `root` (not following symlinks) with a fingerprint:
    content hash and mode for files, target for symlinks."""
    out: dict[str, str] = {}
    skip_abs = {os.path.abspath(s) for s in skip}
    if not root.exists() and not root.is_symlink():
        return out
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        if os.path.abspath(dirpath) in skip_abs:
            dirnames[:] = []
            continue
        keep = []
        for dn in dirnames:
            p = os.path.join(dirpath, dn)
            if os.path.abspath(p) in skip_abs:
                continue
            if os.path.islink(p):
                out[os.path.relpath(p, root)] = "link:" + os.readlink(p)
            else:
                out[os.path.relpath(p, root) + "/"] = "dir"
                keep.append(dn)
        dirnames[:] = keep
        for fn in filenames:
            p = os.path.join(dirpath, fn)
            rel = os.path.relpath(p, root)
            if os.path.islink(p):
                out[rel] = "link:" + os.readlink(p)
                continue
            try:
                st = os.lstat(p)
                if not os.path.isfile(p):
                    out[rel] = f"special:{st.st_mode:o}"
                    continue
                with open(p, "rb") as f:
                    h = hashlib.blake2b(f.read(), digest_size=16).hexdigest()
                out[rel] = f"{h}:{st.st_mode:o}"
            except OSError as e:
                out[rel] = f"unreadable:{e.errno}"
    return out


def diff(before: dict[str, str], after: dict[str, str]) -> tuple[list[str], list[str]]:
    """(paths lost or changed, paths added)."""
    lost = sorted(p for p in before if after.get(p) != before[p])
    added = sorted(p for p in after if p not in before)
    return lost, added


# --- stores ---------------------------------------------------------------


def snapshot(store: Path) -> dict[str, dict[str, str]]:
    """Instance key -> {output name: object hash}, from the manifests."""
    snap: dict[str, dict[str, str]] = {}
    inst = store / "instances"
    if not inst.is_dir():
        return snap
    for p in sorted(inst.glob("*.json")):
        try:
            m = json.loads(p.read_text())
            snap[m["key"]] = {k: v["hash"] for k, v in m.get("outputs", {}).items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            snap[p.stem] = {"<unreadable>": ""}
    return snap


def snapshot_diff(ref: dict, got: dict) -> str:
    """'' when equal, else a short description."""
    if ref == got:
        return ""
    missing = sorted(set(ref) - set(got))
    extra = sorted(set(got) - set(ref))
    changed = sorted(k for k in set(ref) & set(got) if ref[k] != got[k])
    parts = []
    if missing:
        parts.append(f"{len(missing)} keys missing ({missing[0][:12]}…)")
    if extra:
        parts.append(f"{len(extra)} extra keys ({extra[0][:12]}…)")
    if changed:
        parts.append(f"{len(changed)} keys with other output hashes ({changed[0][:12]}…)")
    return "; ".join(parts)


def objects_exist(store: Path, snap: dict) -> list[str]:
    """Object hashes the snapshot names that are not regular files in the store."""
    missing = []
    for outs in snap.values():
        for h in outs.values():
            d = store / "objects" / h[:2]
            if not d.is_dir() or not any(
                f.name.startswith(h) and f.is_file() and not f.is_symlink() for f in d.iterdir()
            ):
                missing.append(h)
    return missing


def fresh_dir(d: Path) -> Path:
    if d.exists() or d.is_symlink():
        if d.is_symlink() or d.is_file():
            d.unlink()
        else:
            shutil.rmtree(d)
    d.mkdir(parents=True)
    return d


# --- results --------------------------------------------------------------


@dataclasses.dataclass
class Result:
    area: str
    case: str
    survived: bool = True
    lost_data: bool = False
    wrong_exit: bool = False
    panic: bool = False
    hang: bool = False
    touched_outside: bool = False
    skipped: str = ""
    detail: str = ""

    def fail(self, what: str, kind: str) -> None:
        """Records a failure of `kind` (a field name) with a description."""
        setattr(self, kind, True)
        self.survived = False
        self.detail = (self.detail + "; " if self.detail else "") + what


def judge_proc(r: Result, p: Proc, expect: tuple[int, ...], what: str = "") -> None:
    """Panic, hang or an exit outside `expect` marks `r`."""
    label = what or " ".join(p.args[:2])
    if p.hang:
        r.fail(f"{label}: hang after {p.secs:.0f} s", "hang")
    elif p.panicked:
        first = next((l for l in p.err.splitlines() if "panicked" in l), p.err[:200])
        r.fail(f"{label}: panic: {first.strip()}", "panic")
    elif p.code not in expect:
        tail = p.err.strip().splitlines()[-1:] or [""]
        r.fail(f"{label}: exit {p.exit}, expected {'/'.join(map(str, expect))}: {tail[0][:300]}", "wrong_exit")


AREAS = [
    ("a", "bad input (pipelines, parameters, packing files, paths, CLI)"),
    ("b", "kill -9 during `run`"),
    ("c", "SIGINT / SIGTERM / SIGHUP mid-run"),
    ("d", "disk full (tmpfs: size, 100 % full, inode exhaustion)"),
    ("e", "store corruption (objects, manifests, `last/`, stray files)"),
    ("f", "concurrent runs (4 at once) + gc / --no-wait / verify / status"),
    ("g", "symlinks in and around the store (gc, run)"),
    ("h", "load: 2 000-instance sweep"),
]


def table(results: list[Result]) -> str:
    cols = ["area", "tried", "survived", "lost data", "wrong exit code", "panic", "hang",
            "files touched outside the store"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for key, title in AREAS:
        rs = [r for r in results if r.area == key]
        if not rs:
            continue
        ran = [r for r in rs if not r.skipped]
        if not ran:
            lines.append(f"| ({key}) {title} | skipped: {rs[0].skipped} | – | – | – | – | – | – |")
            continue
        n = lambda f: sum(1 for r in ran if getattr(r, f))
        skipped = len(rs) - len(ran)
        tried = f"{len(ran)}" + (f" (+{skipped} skipped)" if skipped else "")
        lines.append(
            f"| ({key}) {title} | {tried} | {n('survived')} | {n('lost_data')} | {n('wrong_exit')} "
            f"| {n('panic')} | {n('hang')} | {n('touched_outside')} |"
        )
    return "\n".join(lines)


def failures(results: list[Result]) -> str:
    lines = []
    for r in results:
        if not r.survived and not r.skipped:
            lines.append(f"- ({r.area}) `{r.case}`: {r.detail}")
    for r in results:
        if r.skipped:
            lines.append(f"- ({r.area}) `{r.case}` skipped: {r.skipped}")
    return "\n".join(lines)
