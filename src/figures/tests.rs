//! Figure tests: each function writes a decodable PNG and an SVG carrying
//! the axis labels; failures leave no files. Set `BPMCAL_FIG_DIR` to keep
//! the rendered examples for inspection.

use super::*;
use crate::fracture::BreakMode;

fn out_dir(name: &str) -> (PathBuf, bool) {
    match std::env::var_os("BPMCAL_FIG_DIR") {
        Some(d) => {
            let d = PathBuf::from(d);
            std::fs::create_dir_all(&d).unwrap();
            (d, true)
        }
        None => {
            let d =
                std::env::temp_dir().join(format!("bpmcal-figtest-{}-{name}", std::process::id()));
            std::fs::create_dir_all(&d).unwrap();
            (d, false)
        }
    }
}

/// PNG signature, IHDR size, non-trivial length; SVG holds every `text`.
fn check(r: &Rendered, size: Option<(u32, u32)>, texts: &[&str]) {
    let png = std::fs::read(&r.png).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{}", r.png.display());
    assert_eq!(&png[12..16], b"IHDR");
    let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
    if let Some(s) = size {
        assert_eq!((w, h), s);
    }
    assert!(png.len() > 10_000, "PNG only {} bytes", png.len());
    let svg = std::fs::read_to_string(&r.svg).unwrap();
    assert!(
        svg.starts_with("<svg") || svg.contains("<svg"),
        "not an SVG"
    );
    for t in texts {
        assert!(svg.contains(t), "SVG lacks {t:?}");
    }
    // no temporaries left behind
    let dir = r.png.parent().unwrap();
    let stem = r.png.file_stem().unwrap().to_str().unwrap();
    for e in std::fs::read_dir(dir).unwrap() {
        let n = e.unwrap().file_name().into_string().unwrap();
        assert!(
            !(n.starts_with(stem) && n.contains(".tmp-")),
            "temporary left: {n}"
        );
    }
}

