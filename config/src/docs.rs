//! The config's own documentation, generated from its doc comments and defaults: the commented
//! `configs/default.toml` and `docs/configuration.md`. Both are checked in and a test keeps them
//! identical to what this module generates, so the doc comments are the single source.

use serde_json::Value as Json;

use crate::Config;
use crate::capacity;

/// One key of the config as documentation sees it.
struct Key {
    /// Dotted path, such as `timing.rate_hz`.
    path: String,
    /// The doc comment, its lines kept.
    doc: String,
    /// Type as a reader would name it.
    type_name: String,
    /// Allowed values of a choice, with their meaning.
    choices: Vec<(String, String)>,
    /// Default, as TOML writes it.
    default: toml::Value,
}

/// A `[table]` of keys: a section, or a table nested in one.
struct Table {
    path: String,
    doc: String,
    keys: Vec<Key>,
}

/// The default config as commented TOML: every key, its doc comment and its default.
pub fn default_toml() -> String {
    let mut out = String::from(
        "# robovln configuration: the embedded default, printed by `robovln config default`.\n\
         #\n\
         # A config file needs only the keys it changes; every key it leaves out keeps the value\n\
         # shown here. `robovln config check FILE` validates a file and prints its hash.\n\
         # Generated from the doc comments in config/src/sections/; docs/configuration.md has\n\
         # the same as a table.\n",
    );
    for table in tables() {
        out.push('\n');
        push_comment(&mut out, &table.doc);
        out.push_str(&format!("[{}]\n", table.path));
        for key in &table.keys {
            push_comment(&mut out, &key.doc);
            if !key.choices.is_empty() {
                let names: Vec<_> = key.choices.iter().map(|(n, _)| n.as_str()).collect();
                out.push_str(&format!("# One of: {}.\n", names.join(", ")));
            }
            let name = key.path.rsplit('.').next().unwrap_or(&key.path);
            out.push_str(&format!("{name} = {}\n", key.default));
        }
    }
    out
}

/// A Markdown reference of every key: type, default, unit and meaning.
pub fn reference_markdown() -> String {
    let mut out = String::from(
        "# Configuration reference\n\n\
         <!-- Generated from the doc comments of robovln-config; a test keeps it in sync. To \
         regenerate: ROBOVLN_BLESS=1 cargo test -p robovln-config --test docs -->\n\n\
         Every setting of robovln, with its default and unit. A config file needs only the keys \
         it changes. Loading layers the built-in defaults (`configs/default.toml`), then the \
         file given with `--config`, then command-line flags (`--set KEY=VALUE`, and flags such \
         as `--mode`), and refuses unknown keys, wrong types and out-of-range values, naming the \
         file, the key path and the line.\n\n\
         `robovln config default` prints the defaults; `robovln config check FILE` validates a \
         file and prints the SHA-256 hash of its effective config, the hash every record \
         carries.\n",
    );
    for table in tables() {
        out.push_str(&format!(
            "\n## `[{}]`\n\n{}\n\n",
            table.path,
            flatten(&table.doc)
        ));
        out.push_str("| Key | Type | Default | Meaning |\n|---|---|---|---|\n");
        for key in &table.keys {
            let mut meaning = flatten(&key.doc);
            for (name, doc) in &key.choices {
                meaning.push_str(&format!("<br>`{name}`: {}", flatten(doc)));
            }
            out.push_str(&format!(
                "| `{}` | {} | `{}` | {} |\n",
                key.path,
                key.type_name,
                key.default,
                meaning.replace('|', "\\|")
            ));
        }
    }
    out.push_str(&format!(
        "\n## Fixed capacities\n\n\
         Shared-memory messages and fixed-size buffers are sized at compile time. A config that \
         asks for more is refused at load time, never reallocated mid-run.\n\n\
         | Capacity | Value |\n|---|---|\n\
         | sensor width | {} px |\n\
         | sensor height | {} px |\n\
         | instruction tokens | {} |\n\
         | reference path points | {} |\n\
         | length of `ipc.domain` | {} bytes |\n",
        capacity::SENSOR_MAX_WIDTH,
        capacity::SENSOR_MAX_HEIGHT,
        capacity::INSTRUCTION_MAX_TOKENS,
        capacity::PATH_MAX_POINTS,
        capacity::DOMAIN_MAX_LEN,
    ));
    out
}

