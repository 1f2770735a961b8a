//! The manual: every relative link and image in the README, the changelog
//! and the book (`docs/`) resolves, the book's `SUMMARY.md` lists every
//! page, the README stays a front page, and the data page's recipes run
//! as written with pandas, pyarrow, polars and DuckDB.

use crate::common;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every Markdown file of the manual.
fn pages() -> Vec<PathBuf> {
    let mut out = vec![root().join("README.md"), root().join("CHANGELOG.md")];
    out.extend(common::files_under(&root().join("docs"), "md"));
    out
}

/// The targets of a page's Markdown links and images: `[..](target)`.
fn targets(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("](") {
        rest = &rest[i + 2..];
        if let Some(j) = rest.find(')') {
            out.push(rest[..j].to_string());
            rest = &rest[j..];
        }
    }
    out
}

#[test]
fn every_relative_link_and_image_resolves() {
    let mut checked = 0;
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        for t in targets(&text) {
            if t.contains("://") || t.starts_with("mailto:") || t.starts_with('#') {
                continue;
            }
            let file = t.split('#').next().unwrap();
            let target = page.parent().unwrap().join(file);
            assert!(
                target.exists(),
                "{}: the link {t} goes nowhere",
                page.strip_prefix(root()).unwrap().display()
            );
            checked += 1;
        }
    }
    assert!(checked > 40, "only {checked} links found");
}

#[test]
fn the_book_lists_every_page_and_the_readme_is_a_front_page() {
    let docs = root().join("docs");
    let summary = std::fs::read_to_string(docs.join("SUMMARY.md")).unwrap();
    let listed: Vec<PathBuf> = targets(&summary).iter().map(|t| docs.join(t)).collect();
    for page in pages().iter().filter(|p| p.starts_with(&docs)) {
        if page.ends_with("SUMMARY.md") {
            continue;
        }
        assert!(
            listed.contains(page),
            "SUMMARY.md does not list {}",
            page.display()
        );
    }
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let lines = readme.lines().count();
    assert!(lines <= 250, "README.md has {lines} lines");
}

/// The Python to run the recipes with (see [`common::python`]).
fn python() -> Option<PathBuf> {
    common::python("pandas, pyarrow, polars, duckdb", "the data page's recipes")
}

/// The fenced Python blocks of a page.
fn python_blocks(text: &str) -> Vec<String> {
    let mut blocks = Vec::new();
    let mut current: Option<String> = None;
    for line in text.lines() {
        match (&mut current, line.trim_start()) {
            (None, "```python") => current = Some(String::new()),
            (Some(_), "```") => blocks.push(current.take().unwrap()),
            (Some(b), _) => {
                b.push_str(line);
                b.push('\n');
            }
            _ => {}
        }
    }
    blocks
}

#[test]
fn the_data_recipes_run_as_written() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let o = common::slidemap()
        .args(["sweep", "--x", "fs=1:2:6", "--y", "f0=2:3:5", "--tile", "3"])
        .args([
            "--transient",
            "6",
            "--window",
            "3",
            "--backend",
            "cpu",
            "--out",
        ])
        .arg(dir.path().join("out/sweep"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let page = std::fs::read_to_string(root().join("docs/guide/data.md")).unwrap();
    let blocks = python_blocks(&page);
    assert!(blocks.len() >= 4, "{} recipes", blocks.len());
    for block in blocks {
        let o = std::process::Command::new(&python)
            .args(["-c", &block])
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "this recipe failed:\n{block}\n{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}
