//! Human-readable plugin documentation for `radarflow plugins`.

use radarflow_core::PluginFactory;
use std::fmt::Write;

/// One line per plugin: name, version, origin and summary.
pub fn plugin_line(f: &dyn PluginFactory) -> String {
    let d = f.descriptor();
    format!(
        "{:<20} {:<8} {:<40} {}",
        d.name,
        d.version,
        f.origin().to_string(),
        d.summary
    )
}

/// The full documentation of one plugin: ports, params, docs.
pub fn plugin_page(f: &dyn PluginFactory) -> String {
    let d = f.descriptor();
    let mut s = String::new();
    let _ = writeln!(s, "{} {} ({})", d.name, d.version, f.origin());
    let _ = writeln!(s, "  {}", d.summary);
    if !d.doc.is_empty() {
        let _ = writeln!(s);
        for line in d.doc.lines() {
            let _ = writeln!(s, "  {line}");
        }
    }
    let _ = writeln!(s, "\ninputs:");
    if d.inputs.is_empty() {
        let _ = writeln!(s, "  (none: this is a source)");
    }
    for p in &d.inputs {
        let _ = writeln!(s, "  {:<12} {}\n  {:<12} {}", p.name, p.schema, "", p.doc);
    }
    let _ = writeln!(s, "outputs:");
    if d.outputs.is_empty() {
        let _ = writeln!(s, "  (none: this is a sink)");
    }
    for p in &d.outputs {
        let _ = writeln!(s, "  {:<12} {}\n  {:<12} {}", p.name, p.schema, "", p.doc);
    }
    let _ = writeln!(s, "params:");
    if d.params.is_empty() {
        let _ = writeln!(s, "  (none)");
    }
    for p in &d.params {
        let default = match &p.default {
            Some(v) => format!("default {v}"),
            None => "required".to_string(),
        };
        let mut extra = String::new();
        if !p.choices.is_empty() {
            extra = format!(" one of: {}", p.choices.join(", "));
        }
        if let Some((lo, hi)) = p.range {
            extra.push_str(&format!(" in {lo}..={hi}"));
        }
        let _ = writeln!(
            s,
            "  {:<12} {} ({default}){extra}\n  {:<12} {}",
            p.name,
            p.kind.name(),
            "",
            p.doc
        );
    }
    s
}
