"""Area (a): the bad-input corpus and its runner.

Every case is a row of a table below: a name, the files of its working
directory, the bpmcal arguments, extra environment, the exits it may end
with, and what its stderr must (or must not) say. A case runs in a fresh
directory next to a sentinel directory, under a deadline and the 8 GiB
address-space cap; it fails on a panic, a hang, an exit outside its
`expect`, an exit 2 without an `error:` line, or any change to the
directory outside the store.
"""

from __future__ import annotations

import dataclasses
import os
import random
import stat
from pathlib import Path

import harness as H

# Special file values.
DIR = object()  # a directory
FIFO = object()  # a named pipe


@dataclasses.dataclass
class Case:
    name: str
    files: dict  # name -> str | bytes | DIR | FIFO | ("symlink", target) | ("chmod000", text)
    args: list[str] = dataclasses.field(default_factory=lambda: ["run", "p.yaml"])
    env: dict[str, str] = dataclasses.field(default_factory=dict)
    expect: tuple[int, ...] = (2,)
    needle: str = ""  # stderr must contain this
    absent: str = ""  # stderr must not contain this
    as_nobody: bool = False
    timeout: float = 60
    check: str = ""  # extra check by name (see run_case)
    # A bad input must be refused before it allocates much: more peak RSS
    # than this (MB) is a failure even when the exit is right.
    max_rss_mb: float = 1024


# --- pipeline builders ------------------------------------------------------

LAT = "{method: lattice, nx: 4, ny: 4, radius: 1.0e-3}"
LAT_COMP = "{method: lattice, nx: 10, ny: 21, radius: 1.0e-3, tol: 1.0e-6}"
GOOD = f"name: good\nstages:\n  pack:\n    uses: packing\n    with: {LAT}\n"


def one(uses: str, with_: str) -> str:
    return f"stages:\n  s:\n    uses: {uses}\n    with: {with_}\n"


def after_pack(uses: str, with_: str, pack: str = LAT, inputs: str = "{packing: p}") -> str:
    return (
        f"stages:\n  p:\n    uses: packing\n    with: {pack}\n"
        f"  s:\n    uses: {uses}\n    inputs: {inputs}\n    with: {with_}\n"
    )


def after_comp(uses: str, with_: str, inputs: str = "{compression: c}") -> str:
    return (
        f"stages:\n  p:\n    uses: packing\n    with: {LAT_COMP}\n"
        "  c:\n    uses: compression_test\n    inputs: {packing: p}\n"
        "    with: {alpha: 1.0, max_strain: 1.0e-5}\n"
        f"  s:\n    uses: {uses}\n    inputs: {inputs}\n    with: {with_}\n"
    )


GF_BASE = 'curve: c.csv, x_unit: "1", y_unit: Pa, final_strain: 1.0e-4'
CURVE = "strain,stress\n0,0\n0.0001,1e6\n0.0002,5e5\n"


def gf(extra: str) -> dict:
    return {
        "p.yaml": after_comp("gf_calibration", "{" + GF_BASE + extra + "}", "{template: c}"),
        "c.csv": CURVE,
    }


def p(text) -> dict:
    return {"p.yaml": text}


FILE_PACK = "stages:\n  p:\n    uses: packing\n    with: {method: file, file: FILE, width: 0.01, height: 0.01, tol: 1.0e-6}\n"


def packing_file(name: str, content) -> dict:
    return {"p.yaml": FILE_PACK.replace("FILE", name), name: content}


def csv(rows: list[str], header: str = "x,y,r") -> str:
    return header + "\n" + "".join(r + "\n" for r in rows)


GOOD_ROWS = ["0.001,0.001,0.001", "0.003,0.001,0.001", "0.002,0.0027,0.001", "0.005,0.005,0.0012"]


def grid_csv(n: int, r: float) -> str:
    return csv([f"{0.001 + 0.001 * (k % n)},{0.001 + 0.001 * (k // n)},{r}" for k in range(n * n)])


SECRET = "root:$6$hunter2$abcdefghijklmnop:19000:0:99999:7:::"


def rand_bytes(n: int, seed: int) -> bytes:
    r = random.Random(seed)
    return bytes(r.randrange(256) for _ in range(n))


def billion_laughs() -> str:
    s = 'a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n'
    for k in range(1, 10):
        s += f"a{k}: &a{k} [" + ",".join([f"*a{k-1}"] * 9) + "]\n"
    return s + "stages: *a9\n"


# --- the corpus -------------------------------------------------------------

