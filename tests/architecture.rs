//! The layering ARCHITECTURE.md draws, checked on the source: which
//! top-level module may use which (and so no import cycle), physics modules
//! without I/O crates, and no function longer than 120 lines outside tests.
//!
//! The source is read with a small lexer that blanks comments, strings and
//! character literals (keeping line breaks), so a `crate::x` or a brace in
//! a doc comment or a string does not count.

use petgraph::algo::tarjan_scc;
use petgraph::graph::DiGraph;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The physics and numerics modules: pure numerics, no I/O crates.
const PHYSICS: &[&str] = &[
    "model",
    "calibration",
    "sparse",
    "packing",
    "fem",
    "elastic",
    "dem",
    "fracture",
];

/// The other top-level modules, bottom to top.
const ABOVE_PHYSICS: &[&str] = &[
    "figures", "artifact", "pipeline", "stages", "report", "bench", "cli",
];

/// Every top-level module.
fn modules() -> Vec<&'static str> {
    [PHYSICS, ABOVE_PHYSICS].concat()
}

/// What a top-level module may use, after ARCHITECTURE.md's diagram:
/// physics → stages → pipeline, the report and the bench over them, the
/// command line over everything.
fn allowed(module: &str) -> Vec<&'static str> {
    let with = |base: &[&'static str], more: &[&'static str]| [base, more].concat();
    match module {
        "model" | "calibration" | "sparse" | "artifact" => vec![],
        "packing" | "dem" | "fracture" => vec!["model"],
        "fem" | "elastic" => vec!["model", "sparse"],
        "figures" => vec!["model", "fracture"],
        "pipeline" => vec!["artifact"],
        "stages" => with(PHYSICS, &["artifact", "pipeline"]),
        // the report post-processes artifacts with pure physics (fracture
        // statistics, bond detection to recount N_c at other tolerances)
        "report" => vec![
            "model", "packing", "fracture", "figures", "artifact", "pipeline", "stages",
        ],
        "bench" => with(PHYSICS, &["figures", "artifact", "pipeline", "stages"]),
        "cli" => modules().into_iter().filter(|m| *m != "cli").collect(),
        other => panic!("`{other}` is not a known top-level module"),
    }
}

/// Names the physics never uses (files, tables, YAML, terminals).
const IO_NAMES: &[&str] = &[
    "parquet",
    "arrow_array",
    "arrow_schema",
    "serde_yaml_ng",
    "indicatif",
    "std::fs",
    "println",
    "eprintln",
    "print",
    "eprint",
];

const MAX_FN_LINES: usize = 120;

/// Blank comments, string and character literals, keeping every newline, so
/// that what is left is code with the same line numbers.
fn code_only(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let blank = |out: &mut Vec<u8>, seg: &[u8]| {
        out.extend(seg.iter().map(|&c| if c == b'\n' { b'\n' } else { b' ' }))
    };
    let mut i = 0;
    while i < b.len() {
        let rest = &b[i..];
        let prev_ident = i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        if rest.starts_with(b"//") {
            let end = rest.iter().position(|&c| c == b'\n').unwrap_or(rest.len());
            blank(&mut out, &rest[..end]);
            i += end;
        } else if rest.starts_with(b"/*") {
            // block comments nest
            let (mut depth, mut j) = (0usize, 0usize);
            loop {
                if rest[j..].starts_with(b"/*") {
                    depth += 1;
                    j += 2;
                } else if rest[j..].starts_with(b"*/") {
                    depth -= 1;
                    j += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    j += 1;
                }
            }
            blank(&mut out, &rest[..j]);
            i += j;
        } else if !prev_ident && (rest.starts_with(b"r#") || rest.starts_with(b"r\"")) {
            let hashes = rest[1..].iter().take_while(|&&c| c == b'#').count();
            if rest.get(1 + hashes) != Some(&b'"') {
                out.push(b[i]);
                i += 1;
                continue;
            }
            let mut close = vec![b'"'];
            close.extend(std::iter::repeat_n(b'#', hashes));
            let body = 2 + hashes;
            let end = rest[body..]
                .windows(close.len())
                .position(|w| w == close.as_slice())
                .expect("raw string closes")
                + body
                + close.len();
            blank(&mut out, &rest[..end]);
            i += end;
        } else if rest[0] == b'"' {
            let mut j = 1;
            while rest[j] != b'"' {
                j += if rest[j] == b'\\' { 2 } else { 1 };
            }
            blank(&mut out, &rest[..=j]);
            i += j + 1;
        } else if rest[0] == b'\'' {
            // a character literal ('x', '\n', '\u{..}', '"'); else a lifetime
            let len = if rest.get(1) == Some(&b'\\') {
                rest[2..].iter().position(|&c| c == b'\'').map(|p| p + 3)
            } else {
                let ch = std::str::from_utf8(&rest[1..rest.len().min(6)])
                    .ok()
                    .or_else(|| {
                        (2..6)
                            .rev()
                            .find_map(|k| std::str::from_utf8(&rest[1..rest.len().min(k)]).ok())
                    })
                    .and_then(|s| s.chars().next());
                ch.and_then(|c| {
                    let n = c.len_utf8();
                    (rest.get(1 + n) == Some(&b'\'')).then_some(n + 2)
                })
            };
            match len {
                Some(n) => {
                    blank(&mut out, &rest[..n]);
                    i += n;
                }
                None => {
                    out.push(b'\'');
                    i += 1;
                }
            }
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).expect("blanking keeps UTF-8 outside literals")
}

/// The index just past the `}` matching the `{` at `open`.
fn matching_brace(s: &[u8], open: usize) -> usize {
    let mut depth = 0usize;
    for (k, &c) in s.iter().enumerate().skip(open) {
        match c {
            b'{' => depth += 1,
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    return k + 1;
                }
            }
            _ => {}
        }
    }
    panic!("unbalanced braces")
}

