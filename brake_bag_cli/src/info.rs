//! `brake_bag info`: what `ros2 bag info` shows, plus each topic's rate.

use brake_bag::BagInfo;

/// Seconds since the epoch [ns] as `s.nnnnnnnnn`.
fn secs(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// The human-readable table.
pub fn render(info: &BagInfo) -> String {
    let mut s = String::new();
    s += &format!(
        "Files:          {}\n",
        info.files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    s += &format!(
        "Bag size:       {:.1} KiB\nStorage:        mcap (profile {}, chunk compression {})\n",
        info.size_bytes as f64 / 1024.0,
        if info.profile.is_empty() {
            "none"
        } else {
            &info.profile
        },
        if info.compression.is_empty() {
            "none"
        } else {
            &info.compression
        }
    );
    s += &format!(
        "Duration:       {:.6} s\nStart:          {} s\nEnd:            {} s\nMessages:       {}\nTopics:\n",
        info.duration_s(),
        secs(info.start_ns),
        secs(info.end_ns),
        info.message_count()
    );
    let w = info.topics.keys().map(|t| t.len()).max().unwrap_or(0);
    for (name, t) in &info.topics {
        s += &format!(
            "  {name:<w$}  {:<36} {:>9} msgs  {:>10.1} Hz\n",
            t.type_name,
            t.count,
            t.rate_hz()
        );
    }
    s
}

/// The same as JSON (`--json`), for scripts.
pub fn json(info: &BagInfo) -> serde_json::Value {
    let topics: serde_json::Map<String, serde_json::Value> = info
        .topics
        .iter()
        .map(|(n, t)| {
            (
                n.clone(),
                serde_json::json!({
                    "type": t.type_name,
                    "count": t.count,
                    "first_ns": t.first_ns,
                    "last_ns": t.last_ns,
                    "rate_hz": t.rate_hz(),
                }),
            )
        })
        .collect();
    serde_json::json!({
        "files": info.files,
        "size_bytes": info.size_bytes,
        "profile": info.profile,
        "compression": info.compression,
        "start_ns": info.start_ns,
        "end_ns": info.end_ns,
        "duration_s": info.duration_s(),
        "message_count": info.message_count(),
        "topics": topics,
    })
}