YAML = [
    Case("y01_unclosed_flow", p("stages:\n  p:\n    uses: packing\n    with: {method: lattice, nx: 4\n")),
    Case("y02_tab_indent", p("stages:\n\tp:\n\t\tuses: packing\n")),
    Case("y03_duplicate_stage", p(GOOD + "  pack:\n    uses: packing\n    with: {}\n")),
    Case("y04_duplicate_param", p(one("packing", "{method: lattice, nx: 4, nx: 5, ny: 4, radius: 1.0e-3}"))),
    Case("y05_empty_file", p(""), expect=(0, 2)),
    Case("y06_comments_only", p("# nothing here\n# at all\n"), expect=(0, 2)),
    Case("y07_random_bytes_4k", p(rand_bytes(4096, 1))),
    Case("y08_non_utf8", p(b"stages:\n  p:\n    uses: pack\xff\xfeing\n")),
    Case("y09_top_level_list", p("- stages\n- p\n")),
    Case("y10_top_level_scalar", p("42\n")),
    Case("y11_unknown_top_key", p(GOOD + "extra: 1\n")),
    Case("y12_billion_laughs", p(billion_laughs())),
    Case("y13_deep_flow_nesting", p("stages: " + "[" * 20000 + "]" * 20000 + "\n")),
    Case("y14_deep_map_nesting", p("stages: " + "{a: " * 20000 + "1" + "}" * 20000 + "\n")),
    Case("y15_missing_uses", p("stages:\n  p:\n    with: {nx: 4}\n")),
    Case("y16_stages_no_value", p("stages:\n"), expect=(0, 2)),
    Case("y17_stages_a_list", p("stages:\n  - p\n  - q\n")),
    Case("y18_with_a_list", p("stages:\n  p:\n    uses: packing\n    with: [1, 2]\n")),
    Case("y19_uses_a_number", p("stages:\n  p:\n    uses: 5\n")),
    Case("y20_stage_null", p("stages:\n  p: ~\n")),
    Case("y21_merge_key", p("base: &b {method: lattice, nx: 4, ny: 4, radius: 1.0e-3}\nstages:\n  p:\n    uses: packing\n    with: {<<: *b}\n")),
    Case("y22_one_megabyte_key", p("stages:\n  " + "a" * (1 << 20) + ":\n    uses: packing\n")),
    Case("y23_bom", p("\ufeff" + GOOD), expect=(0, 2)),
    Case("y24_crlf", p(GOOD.replace("\n", "\r\n")), expect=(0,)),
    Case("y25_unterminated_string", p(one("packing", '{method: "lattice, nx: 4}'))),
    Case("y26_name_a_list", p("name: [a, b]\n" + GOOD.split("\n", 1)[1])),
    Case("y27_params_a_list", p("params: [1, 2]\n" + GOOD.split("\n", 1)[1])),
    Case("y28_undefined_alias", p("stages: *nope\n")),
    Case("y29_nul_bytes", p(b"stages:\n  p:\x00\n    uses: packing\n")),
]


def lat(**kw) -> str:
    d = {"method": "lattice", "nx": "4", "ny": "4", "radius": "1.0e-3"}
    d.update({k: str(v) for k, v in kw.items()})
    return "{" + ", ".join(f"{k}: {v}" for k, v in d.items()) + "}"


RND = "{method: random, count: 100, width: 0.02, height: 0.02, packing_fraction: 1.0%s}"
TYPES = [
    Case("t01_string_for_int", p(one("packing", lat(nx='"five"')))),
    Case("t02_float_for_int", p(one("packing", lat(nx=4.5)))),
    Case("t03_int_above_u64", p(one("packing", lat(nx=18446744073709551616)))),
    Case("t04_int_far_above_u64", p(one("packing", lat(nx=99999999999999999999999)))),
    Case("t05_radius_nan", p(one("packing", lat(radius=".nan")))),
    Case("t06_radius_inf", p(one("packing", lat(radius=".inf")))),
    Case("t07_radius_minus_inf", p(one("packing", lat(radius="-.inf")))),
    Case("t08_radius_nan_string", p(one("packing", lat(radius="nan")))),
    Case("t09_radius_negative", p(one("packing", lat(radius=-1.0e-3)))),
    Case("t10_radius_zero", p(one("packing", lat(radius=0)))),
    Case("t11_nx_zero", p(one("packing", lat(nx=0)))),
    Case("t12_nx_negative", p(one("packing", lat(nx=-3)))),
    Case("t13_phi_above_max", p(one("packing", "{method: random, count: 100, packing_fraction: 5.0}"))),
    Case("t14_tol_1", p(one("packing", lat(tol=1)))),
    Case("t15_enum_wrong_case", p(one("packing", lat(method="Lattice")))),
    Case("t16_enum_unknown", p(one("packing", lat(lattice="triangle")))),
    Case("t17_seed_minus_1", p(one("packing", RND % ", seed: -1"))),
    Case("t18_seed_2_64", p(one("packing", RND % ", seed: 18446744073709551616"))),
    Case("t19_bool_for_float", p(one("packing", lat(radius="true")))),
    Case("t20_list_for_float", p(one("packing", lat(radius="[1, 2]")))),
    Case("t21_map_for_float", p(one("packing", lat(radius="{a: 1}")))),
    Case("t22_null_for_required", p(one("packing", lat(radius="null")))),
    Case("t23_quoted_number", p(one("packing", lat(radius='"1.0e-3"'))), expect=(0, 2)),
    Case("t24_E_negative", p(after_pack("elastic_run", "{E: -30.0e9}"))),
    Case("t25_nu_half", p(after_pack("elastic_run", "{nu: 0.5}"))),
    Case("t26_nu_below_minus_1", p(after_pack("elastic_run", "{nu: -1.5}"))),
    Case("t27_fem_nu_nan", p(one("fem_reference", "{nu: .nan, triangles: 200}"))),
    Case("t28_alpha_negative", p(after_pack("compression_test", "{alpha: -1.0}", LAT_COMP))),
    Case("t29_alpha_inf", p(after_pack("compression_test", "{alpha: .inf}", LAT_COMP))),
    Case("t30_max_strain_zero", p(after_pack("compression_test", "{alpha: 1.0, max_strain: 0}", LAT_COMP))),
    Case("t31_fracture_state_unknown", p(after_comp("fracture_statistics", "{state: middle}"))),
    Case("t32_bottom_unknown", p(after_pack("elastic_run", "{bottom: sideways}"))),
    Case("t33_bool_as_string", p(one("fem_reference", '{error_estimate: "yes", triangles: 200}'))),
    Case("t34_float_list_scalar", p(after_pack("compression_test", "{alpha: 1.0, snapshot_strains: 0.1}", LAT_COMP))),
]

