//! The equation labels in the source and the equation table of `README.md` stay honest.
//!
//! A label is a comment (`//` or `///`, on its own line or after code; module docs `//!` are
//! overviews and do not count) containing `eq. (X)` or `eqs. (X), (Y)` / `eqs. (X)-(Y)` /
//! `eqs. (X) and (Y)`, where `X` is an equation number of the paper (Sobczyk, Perondi and
//! Cunha) or a project equation `PN`. Only the numbers written are counted: `eqs. (1)-(7)`
//! labels 1 and 7, not 2 to 6. An equation reference without parentheses (`eq. 6`) is refused,
//! so that one form is used throughout.
//!
//! Checks:
//! - each of the paper's eqs. (1)-(20) has a label in some `.rs` file under `src/`;
//! - each of them has a row in the README table, and each project equation `PN` of the table
//!   whose file is in this crate has a label `eq. (PN)` under `src/`;
//! - every function the table names exists (`fn name` in the file of its row). Rows whose
//!   equation is implemented on the plant side name files of the plant emulator, which this
//!   test therefore also reads: `../plant-emulator/src/plant/mod.rs`,
//!   `../plant-emulator/src/valve.rs` and `../plant-emulator/src/friction.rs` (read only,
//!   relative to this crate).

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every `.rs` file under `dir`, recursively, sorted.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// The comment part of a source line, `None` for module docs and lines without a comment.
fn comment_of(line: &str) -> Option<&str> {
    let start = line.find("//")?;
    let comment = &line[start..];
    if comment.starts_with("//!") {
        None
    } else {
        Some(comment)
    }
}

/// A comment's labels: the equation names written in `eq. (..)` / `eqs. (..), (..)` forms.
/// An `eq.`/`eqs.` not followed by `(` is an error (the caller reports it).
fn labels_in(comment: &str) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    let mut rest = comment;
    while let Some(at) = rest.find("eq") {
        let after = &rest[at + 2..];
        let after = if let Some(a) = after.strip_prefix("s. ") {
            a
        } else if let Some(a) = after.strip_prefix(". ") {
            a
        } else {
            rest = after;
            continue;
        };
        // only a word "eq"/"eqs": not the end of another word ("freq. ", "seq. ")
        let standalone = rest[..at]
            .chars()
            .next_back()
            .is_none_or(|c| !c.is_alphanumeric());
        if !standalone {
            rest = after;
            continue;
        }
        if !after.starts_with('(') {
            if after.starts_with(|c: char| c.is_ascii_digit()) {
                return Err(format!("unparenthesized equation reference in {comment:?}"));
            }
            rest = after;
            continue;
        }
        // a list of "(X)" joined by ", ", "-", " and " or ", and "
        let mut list = after;
        while let Some(inner) = list.strip_prefix('(') {
            let Some(close) = inner.find(')') else {
                break;
            };
            out.push(inner[..close].to_string());
            list = &inner[close + 1..];
            let next = [", and ", ", ", " and ", "-"]
                .iter()
                .find_map(|sep| list.strip_prefix(sep).filter(|l| l.starts_with('(')));
            match next {
                Some(l) => list = l,
                None => break,
            }
        }
        rest = list;
    }
    Ok(out)
}

/// All labels of the `.rs` files under `src/`, with the file and line of each.
fn source_labels() -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut errors = Vec::new();
    for path in rust_files(&crate_dir().join("src")) {
        let text = fs::read_to_string(&path).unwrap();
        for (n, line) in text.lines().enumerate() {
            let Some(comment) = comment_of(line) else {
                continue;
            };
            match labels_in(comment) {
                Ok(labels) => {
                    for label in labels {
                        out.push((label, format!("{}:{}", path.display(), n + 1)));
                    }
                }
                Err(e) => errors.push(format!("{}:{}: {e}", path.display(), n + 1)),
            }
        }
    }
    assert!(
        errors.is_empty(),
        "write equation labels as `eq. (N)`:\n{}",
        errors.join("\n")
    );
    out
}

/// One row of the README table: equation, functions, file.
struct Row {
    equation: String,
    functions: Vec<String>,
    file: String,
}

