//! Imported disk files of the packing stage (`method: file`): a CSV with a
//! header row, a Parquet table, or whitespace-separated text as DEM codes
//! write it (YADE's `export.text` / `textClumps` sphere files, PFC ball
//! lists `x y r`). Every error names the file and the row or column, never
//! the file's contents. [`yade_sphere_text`] writes the YADE form back.

use crate::artifact::{read_parquet, Column, Table};
use crate::pipeline::stage::StageError;

/// Centre x, centre y and radius columns (m).
pub type Points = (Vec<f64>, Vec<f64>, Vec<f64>);

/// Read x, y, r (m) from a CSV (header row), Parquet or whitespace text
/// file (see [`read_text`]).
pub fn read_points(path: &str) -> Result<Points, StageError> {
    let p = std::path::Path::new(path);
    if !p.exists() {
        return Err(StageError::bad(format!(
            "parameter `file`: {path} does not exist"
        )));
    }
    let table = if path.ends_with(".parquet") {
        read_parquet(p)
            .map_err(|e| StageError::bad(format!("parameter `file`: {e}")))?
            .0
    } else {
        let text =
            std::fs::read_to_string(path).map_err(|e| StageError::bad(format!("{path}: {e}")))?;
        let comma = data_lines(&text)
            .next()
            .is_some_and(|(_, l)| l.contains(','));
        if comma {
            parse_csv(path, &text)?
        } else {
            return read_text(path, &text);
        }
    };
    let col = |n: &str| {
        table.f64s(path, n).map_err(|e| {
            StageError::bad(format!(
                "parameter `file`: {e} (x, y, r in metres are required)"
            ))
        })
    };
    Ok((col("x")?, col("y")?, col("r")?))
}

/// The non-empty lines that are not `#` comments, with their 1-based line
/// numbers.
fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(k, l)| (k + 1, l))
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
}

/// A header field as a column name: kept when it looks like one (short,
/// letters, digits, `_`, `-`, `.`, spaces), else `column N`, so that no
/// error ever quotes arbitrary file contents.
fn plain_name(k: usize, s: &str) -> String {
    let plain = !s.is_empty()
        && s.len() <= 64
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | ' '));
    if plain {
        s.to_string()
    } else {
        format!("column {}", k + 1)
    }
}

/// A numeric CSV with a header row.
pub fn read_csv(path: &str) -> Result<Table, StageError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| StageError::bad(format!("{path}: {e}")))?;
    parse_csv(path, &text)
}

fn parse_csv(path: &str, text: &str) -> Result<Table, StageError> {
    let mut lines = data_lines(text).map(|(_, l)| l);
    let header: Vec<String> = lines
        .next()
        .ok_or_else(|| StageError::bad(format!("{path}: empty file (a header row is required)")))?
        .split(',')
        .enumerate()
        .map(|(k, s)| plain_name(k, s.trim()))
        .collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
    for (n, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        if f.len() != header.len() {
            return Err(StageError::bad(format!(
                "{path}: row {}: {} fields, the header has {}",
                n + 2,
                f.len(),
                header.len()
            )));
        }
        for (k, v) in f.iter().enumerate() {
            cols[k].push(number(path, &format!("row {}", n + 2), &header[k], v)?);
        }
    }
    Ok(Table {
        columns: header
            .into_iter()
            .zip(cols)
            .map(|(h, c)| (h, Column::F64(c)))
            .collect(),
    })
}

/// One field as a number. The field itself is never quoted: the file may
/// not be the user's, and an error message must not disclose it.
fn number(path: &str, row: &str, column: &str, v: &str) -> Result<f64, StageError> {
    v.trim().parse().map_err(|_| {
        StageError::bad(format!(
            "{path}: {row}, column `{column}`: not a number ({} characters; a decimal number is expected)",
            v.trim().chars().count()
        ))
    })
}