COMP = lambda w: p(after_pack("compression_test", "{alpha: 1.0, max_steps: 1000, " + w + "}", LAT_COMP))
RANGES = [
    Case("r01_platen_velocity_1e308", COMP("platen_velocity: 1.0e308"), needle="platen_velocity"),
    Case("r02_platen_velocity_1e50", COMP("platen_velocity: 1.0e50"), needle="platen_velocity"),
    Case("r03_platen_velocity_1e150", COMP("platen_velocity: 1.0e150")),
    Case("r04_platen_velocity_1e10", COMP("platen_velocity: 1.0e10")),
    Case("r05_platen_velocity_zero", COMP("platen_velocity: 0")),
    Case("r06_platen_velocity_negative", COMP("platen_velocity: -0.05")),
    Case("r07_pressure_1e308", p(after_pack("elastic_run", "{pressure: 1.0e308}"))),
    Case("r08_pressure_minus_1e308", p(after_pack("elastic_run", "{pressure: -1.0e308}"))),
    Case("r09_mass_scaling_1e308", COMP("mass_scaling: 1.0e308")),
    Case("r10_plate_thickness_1e308", p(one("fem_reference", "{plate_thickness: 1.0e308, triangles: 200}"))),
    Case("r11_debt_interval_i64_max", COMP("debt_interval: 9223372036854775807")),
    Case("r12_fem_pressure_zero", p(one("fem_reference", "{pressure: 0, triangles: 200}"))),
    Case("r13_fem_width_1e-300", p(one("fem_reference", "{width: 1.0e-300, triangles: 200}"))),
    Case("r14_explicit_kn_ks_1e308", p(after_pack("compression_test", "{stiffness: explicit, kn: 1.0e308, ks: 1.0e308, max_steps: 1000}", LAT_COMP))),
    Case("r15_lattice_radius_1e308", p(one("packing", lat(radius=1.0e308)))),
    Case("r16_lattice_radius_subnormal", p(one("packing", lat(radius=1.0e-320)))),
    Case("r17_random_radius_min_subnormal", p(one("packing", "{method: random, radius: 5.0e-324, packing_fraction: 1.0}"))),
    Case("r18_random_width_1e300", p(one("packing", "{method: random, count: 100, width: 1.0e300, height: 0.1}"))),
    Case("r19_E_inf", p(after_pack("elastic_run", "{E: .inf}"))),
    Case("r20_snapshot_nan", COMP("snapshot_strains: [.nan]")),
    Case("r21_elastic_pressure_zero", p(after_pack("elastic_run", "{pressure: 0}"))),
    Case("r22_friction_angle_90", COMP("friction_angle: 90")),
    Case("r23_safety_1", COMP("safety: 1.0")),
    Case("r24_local_damping_1", COMP("local_damping: 1.0")),
    Case("r25_density_zero", COMP("density: 0")),
    Case("r26_grading_below_1", p(one("fem_reference", "{grading: 0.5, triangles: 200}"))),
    Case("r27_fem_triangles_1", p(one("fem_reference", "{triangles: 1}"))),
    Case("r28_notch_deeper_than_half", COMP("notch_depth: 1.0")),
]

FRAC = lambda w: p(after_comp("fracture_statistics", w))
SIZES = [
    Case("s01_lattice_1e12_disks", p(one("packing", lat(nx=1000000, ny=1000000))), needle="`nx` × `ny`"),
    Case("s02_lattice_1e8_disks", p(one("packing", lat(nx=10000, ny=10000))), needle="needs about"),
    Case("s03_set_lattice_1e12", p(GOOD), args=["run", "p.yaml", "--set", "pack.nx=1000000", "--set", "pack.ny=1000000"], needle="`nx` × `ny`"),
    Case("s04_random_count_1e12", p(one("packing", "{method: random, count: 1000000000000, packing_fraction: 1.0}"))),
    Case("s05_random_count_1e9", p(one("packing", "{method: random, count: 1000000000, packing_fraction: 1.0}")), needle="BPMCAL_MEMORY_LIMIT"),
    Case("s06_random_box_1e-300", p(one("packing", "{method: random, count: 100, width: 1.0e-300, height: 1.0e-300}"))),
    Case("s07_random_box_1e6_derived_count", p(one("packing", "{method: random, radius: 1.0e-3, packing_fraction: 1.0, width: 1.0e6, height: 1.0e6}"))),
    Case("s08_fracture_grid_1e18", FRAC("{grid_nx: 1000000000, grid_ny: 1000000000}"), needle="grid_nx"),
    Case("s09_fracture_series_1e12", FRAC("{series_points: 1000000000000}"), needle="series_points"),
    Case("s10_fem_triangles_5e7", p(one("fem_reference", "{triangles: 50000000}"))),
    Case("s11_fem_triangles_1e12", p(one("fem_reference", "{triangles: 1000000000000}"))),
    Case("s12_fem_cells_1e9", p(one("fem_reference", "{cells: 1000000000}"))),
    Case("s13_gf_scan_1e9", gf(", scan: 1000000000, max_evaluations: 1000000000000")),
    Case("s14_gf_noise_repeats_1e9", gf(", noise_repeats: 1000000000")),
    Case("s15_gf_samples_1e9", gf(", samples: 1000000000"), needle="samples"),
    Case("s16_gf_packings_1e9", gf(", packings: 1000000000"), needle="packings"),
    Case("s17_gf_max_evaluations_1e9", gf(", max_evaluations: 1000000000"), needle="max_evaluations"),
    Case("s18_memory_limit_1M", p(one("packing", "{method: random, count: 20000, packing_fraction: 1.0}")), env={"BPMCAL_MEMORY_LIMIT": "1M"}, needle="BPMCAL_MEMORY_LIMIT=1M"),
    Case("s19_memory_limit_garbage", p(GOOD), env={"BPMCAL_MEMORY_LIMIT": "lots"}, needle="BPMCAL_MEMORY_LIMIT"),
    Case("s20_memory_limit_zero", p(GOOD), env={"BPMCAL_MEMORY_LIMIT": "0"}, needle="BPMCAL_MEMORY_LIMIT"),
    Case("s21_memory_limit_negative", p(GOOD), env={"BPMCAL_MEMORY_LIMIT": "-5G"}, needle="BPMCAL_MEMORY_LIMIT"),
    Case("s22_max_input_bytes_small", packing_file("d.csv", csv(GOOD_ROWS)), env={"BPMCAL_MAX_INPUT_BYTES": "10"}, needle="BPMCAL_MAX_INPUT_BYTES"),
    Case("s23_max_input_bytes_garbage", gf(""), env={"BPMCAL_MAX_INPUT_BYTES": "abc"}, needle="BPMCAL_MAX_INPUT_BYTES"),
    Case("s24_max_input_bytes_curve", gf(""), env={"BPMCAL_MAX_INPUT_BYTES": "20"}, needle="BPMCAL_MAX_INPUT_BYTES"),
    Case("s25_random_derives_too_many_ids", p(one("packing", "{method: random, radius: 1.0e-9, packing_fraction: 1.0, width: 1.0, height: 1.0}")), needle="derives"),
    Case("s26_snapshot_strains_100000", COMP("max_strain: 1.0e-5, snapshot_strains: [" + ", ".join(f"{k * 1e-10:.3e}" for k in range(1, 100001)) + "]"), expect=(0, 2), max_rss_mb=4096),  # a valid, heavy input
    Case("s27_jobs_1e6", p(GOOD), args=["run", "p.yaml", "--jobs", "1000000"], expect=(0, 2)),
    Case("s28_memory_limit_raised_dry_run", p(one("packing", "{method: random, count: 1.0e9, packing_fraction: 1.0}")), args=["run", "p.yaml", "--dry-run"], env={"BPMCAL_MEMORY_LIMIT": "4T"}, expect=(0,)),
    Case("s29_sweep_1e6_instances_dry_run",
         p("stages:\n  p:\n    uses: packing\n    with: {method: lattice, radius: 1.0e-3}\n"
           "    sweep: {seed: [" + ",".join(map(str, range(100))) + "], nx: [" + ",".join(map(str, range(3, 103))) + "], ny: [" + ",".join(map(str, range(3, 103))) + "]}\n"),
         args=["run", "p.yaml", "--dry-run"], expect=(0, 2), timeout=120),
]