/// The texts between backticks in `cell`.
fn backticked(cell: &str) -> Vec<String> {
    cell.split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

fn readme_rows() -> Vec<Row> {
    let readme = fs::read_to_string(crate_dir().join("README.md")).unwrap();
    let mut rows = Vec::new();
    for line in readme.lines() {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        // "| Eq. | What | Function(s) | File | Derivation |" splits into 7 cells
        if cells.len() != 7 || !(cells[1].starts_with('(') || cells[1].starts_with('P')) {
            continue;
        }
        let equation = cells[1].trim_start_matches('(').trim_end_matches(')');
        let files = backticked(cells[4]);
        assert!(
            files.len() <= 1,
            "README row {line:?}: one file per row, got {files:?}"
        );
        rows.push(Row {
            equation: equation.to_string(),
            functions: backticked(cells[3]),
            file: files.into_iter().next().unwrap_or_default(),
        });
    }
    assert!(
        rows.len() > 20,
        "README.md: equation table not found ({} rows)",
        rows.len()
    );
    rows
}

fn paper_equations() -> impl Iterator<Item = String> {
    (1..=20).map(|n| n.to_string())
}

#[test]
fn every_paper_equation_1_to_20_is_labelled_in_src() {
    let labelled: BTreeSet<String> = source_labels().into_iter().map(|(l, _)| l).collect();
    let missing: Vec<String> = paper_equations()
        .filter(|n| !labelled.contains(n))
        .collect();
    assert!(
        missing.is_empty(),
        "equations of the paper without a label `eq. (N)` in pneumatics/src: {missing:?}"
    );
}

#[test]
fn the_readme_table_covers_every_equation_and_every_project_equation_is_labelled() {
    let rows = readme_rows();
    let in_table: BTreeSet<&str> = rows.iter().map(|r| r.equation.as_str()).collect();
    let missing: Vec<String> = paper_equations()
        .filter(|n| !in_table.contains(n.as_str()))
        .collect();
    assert!(
        missing.is_empty(),
        "equations of the paper without a row in README.md: {missing:?}"
    );
    let labelled: BTreeSet<String> = source_labels().into_iter().map(|(l, _)| l).collect();
    let unlabelled: BTreeSet<&str> = rows
        .iter()
        .filter(|r| r.equation.starts_with('P') && r.file.starts_with("src/"))
        .map(|r| r.equation.as_str())
        .filter(|p| !labelled.contains(*p))
        .collect();
    assert!(
        unlabelled.is_empty(),
        "project equations of README.md without a label `eq. (PN)` in pneumatics/src: \
         {unlabelled:?}"
    );
    // and no label names a project equation the table does not list
    let unknown: BTreeSet<String> = labelled
        .into_iter()
        .filter(|l| l.starts_with('P') && !in_table.contains(l.as_str()))
        .collect();
    assert!(
        unknown.is_empty(),
        "labels of project equations missing from README.md: {unknown:?}"
    );
}

#[test]
fn every_function_in_the_readme_table_exists_in_its_file() {
    let mut problems = Vec::new();
    for row in readme_rows() {
        if row.functions.is_empty() {
            continue; // e.g. an equation of the proofs that is not implemented
        }
        let path = crate_dir().join(&row.file);
        let Ok(text) = fs::read_to_string(&path) else {
            problems.push(format!(
                "({}) {}: file not found",
                row.equation,
                path.display()
            ));
            continue;
        };
        for function in &row.functions {
            let name = function.rsplit("::").next().unwrap().trim_end_matches("()");
            let found = [format!("fn {name}("), format!("fn {name}<")]
                .iter()
                .any(|decl| text.contains(decl.as_str()));
            if !found {
                problems.push(format!(
                    "({}) `{function}`: no `fn {name}` in {}",
                    row.equation, row.file
                ));
            }
        }
    }
    assert!(
        problems.is_empty(),
        "README.md names functions that do not exist:\n{}",
        problems.join("\n")
    );
}

#[test]
fn the_label_parser_reads_the_forms_in_use() {
    let labels = |c: &str| labels_in(c).unwrap();
    assert_eq!(labels("// eq. (4)"), ["4"]);
    assert_eq!(
        labels("/// eqs. (2), (3), (6) and (7)"),
        ["2", "3", "6", "7"]
    );
    assert_eq!(
        labels("// eqs. (12)-(13) and eq. (P8): x"),
        ["12", "13", "P8"]
    );
    assert_eq!(labels("// eq. (8). With it, eq. (11): d(t)"), ["8", "11"]);
    assert_eq!(
        labels("// the freq. (Hz) and a seq. (1)"),
        Vec::<String>::new()
    );
    assert_eq!(
        labels("// law (12) alone is no label"),
        Vec::<String>::new()
    );
    assert!(labels_in("// eq. 6").is_err());
    assert_eq!(comment_of("//! eq. (1) in module docs"), None);
    assert_eq!(comment_of("let x = 1; // eq. (8)"), Some("// eq. (8)"));
}