fn cleanup(d: &Path, keep: bool) {
    if !keep {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn fmt_ticks() {
    assert_eq!(fmt_num(0.30000000000000004), "0.3");
    assert_eq!(fmt_num(250.0), "250");
    assert_eq!(fmt_num(2.5e-5), "2.5e-5");
    assert_eq!(fmt_num(0.0), "0");
    assert_eq!(fmt_num(1.5e6), "1.5e6");
}

#[test]
fn tick_choice() {
    let (major, minor) = lin_ticks(-0.05, 3.1);
    let want = [0.0, 1.0, 2.0, 3.0];
    assert_eq!(major.len(), want.len());
    assert!(
        major.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12),
        "{major:?}"
    );
    assert!(minor.len() > major.len());
    // under a decade: linear ticks 4, 4.5, …, 6.5 in log space
    let (m, _) = log_ticks(3.8f64.log10(), 6.6f64.log10());
    let vals: Vec<String> = m.iter().map(|v| fmt_num(10f64.powf(*v))).collect();
    assert_eq!(vals, ["4", "4.5", "5", "5.5", "6", "6.5"]);
    // two decades: 1-2-5
    let (m, _) = log_ticks(-2.1, 0.1);
    let vals: Vec<String> = m.iter().map(|v| fmt_num(10f64.powf(*v))).collect();
    assert_eq!(vals, ["0.01", "0.02", "0.05", "0.1", "0.2", "0.5", "1"]);
    // twelve decades: thinned decades
    let (m, minor) = log_ticks(-6.0, 6.0);
    assert!(m.len() <= 9 && minor.is_empty());
}

#[test]
fn line_chart_with_secondary_axis() {
    let (d, keep) = out_dir("line");
    // fig. 5 shape: stress rises, peaks at 200 µε, softens; D grows after 150 µε
    let eps: Vec<f64> = (0..=300).map(|k| k as f64).collect();
    let stress: Vec<(f64, f64)> = eps
        .iter()
        .map(|&e| {
            (
                e,
                if e < 200.0 {
                    30e9 * e * 1e-6 * (1.0 - e / 600.0) / 1e6
                } else {
                    4.0 * (1.0 - (e - 200.0) / 150.0).max(0.1)
                },
            )
        })
        .collect();
    let dd: Vec<(f64, f64)> = eps
        .iter()
        .map(|&e| (e, if e < 150.0 { 0.0 } else { 0.0008 * (e - 150.0) }))
        .collect();
    let sec = SecondaryAxis {
        label: "fracture degree D (–)".into(),
        series: vec![Series::new(
            "fracture degree D",
            dd,
            Style::dashed(Rgb::RED),
        )],
    };
    let r = line_chart(
        &d.join("fig5_stress_strain"),
        "Uniaxial compression: stress and fracture degree",
        "axial strain (µε)",
        "axial stress (MPa)",
        &[Series::new("axial stress", stress, Style::line(PALETTE[0]))],
        Some(&sec),
    )
    .unwrap();
    check(
        &r,
        Some((1000, 750)),
        &[
            "axial strain (µε)",
            "axial stress (MPa)",
            "fracture degree D (–)",
            "axial stress",
        ],
    );
    cleanup(&d, keep);
}

#[test]
fn scatter_with_power_fit_on_log_axes() {
    let (d, keep) = out_dir("scatter");
    let mut groups = Vec::new();
    for case in 0..5 {
        let pts: Vec<(f64, f64)> = (0..6)
            .map(|k| {
                let nc = 4.0 + 0.35 * k as f64 + 0.1 * case as f64;
                (
                    nc,
                    9.13 * nc.powf(-2.54) * (1.0 + 0.03 * ((k * 7 + case * 3) % 5) as f64 - 0.06),
                )
            })
            .collect();
        groups.push(Series::new(
            format!("case {}", case + 1),
            pts,
            Style::points(PALETTE[case], MARKERS[case]),
        ));
    }
    let fit = Series::new(
        "fit 9.13 N_c^-2.54",
        sample_curve(|x| 9.13 * x.powf(-2.54), 3.8, 6.5, 100, true),
        Style::line(Rgb::BLACK),
    );
    let r = scatter_with_fit(
        &d.join("fig2_energy_vs_nc"),
        "Particle strain energy vs mean neighbour number",
        "mean neighbour number N_c (–)",
        "strain energy L_p (J/m)",
        &groups,
        &[fit],
        LogAxes { x: true, y: true },
    )
    .unwrap();
    check(
        &r,
        Some((1000, 750)),
        &[
            "mean neighbour number N_c (–)",
            "strain energy L_p (J/m)",
            "case 5",
            "fit 9.13",
        ],
    );
    // linear axes as well
    let r = scatter_with_fit(
        &d.join("fig4_alpha"),
        "α vs N_c",
        "N_c (–)",
        "α (–)",
        &groups,
        &[],
        LogAxes::default(),
    )
    .unwrap();
    check(&r, None, &["N_c (–)", "α (–)"]);
    cleanup(&d, keep);
}

#[test]
fn fracture_field_keeps_aspect() {
    let (d, keep) = out_dir("field");
    let r = 0.4e-3;
    let mut marks = Vec::new();
    let (w, h) = (0.05, 0.10);
    // a 64° band of lattice bonds, with some tension breaks scattered
    let nx = 62;
    let ny = 143;
    for j in 0..ny {
        let y = r + j as f64 * 3f64.sqrt() * r;
        let (n, x0) = if j % 2 == 0 {
            (nx, r)
        } else {
            (nx - 1, 2.0 * r)
        };
        for i in 0..n {
            let x = x0 + 2.0 * r * i as f64;
            for (k, ang) in [0.0f64, 60.0, 120.0].iter().enumerate() {
                let nrm = [ang.to_radians().cos(), ang.to_radians().sin()];
                let (cx, cy) = (x + r * nrm[0], y + r * nrm[1]);
                let th = 64f64.to_radians();
                let dist = (-(cx - 0.025) * th.sin() + (cy - 0.05) * th.cos()).abs();
                let hash = (i * 31 + j * 17 + k * 7) % 97;
                if cx < w && cy < h && (dist < 3.0 * r && hash % 3 != 0 || hash == 0) {
                    let mode = if hash % 4 == 0 {
                        BreakMode::Tension
                    } else {
                        BreakMode::Shear
                    };
                    marks.push(BreakMark {
                        x: cx,
                        y: cy,
                        normal: Some(nrm),
                        mode,
                    });
                }
            }
        }
    }
    marks.push(BreakMark {
        x: 0.01,
        y: 0.01,
        normal: None,
        mode: BreakMode::Tension,
    });
    let res = fracture_field(
        &d.join("fig6_fracture_field"),
        "Fracture field at 258 µε (post-peak)",
        w,
        h,
        &marks,
        2.0 * r,
    )
    .unwrap();
    // plot area 410 × 820 px: width = 410 + 120 + legend strip
    check(
        &res,
        Some((410 + 120 + FIELD_LEGEND_W, 820 + 150)),
        &["x (mm)", "y (mm)", "shear", "tension"],
    );
    assert!(fracture_field(&d.join("bad"), "t", 0.0, 1.0, &marks, 1e-3).is_err());
    cleanup(&d, keep);
}

#[test]
fn root_finding_plot() {
    let (d, keep) = out_dir("root");
    let f = |g: f64| 40.0 - 0.5 * g - 8.0 * (g / 30.0).sin();
    let samples: Vec<(f64, f64)> = (0..=10)
        .map(|k| 10.0 * k as f64)
        .map(|g| (g, f(g)))
        .collect();
    let iterates: Vec<(f64, f64)> = [60.0, 70.0, 65.0, 66.5]
        .iter()
        .map(|&g| (g, f(g)))
        .collect();
    let search = RootSearch {
        samples,
        bracket: Some((60.0, 70.0)),
        iterates,
        root: Some(66.4),
    };
    let r = root_finding(
        &d.join("gf_root"),
        "G_f calibration: f(G_f) = A_1 − A_f",
        "fracture energy G_f (J/m²)",
        "f = A_1 − A_f (J/m)",
        &search,
    )
    .unwrap();
    check(
        &r,
        Some((1000, 750)),
        &[
            "fracture energy G_f (J/m²)",
            "f = A_1 − A_f (J/m)",
            "bracket",
            "root G_f",
        ],
    );
    cleanup(&d, keep);
}

#[test]
fn failures_leave_nothing() {
    // always a private directory: other tests write temporaries concurrently
    let (d, keep) = (
        std::env::temp_dir().join(format!("bpmcal-figtest-{}-fail", std::process::id())),
        false,
    );
    std::fs::create_dir_all(&d).unwrap();
    let stem = d.join("empty");
    let e = line_chart(&stem, "t", "x (m)", "y (m)", &[], None).unwrap_err();
    assert!(matches!(e, FigureError::NoData(_)), "{e}");
    // only non-positive data on a log axis
    let s = Series::new(
        "neg",
        vec![(1.0, -1.0), (2.0, 0.0)],
        Style::points(PALETTE[0], Marker::Circle),
    );
    assert!(scatter_with_fit(
        &stem,
        "t",
        "x",
        "y",
        std::slice::from_ref(&s),
        &[],
        LogAxes { x: false, y: true }
    )
    .is_err());
    // unwritable target directory
    let missing = d.join("no/such/dir/fig");
    assert!(line_chart(
        &missing,
        "t",
        "x (m)",
        "y (m)",
        std::slice::from_ref(&s),
        None
    )
    .is_err());
    // target SVG name taken by a directory: no PNG either
    let blocked = d.join("blocked");
    std::fs::create_dir_all(with_suffix(&blocked, ".svg")).unwrap();
    assert!(line_chart(&blocked, "t", "x (m)", "y (m)", &[s], None).is_err());
    let names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert!(
        names
            .iter()
            .all(|n| !n.starts_with("empty") && !n.contains(".tmp-") && n != "blocked.png"),
        "{names:?}"
    );
    let _ = std::fs::remove_dir_all(with_suffix(&blocked, ".svg"));
    cleanup(&d, keep);
}

/// The G_f report's bug: `line_chart` pinned its legend to the upper left,
/// over the peak of a softening curve that peaks early (the tension twin's
/// five specimens), while the upper right held only a thin reference line.
#[test]
fn a_curve_that_peaks_early_keeps_the_line_charts_legend_off_its_peak() {
    let eps: Vec<f64> = (0..=600).map(|k| k as f64).collect();
    // linear to 1.4 MPa at 90 µε, then softening towards zero
    let curve = |shift: f64| -> Vec<(f64, f64)> {
        eps.iter()
            .map(|&e| {
                let s = if e < 90.0 {
                    1.4 * e / 90.0
                } else {
                    1.4 * (-(e - 90.0 - shift) / 120.0).exp().min(1.0)
                };
                (e, s)
            })
            .collect()
    };
    let mut series: Vec<Series> = (0..5)
        .map(|k| {
            Series::new(
                if k == 0 {
                    "experiment (5 specimens)"
                } else {
                    ""
                },
                curve(10.0 * k as f64),
                Style::line(Rgb::BLACK),
            )
        })
        .collect();
    series.push(Series::new(
        "work integrated to 550 µε",
        vec![(550.0, 0.0), (550.0, 1.4)],
        Style {
            color: Rgb::GREY,
            draw: Draw::Dashed,
            width: 1,
        },
    ));
    let c = line_chart_spec(
        "t",
        "axial strain ε (µε)",
        "axial stress σ (MPa)",
        &series,
        None,
    );
    let ((x0, x1), (y0, y1), y2) = c.ranges().unwrap();
    let pos = c.legend_corner((x0, x1), (y0, y1), y2);
    assert!(
        matches!(pos, SeriesLabelPosition::UpperRight),
        "legend at {pos:?}, expected the empty upper right"
    );
    // and the public function renders without pinning a corner
    let (d, keep) = out_dir("peak_legend");
    let r = line_chart(
        &d.join("gf_curves"),
        "t",
        "axial strain ε (µε)",
        "axial stress σ (MPa)",
        &series,
        None,
    )
    .unwrap();
    check(&r, Some((1000, 750)), &["experiment (5 specimens)"]);
    cleanup(&d, keep);
}