GRAPH = [
    Case("g01_unknown_stage_type", p("stages:\n  p:\n    uses: nosuch\n")),
    Case("g02_unknown_parameter", p(one("packing", lat(nope=1)))),
    Case("g03_unknown_input", p(after_pack("elastic_run", "{}", inputs="{nope: p}"))),
    Case("g04_wrong_input_stage_type", p("stages:\n  f:\n    uses: fem_reference\n    with: {triangles: 200}\n  e:\n    uses: elastic_run\n    inputs: {packing: f}\n")),
    Case("g05_missing_required_input", p("stages:\n  e:\n    uses: elastic_run\n")),
    Case("g06_input_names_no_stage", p("stages:\n  e:\n    uses: elastic_run\n    inputs: {packing: ghost}\n")),
    Case("g07_self_cycle", p("stages:\n  c:\n    uses: compression_test\n    inputs: {packing: c}\n")),
    Case("g08_two_cycle", p("stages:\n  a:\n    uses: fracture_statistics\n    inputs: {compression: b}\n  b:\n    uses: compression_test\n    inputs: {packing: a}\n")),
    Case("g09_undefined_param_ref", p(one("packing", lat(radius='"${nope}"')))),
    Case("g10_recursive_params", p('params:\n  A: "${B}"\n  B: "${A}"\n' + one("packing", lat(nx='"${A}"')))),
    Case("g11_self_recursive_param", p('params:\n  A: "${A}"\n' + one("packing", lat(nx='"${A}"')))),
    Case("g12_empty_sweep", p(one("packing", lat()) + "    sweep: {nx: []}\n")),
    Case("g13_scalar_sweep", p(one("packing", lat()) + "    sweep: {nx: 5}\n")),
    Case("g14_unknown_sweep_param", p(one("packing", lat()) + "    sweep: {nope: [1, 2]}\n")),
    Case("g15_zip_unequal", p(one("packing", lat()) + "    sweep: {nx: [4, 5], ny: [4]}\n    mode: zip\n")),
    Case("g16_unknown_mode", p(one("packing", lat()) + "    sweep: {nx: [4, 5]}\n    mode: diagonal\n")),
    Case("g17_sweep_a_map", p(one("packing", lat()) + "    sweep: {nx: {a: 1}}\n")),
    Case("g18_unclosed_ref", p(one("packing", lat(radius='"${r"')))),
    Case("g19_param_map_used_as_number", p("params:\n  r: {a: 1}\n" + one("packing", lat(radius='"${r}"')))),
    Case("g20_empty_stage_name", p('stages:\n  "":\n    uses: packing\n    with: ' + LAT + "\n")),
    Case("g21_stage_name_with_slash", p("stages:\n  a/b:\n    uses: packing\n    with: " + LAT + "\n"), expect=(0, 2)),
    Case("g22_stage_name_dotdot", p('stages:\n  "..":\n    uses: packing\n    with: ' + LAT + "\n"), expect=(0, 2), check="nothing_at_store_root"),
    Case("g23_stage_name_unicode", p("stages:\n  пакет é:\n    uses: packing\n    with: " + LAT + "\n"), expect=(0, 2)),
    Case("g24_target_nosuch", p(GOOD), args=["run", "p.yaml", "--target", "nosuch"]),
    Case("g25_target_empty", p(GOOD), args=["run", "p.yaml", "--target", ""]),
    Case("g26_sweep_over_input", p(after_pack("elastic_run", "{}") + "    sweep: {packing: [p, p]}\n")),
    Case("g27_fit_without_fem", p(after_pack("elastic_run", "{}", inputs="{packing: p}").replace("  s:", "  e:") + "  a:\n    uses: alpha_fit\n    inputs: {elastic: e}\n")),
]

