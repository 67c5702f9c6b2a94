//! Where a chart's legend goes: the plot corner whose legend box would
//! cover the fewest drawn samples (markers, and points along every line and
//! reference line), so that a legend does not hide data or a reference band.

use plotters::prelude::SeriesLabelPosition;

/// The corners in the order they are preferred on a tie.
const CORNERS: [SeriesLabelPosition; 4] = [
    SeriesLabelPosition::UpperRight,
    SeriesLabelPosition::UpperLeft,
    SeriesLabelPosition::LowerRight,
    SeriesLabelPosition::LowerLeft,
];

/// The corner for a legend box `w` × `h` (fractions of the plot area's
/// width and height) over `samples` (positions as fractions of the plot
/// area, 0 at the left and bottom).
pub(super) fn least_covered_corner(samples: &[(f64, f64)], w: f64, h: f64) -> SeriesLabelPosition {
    let covered = |c: &SeriesLabelPosition| {
        let (left, bottom) = match c {
            SeriesLabelPosition::UpperRight => (1.0 - w, 1.0 - h),
            SeriesLabelPosition::UpperLeft => (0.0, 1.0 - h),
            SeriesLabelPosition::LowerRight => (1.0 - w, 0.0),
            _ => (0.0, 0.0),
        };
        samples
            .iter()
            .filter(|&&(x, y)| x >= left && x <= left + w && y >= bottom && y <= bottom + h)
            .count()
    };
    let mut best = (usize::MAX, SeriesLabelPosition::UpperRight);
    for c in CORNERS {
        let n = covered(&c);
        if n < best.0 {
            best = (n, c);
        }
    }
    best.1
}

/// `points` with `per_segment` samples along each segment between
/// consecutive points (what a drawn line covers).
pub(super) fn along_lines(points: &[(f64, f64)], per_segment: usize) -> Vec<(f64, f64)> {
    let mut v = Vec::with_capacity(points.len() * per_segment.max(1));
    for w in points.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        for k in 0..per_segment {
            let t = k as f64 / per_segment as f64;
            v.push((x0 + t * (x1 - x0), y0 + t * (y1 - y0)));
        }
    }
    v.extend(points.last().copied());
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    fn name(c: SeriesLabelPosition) -> &'static str {
        match c {
            SeriesLabelPosition::UpperRight => "upper right",
            SeriesLabelPosition::UpperLeft => "upper left",
            SeriesLabelPosition::LowerRight => "lower right",
            SeriesLabelPosition::LowerLeft => "lower left",
            _ => "other",
        }
    }

    /// The calibration-check figure's bug: a ±5 % band line near the top
    /// ran under an upper-right legend.
    #[test]
    fn a_band_line_under_the_upper_right_corner_moves_the_legend() {
        let mut s = along_lines(&[(0.0, 0.8), (1.0, 0.8)], 50);
        // a cluster of data in the lower right
        s.extend((0..20).map(|k| (0.8 + 0.005 * k as f64, 0.1)));
        let c = least_covered_corner(&s, 0.45, 0.3);
        assert_eq!(name(c), "lower left");
        // with nothing drawn, the usual corner
        assert_eq!(name(least_covered_corner(&[], 0.45, 0.3)), "upper right");
    }

    #[test]
    fn along_lines_samples_every_segment_and_keeps_the_end() {
        let v = along_lines(&[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)], 4);
        assert_eq!(v.len(), 9);
        assert_eq!(v[2], (0.5, 0.0));
        assert_eq!(v[8], (1.0, 1.0));
    }
}
