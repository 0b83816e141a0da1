//! Command-line parameter overrides: `--set node.param=value`.

use super::parse::param_value;
use crate::params::ParamValue;
use std::fmt;
use toml::de::DeValue;

/// One `--set node.param=value`: replaces (or sets) a param of one node before
/// the params are checked, so an override is checked like a value in the file.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamOverride {
    /// Node id.
    pub node: String,
    /// Param name.
    pub param: String,
    /// New value.
    pub value: ParamValue,
}

impl ParamOverride {
    /// Parses `node.param=value`. The value is read as a TOML value (`3`,
    /// `2.5`, `true`, `[1, 2]`, `"s"`); anything that is not one is taken as a
    /// bare string (`--set sink.output=out/stats.json`).
    pub fn parse(text: &str) -> Result<ParamOverride, String> {
        let (target, value) = text
            .split_once('=')
            .ok_or_else(|| format!("`--set {text}`: expected `node.param=value`"))?;
        let (node, param) = target.trim().split_once('.').ok_or_else(|| {
            format!("`--set {text}`: expected `node.param=value`, found no `.` before `=`")
        })?;
        let (node, param) = (node.trim(), param.trim());
        if node.is_empty() || param.is_empty() {
            return Err(format!(
                "`--set {text}`: expected `node.param=value`, the node or param is empty"
            ));
        }
        let raw = value.trim();
        let value = match DeValue::parse(raw) {
            Ok(v) => match v.get_ref() {
                // A date-like bare word is more likely meant as a string.
                DeValue::Datetime(_) => ParamValue::String(raw.to_string()),
                other => param_value(other).map_err(|e| format!("`--set {text}`: {e}"))?,
            },
            Err(_) => ParamValue::String(raw.to_string()),
        };
        Ok(ParamOverride {
            node: node.to_string(),
            param: param.to_string(),
            value,
        })
    }

    /// `--set node.param`, as diagnostics name an override.
    pub fn key(&self) -> String {
        format!("--set {}.{}", self.node, self.param)
    }
}

impl fmt::Display for ParamOverride {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}={}", self.node, self.param, self.value)
    }
}

impl std::str::FromStr for ParamOverride {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ParamOverride::parse(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn value(text: &str) -> ParamValue {
        ParamOverride::parse(text).unwrap().value
    }

    #[test]
    fn values_parse_as_toml_then_as_bare_strings() {
        let o = ParamOverride::parse("radar.frames=3").unwrap();
        assert_eq!((o.node.as_str(), o.param.as_str()), ("radar", "frames"));
        assert_eq!(o.value, ParamValue::Int(3));
        assert_eq!(value("a.b=2.5"), ParamValue::Float(2.5));
        assert_eq!(value("a.b=true"), ParamValue::Bool(true));
        assert_eq!(
            value("a.b=[1, 2]"),
            ParamValue::List(vec![ParamValue::Int(1), ParamValue::Int(2)])
        );
        assert_eq!(value("a.b=\"s\""), ParamValue::String("s".into()));
        assert_eq!(
            value("a.b=out/x.json"),
            ParamValue::String("out/x.json".into())
        );
        assert_eq!(
            value("a.b=2024-01-01"),
            ParamValue::String("2024-01-01".into())
        );
    }

    #[test]
    fn malformed_overrides_are_rejected() {
        assert!(
            ParamOverride::parse("radar=3")
                .unwrap_err()
                .contains("node.param=value")
        );
        assert!(ParamOverride::parse("radar.frames").is_err());
        assert!(ParamOverride::parse(".frames=3").is_err());
        assert!(ParamOverride::parse("a.b={ x = 1 }").is_err());
    }
}
