//! Shared helpers of the fluid verification tests: norms, observed orders and
//! the writer of `docs/verification.md` (section "Fluid", one "###" block per case).
#![allow(dead_code)]

use ifprs_fvm::Real;
use std::path::PathBuf;
use std::sync::Mutex;

static DOC_LOCK: Mutex<()> = Mutex::new(());

/// Observed order between two errors on grids with spacing ratio `r` (coarse / fine).
pub fn order(e_coarse: Real, e_fine: Real, r: Real) -> Real {
    (e_coarse / e_fine).ln() / r.ln()
}

/// Path of `docs/verification.md` at the workspace root.
pub fn verification_doc() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/verification.md")
}

/// Replaces (or appends) the block `### {case}` inside the `## Fluid` section of
/// `docs/verification.md`, leaving every other section untouched.
pub fn write_case(case: &str, body: &str) {
    let _g = DOC_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let path = verification_doc();
    let text = std::fs::read_to_string(&path).unwrap_or_else(|_| "# Verification\n".to_string());
    let (before, fluid, after) = split_section(&text, "## Fluid");
    let mut fluid = if fluid.is_empty() {
        "## Fluid\n\nFinite-volume fluid (`crates/fvm`). Each block below is written by the test named in it; \
         rerun the command to regenerate it.\n"
            .to_string()
    } else {
        fluid
    };
    let head = format!("### {case}");
    let block = format!("{head}\n\n{}\n", body.trim_end());
    if let Some(start) = fluid.find(&format!("{head}\n")) {
        let rest = &fluid[start + head.len()..];
        let end = rest.find("\n### ").map(|e| start + head.len() + e + 1).unwrap_or(fluid.len());
        fluid.replace_range(start..end, &block);
    } else {
        if !fluid.ends_with("\n\n") {
            fluid.push('\n');
        }
        fluid.push_str(&block);
    }
    if !fluid.ends_with('\n') {
        fluid.push('\n');
    }
    let mut out = before;
    if !out.is_empty() && !out.ends_with("\n\n") {
        out.push('\n');
    }
    out.push_str(&fluid);
    if !after.is_empty() {
        out.push('\n');
        out.push_str(&after);
    }
    std::fs::write(&path, out).expect("write docs/verification.md");
}

/// Splits `text` into (before, the section starting at `heading` up to the next
/// `## ` heading, after).
fn split_section(text: &str, heading: &str) -> (String, String, String) {
    let mut start = None;
    let mut pos = 0;
    for line in text.split_inclusive('\n') {
        if line.trim_end() == heading {
            start = Some(pos);
            break;
        }
        pos += line.len();
    }
    let Some(s) = start else {
        return (text.to_string(), String::new(), String::new());
    };
    let rest = &text[s + heading.len()..];
    let mut end = text.len();
    let mut p = s + heading.len();
    for line in rest.split_inclusive('\n') {
        if line.starts_with("## ") && p != s + heading.len() {
            end = p;
            break;
        }
        p += line.len();
    }
    (text[..s].to_string(), text[s..end].trim_end().to_string() + "\n", text[end..].to_string())
}
