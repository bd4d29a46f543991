//! Bounds on the text the service takes and gives back.
//!
//! Every text field a client sends has a maximum length ([`max_chars`]), checked before anything
//! is stored, with an error that names the field, its length and the bound; and no message ever
//! quotes more than a short prefix of what a client sent ([`shown`]), so a megabyte of bad input
//! is never echoed into a log, a problem or a gRPC status (whose message travels in a header).

/// Characters of untrusted input a message quotes at most.
pub const SHOWN_CHARS: usize = 40;

/// Longest short text: names, codes, labels, ids, units, scale names.
pub const MAX_NAME_CHARS: usize = 200;

/// Longest prompt of a questionnaire item.
pub const MAX_PROMPT_CHARS: usize = 1_000;

/// Longest long text: descriptions, notes, free-text answers.
pub const MAX_TEXT_CHARS: usize = 4_000;

/// Longest configuration sent inline (a washout or platform TOML document).
pub const MAX_TOML_CHARS: usize = 64 * 1024;

/// The bound of a text field called `field` (the last segment of its JSON path): long text for
/// descriptions, notes and answers, prompts for prompts, inline TOML for configurations, and the
/// short bound for everything else.
pub fn max_chars(field: &str) -> usize {
    match field {
        "description" | "notes" | "note" | "text" | "comment" => MAX_TEXT_CHARS,
        "prompt" => MAX_PROMPT_CHARS,
        "toml" | "cueing_toml" | "platform_toml" => MAX_TOML_CHARS,
        _ => MAX_NAME_CHARS,
    }
}

/// `text` as a message quotes it: at most [`SHOWN_CHARS`] characters, then `…` and its length.
pub fn shown(text: &str) -> String {
    match text.char_indices().nth(SHOWN_CHARS) {
        None => text.to_owned(),
        Some((end, _)) => format!("{}… ({} bytes)", &text[..end], text.len()),
    }
}

/// Refuses `value` of field `field` when it is longer than `max` characters.
pub fn check(field: &str, value: &str, max: usize) -> Result<(), String> {
    let chars = value.chars().count();
    if chars > max {
        return Err(format!(
            "{field} is {chars} characters long, more than the {max} allowed"
        ));
    }
    Ok(())
}

/// Checks every string in a JSON document against the bound of its field ([`max_chars`]); the
/// error names the path (`items[2].prompt`).
pub fn check_json(value: &serde_json::Value) -> Result<(), String> {
    fn walk(value: &serde_json::Value, path: &mut String, field: &str) -> Result<(), String> {
        match value {
            serde_json::Value::String(s) => check(path, s, max_chars(field)),
            serde_json::Value::Array(items) => {
                for (i, item) in items.iter().enumerate() {
                    let len = path.len();
                    path.push_str(&format!("[{i}]"));
                    walk(item, path, field)?;
                    path.truncate(len);
                }
                Ok(())
            }
            serde_json::Value::Object(fields) => {
                for (name, item) in fields {
                    // A key is text too.
                    check("a field name", name, MAX_NAME_CHARS)?;
                    let len = path.len();
                    if !path.is_empty() {
                        path.push('.');
                    }
                    path.push_str(name);
                    walk(item, path, name)?;
                    path.truncate(len);
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
    walk(value, &mut String::new(), "")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_input_is_quoted_by_a_prefix_only() {
        assert_eq!(shown("short"), "short");
        let long = "9".repeat(300);
        let quoted = shown(&long);
        assert!(quoted.starts_with(&"9".repeat(SHOWN_CHARS)), "{quoted}");
        assert!(quoted.ends_with("… (300 bytes)"), "{quoted}");
        assert!(quoted.len() < 60);
        // Cut on a character boundary.
        assert!(shown(&"é".repeat(100)).starts_with(&"é".repeat(SHOWN_CHARS)));
    }

    #[test]
    fn every_string_is_held_to_its_fields_bound_and_named_by_its_path() {
        let ok = serde_json::json!({"name": "A", "description": "d".repeat(MAX_TEXT_CHARS)});
        assert_eq!(check_json(&ok), Ok(()));
        let long_name = serde_json::json!({"name": "n".repeat(MAX_NAME_CHARS + 1)});
        assert_eq!(
            check_json(&long_name),
            Err("name is 201 characters long, more than the 200 allowed".into())
        );
        let nested = serde_json::json!({"items": [{"prompt": "p"}, {"prompt": "p".repeat(1001)}]});
        assert_eq!(
            check_json(&nested),
            Err("items[1].prompt is 1001 characters long, more than the 1000 allowed".into())
        );
        let key = serde_json::json!({"k".repeat(300): 1});
        assert!(
            check_json(&key)
                .expect_err("long key")
                .starts_with("a field name is 300")
        );
    }
}
