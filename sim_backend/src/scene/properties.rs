//! Java `.properties` files, as Sweet Home 3D writes its furniture catalogs: ISO-8859-1 text,
//! `key=value` (or `key: value`, or `key value`), `#`/`!` comments, `\uXXXX` escapes and lines
//! continued by a trailing backslash.

use std::collections::BTreeMap;

/// Parses the bytes of a properties file into its keys and values; a later key wins.
pub fn parse(bytes: &[u8]) -> BTreeMap<String, String> {
    // ISO-8859-1: each byte is the code point of the same value.
    let text: String = bytes.iter().map(|&b| char::from(b)).collect();
    let mut out = BTreeMap::new();
    let mut lines = text.lines();
    while let Some(first) = lines.next() {
        let mut logical = first.trim_start().to_owned();
        if logical.is_empty() || logical.starts_with('#') || logical.starts_with('!') {
            continue;
        }
        while ends_continued(&logical) {
            logical.pop();
            match lines.next() {
                Some(next) => logical.push_str(next.trim_start()),
                None => break,
            }
        }
        let (key, value) = split(&logical);
        out.insert(unescape(key), unescape(value.trim_start()));
    }
    out
}

/// Whether a line ends in an odd number of backslashes: the last escapes the line break.
fn ends_continued(line: &str) -> bool {
    line.chars().rev().take_while(|&c| c == '\\').count() % 2 == 1
}

/// The key (up to the first unescaped `=`, `:` or blank) and the rest.
fn split(line: &str) -> (&str, &str) {
    let mut escaped = false;
    for (i, c) in line.char_indices() {
        if escaped {
            escaped = false;
        } else if c == '\\' {
            escaped = true;
        } else if c == '=' || c == ':' || c.is_whitespace() {
            let rest = line[i..].trim_start();
            let rest = if !c.is_whitespace() || rest.starts_with(['=', ':']) {
                &rest[1..]
            } else {
                rest
            };
            return (&line[..i], rest);
        }
    }
    (line, "")
}

/// Resolves `\uXXXX`, `\t`, `\n`, `\r`, `\f` and `\x` (for any other x).
fn unescape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        if c != '\\' {
            out.push(c);
            continue;
        }
        match chars.next() {
            Some('u') => {
                let hex: String = chars.by_ref().take(4).collect();
                match u32::from_str_radix(&hex, 16).ok().and_then(char::from_u32) {
                    Some(decoded) => out.push(decoded),
                    None => out.push_str(&hex),
                }
            }
            Some('t') => out.push('\t'),
            Some('n') => out.push('\n'),
            Some('r') => out.push('\r'),
            Some('f') => out.push('\u{c}'),
            Some(other) => out.push(other),
            None => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_values_escapes_and_continuations() {
        let p = parse(
            b"# a catalog\n! also a comment\nname#1=Bill 10\\u20ac\ncategory#1 : Living room\nid spaced value\nlong=one, \\\n    two\nempty=\ncopyright=\xa9 eTeks\n",
        );
        assert_eq!(p["name#1"], "Bill 10\u{20ac}");
        assert_eq!(p["category#1"], "Living room");
        assert_eq!(p["id"], "spaced value");
        assert_eq!(p["long"], "one, two");
        assert_eq!(p["empty"], "");
        assert_eq!(p["copyright"], "\u{a9} eTeks", "ISO-8859-1 bytes");
        assert_eq!(p.len(), 6);
    }

    #[test]
    fn an_escaped_separator_stays_in_the_key() {
        assert_eq!(parse(b"a\\=b=c\n")["a=b"], "c");
    }
}
