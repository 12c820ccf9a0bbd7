//! The architecture, held by a test (DESIGN.md §"Architecture"): the math core
//! (`src/observer`, `src/observability`, `src/sim`) does no I/O, reads no clock, knows no serde,
//! async runtime or HTTP, and uses nothing of the outer layers; serde is derived only in
//! `src/wire.rs` and `src/wire/`; the session layer knows nothing of the server or the CLI.
//! Comments are skipped, so a doc comment may name what a module does not use.

use std::path::{Path, PathBuf};

/// Every `.rs` file under `dir`, recursively.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            out.extend(rust_files(&path));
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
    out.sort();
    out
}

/// The code lines of a file (line comments and doc comments dropped), with their numbers.
fn code_lines(path: &Path) -> Vec<(usize, String)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim_start().starts_with("//"))
        .map(|(i, l)| (i + 1, l.split(" // ").next().unwrap_or(l).to_string()))
        .collect()
}

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// Lines of the files under `dirs` that contain any of `forbidden`: `file:line: text`.
fn offending(dirs: &[&str], forbidden: &[&str]) -> Vec<String> {
    let mut out = Vec::new();
    for dir in dirs {
        let root = src().join(dir);
        let files = if root.is_dir() { rust_files(&root) } else { vec![root] };
        for file in files {
            for (n, line) in code_lines(&file) {
                if forbidden.iter().any(|f| line.contains(f)) {
                    out.push(format!("{}:{n}: {}", file.display(), line.trim()));
                }
            }
        }
    }
    out
}

#[test]
fn the_math_core_does_no_io_reads_no_clock_and_uses_no_outer_layer() {
    let forbidden = [
        "std::fs",
        "std::net",
        "std::io",
        "std::env",
        "std::process",
        "std::thread",
        "SystemTime",
        "Instant",
        "tokio",
        "axum",
        "serde",
        "tracing",
        "println!",
        "eprintln!",
        "crate::wire",
        "crate::session",
        "crate::server",
        "crate::gnss",
        "crate::cli",
        "crate::reproduce",
    ];
    let found = offending(&["observer", "observability", "sim"], &forbidden);
    assert!(found.is_empty(), "the math core reaches outward:\n{}", found.join("\n"));
}

#[test]
fn serde_is_derived_only_in_the_wire_module() {
    let wire = src().join("wire");
    let mut found = Vec::new();
    for file in rust_files(&src()) {
        if file == src().join("wire.rs") || file.starts_with(&wire) {
            continue;
        }
        for (n, line) in code_lines(&file) {
            if line.contains("derive(") && (line.contains("Serialize") || line.contains("Deserialize")) {
                found.push(format!("{}:{n}: {}", file.display(), line.trim()));
            }
        }
    }
    assert!(found.is_empty(), "serde derives outside src/wire:\n{}", found.join("\n"));
}

#[test]
fn the_session_and_file_layers_know_nothing_of_the_server_or_the_cli() {
    let forbidden = ["crate::server", "crate::cli", "tokio", "axum"];
    let found = offending(&["session", "session.rs", "gnss", "wire", "wire.rs", "reproduce"], &forbidden);
    assert!(found.is_empty(), "an inner layer reaches outward:\n{}", found.join("\n"));
}