fn is_ident(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_'
}

/// Positions of the word `w` in `s` (not inside a longer identifier).
fn words<'a>(s: &'a str, w: &'a str) -> impl Iterator<Item = usize> + 'a {
    s.match_indices(w).map(|(k, _)| k).filter(move |&k| {
        let b = s.as_bytes();
        (k == 0 || !is_ident(b[k - 1])) && b.get(k + w.len()).is_none_or(|&c| !is_ident(c))
    })
}

/// The code without its `#[cfg(test)]` items (test modules and functions).
fn without_tests(code: &str) -> String {
    let mut s = code.as_bytes().to_vec();
    let text = code.to_string();
    for (k, _) in text.match_indices("#[cfg(test)]") {
        let Some(open) = s[k..].iter().position(|&c| c == b'{' || c == b';') else {
            continue;
        };
        if s[k + open] == b';' {
            continue; // `#[cfg(test)] mod tests;`: the file is skipped by name
        }
        let end = matching_brace(&s, k + open);
        for c in &mut s[k..end] {
            if *c != b'\n' {
                *c = b' ';
            }
        }
    }
    String::from_utf8(s).unwrap()
}

struct Source {
    /// Top-level module, e.g. `dem` for src/dem/engine.rs.
    module: String,
    path: PathBuf,
    /// Code only, without tests.
    code: String,
}

fn sources() -> Vec<Source> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    walk(&src, &mut files);
    files.sort();
    files
        .into_iter()
        .filter(|p| p.file_name().is_some_and(|f| f != "tests.rs"))
        .filter_map(|p| {
            let rel = p.strip_prefix(&src).unwrap();
            let first = rel.components().next()?.as_os_str().to_str()?;
            let module = first.trim_end_matches(".rs").to_string();
            if module == "lib" || module == "main" {
                return None;
            }
            let code = without_tests(&code_only(&std::fs::read_to_string(&p).unwrap()));
            Some(Source {
                module,
                path: rel.to_path_buf(),
                code,
            })
        })
        .collect()
}

/// (module, module it uses, a file that does) over `crate::X` paths,
/// `use crate::{X, ...}` groups included.
fn uses(srcs: &[Source]) -> BTreeMap<(String, String), PathBuf> {
    let mut edges = BTreeMap::new();
    for s in srcs {
        for k in words(&s.code, "crate") {
            let after = &s.code[k + 5..];
            let t = after.trim_start();
            let Some(path) = t.strip_prefix("::") else {
                continue;
            };
            let path = path.trim_start();
            let names: Vec<String> = if path.starts_with('{') {
                // the first path segment of every item of the group
                let open = s.code.len() - path.len();
                let group = &s.code[open + 1..matching_brace(s.code.as_bytes(), open) - 1];
                let mut depth = 0;
                let mut items = vec![String::new()];
                for c in group.chars() {
                    match c {
                        '{' => depth += 1,
                        '}' => depth -= 1,
                        ',' if depth == 0 => items.push(String::new()),
                        _ => items.last_mut().unwrap().push(c),
                    }
                }
                items
                    .iter()
                    .filter_map(|i| i.trim().split("::").next().map(|n| n.trim().to_string()))
                    .filter(|n| !n.is_empty())
                    .collect()
            } else {
                vec![path.chars().take_while(|&c| is_ident(c as u8)).collect()]
            };
            for n in names {
                if n != s.module && modules().contains(&n.as_str()) {
                    edges
                        .entry((s.module.clone(), n))
                        .or_insert_with(|| s.path.clone());
                }
            }
        }
    }
    edges
}

#[test]
fn every_top_level_module_is_in_the_layer_table() {
    let known: BTreeSet<&str> = modules().into_iter().collect();
    let found: BTreeSet<String> = sources().into_iter().map(|s| s.module).collect();
    let missing: Vec<&String> = found
        .iter()
        .filter(|m| !known.contains(m.as_str()))
        .collect();
    assert!(
        missing.is_empty(),
        "modules not in PHYSICS or ABOVE_PHYSICS: {missing:?}"
    );
}

