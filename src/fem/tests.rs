use super::*;

fn paper(cells: usize, pattern: Pattern, kind: ElementKind) -> FemParams {
    FemParams {
        mesh: MeshSize::Cells(cells),
        pattern,
        elements: kind,
        ..FemParams::default()
    }
}

#[test]
fn explore() {
    for plates in [0.0, 0.01] {
    for kind in [ElementKind::Quadratic, ElementKind::Linear] {
    for beta in [1.5, 2.0, 2.5, 3.0] {
        for n in [8, 16, 32, 64, 128] {
            if kind == ElementKind::Linear && n < 32 { continue; }
            let p = FemParams { grading: beta, plate_thickness: plates, ..paper(n, Pattern::Alternating, kind) };
            let r = match run(&p) { Ok(r) => r, Err(e) => { println!("{e}"); continue } };
            println!("pl {plates} {kind:?} b {beta} n {n} tri {} dofs {} Es {:.10} Et {:.10} t {:.4}", r.triangles, r.dofs, r.energy_sample, r.energy_total, r.timings.total_s);
        }
    }
    }
    }
}
