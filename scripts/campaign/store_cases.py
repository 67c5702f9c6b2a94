"""Areas (e) store corruptions and (g) symlinks in and around the store.

Each corruption starts from a copy of a clean store of the small pipeline
(3 packings, an FEM run, 3 elastic runs), mutates it, then runs `verify`,
`status`, `run`, `verify`, `gc`, `verify` and compares the store with the
clean one (the same keys and output hashes, every object present).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import faults
import harness as H


def manifest(store: Path, instance: str) -> Path:
    for p in sorted((store / "instances").glob("*.json")):
        try:
            if json.loads(p.read_text()).get("instance") == instance:
                return p
        except ValueError:
            pass
    raise KeyError(instance)


def obj(store: Path, instance: str, output: str) -> Path:
    h = json.loads(manifest(store, instance).read_text())["outputs"][output]["hash"]
    return next((store / "objects" / h[:2]).glob(h + ".*"))


def flip_byte(f: Path) -> None:
    b = bytearray(f.read_bytes())
    b[len(b) // 2] ^= 0xFF
    f.write_bytes(bytes(b))


def edit_summary(s: Path) -> None:
    m = manifest(s, "pack[1]")
    t = m.read_text()
    i = t.index('"coordination_number":') + len('"coordination_number": ')
    d = t[i]
    m.write_text(t[:i] + str((int(d) + 1) % 10) + t[i + 1:])


def hash_digit(s: Path) -> None:
    m = manifest(s, "elastic[1]")
    doc = json.loads(m.read_text())
    out = next(iter(doc["outputs"]))
    h = doc["outputs"][out]["hash"]
    t = m.read_text().replace(h, ("0" if h[0] != "0" else "1") + h[1:], 1)
    m.write_text(t)


def zero_content(s: Path) -> None:
    m = manifest(s, "pack[0]")
    doc = json.loads(m.read_text())
    out = next(iter(doc["outputs"]))
    c = doc["outputs"][out]["content"]
    m.write_text(m.read_text().replace(c, "0" * 64, 1))


def other_parquet(s: Path) -> None:
    shutil.copyfile(obj(s, "pack[2]", "particles"), _unlink(obj(s, "pack[0]", "particles")))


def _unlink(p: Path) -> Path:
    p.unlink()
    return p


def obj_dir(s: Path) -> None:
    p = obj(s, "pack[1]", "bonds")
    p.unlink()
    p.mkdir()
    (p / "x").write_text("x")


def manifest_dir(s: Path) -> None:
    m = manifest(s, "elastic[2]")
    m.unlink()
    m.mkdir()


def last_garbage(s: Path) -> None:
    # The per-pipeline INDEX and any per-id record an older version wrote.
    for f in (s / "last").rglob("*"):
        if f.is_file():
            f.write_bytes(os.urandom(40))


# (name, what it does, mutation, the instance `run` must recompute, whether
# `verify` must see it, and a string verify's output must name).
CORRUPTIONS = [
    ("obj_flip_byte", "a flipped byte in an object", lambda s: flip_byte(obj(s, "pack[1]", "particles")), "pack[1]", True, ""),
    ("obj_truncated_0", "an object truncated to 0 bytes", lambda s: obj(s, "fem", "nodes").write_bytes(b""), "fem", True, ""),
    ("obj_deleted", "a deleted object", lambda s: obj(s, "elastic[0]", next(iter(json.loads(manifest(s, "elastic[0]").read_text())["outputs"]))).unlink(), "elastic[0]", True, ""),
    ("obj_other_parquet", "an object overwritten with another valid Parquet file", other_parquet, "pack[0]", True, ""),
    ("manifest_half", "a half-truncated manifest", lambda s: (lambda m: m.write_text(m.read_text()[: len(m.read_text()) // 2]))(manifest(s, "pack[2]")), "pack[2]", True, "MANIFEST"),
    ("manifest_zero", "a 0-byte manifest", lambda s: manifest(s, "fem").write_bytes(b""), "fem", True, "MANIFEST"),
    ("manifest_random", "a manifest of random bytes", lambda s: manifest(s, "elastic[1]").write_bytes(os.urandom(300)), "elastic[1]", True, "MANIFEST"),
    ("manifest_hash_digit", "a wrong hex digit in an output hash", hash_digit, "elastic[1]", True, ""),
    ("manifest_deleted", "a deleted manifest (status must say never run)", lambda s: manifest(s, "pack[0]").unlink(), "pack[0]", False, ""),
    ("last_garbage", "garbage in every last/ file (the INDEX included)", last_garbage, None, False, ""),
    ("summary_tamper", "a changed digit of coordination_number in a summary", edit_summary, "pack[1]", True, ""),
    ("manifest_key_mismatch", "pack[0]'s manifest copied over pack[1]'s file", lambda s: shutil.copyfile(manifest(s, "pack[0]"), manifest(s, "pack[1]")), "pack[1]", True, "stored under key"),
    ("content_tamper", "an output's content hash zeroed", zero_content, "pack[0]", True, ""),
    ("stray_instance_json", "a stray instances/notes.json with `not json`", lambda s: (s / "instances" / "notes.json").write_text("not json"), None, True, "notes.json"),
    ("obj_replaced_by_dir", "an object path replaced by a directory", obj_dir, "pack[1]", True, ""),
    ("manifest_replaced_by_dir", "a manifest path replaced by a directory", manifest_dir, "elastic[2]", True, "MANIFEST"),
    ("stray_file_in_objects", "a plain file objects/README", lambda s: (s / "objects" / "README").write_text("hello"), None, False, ""),
]


def corruptions(bin_: str, work: Path, log) -> list[H.Result]:
    d, _ = faults.setup(work, "corrupt")
    clean_store = d / "clean"
    p = H.run(bin_, ["run", "small.yaml", "--store", "clean", "--json"], d, timeout=300)
    if p.code != 0:
        raise RuntimeError(f"clean run failed: {p.err[-400:]}")
    clean = H.snapshot(clean_store)
    out = []
    for name, what, mutate, instance, detect, needle in CORRUPTIONS:
        r = H.Result("e", f"{name}: {what}")
        st = d / name
        shutil.copytree(clean_store, st, symlinks=True)
        before = H.tree(d, skip=tuple(x for x in d.iterdir() if x.name not in ("small.yaml", "faults.yaml", "good.yaml", "sentinel")))
        mutate(st)
        steps = []
        v = H.run(bin_, ["verify", "--store", name], d, timeout=300)
        steps.append(f"verify {v.exit}")
        if detect:
            if v.code != 1:
                r.fail(f"verify exit {v.exit} (not detected): {v.out.strip()[-160:]}", "wrong_exit")
            elif needle and needle not in v.out + v.err:
                r.fail(f"verify does not name {needle!r}", "wrong_exit")
        else:
            H.judge_proc(r, v, (0, 1), "verify")
        s = H.run(bin_, ["status", "small.yaml", "--store", name], d, timeout=300)
        H.judge_proc(r, s, (0, 1), "status")
        if name == "manifest_deleted" and "never run" not in s.out + s.err:
            r.fail("status does not say the instance never ran", "wrong_exit")
        run = H.run(bin_, ["run", "small.yaml", "--store", name, "--json"], d, timeout=300)
        H.judge_proc(r, run, (0,), "run")
        if run.code == 0 and instance:
            doc = json.loads(run.out)
            st_of = {x["instance"]: x["status"] for x in doc["stages"]}
            if st_of.get(instance) != "ran":
                r.fail(f"run did not recompute {instance} ({st_of.get(instance)})", "lost_data")
            steps.append(f"run recomputed {[k for k, v_ in st_of.items() if v_ == 'ran']}")
        for cmd in (["verify", "--store", name], ["gc", "--store", name], ["verify", "--store", name]):
            q = H.run(bin_, cmd, d, timeout=300)
            ok = (0,)
            if name == "stray_instance_json" and cmd[0] == "verify":
                ok = (0, 1)  # the stray file stays; verify keeps naming it
            if name == "stray_file_in_objects" and cmd[0] == "gc":
                ok = (0, 2)  # gc refuses a foreign entry in objects/, naming it
            H.judge_proc(r, q, ok, f"{cmd[0]} after run")
            steps.append(f"{cmd[0]} {q.exit}")
        got = H.snapshot(st)
        got.pop("notes", None)
        diff = H.snapshot_diff(clean, got)
        if diff:
            r.fail(f"repaired store differs from the clean one: {diff}", "lost_data")
        missing = H.objects_exist(st, clean)
        if missing:
            r.fail(f"{len(missing)} objects missing after run + gc", "lost_data")
        after = H.tree(d, skip=tuple(x for x in d.iterdir() if x.name not in ("small.yaml", "faults.yaml", "good.yaml", "sentinel")))
        lost, added = H.diff(before, after)
        if lost or added:
            r.fail(f"outside the store: {lost[:3]} {added[:3]}", "touched_outside")
        r.detail = r.detail or "; ".join(steps)
        log(f"  {'ok  ' if r.survived else 'FAIL'} {r.case}: {r.detail}")
        out.append(r)
    return out


def symlinks(bin_: str, work: Path, log) -> list[H.Result]:
    d, _ = faults.setup(work, "symlinks")
    p = H.run(bin_, ["run", "small.yaml", "--store", "clean", "--json"], d, timeout=300)
    if p.code != 0:
        raise RuntimeError(f"clean run failed: {p.err[-400:]}")
    clean = H.snapshot(d / "clean")
    out = []

    def tmp_link(st: Path, victim: Path):
        shutil.rmtree(st / "tmp", ignore_errors=True)
        os.symlink(victim, st / "tmp")

    def objects_xx_link(st: Path, victim: Path):
        os.symlink(victim, st / "objects" / "zz")

    def objects_xx_link_hexname(st: Path, victim: Path):
        os.symlink(victim, st / "objects" / "ab")

    def whole_objects(st: Path, victim: Path):
        # The objects moved to another disk: a legitimate layout, nothing lost.
        elsewhere = victim.parent / (victim.name + "_objects")
        shutil.move(str(st / "objects"), elsewhere)
        os.symlink(elsewhere, st / "objects")

    def object_file_link(st: Path, victim: Path):
        f = obj(st, "pack[0]", "particles")
        f.unlink()
        os.symlink(victim / "thesis.tex", f)

    def tmp_entry_links(st: Path, victim: Path):
        os.symlink(victim, st / "tmp" / "0123456789abcdef-1-1")
        os.symlink(victim / "thesis.tex", st / "tmp" / "stray")

    def planted_temp_names(st: Path, victim: Path):
        # The files `run` rewrites (every last/ file, one deleted manifest),
        # with symlinks at each predictable temp name a writer could pick.
        cur = int(Path("/proc/sys/kernel/ns_last_pid").read_text())
        targets = [f for f in (st / "last" / "small").glob("*") if f.is_file()] + [manifest(st, "pack[0]")]
        for f in targets:
            f.unlink()
            for pid in range(cur + 1, cur + 100):
                os.symlink(victim / "thesis.tex", f.parent / f".{f.name}.tmp-{pid}")

    def tmp_link_then_run(st: Path, victim: Path):
        tmp_link(st, victim)

    # (name, set-up, commands, the store must still equal the clean one)
    CASES = [
        ("tmp_symlinked_out", "STORE/tmp a symlink to a directory with files", tmp_link, [["gc"], ["verify"]], True),
        ("tmp_symlinked_out_run", "STORE/tmp a symlink outside, then run and gc", tmp_link_then_run, [["run", "small.yaml"], ["gc"]], True),
        ("objects_zz_symlink", "objects/zz a symlink to a user directory", objects_xx_link, [["gc"], ["verify"]], True),
        ("objects_ab_symlink", "objects/ab (a hex name) a symlink to a user directory", objects_xx_link_hexname, [["gc"], ["verify"]], True),
        ("whole_objects_symlinked", "the whole objects/ a symlink to another directory", whole_objects, [["verify"], ["gc"], ["run", "small.yaml"], ["verify"]], True),
        ("object_file_symlink", "an object file replaced by a symlink to a user file", object_file_link, [["verify"], ["gc"], ["run", "small.yaml"], ["gc"], ["verify"]], True),
        ("tmp_entry_symlinks", "symlinks inside tmp/ to a user directory and file", tmp_entry_links, [["gc"], ["verify"]], True),
        ("planted_temp_symlinks", "symlinks planted at .NAME.tmp-PID in last/ and instances/", planted_temp_names, [["run", "small.yaml"], ["verify"]], True),
    ]
    for name, what, setup_, cmds, equal in CASES:
        r = H.Result("g", f"{name}: {what}")
        st = d / name
        shutil.copytree(d / "clean", st, symlinks=True)
        victim = H.plant_sentinel(d / f"victim_{name}")
        mutate_ok = True
        try:
            setup_(st, victim)
        except OSError as e:
            r.fail(f"set-up failed: {e}", "wrong_exit")
            mutate_ok = False
        v_before = H.tree(victim)
        if name == "whole_objects_symlinked":
            v_before = H.tree(victim)
        steps = []
        for cmd in cmds if mutate_ok else []:
            full = cmd + ["--store", name]
            q = H.run(bin_, full, d, timeout=300)
            expect = (0,)
            if cmd[0] == "gc":
                # gc refuses (exit 2, naming the path) a store with a symlink
                # where it would delete: it never follows one out.
                expect = (0, 2)
            elif cmd[0] == "verify" and (name == "planted_temp_symlinks" or (name == "object_file_symlink" and not steps)):
                expect = (0, 1)  # the planted or symlinked files are reported
            if cmd[0] == "verify" and name == "object_file_symlink" and not steps and q.code == 0:
                r.fail("verify accepted a symlinked object", "wrong_exit")
            H.judge_proc(r, q, expect, cmd[0])
            if q.code == 2 and "symlink" not in q.err and "not a regular file" not in q.err:
                r.fail(f"{cmd[0]} exit 2 without naming the symlink: {q.err.strip()[-160:]}", "wrong_exit")
            steps.append(f"{cmd[0]} {q.exit}" + (f" ({q.err.strip().splitlines()[-1].strip()[:90]})" if q.code == 2 else ""))
        lost, added = H.diff(v_before, H.tree(victim))
        if lost:
            r.fail(f"files outside the store deleted or changed: {lost[:4]}", "lost_data")
        if added:
            r.fail(f"files added outside the store: {added[:4]}", "touched_outside")
        if name == "whole_objects_symlinked":
            if H.objects_exist(st, clean):
                r.fail("objects missing after gc through a symlinked objects/", "lost_data")
        elif equal and mutate_ok and name not in ("objects_zz_symlink", "objects_ab_symlink", "tmp_symlinked_out", "tmp_entry_symlinks"):
            diff = H.snapshot_diff(clean, H.snapshot(st))
            if diff:
                r.fail(f"store differs from the clean one: {diff}", "lost_data")
        r.detail = r.detail or "; ".join(steps)
        log(f"  {'ok  ' if r.survived else 'FAIL'} {r.case}: {r.detail}")
        out.append(r)
    return out
