//! Safeguarded refinement of a sign change of f in a bracket [lo, hi].
//!
//! Bisection halves the bracket; the Illinois variant of regula falsi takes
//! the secant point `m = (lo f(hi) − hi f(lo)) / (f(hi) − f(lo))` and halves
//! the retained end's f when the same end is kept twice (which restores
//! superlinear convergence), falling back to the midpoint when the secant
//! point leaves the bracket. The bracket always keeps a sign change, so the
//! method cannot diverge whatever f is, noise included.

/// Bisection or Illinois.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    Bisection,
    Illinois,
}

/// When to stop: bracket narrower than `rel_width` × its midpoint, or
/// |f| at an end below `abs_f` (Illinois: its working, halved value).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    pub rel_width: f64,
    pub abs_f: f64,
}

/// A bracket with f at both ends (f(lo) and f(hi) of opposite signs, or one
/// of them zero).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bracket {
    pub lo: f64,
    pub f_lo: f64,
    pub hi: f64,
    pub f_hi: f64,
}

/// Narrow `b` by evaluating `f` until `tol` is met; returns the final bracket
/// (with the true f values at its ends). An error of `f` ends the search.
pub fn refine<E>(
    method: Method,
    mut b: Bracket,
    tol: Tolerance,
    f: &mut dyn FnMut(f64) -> Result<f64, E>,
) -> Result<Bracket, E> {
    // f values as the method sees them (Illinois halves the kept end's).
    let (mut wlo, mut whi) = (b.f_lo, b.f_hi);
    let mut side = 0i32;
    loop {
        let width_ok = (b.hi - b.lo) <= tol.rel_width * 0.5 * (b.lo + b.hi).abs().max(1e-12);
        // The f test reads the method's working values (Illinois' halved
        // ones), which is what the search converges on.
        let f_ok = wlo.abs().min(whi.abs()) <= tol.abs_f;
        if width_ok || f_ok || wlo == 0.0 || whi == 0.0 {
            return Ok(b);
        }
        let mid = match method {
            Method::Illinois => {
                let m = (b.lo * whi - b.hi * wlo) / (whi - wlo);
                if m.is_finite() && m > b.lo && m < b.hi {
                    m
                } else {
                    0.5 * (b.lo + b.hi)
                }
            }
            Method::Bisection => 0.5 * (b.lo + b.hi),
        };
        let fm = f(mid)?;
        if fm.signum() == b.f_lo.signum() {
            (b.lo, b.f_lo, wlo) = (mid, fm, fm);
            if side == -1 && method == Method::Illinois {
                whi *= 0.5;
            }
            side = -1;
        } else {
            (b.hi, b.f_hi, whi) = (mid, fm, fm);
            if side == 1 && method == Method::Illinois {
                wlo *= 0.5;
            }
            side = 1;
        }
    }
}

/// The most evaluations [`refine`] can take from a bracket [lo, hi]
/// (0 < lo < hi) to meet the width test alone: bisection halves the width w
/// each time and stops at w ≤ rel_width × midpoint ≥ rel_width × lo, so
/// ⌈log₂(w / (rel_width · lo))⌉. Illinois takes at most as many in practice
/// (it falls back to midpoints), and the |f| test can stop either sooner.
/// For a progress total, not a guarantee for Illinois.
pub fn bisection_bound(lo: f64, hi: f64, rel_width: f64) -> usize {
    let w = hi - lo;
    let target = rel_width * lo;
    if !(w > 0.0 && target > 0.0) || w <= target {
        return 0;
    }
    (w / target).log2().ceil() as usize
}

