//! The layers of the library, bottom to top, as the README's "Layout" table gives them: a file
//! may use (`crate::…`) what lies in its own top-level module or in a lower layer, never what
//! lies beside or above it. Read from the source text, so a new import that runs upwards fails
//! here the day it is written.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::{Path, PathBuf};

/// Top-level modules of `src/` and their layer (README "Layout").
const LAYERS: &[(&str, u8)] = &[
    ("stats", 0),
    ("geometry", 1),
    ("safety", 1),
    ("rng", 1),
    ("uwb", 1),
    ("docking", 2),
    ("plant", 2),
    ("vocabulary", 2),
    ("flightlog", 3),
    ("autopilot", 4),
    ("mission", 5),
    ("sim", 6),
    ("init", 6),
    ("formation", 7),
    ("service", 8),
    ("report", 9),
    ("demo", 10),
];

fn layer(module: &str) -> Option<u8> {
    LAYERS.iter().find(|(m, _)| *m == module).map(|(_, l)| *l)
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let path = entry.path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The top-level module a file of `src/` belongs to (`None` for the crate root and the CLI).
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let relative = file.strip_prefix(src).unwrap();
    let first = relative.components().next()?.as_os_str().to_string_lossy();
    let name = first.trim_end_matches(".rs").to_owned();
    layer(&name).map(|_| name)
}

/// Every `crate::MODULE` a line names, outside comments.
fn crate_paths(line: &str) -> Vec<String> {
    let code = line.split("//").next().unwrap_or("");
    let mut found = Vec::new();
    let mut rest = code;
    while let Some(at) = rest.find("crate::") {
        let after = &rest[at + "crate::".len()..];
        let name: String = after
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if !name.is_empty() {
            found.push(name);
        }
        rest = after;
    }
    found
}

#[test]
fn no_file_imports_from_beside_or_above_its_layer() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut checked = 0;
    let mut violations = Vec::new();
    for file in &files {
        let Some(module) = module_of(&src, file) else {
            continue;
        };
        let own = layer(&module).unwrap();
        checked += 1;
        let text = std::fs::read_to_string(file).unwrap();
        // Unit tests may reach up (a test of a decoder may build a mission); code may not.
        let code = text.split("#[cfg(test)]\nmod ").next().unwrap_or(&text);
        for (number, line) in code.lines().enumerate() {
            for used in crate_paths(line) {
                let Some(theirs) = layer(&used) else {
                    violations.push(format!(
                        "{}:{}: crate::{used} is in no layer of the table",
                        file.display(),
                        number + 1
                    ));
                    continue;
                };
                if used != module && theirs >= own {
                    violations.push(format!(
                        "{}:{}: {module} (layer {own}) uses crate::{used} (layer {theirs})",
                        file.display(),
                        number + 1
                    ));
                }
            }
        }
    }
    assert!(checked > 60, "only {checked} files read");
    assert!(violations.is_empty(), "{}", violations.join("\n"));
}

#[test]
fn every_top_level_module_has_a_layer() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap();
    for line in lib.lines() {
        if let Some(name) = line.strip_prefix("pub mod ") {
            let name = name.trim_end_matches(';');
            assert!(
                layer(name).is_some(),
                "src/{name} is in no layer: add it to LAYERS and the README"
            );
        }
    }
}