#[test]
fn top_level_modules_use_only_the_layers_below_them() {
    let srcs = sources();
    let edges = uses(&srcs);
    assert!(
        edges.len() > 20,
        "the scan found only {} uses: the lexer is broken",
        edges.len()
    );
    let bad: Vec<String> = edges
        .iter()
        .filter(|((from, to), _)| !allowed(from).contains(&to.as_str()))
        .map(|((from, to), file)| format!("{from} uses {to} (src/{})", file.display()))
        .collect();
    assert!(
        bad.is_empty(),
        "uses against the layering:\n{}",
        bad.join("\n")
    );
}

#[test]
fn no_import_cycle_between_top_level_modules() {
    let srcs = sources();
    let edges = uses(&srcs);
    let mut g = DiGraph::<&str, ()>::new();
    let node: BTreeMap<&str, _> = modules().into_iter().map(|m| (m, g.add_node(m))).collect();
    for (from, to) in edges.keys() {
        g.add_edge(node[from.as_str()], node[to.as_str()], ());
    }
    let cycles: Vec<Vec<&str>> = tarjan_scc(&g)
        .into_iter()
        .filter(|c| c.len() > 1)
        .map(|c| c.iter().map(|&n| g[n]).collect())
        .collect();
    assert!(cycles.is_empty(), "import cycles: {cycles:?}");
}

#[test]
fn physics_modules_do_no_io() {
    let bad: Vec<String> = sources()
        .iter()
        .filter(|s| PHYSICS.contains(&s.module.as_str()))
        .flat_map(|s| {
            IO_NAMES.iter().filter_map(move |w| {
                words(&s.code, w).next().map(|k| {
                    let line = s.code[..k].matches('\n').count() + 1;
                    format!("src/{}:{line}: {w}", s.path.display())
                })
            })
        })
        .collect();
    assert!(bad.is_empty(), "I/O in the physics:\n{}", bad.join("\n"));
}

/// (lines, file, first line, name) of every `fn` with a body.
fn functions(s: &Source) -> Vec<(usize, String, usize, String)> {
    let b = s.code.as_bytes();
    let mut out = Vec::new();
    for k in words(&s.code, "fn") {
        let name: String = s.code[k + 2..]
            .trim_start()
            .chars()
            .take_while(|&c| is_ident(c as u8))
            .collect();
        if name.is_empty() {
            continue; // a fn pointer type
        }
        // the signature ends at the first `{` or `;` outside () and []
        let mut depth = 0i32;
        let mut body = None;
        for (j, &c) in b.iter().enumerate().skip(k) {
            match c {
                b'(' | b'[' => depth += 1,
                b')' | b']' => depth -= 1,
                b'{' if depth == 0 => {
                    body = Some(j);
                    break;
                }
                b';' if depth == 0 => break,
                _ => {}
            }
        }
        let Some(open) = body else { continue };
        let end = matching_brace(b, open);
        let first = s.code[..k].matches('\n').count() + 1;
        let last = s.code[..end].matches('\n').count() + 1;
        out.push((last - first + 1, s.path.display().to_string(), first, name));
    }
    out
}

#[test]
fn no_function_over_120_lines_outside_tests() {
    let mut all: Vec<_> = sources().iter().flat_map(functions).collect();
    all.sort_by(|a, b| b.cmp(a));
    assert!(
        all.len() > 500,
        "only {} functions found: the scan is broken",
        all.len()
    );
    let longest: Vec<String> = all
        .iter()
        .take(10)
        .map(|(n, f, l, name)| format!("{n:4} src/{f}:{l} {name}"))
        .collect();
    eprintln!("the ten longest functions:\n{}", longest.join("\n"));
    let long: Vec<&String> = longest
        .iter()
        .zip(&all)
        .filter(|(_, f)| f.0 > MAX_FN_LINES)
        .map(|(s, _)| s)
        .collect();
    assert!(
        long.is_empty(),
        "functions over {MAX_FN_LINES} lines:\n{}",
        long.iter()
            .map(|s| s.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    );
}

#[test]
fn the_lexer_blanks_comments_strings_and_chars_but_not_lifetimes() {
    let src = "fn a<'x>(s: &'x str) -> char { let _ = \"{ crate::cli\"; '{' } // crate::cli {\n/* crate::report /* { */ */ r#\"}\"#";
    let c = code_only(src);
    assert_eq!(c.len(), src.len());
    assert!(!c.contains("crate"), "{c}");
    assert_eq!(c.matches('{').count(), 1, "{c}");
    assert_eq!(c.matches('}').count(), 1, "{c}");
    assert!(c.contains("<'x>") && c.contains("&'x str"), "{c}");
    assert_eq!(c.matches('\n').count(), 1);
}

#[test]
fn the_function_scan_finds_a_signature_with_an_array_type() {
    let s = Source {
        module: "m".into(),
        path: "m.rs".into(),
        code: code_only("fn extent(s: &[f64; 4]) -> [f64; 4] {\n    let x = 1;\n    *s\n}\ntrait T { fn f(&self); }\n"),
    };
    let f = functions(&s);
    assert_eq!(f.len(), 1);
    assert_eq!((f[0].0, f[0].3.as_str()), (4, "extent"));
}
