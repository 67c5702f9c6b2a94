//! FEM reference: elements × mesh size → energy error against
//! [`crate::fem::table::REF_FIXED`] and wall time; optional scipy
//! peer on the same assembled matrix.

use std::fmt::Write as _;
use std::time::Instant;

use super::{note, skipped, timed, Row};
use crate::fem::table::REF_FIXED;
use crate::fem::{assemble, mesh, ElementKind, FemParams, MeshSize};

const REFERENCE: &str =
    "REF_FIXED 0.148023863 J/m (graded-T6 extrapolation; fixed bottom, plane strain)";

fn case(kind: ElementKind, grading: f64, mesh: MeshSize) -> FemParams {
    FemParams {
        elements: kind,
        grading,
        mesh,
        ..FemParams::default()
    }
}

pub fn run(quick: bool, rows: &mut Vec<Row>) -> Result<(), String> {
    use ElementKind::{Linear, Quadratic};
    let mut cases: Vec<(&str, ElementKind, f64, MeshSize)> = Vec::new();
    let t3: &[usize] = if quick {
        &[25, 50, 100]
    } else {
        &[25, 50, 100, 200, 300, 450]
    };
    for &c in t3 {
        cases.push(("T3 uniform", Linear, 1.0, MeshSize::Cells(c)));
    }
    cases.push((
        "T3 uniform (paper's 91 612-triangle case)",
        Linear,
        1.0,
        MeshSize::Triangles(91_612),
    ));
    let t6: &[usize] = if quick {
        &[25, 50, 100]
    } else {
        &[25, 50, 100, 200]
    };
    for &c in t6 {
        cases.push(("T6 uniform", Quadratic, 1.0, MeshSize::Cells(c)));
    }
    let g: &[usize] = if quick {
        &[16, 32, 64]
    } else {
        &[16, 32, 64, 128, 256]
    };
    for &c in g {
        cases.push(("T6 graded 2.5", Quadratic, 2.5, MeshSize::Cells(c)));
    }
    for (name, kind, grading, size) in cases {
        let p = case(kind, grading, size);
        // best of 3 for small cases (shared machine), one run for large ones
        let mut best: Option<(crate::fem::FemResult, f64, f64)> = None;
        let reps = match size {
            MeshSize::Cells(c) if c <= 64 => 3,
            _ => 1,
        };
        for _ in 0..reps {
            let (r, wall, cpu) = timed(|| crate::fem::run(&p));
            let r = r.map_err(|e| format!("fem {name}: {e}"))?;
            if best.as_ref().is_none_or(|b| wall < b.1) {
                best = Some((r, wall, cpu));
            }
        }
        let (r, wall, cpu) = best.expect("one repetition");
        let t = r.timings;
        rows.push(Row {
            stage: "fem".into(),
            case: name.into(),
            resolution: format!(
                "{} cells, {} triangles, {} DOFs",
                r.cells, r.triangles, r.dofs
            ),
            time_s: wall,
            error: Some((r.energy_sample - REF_FIXED).abs() / REF_FIXED),
            reference: REFERENCE.into(),
            note: note(
                &format!(
                    "end to end (mesh {:.0} + assembly {:.0} + symbolic {:.0} + factor {:.0} + solve {:.0} + post {:.0} ms), residual {:.1e}, best of {reps}",
                    t.mesh_s * 1e3,
                    t.assembly_s * 1e3,
                    t.symbolic_s * 1e3,
                    t.factor_s * 1e3,
                    t.solve_s * 1e3,
                    t.post_s * 1e3,
                    r.residual
                ),
                cpu,
            ),
        });
    }
    scipy_peer(rows)
}

