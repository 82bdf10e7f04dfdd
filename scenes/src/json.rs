//! JSON read errors said so a person can act on them (block maps and patterns alike).

/// A JSON parse error in words a person can act on.
pub(crate) fn explain_json_error(e: &serde_json::Error) -> String {
    let msg = e.to_string();
    // serde_json appends " at line L column C"; the caller reports those itself.
    let msg = match msg.rfind(" at line ") {
        Some(i) => msg[..i].to_string(),
        None => msg,
    };
    if msg.contains("expected value") {
        format!("{msg} (NaN, Infinity and trailing commas are not JSON)")
    } else {
        msg
    }
}