/// The column names of a whitespace text file: YADE's `#format x_y_z_r…`
/// comment when there is one, else a header line of names, else by the
/// column count (3: PFC's `x y r`; 4: YADE's `x y z r`; 5: YADE's
/// `x y z r clumpId`). Returns the names and whether the first data line
/// is a header.
fn text_columns(path: &str, text: &str, first: &[&str]) -> Result<(Vec<String>, bool), StageError> {
    let yade_format = text
        .lines()
        .map(str::trim)
        .find_map(|l| l.strip_prefix("#format"))
        .map(|f| f.trim().to_string());
    if let Some(f) = yade_format.filter(|f| !f.is_empty()) {
        let names: Vec<String> = f
            .split('_')
            .enumerate()
            .map(|(k, s)| plain_name(k, s))
            .collect();
        return Ok((names, false));
    }
    if first.iter().all(|v| v.parse::<f64>().is_err()) {
        let names = first
            .iter()
            .enumerate()
            .map(|(k, s)| plain_name(k, s))
            .collect();
        return Ok((names, true));
    }
    let names: &[&str] = match first.len() {
        3 => &["x", "y", "r"],
        4 => &["x", "y", "z", "r"],
        5 => &["x", "y", "z", "r", "clumpId"],
        n => {
            return Err(StageError::bad(format!(
                "{path}: {n} whitespace-separated columns: expected 3 (x y r, as PFC ball lists), 4 (x y z r, YADE's export.text) or 5 (x y z r clumpId, YADE's textClumps), a `#format x_y_z_r` line or a header line naming x, y and r"
            )))
        }
    };
    Ok((names.iter().map(|s| s.to_string()).collect(), false))
}

/// Whitespace-separated text of disks in metres (see `text_columns` for
/// how the columns are named). A `z` column must be one plane: a 2D packing
/// exported from a 3D code lies in z = const (YADE's 2D disk layers at
/// z = 0); other columns (clumpId, colour, …) are ignored.
pub fn read_text(path: &str, text: &str) -> Result<Points, StageError> {
    let mut lines = data_lines(text).peekable();
    let Some(&(_, first)) = lines.peek() else {
        return Err(StageError::bad(format!(
            "{path}: no disks (every line is empty or a # comment)"
        )));
    };
    let first: Vec<&str> = first.split_whitespace().collect();
    let (names, header) = text_columns(path, text, &first)?;
    if header {
        lines.next();
    }
    let index = |n: &str| {
        names.iter().position(|c| c == n).ok_or_else(|| {
            StageError::bad(format!(
                "{path}: no `{n}` column among [{}] (x, y, r in metres are required)",
                names.join(", ")
            ))
        })
    };
    let (ix, iy, ir) = (index("x")?, index("y")?, index("r")?);
    let iz = names.iter().position(|c| c == "z");
    let (mut x, mut y, mut r, mut z) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (line, l) in lines {
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.len() != names.len() {
            return Err(StageError::bad(format!(
                "{path}: line {line}: {} fields, expected {} ({})",
                f.len(),
                names.len(),
                names.join(" ")
            )));
        }
        let row = format!("line {line}");
        x.push(number(path, &row, "x", f[ix])?);
        y.push(number(path, &row, "y", f[iy])?);
        r.push(number(path, &row, "r", f[ir])?);
        if let Some(k) = iz {
            z.push(number(path, &row, "z", f[k])?);
        }
    }
    check_plane(path, &z, &r)?;
    Ok((x, y, r))
}

/// YADE's sphere text of disks (x, y, r in metres): a `#format x_y_z_r`
/// line, then `x y 0 r` per disk in shortest round-trip decimals, so the
/// packing stage reads it back bit for bit and `ymport.text` loads it as
/// spheres in the plane z = 0. `key`, when known, goes in a comment line.
pub fn yade_sphere_text(x: &[f64], y: &[f64], r: &[f64], key: Option<&str>) -> String {
    let mut t = String::with_capacity(64 * r.len() + 128);
    t.push_str("#format x_y_z_r\n");
    if let Some(k) = key {
        t.push_str(&format!(
            "# bpmcal particles, key {k}; YADE: ymport.text(file)\n"
        ));
    }
    for ((x, y), r) in x.iter().zip(y).zip(r) {
        t.push_str(&format!("{x:?} {y:?} 0 {r:?}\n"));
    }
    t
}