fn scipy_available() -> bool {
    std::process::Command::new("python3")
        .args(["-c", "import scipy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// scipy's `spsolve` / `splu` on the assembled 91 592-triangle T3 matrix,
/// against faer's symbolic + numeric factorisation + solve of the same system.
fn scipy_peer(rows: &mut Vec<Row>) -> Result<(), String> {
    let case_name = "peer: scipy spsolve / splu, same assembled K (T3, 91 592 triangles)";
    if !scipy_available() {
        rows.push(skipped(
            "fem",
            case_name,
            "scipy not installed (`python3 -c \"import scipy\"` failed)",
        ));
        return Ok(());
    }
    let p = case(ElementKind::Linear, 1.0, MeshSize::Triangles(91_612));
    let m = mesh::build(&p).map_err(|e| e.to_string())?;
    let dofs = assemble::dofs(&m, p.bottom);
    let inc = assemble::incidence(&m);
    let mat = assemble::Materials::new(&p);
    let mut k = assemble::pattern(&m, &inc, &dofs);
    assemble::values(&m, &inc, &dofs, &mat, &mut k);
    let f = assemble::load(&m, &dofs, p.pressure, p.thickness);
    let dir = super::engine::tempfile_dir()?;
    let mut mm = String::with_capacity(k.val.len() * 48);
    let _ = writeln!(mm, "%%MatrixMarket matrix coordinate real symmetric");
    let _ = writeln!(mm, "{} {} {}", k.n, k.n, k.val.len());
    for j in 0..k.n {
        for q in k.col_ptr[j]..k.col_ptr[j + 1] {
            let _ = writeln!(mm, "{} {} {:e}", k.row_idx[q] + 1, j + 1, k.val[q]);
        }
    }
    std::fs::write(dir.join("K.mtx"), mm).map_err(|e| e.to_string())?;
    let fs: String = f.iter().map(|v| format!("{v:e}\n")).collect();
    std::fs::write(dir.join("f.txt"), fs).map_err(|e| e.to_string())?;
    let script = r#"
import sys, time, numpy as np, scipy, scipy.io, scipy.sparse.linalg as sl
K = scipy.io.mmread(sys.argv[1] + "/K.mtx").tocsc(); f = np.loadtxt(sys.argv[1] + "/f.txt")
t = time.perf_counter(); u = sl.spsolve(K, f); a = time.perf_counter() - t
t = time.perf_counter(); lu = sl.splu(K); u2 = lu.solve(f); b = time.perf_counter() - t
print(a, b, 0.5 * f @ u, np.linalg.norm(K @ u - f) / np.linalg.norm(f), scipy.__version__)
"#;
    std::fs::write(dir.join("peer.py"), script).map_err(|e| e.to_string())?;
    let t = Instant::now();
    let out = std::process::Command::new("python3")
        .arg(dir.join("peer.py"))
        .arg(&dir)
        .output()
        .map_err(|e| e.to_string())?;
    let total = t.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&dir);
    if !out.status.success() {
        rows.push(skipped(
            "fem",
            case_name,
            &format!(
                "scipy failed: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            ),
        ));
        return Ok(());
    }
    let txt = String::from_utf8_lossy(&out.stdout);
    let v: Vec<&str> = txt.split_whitespace().collect();
    let num = |i: usize| {
        v.get(i)
            .and_then(|s| s.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    let (spsolve_s, splu_s, energy, resid) = (num(0), num(1), num(2), num(3));
    let ours = crate::fem::run(&p).map_err(|e| e.to_string())?;
    let ours_solve = ours.timings.symbolic_s + ours.timings.factor_s + ours.timings.solve_s;
    for (what, s) in [("spsolve", spsolve_s), ("splu + solve", splu_s)] {
        rows.push(Row {
            stage: "fem".into(),
            case: format!("peer: scipy {} {what}", v.get(4).unwrap_or(&"?")),
            resolution: format!("{} DOFs, {} entries (lower)", k.n, k.val.len()),
            time_s: s,
            error: Some((energy - REF_FIXED).abs() / REF_FIXED),
            reference: REFERENCE.into(),
            note: note(
                &format!(
                    "bpmcal faer ordering+factor+solve {:.0} ms → scipy/bpmcal = {:.1}×; scipy residual {resid:.1e}; subprocess total {total:.1} s",
                    ours_solve * 1e3,
                    s / ours_solve
                ),
                f64::NAN,
            ),
        });
    }
    Ok(())
}