/// Every table of the config in declaration order, nested tables right after their parent.
fn tables() -> Vec<Table> {
    let schema =
        serde_json::to_value(schemars::schema_for!(Config)).expect("a JSON schema is always JSON");
    let defaults = toml::Table::try_from(Config::default())
        .expect("the default config always serialises to a table");
    let mut out = Vec::new();
    for (section, default) in &defaults {
        let field = &schema["properties"][section];
        collect(&schema, section, field, default, &mut out);
    }
    out
}

fn collect(schema: &Json, path: &str, field: &Json, default: &toml::Value, out: &mut Vec<Table>) {
    let def = resolve(schema, field);
    let mut table = Table {
        path: path.to_owned(),
        doc: description(def).to_owned(),
        keys: Vec::new(),
    };
    let mut nested = Vec::new();
    let Some(values) = default.as_table() else {
        return;
    };
    for (name, value) in values {
        let key_path = format!("{path}.{name}");
        let field = &def["properties"][name];
        if let toml::Value::Table(_) = value {
            nested.push((key_path, field, value));
            continue;
        }
        let target = resolve(schema, field);
        let choices = choices(target);
        table.keys.push(Key {
            path: key_path,
            doc: description(field).to_owned(),
            type_name: type_name(target, &choices, value),
            choices,
            default: value.clone(),
        });
    }
    out.push(table);
    for (key_path, field, value) in nested {
        collect(schema, &key_path, field, value, out);
    }
}

/// Follows a `$ref` into `$defs`; a schema without one is returned as it is.
fn resolve<'a>(schema: &'a Json, field: &'a Json) -> &'a Json {
    field["$ref"]
        .as_str()
        .and_then(|r| r.strip_prefix("#/$defs/"))
        .map_or(field, |name| &schema["$defs"][name])
}

fn description(schema: &Json) -> &str {
    schema["description"].as_str().unwrap_or("")
}

fn choices(schema: &Json) -> Vec<(String, String)> {
    let Some(variants) = schema["oneOf"].as_array() else {
        return schema["enum"].as_array().map_or_else(Vec::new, |names| {
            names
                .iter()
                .filter_map(|n| Some((n.as_str()?.to_owned(), String::new())))
                .collect()
        });
    };
    variants
        .iter()
        .filter_map(|v| Some((v["const"].as_str()?.to_owned(), description(v).to_owned())))
        .collect()
}

fn type_name(schema: &Json, choices: &[(String, String)], value: &toml::Value) -> String {
    if !choices.is_empty() {
        let names: Vec<_> = choices.iter().map(|(n, _)| format!("`{n}`")).collect();
        return names.join(" \\| ");
    }
    match (schema["type"].as_str(), value) {
        (Some("array"), _) => "array".into(),
        (Some("integer"), _) if schema["minimum"].as_f64() == Some(0.0) => "integer ≥ 0".into(),
        (_, toml::Value::Integer(_)) => "integer".into(),
        (_, toml::Value::Float(_)) => "float".into(),
        (_, toml::Value::Boolean(_)) => "bool".into(),
        (_, toml::Value::String(_)) => "string".into(),
        _ => "value".into(),
    }
}

fn push_comment(out: &mut String, doc: &str) {
    for line in doc.lines() {
        if line.is_empty() {
            out.push_str("#\n");
        } else {
            out.push_str(&format!("# {line}\n"));
        }
    }
}

fn flatten(doc: &str) -> String {
    doc.split_whitespace().collect::<Vec<_>>().join(" ")
}