/// Relative spread of z allowed in one plane (of the largest radius).
const PLANE_TOLERANCE: f64 = 1e-9;

fn check_plane(path: &str, z: &[f64], r: &[f64]) -> Result<(), StageError> {
    let (lo, hi) = z
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let rmax = r.iter().cloned().fold(0.0, f64::max);
    // f64::min/max skip NaN, so a non-finite z is refused here too.
    let in_plane = z.iter().all(|v| v.is_finite()) && hi - lo <= PLANE_TOLERANCE * rmax;
    if !z.is_empty() && !in_plane {
        return Err(StageError::bad(format!(
            "{path}: z ranges over [{lo:e}, {hi:e}] m: a 2D packing's disks lie in one plane z = const (more than {PLANE_TOLERANCE:e} of the largest radius apart is a 3D packing)"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A YADE sphere file (no header, `x y z r clumpId`) used to be read as
    /// a CSV whose first data line was the header, and refused with "is not
    /// a number".
    #[test]
    fn yade_text_clumps_file_reads_its_first_line_as_a_disk() {
        let text = "#format x_y_z_r_clumpId\n0.0511901 0.0960006 0 0.000420771 -1\n0.00630236 0.102802 0 0.000420756 -1\n";
        let (x, y, r) = read_text("pack.spheres", text).unwrap();
        assert_eq!(x, vec![0.0511901, 0.00630236]);
        assert_eq!(y, vec![0.0960006, 0.102802]);
        assert_eq!(r, vec![0.000420771, 0.000420756]);
        // Without the #format line, five columns are YADE's textClumps.
        let bare = text.lines().skip(1).collect::<Vec<_>>().join("\n");
        assert_eq!(read_text("p", &bare).unwrap().2, r);
    }

    #[test]
    fn yade_sphere_text_reads_back_bit_for_bit() {
        let (x, y, r) = (
            vec![0.1 + 0.2, -1e-300],
            vec![1.0 / 3.0, 2.5],
            vec![4e-4, 1e-3],
        );
        let t = yade_sphere_text(&x, &y, &r, Some("abc"));
        assert!(
            t.starts_with("#format x_y_z_r\n# bpmcal particles, key abc"),
            "{t}"
        );
        assert_eq!(read_text("p.spheres", &t).unwrap(), (x, y, r));
    }

    #[test]
    fn pfc_ball_list_and_a_header_line_name_the_columns() {
        assert_eq!(
            read_text("b.txt", "1 2 0.5\n3 4 0.25\n").unwrap(),
            (vec![1.0, 3.0], vec![2.0, 4.0], vec![0.5, 0.25])
        );
        let named = "id r x y\n7 0.5 1 2\n8 0.25 3 4\n";
        assert_eq!(
            read_text("b.txt", named).unwrap(),
            (vec![1.0, 3.0], vec![2.0, 4.0], vec![0.5, 0.25])
        );
    }

    #[test]
    fn a_3d_packing_and_a_ragged_line_are_refused_by_line() {
        let e = read_text("s.txt", "0 0 0 1\n3 0 0.5 1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.txt") && e.contains("one plane"), "{e}");
        let e = read_text("s.txt", "0 0 0 1\n3 0 1\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 2") && e.contains("3 fields, expected 4"),
            "{e}"
        );
        let e = read_text("s.txt", "0 0 1 2 3 4\n").unwrap_err().to_string();
        assert!(e.contains("6 whitespace-separated columns"), "{e}");
        let e = read_text("s.txt", "0 0 zz\n").unwrap_err().to_string();
        assert!(e.contains("line 1, column `r`: not a number"), "{e}");
    }
}