ST = lambda body: p(body + "stages:\n  s:\n    uses: t\n")
OUT = "    outputs:\n      o: {format: csv, doc: one line}\n"
COMMAND = [
    Case("c01_empty_command", ST("stage_types:\n  t:\n    command: []\n" + OUT)),
    Case("c02_unclosed_brace", ST('stage_types:\n  t:\n    command: ["sh", "-c", "echo {out"]\n' + OUT)),
    Case("c03_unknown_field", ST('stage_types:\n  t:\n    command: ["true"]\n    colour: red\n' + OUT)),
    Case("c04_unknown_param_type", ST('stage_types:\n  t:\n    command: ["true"]\n    params:\n      x: {type: complex, doc: d}\n' + OUT)),
    Case("c05_shadows_builtin", p('stage_types:\n  packing:\n    command: ["true"]\n' + OUT + "stages:\n  s:\n    uses: packing\n")),
    Case("c06_output_format_exe", ST('stage_types:\n  t:\n    command: ["sh", "-c", "echo x > {out}/o.exe"]\n    outputs:\n      o: {format: exe, doc: d}\n'), expect=(0, 2)),  # any extension; the command writes it
    Case("c07_command_a_string", ST('stage_types:\n  t:\n    command: "echo hi"\n' + OUT)),
    Case("c08_command_not_found", ST('stage_types:\n  t:\n    command: ["/nonexistent/tool", "{out}"]\n' + OUT), expect=(1, 2), needle="stage"),
    Case("c09_unknown_placeholder", ST('stage_types:\n  t:\n    command: ["sh", "-c", "echo {nope}"]\n' + OUT)),
    Case("c10_command_exits_3", ST('stage_types:\n  t:\n    command: ["sh", "-c", "exit 3"]\n' + OUT), expect=(1,), needle="stage"),
    Case("c11_command_writes_nothing", ST('stage_types:\n  t:\n    command: ["true"]\n' + OUT), expect=(1,), needle="o"),
    Case("c12_no_outputs", ST('stage_types:\n  t:\n    command: ["true"]\n'), expect=(0, 2)),
    Case("c13_param_missing_value", ST('stage_types:\n  t:\n    command: ["sh", "-c", "echo {params.x} > {out}/o.csv"]\n    params:\n      x: {type: int, doc: d}\n' + OUT)),
    Case("c14_symlink_output", ST('stage_types:\n  t:\n    command: ["sh", "-c", "ln -s $PWD/../sentinel/thesis.tex {out}/o.csv"]\n' + OUT), expect=(1,), check="no_symlink_objects"),
]

FILES = [
    Case("f01_csv_nan", packing_file("d.csv", csv(GOOD_ROWS + ["0.008,0.008,nan"]))),
    Case("f02_csv_inf", packing_file("d.csv", csv(GOOD_ROWS + ["inf,0.008,0.001"]))),
    Case("f03_csv_negative_r", packing_file("d.csv", csv(GOOD_ROWS + ["0.008,0.008,-0.001"]))),
    Case("f04_csv_duplicate_centre", packing_file("d.csv", csv(GOOD_ROWS + ["0.001,0.001,0.001"]))),
    Case("f05_csv_zero_rows", packing_file("d.csv", csv([]))),
    Case("f06_csv_missing_column", packing_file("d.csv", csv(["0.001,0.001", "0.003,0.001"], "x,y"))),
    Case("f07_csv_ragged_row", packing_file("d.csv", csv(GOOD_ROWS + ["0.008,0.008"]))),
    Case("f08_csv_empty_file", packing_file("d.csv", "")),
    Case("f09_csv_non_utf8", packing_file("d.csv", b"x,y,r\n0.001,0.001,0.001\n0.\xff\xfe,0.003,0.001\n")),
    Case("f10_csv_centre_outside_box", packing_file("d.csv", csv(GOOD_ROWS + ["0.5,0.5,0.001"]))),
    Case("f11_csv_phi_78", packing_file("d.csv", grid_csv(10, 0.05))),
    Case("f12_csv_one_huge_disk", packing_file("d.csv", csv(["0.005,0.005,5.0", "0.002,0.002,0.001"]))),
    Case("f13_csv_subnormal_radii", packing_file("d.csv", csv(["0.005,0.005,1e-320", "0.002,0.002,1e-320"]))),
    Case("f14_csv_secret_header", packing_file("d.csv", SECRET + "\n1\n"), absent="hunter2"),
    Case("f15_csv_secret_field", packing_file("d.csv", csv(["0.005,0.005,0.001", "0.002," + SECRET + ",0.001"])), absent="hunter2"),
    Case("f16_csv_1e400", packing_file("d.csv", csv(GOOD_ROWS + ["1e400,0.008,0.001"]))),
    Case("f17_csv_r_zero", packing_file("d.csv", csv(GOOD_ROWS + ["0.008,0.008,0"]))),
    Case("f18_csv_quoted_fields", packing_file("d.csv", csv(['"0.001","0.001","0.001"'] + GOOD_ROWS[1:])), expect=(0, 2)),
    Case("f19_csv_extra_column", packing_file("d.csv", csv([r + ",7" for r in GOOD_ROWS], "x,y,r,id")), expect=(0, 2)),
    Case("f20_csv_bom", packing_file("d.csv", "\ufeff" + csv(GOOD_ROWS)), expect=(0, 2)),
    Case("f21_csv_1e6_columns_header", packing_file("d.csv", ",".join(f"c{k}" for k in range(100000)) + "\n")),
    Case("f22_csv_valid", packing_file("d.csv", csv(GOOD_ROWS)), expect=(0,)),
    Case("f23_etc_shadow", {"p.yaml": FILE_PACK.replace("FILE", "/etc/shadow")}, absent="root:"),
    Case("f24_etc_passwd", {"p.yaml": FILE_PACK.replace("FILE", "/etc/passwd")}, absent="root:"),
]


