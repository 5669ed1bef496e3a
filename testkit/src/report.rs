//! The run's report of tests that did not simply pass once: every rerun (with the reason the
//! earlier attempt was not taken as the verdict), every skip, and every wall-clock check that
//! was measured but not asserted. Each note goes to the process's real stderr (past libtest's
//! capture) and, when [`REPORT_ENV`] names a file, is appended to it as one line:
//!
//! ```text
//! RERUN<TAB>test name<TAB>attempt 2 of 3<TAB>why the first attempt is not the verdict
//! SKIP<TAB>test name<TAB><TAB>why
//! MEASURED<TAB>test name<TAB><TAB>what was measured and why it is not asserted here
//! ```
//!
//! `scripts/test` sets [`REPORT_ENV`] and prints the file, grouped, at its end; the vcan suite
//! does the same inside its guest and hands the lines back.

use std::io::Write;

/// Environment variable naming the report file (appended to; unset = print only).
pub const REPORT_ENV: &str = "PNEUMA_TEST_REPORT";

/// The kinds of note.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Note {
    /// The test ran its check again after an attempt it could attribute to the host.
    Rerun,
    /// The test did not run its check.
    Skip,
    /// A wall-clock figure was measured and printed but not asserted (timing not real here).
    Measured,
}

impl Note {
    /// The report's first column.
    pub fn tag(self) -> &'static str {
        match self {
            Note::Rerun => "RERUN",
            Note::Skip => "SKIP",
            Note::Measured => "MEASURED",
        }
    }
}

/// One report line (no newline).
pub fn line(note: Note, test: &str, attempt: &str, why: &str) -> String {
    let clean = |text: &str| text.replace(['\t', '\n'], " ");
    format!(
        "{}\t{}\t{}\t{}",
        note.tag(),
        clean(test),
        clean(attempt),
        clean(why)
    )
}

fn write_note(note: Note, test: &str, attempt: &str, why: &str) {
    let text = line(note, test, attempt, why);
    let _ = writeln!(std::io::stderr().lock(), "{}", text.replace('\t', " "));
    if let Some(path) = std::env::var_os(REPORT_ENV).filter(|p| !p.is_empty()) {
        // one write(2) of one line with O_APPEND: lines of parallel tests do not interleave
        if let Ok(mut file) = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
        {
            let _ = file.write_all(format!("{text}\n").as_bytes());
        }
    }
}

/// Notes that `test` runs again: attempt `attempt` of `of` follows, because `why`.
pub fn rerun(test: &str, attempt: u32, of: u32, why: &str) {
    write_note(
        Note::Rerun,
        test,
        &format!("attempt {attempt} of {of}"),
        why,
    );
}

/// Notes that `test` skipped its check, because `why`.
pub fn skip(test: &str, why: &str) {
    write_note(Note::Skip, test, "", why);
}

/// Notes that `test` measured `what` without asserting it.
pub fn measured(test: &str, what: &str) {
    write_note(Note::Measured, test, "", what);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_has_four_tab_separated_fields_and_no_newline() {
        let text = line(Note::Rerun, "t\tx", "attempt 2 of 3", "stall\nof 80 ms");
        assert_eq!(text.split('\t').count(), 4);
        assert!(!text.contains('\n'));
        assert!(text.starts_with("RERUN\tt x\t"));
    }
}