/// The root of the straight line through the bracket's ends.
pub fn interpolate(b: &Bracket) -> f64 {
    if b.f_lo == b.f_hi {
        return 0.5 * (b.lo + b.hi);
    }
    (b.lo + (b.hi - b.lo) * b.f_lo / (b.f_lo - b.f_hi)).clamp(b.lo, b.hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solve(method: Method, f: fn(f64) -> f64, lo: f64, hi: f64, rel: f64) -> (Bracket, usize) {
        let mut n = 0;
        let b = Bracket {
            lo,
            f_lo: f(lo),
            hi,
            f_hi: f(hi),
        };
        let tol = Tolerance {
            rel_width: rel,
            abs_f: 1e-12,
        };
        let out = refine::<()>(method, b, tol, &mut |x| {
            n += 1;
            Ok(f(x))
        })
        .unwrap();
        (out, n)
    }

    #[test]
    fn the_bisection_bound_is_the_count_bisection_takes_and_bounds_illinois() {
        // f with its root near the bracket's low end: the midpoint test is
        // met latest there, so the bound is attained
        let f = |x: f64| x - 5.3;
        for (lo, hi, rel) in [(5.0, 80.0, 0.02), (5.0, 12.6, 0.02), (1.0, 2.0, 1e-6)] {
            let bound = bisection_bound(lo, hi, rel);
            let (_, nb) = solve(Method::Bisection, f, lo, hi, rel);
            let (_, ni) = solve(Method::Illinois, f, lo, hi, rel);
            assert!(
                nb <= bound && ni <= bound,
                "{lo}..{hi}: {nb}, {ni} > {bound}"
            );
            assert!(
                nb + 1 >= bound,
                "{lo}..{hi}: bisection took {nb}, bound {bound}"
            );
        }
        assert_eq!(bisection_bound(5.0, 80.0, 0.02), 10); // 75/0.1 = 750 → 2^10
        assert_eq!(bisection_bound(5.0, 5.05, 0.02), 0);
    }

    #[test]
    fn bisection_and_illinois_find_the_cube_root_of_eight() {
        let f = |x: f64| x * x * x - 8.0;
        for m in [Method::Bisection, Method::Illinois] {
            let (b, n) = solve(m, f, 0.5, 5.0, 1e-10);
            let r = interpolate(&b);
            assert!((r - 2.0).abs() < 1e-9, "{m:?}: {r}");
            assert!(b.lo <= 2.0 && 2.0 <= b.hi || b.f_lo == 0.0 || b.f_hi == 0.0);
            assert!(n < 60, "{m:?}: {n} evaluations");
        }
    }

    #[test]
    fn illinois_needs_fewer_evaluations_than_bisection_on_a_smooth_function() {
        // A decreasing f, as f = A_1 − A_f(G_f) is.
        let f = |g: f64| 300.0 - 12.0 * g - 0.05 * g * g;
        let (_, nb) = solve(Method::Bisection, f, 5.0, 80.0, 1e-8);
        let (bi, ni) = solve(Method::Illinois, f, 5.0, 80.0, 1e-8);
        let exact = (-12.0 + (144.0f64 + 4.0 * 0.05 * 300.0).sqrt()) / (2.0 * 0.05);
        assert!((interpolate(&bi) - exact).abs() < 1e-6);
        assert!(ni < nb, "Illinois {ni} vs bisection {nb}");
    }

    #[test]
    fn a_noisy_function_keeps_a_sign_change_in_the_bracket() {
        // A step with noise: the bracket must still hold a sign change.
        let f = |x: f64| {
            if x < 1.3 {
                1.0 + 0.3 * (17.0 * x).sin()
            } else {
                -1.0 + 0.3 * (23.0 * x).cos()
            }
        };
        for m in [Method::Bisection, Method::Illinois] {
            let (b, _) = solve(m, f, 0.0, 4.0, 1e-6);
            assert!(b.f_lo.signum() != b.f_hi.signum(), "{m:?}: {b:?}");
            assert!(
                (b.lo - 1.3).abs() < 1e-5 && (b.hi - 1.3).abs() < 1e-5,
                "{m:?}: {b:?}"
            );
        }
    }

    #[test]
    fn an_error_of_f_ends_the_search() {
        let b = Bracket {
            lo: 0.0,
            f_lo: 1.0,
            hi: 1.0,
            f_hi: -1.0,
        };
        let tol = Tolerance {
            rel_width: 1e-9,
            abs_f: 0.0,
        };
        let r = refine(Method::Bisection, b, tol, &mut |_| Err("budget"));
        assert_eq!(r, Err("budget"));
    }
}