def parquet_cases() -> list[Case]:
    """Packing Parquet files; skipped (one case, with the reason) without pyarrow."""
    try:
        import io

        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as e:
        return [Case("q00_parquet", {}, check=f"skip:pyarrow not importable ({e})")]

    def pq_bytes(cols: dict) -> bytes:
        b = io.BytesIO()
        pq.write_table(pa.table(cols), b)
        return b.getvalue()

    x, y, r = [0.001, 0.003, 0.002, 0.005], [0.001, 0.001, 0.0027, 0.005], [0.001, 0.001, 0.001, 0.0012]
    good = pq_bytes({"x": x, "y": y, "r": r})
    f = lambda name, content, **kw: Case(name, packing_file("d.parquet", content), **kw)
    return [
        f("q01_parquet_nan", pq_bytes({"x": x, "y": y, "r": r[:3] + [float("nan")]})),
        f("q02_parquet_null", pq_bytes({"x": x, "y": y, "r": pa.array(r[:3] + [None], pa.float64())})),
        f("q03_parquet_zero_rows", pq_bytes({"x": pa.array([], pa.float64()), "y": pa.array([], pa.float64()), "r": pa.array([], pa.float64())})),
        f("q04_parquet_missing_column", pq_bytes({"x": x, "y": y})),
        f("q05_parquet_string_column", pq_bytes({"x": x, "y": y, "r": ["a", "b", "c", "d"]})),
        f("q06_parquet_negative_r", pq_bytes({"x": x, "y": y, "r": r[:3] + [-0.001]})),
        f("q07_parquet_duplicate", pq_bytes({"x": x[:3] + [x[0]], "y": y[:3] + [y[0]], "r": r})),
        f("q08_parquet_garbage", rand_bytes(2000, 8)),
        f("q09_parquet_truncated", good[: len(good) // 2]),
        f("q10_parquet_int_columns", pq_bytes({"x": [1, 3, 2, 5], "y": [1, 1, 3, 5], "r": [1, 1, 1, 1]}), expect=(0, 2)),
        f("q11_parquet_valid", good, expect=(0,)),
        f("q12_parquet_inf", pq_bytes({"x": x[:3] + [float("inf")], "y": y, "r": r})),
    ]


PATHS = [
    Case("p01_pipeline_is_directory", {"p.yaml": DIR}),
    Case("p02_pipeline_missing", {}, args=["run", "nosuch.yaml"]),
    Case("p03_pipeline_unreadable_as_nobody", {"p.yaml": ("chmod000", GOOD)}, as_nobody=True, expect=(2,)),
    Case("p04_packing_unreadable_as_nobody", {"p.yaml": FILE_PACK.replace("FILE", "d.csv"), "d.csv": ("chmod000", csv(GOOD_ROWS))}, as_nobody=True, expect=(2,)),
    Case("p05_packing_is_directory", packing_file("d.csv", DIR)),
    Case("p06_packing_missing", {"p.yaml": FILE_PACK.replace("FILE", "nosuch.csv")}),
    Case("p07_store_is_a_file", {"p.yaml": GOOD, "store.txt": "keep me\n"}, args=["run", "p.yaml", "--store", "store.txt"], expect=(1, 2)),
    Case("p08_dev_zero", {"p.yaml": FILE_PACK.replace("FILE", "/dev/zero")}, needle="not a regular file"),
    Case("p09_dev_urandom", {"p.yaml": FILE_PACK.replace("FILE", "/dev/urandom")}, needle="not a regular file"),
    Case("p10_fifo", packing_file("d.csv", FIFO), needle="not a regular file"),
    Case("p11_dev_null", {"p.yaml": FILE_PACK.replace("FILE", "/dev/null")}),
    Case("p12_symlink_to_dev_zero", packing_file("d.csv", ("symlink", "/dev/zero"))),
    Case("p13_gf_curve_dev_zero", {**gf(""), "c.csv": ("symlink", "/dev/zero")}),
    Case("p14_pipeline_dev_zero", {}, args=["run", "/dev/zero"]),
    Case("p15_pipeline_fifo", {"p.yaml": FIFO}),
    Case("p16_packing_dotdot_missing", {"p.yaml": FILE_PACK.replace("FILE", "../../../../nonexistent/d.csv")}),
    Case("p17_store_deep_new_path", {"p.yaml": GOOD}, args=["run", "p.yaml", "--store", "a/b/c/st"], expect=(0,), check="store_at:a/b/c/st"),
    Case("p18_store_dev_null", {"p.yaml": GOOD}, args=["run", "p.yaml", "--store", "/dev/null"], expect=(1, 2)),
    Case("p19_store_unwritable_as_nobody", {"p.yaml": GOOD, "ro": DIR}, args=["run", "p.yaml", "--store", "ro/st"], as_nobody=True, expect=(1, 2)),
    Case("p20_packing_symlink_loop", packing_file("d.csv", ("symlink", "d.csv"))),
    Case("p21_pipeline_dev_urandom_as_pipeline", {}, args=["run", "/dev/urandom"]),
    Case("p22_gf_curve_directory", {**gf(""), "c.csv": DIR}),
]

NAMES = [
    Case("n01_empty_param_key", p(one("packing", '{"": 1, method: lattice, nx: 4, ny: 4, radius: 1.0e-3}')), needle="empty parameter name"),
    Case("n02_set_stage_dot", p(GOOD), args=["run", "p.yaml", "--set", "pack.=5"]),
    Case("n03_set_dot_param", p(GOOD), args=["run", "p.yaml", "--set", ".nx=5"]),
    Case("n04_set_equals_only", p(GOOD), args=["run", "p.yaml", "--set", "="]),
    Case("n05_set_empty_key", p(GOOD), args=["run", "p.yaml", "--set", "=5"]),
    Case("n06_status_set_stage_dot", p(GOOD), args=["status", "p.yaml", "--set", "pack.=5"]),
    Case("n07_name_dotdot", p('name: ".."\n' + GOOD.split("\n", 1)[1]), expect=(0,), check="nothing_at_store_root"),
    Case("n08_name_dotdot_dotdot", p('name: "../.."\n' + GOOD.split("\n", 1)[1]), expect=(0,), check="nothing_at_store_root"),
    Case("n09_name_absolute", p('name: "/tmp/escape"\n' + GOOD.split("\n", 1)[1]), expect=(0, 2), check="nothing_at_store_root"),
    Case("n10_name_empty", p('name: ""\n' + GOOD.split("\n", 1)[1]), expect=(0, 2)),
    Case("n11_store_env_empty_run", p(GOOD), env={"BPMCAL_STORE": ""}, needle="BPMCAL_STORE"),
    Case("n12_store_env_empty_gc", {}, args=["gc"], env={"BPMCAL_STORE": ""}, needle="BPMCAL_STORE"),
    Case("n13_store_env_empty_verify", {}, args=["verify"], env={"BPMCAL_STORE": ""}, needle="BPMCAL_STORE"),
    Case("n14_store_env_empty_status", p(GOOD), args=["status", "p.yaml"], env={"BPMCAL_STORE": ""}, needle="BPMCAL_STORE"),
    Case("n15_empty_params_key", p('params:\n  "": 1\n' + GOOD.split("\n", 1)[1])),
    Case("n16_name_dot", p('name: "."\n' + GOOD.split("\n", 1)[1]), expect=(0, 2), check="nothing_at_store_root"),
    Case("n17_store_env_whitespace", p(GOOD), env={"BPMCAL_STORE": "   "}, expect=(0, 2)),
]

SET = [
    Case("v01_set_unknown_stage", p(GOOD), args=["run", "p.yaml", "--set", "nosuch.nx=1"]),
    Case("v02_set_unknown_param", p(GOOD), args=["run", "p.yaml", "--set", "pack.nope=1"]),
    Case("v03_set_not_a_number", p(GOOD), args=["run", "p.yaml", "--set", "pack.nx=abc"]),
    Case("v04_set_no_equals", p(GOOD), args=["run", "p.yaml", "--set", "pack.nx"]),
    Case("v05_set_1e400", p(GOOD), args=["run", "p.yaml", "--set", "pack.radius=1e400"]),
    Case("v06_set_negative", p(GOOD), args=["run", "p.yaml", "--set", "pack.nx=-1"]),
    Case("v07_set_param_nan", p("params:\n  r: 1.0e-3\n" + one("packing", lat(radius='"${r}"'))), args=["run", "p.yaml", "--set", "r=.nan"]),
    Case("v08_set_valid", p(GOOD), args=["run", "p.yaml", "--set", "pack.nx=5"], expect=(0,)),
    Case("v09_set_empty_value", p(GOOD), args=["run", "p.yaml", "--set", "pack.nx="]),
    Case("v10_set_three_parts", p(GOOD), args=["run", "p.yaml", "--set", "pack.with.nx=3"]),
    Case("v11_set_a_b_c", p(GOOD), args=["run", "p.yaml", "--set", "a.b.c=1"]),
    Case("v12_set_bad_enum", p(GOOD), args=["run", "p.yaml", "--set", "pack.method=nosuch"]),
    Case("v13_set_list", p(GOOD), args=["run", "p.yaml", "--set", "pack.nx=[1, 2]"]),
    Case("v14_set_map", p(GOOD), args=["run", "p.yaml", "--set", "pack.nx={}"]),
    Case("v15_set_yaml_injection", p(GOOD), args=["run", "p.yaml", "--set", "pack.nx=4\nstages: {}"]),
    Case("v16_executor_unknown", p(GOOD), args=["run", "p.yaml", "--executor", "nosuch"]),
    Case("v17_dag_format_unknown", p(GOOD), args=["dag", "p.yaml", "--format", "nosuch"]),
    Case("v18_show_unknown_stage", p(GOOD), args=["show", "p.yaml", "nosuch"]),
    Case("v19_lineage_garbage", {"g.parquet": rand_bytes(500, 19)}, args=["lineage", "g.parquet"]),
    Case("v20_lineage_directory", {"d": DIR}, args=["lineage", "d"]),
    Case("v21_lineage_missing", {}, args=["lineage", "nosuch.parquet"]),
    Case("v22_export_garbage", {"g.parquet": rand_bytes(500, 22)}, args=["export", "g.parquet"]),
    Case("v23_export_directory", {"d": DIR}, args=["export", "d"]),
    Case("v24_jobs_zero", p(GOOD), args=["run", "p.yaml", "--jobs", "0"]),
    Case("v25_jobs_negative", p(GOOD), args=["run", "p.yaml", "--jobs", "-1"]),
    Case("v26_jobs_not_a_number", p(GOOD), args=["run", "p.yaml", "--jobs", "abc"]),
    Case("v27_unknown_flag", p(GOOD), args=["run", "p.yaml", "--nosuchflag"]),
    Case("v28_unknown_subcommand", {}, args=["frobnicate"]),
    Case("v29_status_bad_pipeline", p("stages: [\n"), args=["status", "p.yaml"]),
    Case("v30_verify_missing_store", {}, args=["verify", "--store", "nosuch"], expect=(0, 1, 2)),
    Case("v31_gc_not_a_store", {"notastore": DIR, "notastore/keep.txt": "keep\n"}, args=["gc", "--store", "notastore"], expect=(1, 2)),
    Case("v32_lineage_foreign_parquet", {}, args=["lineage", "FOREIGN"], check="foreign_parquet"),
    Case("v33_bench_unknown_group", {}, args=["bench", "--only", "nosuch", "--out", "r.md"]),
    Case("v34_dry_run_with_bad_set", p(GOOD), args=["run", "p.yaml", "--dry-run", "--set", "pack.nx=0"]),
]


def corpus() -> list[Case]:
    return YAML + TYPES + RANGES + SIZES + GRAPH + COMMAND + FILES + parquet_cases() + PATHS + NAMES + SET


# --- running ----------------------------------------------------------------


def materialise(d: Path, files: dict) -> None:
    for name, v in files.items():
        f = d / name
        f.parent.mkdir(parents=True, exist_ok=True)
        if v is DIR:
            f.mkdir(exist_ok=True)
        elif v is FIFO:
            os.mkfifo(f)
        elif isinstance(v, tuple) and v[0] == "symlink":
            os.symlink(v[1], f)
        elif isinstance(v, tuple) and v[0] == "chmod000":
            f.write_text(v[1])
            os.chmod(f, 0)
        elif isinstance(v, bytes):
            f.write_bytes(v)
        else:
            f.write_text(v)


def run_case(bin_: str, c: Case, root: Path, sentinel_root: Path) -> H.Result:
    r = H.Result("a", c.name)
    if c.check.startswith("skip:"):
        r.skipped = c.check[5:]
        return r
    d = H.fresh_dir(root / c.name)
    os.chmod(d, 0o755)
    sentinel = H.plant_sentinel(d / "sentinel")
    materialise(d, c.files)
    args = list(c.args)
    if "FOREIGN" in args:
        foreign = d / "foreign.parquet"
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq

            pq.write_table(pa.table({"a": [1, 2]}), foreign)
        except ImportError:
            foreign.write_bytes(b"PAR1" + b"\0" * 32 + b"PAR1")
        args[args.index("FOREIGN")] = str(foreign)
    uses_store = args[0] in ("run", "status", "gc", "verify") and "--store" not in args and "BPMCAL_STORE" not in c.env
    if uses_store:
        args += ["--store", "st"]
    if "--store" in args:
        store_arg = args[args.index("--store") + 1]
    else:  # BPMCAL_STORE, else the default store in the working directory
        store_arg = c.env.get("BPMCAL_STORE") or ".bpmcal"
    uid = None
    if c.as_nobody:
        uid = 65534
        for dp, dns, fns in os.walk(d):
            for n in dns + fns:
                q = Path(dp) / n
                if q.is_symlink():
                    continue
                if q.is_dir():
                    os.chmod(q, 0o555 if n == "ro" else 0o777)
        os.chmod(d, 0o777)
    before = H.tree(d)
    store_existed = bool(store_arg) and (d / store_arg).exists()
    before_global = H.tree(sentinel_root)
    p = H.run(bin_, args, d, c.env, c.timeout, uid)
    H.judge_proc(r, p, c.expect, "bpmcal")
    if p.code == 2 and "error" not in p.err:
        r.fail("exit 2 without an `error:` message", "wrong_exit")
    if p.max_rss_mb > c.max_rss_mb and not r.hang:
        r.fail(f"peak RSS {p.max_rss_mb:.0f} MB before exit {p.exit} (allowed {c.max_rss_mb:.0f} MB)", "wrong_exit")
    if c.needle and c.needle not in p.err and not r.hang:
        r.fail(f"stderr does not say {c.needle!r}: {p.err.strip()[:300]}", "wrong_exit")
    if c.absent and c.absent in p.err:
        r.fail(f"stderr quotes file contents ({c.absent!r})", "touched_outside")
    # Nothing outside the store changes: the case directory (the store and
    # the directories leading to it excepted) and the shared sentinel.
    store_rel = os.path.normpath(store_arg) if store_arg and not os.path.isabs(store_arg) else None
    skip = (d / store_rel,) if store_rel and not store_existed and (d / store_rel).is_dir() else ()
    after = H.tree(d, skip=skip)
    lost, added = H.diff(before, after)
    if store_rel:
        parents = {str(Path(*Path(store_rel).parts[:k])) + "/" for k in range(1, len(Path(store_rel).parts) + 1)}
        added = [a for a in added if a not in parents]
    if any(x.startswith("sentinel") for x in lost):
        r.fail(f"sentinel files changed or lost: {lost[:3]}", "lost_data")
    if lost or added:
        r.fail(f"outside the store: changed {lost[:3]}, added {added[:3]}", "touched_outside")
    gl, ga = H.diff(before_global, H.tree(sentinel_root))
    if gl or ga:
        r.fail(f"global sentinel changed: {gl[:3]} {ga[:3]}", "lost_data")
    # Case-specific checks.
    if c.check == "nothing_at_store_root":
        st = d / "st"
        stray = [x.name for x in st.iterdir() if x.name not in ("LOCK", "instances", "objects", "tmp", "last", "quarantine", "jobs")] if st.is_dir() else []
        last = list((st / "last").iterdir()) if (st / "last").is_dir() else []
        if stray or any(x.name.startswith(".") for x in last):
            r.fail(f"a pipeline or stage name escaped last/: {stray} {[x.name for x in last]}", "touched_outside")
        if Path("/tmp/escape").exists():
            r.fail("/tmp/escape was created", "touched_outside")
    elif c.check.startswith("store_at:"):
        if not (d / c.check[9:] / "instances").is_dir():
            r.fail("the store was not created at the --store path", "wrong_exit")
    elif c.check == "no_symlink_objects":
        objs = d / "st" / "objects"
        links = [str(x) for x in objs.rglob("*") if x.is_symlink()] if objs.is_dir() else []
        if links:
            r.fail(f"a symlink was published as an object: {links[0]}", "touched_outside")
    if c.as_nobody:
        for dp, dns, fns in os.walk(d):
            for n in dns + fns:
                q = Path(dp) / n
                if not q.is_symlink():
                    os.chmod(q, 0o755 if q.is_dir() else 0o644)
    r.detail = (r.detail or f"exit {p.exit} in {p.secs:.2f} s, {p.max_rss_mb:.0f} MB") + (
        f" | {p.err.strip().splitlines()[-1][:200]}" if p.err.strip() else ""
    )
    return r


def run_all(bin_: str, work: Path, only: str = "", log=print) -> list[H.Result]:
    root = H.fresh_dir(work / "bad")
    sentinel_root = H.plant_sentinel(work / "sentinel_bad")
    out = []
    for c in corpus():
        if only and only not in c.name:
            continue
        r = run_case(bin_, c, root, sentinel_root)
        log(f"  {'ok  ' if r.survived else 'FAIL'} {c.name}: {r.skipped or r.detail}")
        out.append(r)
    return out
