//! `Log`: writes a message to the log (`tracing`, target `catena::mission`) and succeeds.
//! `{key}` inside the message is replaced by the blackboard value.

use catena_engine::{Blackboard, Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

const LEVELS: &[&str] = &["trace", "debug", "info", "warn", "error"];

pub fn kind() -> LeafKind {
    LeafKind::action(
        "Log",
        "Logs a message ({key} replaced by its value) and succeeds",
        |_| Ok(Box::new(Log)),
    )
    .port(PortSpec::input(
        "message",
        PortType::Str,
        "text; {key} is replaced by the blackboard value",
    ))
    .port(PortSpec::input("level", PortType::Enum(LEVELS), "log level").with_default("info"))
}

struct Log;

/// Replaces every `{key}` naming a blackboard key with its value (unknown ones are kept).
pub(crate) fn interpolate(text: &str, bb: &Blackboard) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let after = &rest[open + 1..];
        match after.find('}') {
            Some(close) if catena_engine::is_key_name(&after[..close]) => {
                match bb.get(&after[..close]) {
                    Some(v) => out.push_str(&v.to_string()),
                    None => out.push_str(&rest[open..open + close + 2]),
                }
                rest = &after[close + 1..];
            }
            _ => {
                out.push('{');
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

impl Leaf for Log {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let message: String = ctx.input("message")?;
        let level: String = ctx.input("level")?;
        let text = interpolate(&message, ctx.blackboard());
        let node = ctx.path();
        let t_s = ctx.now_s();
        match level.as_str() {
            "trace" => tracing::trace!(target: "catena::mission", node, t_s, "{text}"),
            "debug" => tracing::debug!(target: "catena::mission", node, t_s, "{text}"),
            "warn" => tracing::warn!(target: "catena::mission", node, t_s, "{text}"),
            "error" => tracing::error!(target: "catena::mission", node, t_s, "{text}"),
            _ => tracing::info!(target: "catena::mission", node, t_s, "{text}"),
        }
        Ok(Status::Success)
    }
}

#[cfg(test)]
mod tests {
    use super::interpolate;
    use crate::testing::tree;
    use catena_engine::{Blackboard, Status};

    #[test]
    fn interpolates_keys() {
        let mut bb = Blackboard::new();
        bb.set("alt", 1.5);
        bb.set("phase", "survey");
        assert_eq!(
            interpolate("at {alt} m in {phase}", &bb),
            "at 1.5 m in survey"
        );
        assert_eq!(
            interpolate("{missing} {not a key} {", &bb),
            "{missing} {not a key} {"
        );
    }

    #[test]
    fn logs_and_succeeds() {
        let mut t = tree("main: { Log: { message: hello, level: warn } }");
        assert_eq!(t.tick(0.0).status, Status::Success);
    }
}
