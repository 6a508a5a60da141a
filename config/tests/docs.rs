//! The checked-in `configs/default.toml` and `docs/configuration.md` are what the doc comments
//! generate. `ROBOVLN_BLESS=1` rewrites them instead of failing.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::PathBuf;

use robovln_config::{Config, DEFAULT_TOML, default_toml, reference_markdown};

fn repo_file(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(relative)
}

fn check_generated(relative: &str, generated: &str) {
    let path = repo_file(relative);
    if std::env::var_os("ROBOVLN_BLESS").is_some() {
        std::fs::write(&path, generated).unwrap();
        return;
    }
    let on_disk = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        on_disk == generated,
        "{relative} is out of date with the config's doc comments; regenerate it with \
         ROBOVLN_BLESS=1 cargo test -p robovln-config --test docs"
    );
}

#[test]
fn default_toml_is_generated_from_the_doc_comments() {
    check_generated("configs/default.toml", &default_toml());
}

#[test]
fn configuration_reference_is_generated_from_the_doc_comments() {
    check_generated("docs/configuration.md", &reference_markdown());
}

#[test]
fn embedded_default_parses_to_the_defaults() {
    assert_eq!(
        Config::from_toml(DEFAULT_TOML, "default.toml").unwrap(),
        Config::default()
    );
}

#[test]
fn embedded_default_writes_out_every_key() {
    let written: toml::Table = toml::from_str(DEFAULT_TOML).unwrap();
    let defaults = toml::Table::try_from(Config::default()).unwrap();
    assert_eq!(written, defaults);
}

#[test]
fn every_key_documents_its_unit() {
    // A key's doc comment ends with its unit in brackets, such as "[m/s]." or "[bool]."
    let mut undocumented = Vec::new();
    for line in reference_markdown()
        .lines()
        .filter(|l| l.starts_with("| `"))
    {
        let cells: Vec<&str> = line.split(" | ").collect();
        let meaning = cells[3].split("<br>").next().unwrap();
        let has_unit = meaning
            .rfind('[')
            .is_some_and(|open| meaning[open..].contains(']'));
        if !has_unit {
            undocumented.push(cells[0].to_owned());
        }
    }
    assert!(
        undocumented.is_empty(),
        "keys without a unit in brackets: {undocumented:?}"
    );
}

#[test]
fn reference_lists_every_key_once() {
    let markdown = reference_markdown();
    let defaults = toml::Table::try_from(Config::default()).unwrap();
    let mut keys = Vec::new();
    leaf_keys("", &defaults, &mut keys);
    assert!(
        keys.len() > 100,
        "expected the full config, found {} keys",
        keys.len()
    );
    for key in keys {
        let row = format!("| `{key}` |");
        assert_eq!(
            markdown.matches(&row).count(),
            1,
            "{key} in docs/configuration.md"
        );
    }
}

fn leaf_keys(prefix: &str, table: &toml::Table, out: &mut Vec<String>) {
    for (name, value) in table {
        let path = if prefix.is_empty() {
            name.clone()
        } else {
            format!("{prefix}.{name}")
        };
        match value {
            toml::Value::Table(t) => leaf_keys(&path, t, out),
            _ => out.push(path),
        }
    }
}
