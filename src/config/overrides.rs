//! `--set key=value` and sweep axes: a dotted key path into a scenario (`controller.chadc.k_ps`,
//! `failure[0].effectiveness`), a TOML value, and where the override came from, so an error it
//! causes can say so. Also finds the line of a key in a scenario file, for error messages.

use std::fmt;

/// One step of a key path: a table key, optionally indexing an array (`gust[1]`).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Segment {
    pub name: String,
    pub index: Option<usize>,
}

/// A dotted key path into a scenario, e.g. `wind.gust[1].x_mps`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct KeyPath(pub Vec<Segment>);

impl KeyPath {
    /// Parse `a.b[2].c`. Names are letters, digits, `_` and `-`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let bad = |why: &str| {
            format!(
                "key '{s}': {why} (expected e.g. controller.chadc.k_ps or failure[0].effectiveness)"
            )
        };
        if s.trim().is_empty() {
            return Err(bad("empty"));
        }
        let mut segs = Vec::new();
        for part in s.trim().split('.') {
            let (name, index) = match part.split_once('[') {
                Some((name, rest)) => {
                    let idx = rest
                        .strip_suffix(']')
                        .and_then(|i| i.trim().parse::<usize>().ok())
                        .ok_or_else(|| bad("an index is written [N]"))?;
                    (name, Some(idx))
                }
                None => (part, None),
            };
            let name = name.trim();
            if name.is_empty()
                || !name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
            {
                return Err(bad("a name is letters, digits, '_' and '-'"));
            }
            segs.push(Segment {
                name: name.to_string(),
                index,
            });
        }
        Ok(KeyPath(segs))
    }

    /// The leading key path of a validation message (`plant.mass_kg must be ...` ->
    /// `plant.mass_kg`), if it starts with one.
    pub fn leading(message: &str) -> Option<Self> {
        let end = message
            .find(|c: char| !(c.is_ascii_alphanumeric() || "_-.[]".contains(c)))
            .unwrap_or(message.len());
        let token = message[..end].trim_end_matches('.');
        if !token.contains('.') && !token.contains('[') {
            return None;
        }
        Self::parse(token).ok()
    }

    /// The table this path's leaf sits in (indices dropped), "" for the top level.
    pub fn parent_table(&self) -> String {
        let n = self.0.len().saturating_sub(1);
        self.0[..n]
            .iter()
            .map(|s| s.name.as_str())
            .collect::<Vec<_>>()
            .join(".")
    }

    /// The path itself as a table name (indices dropped).
    pub fn as_table(&self) -> String {
        self.0
            .iter()
            .map(|s| s.name.as_str())
            .collect::<Vec<_>>()
            .join(".")
    }

    /// Whether `self` is `other` or lies inside it (`failure[0].t_s` inside `failure[0]` and
    /// inside `failure`).
    pub fn starts_with(&self, other: &KeyPath) -> bool {
        other.0.len() <= self.0.len()
            && other.0.iter().zip(&self.0).enumerate().all(|(i, (o, s))| {
                o.name == s.name
                    && (o.index == s.index || (o.index.is_none() && i + 1 == other.0.len()))
            })
    }
}

impl fmt::Display for KeyPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, s) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(".")?;
            }
            f.write_str(&s.name)?;
            if let Some(k) = s.index {
                write!(f, "[{k}]")?;
            }
        }
        Ok(())
    }
}

/// One override: set `key` to `value`. `origin` says where it came from, for messages
/// (`--set run.seed=3`, `sweep.toml: line 12, [sweep.grid]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    pub key: KeyPath,
    pub value: toml::Value,
    pub origin: String,
}

impl Override {
    /// From a command-line `key=value`. The value is read as TOML (`40`, `0.5`, `true`,
    /// `[1.0, 2.0, 3.0]`, `"text"`); anything that is not TOML is taken as a string, so
    /// `controller.kind=smc` needs no quotes.
    pub fn parse_cli(arg: &str) -> Result<Self, String> {
        let (k, v) = arg
            .split_once('=')
            .ok_or_else(|| format!("--set {arg}: expected key=value, e.g. run.duration_s=20"))?;
        let key = KeyPath::parse(k).map_err(|e| format!("--set {arg}: {e}"))?;
        Ok(Override {
            key,
            value: parse_value(v.trim()),
            origin: format!("--set {arg}"),
        })
    }
}

/// A TOML value from its text, or the text itself as a string when it is not TOML.
pub fn parse_value(text: &str) -> toml::Value {
    toml::from_str::<toml::Table>(&format!("v = {text}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(text.to_string()))
}

/// A value as it would be written in a TOML file (strings quoted) or, with `bare`, strings
/// unquoted (for table cells and labels).
pub fn value_text(v: &toml::Value, bare: bool) -> String {
    match v {
        toml::Value::String(s) if bare => s.clone(),
        toml::Value::Float(x) => crate::report::number(*x),
        other => other.to_string(),
    }
}

/// Set `key` in `table` to `value`, creating missing tables on the way. An index may name an
/// existing array element or the next one (which is appended as an empty table).
pub fn set(table: &mut toml::Table, key: &KeyPath, value: toml::Value) -> Result<(), String> {
    let (last, init) = key.0.split_last().ok_or("empty key")?;
    let mut cur = table;
    for seg in init {
        let slot = cur
            .entry(seg.name.clone())
            .or_insert_with(|| match seg.index {
                Some(_) => toml::Value::Array(Vec::new()),
                None => toml::Value::Table(toml::Table::new()),
            });
        let slot = index_into(slot, seg, key)?;
        cur = match slot {
            toml::Value::Table(t) => t,
            other => {
                return Err(format!(
                    "{key}: '{}' is a {}, not a table",
                    seg.name,
                    other.type_str()
                ));
            }
        };
    }
    match last.index {
        None => {
            cur.insert(last.name.clone(), value);
        }
        Some(_) => {
            let slot = cur
                .entry(last.name.clone())
                .or_insert_with(|| toml::Value::Array(Vec::new()));
            *index_into(slot, last, key)? = value;
        }
    }
    Ok(())
}

fn index_into<'a>(
    slot: &'a mut toml::Value,
    seg: &Segment,
    key: &KeyPath,
) -> Result<&'a mut toml::Value, String> {
    let Some(i) = seg.index else {
        return Ok(slot);
    };
    let toml::Value::Array(a) = slot else {
        return Err(format!("{key}: '{}' is not an array", seg.name));
    };
    if i == a.len() {
        a.push(toml::Value::Table(toml::Table::new()));
    }
    let n = a.len();
    a.get_mut(i).ok_or_else(|| {
        format!(
            "{key}: '{}' has {n} entries, so the index is at most {n}",
            seg.name
        )
    })
}

/// The value at `key` in `table`, if there is one.
pub fn get<'a>(table: &'a toml::Table, key: &KeyPath) -> Option<&'a toml::Value> {
    let mut cur: Option<&toml::Value> = None;
    let mut t = table;
    for (i, seg) in key.0.iter().enumerate() {
        let mut v = t.get(&seg.name)?;
        if let Some(k) = seg.index {
            v = v.as_array()?.get(k)?;
        }
        if i + 1 < key.0.len() {
            t = v.as_table()?;
        }
        cur = Some(v);
    }
    cur
}

/// Where `key` is written in the TOML `text`: the 1-based line of its value, or of the nearest
/// enclosing table or array element that is written there.
pub fn line_of(text: &str, key: &KeyPath) -> Option<usize> {
    let doc = toml::de::DeTable::parse(text).ok()?;
    let mut table = doc.get_ref();
    let mut best: Option<usize> = None;
    for (i, seg) in key.0.iter().enumerate() {
        let Some((k, v)) = table.get_key_value(seg.name.as_str()) else {
            break;
        };
        let mut value = v;
        best = Some(k.span().start);
        if let Some(idx) = seg.index {
            match value.get_ref().as_array().and_then(|a| a.get(idx)) {
                Some(e) => {
                    value = e;
                    best = Some(e.span().start);
                }
                None => break,
            }
        } else if !value.get_ref().is_table() {
            best = Some(value.span().start.max(k.span().start));
        }
        if i + 1 < key.0.len() {
            match value.get_ref().as_table() {
                Some(t) => table = t,
                None => break,
            }
        }
    }
    best.map(|offset| text[..offset.min(text.len())].matches('\n').count() + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_paths_parse_print_and_nest() {
        let k = KeyPath::parse("wind.gust[1].x_mps").unwrap();
        assert_eq!(k.to_string(), "wind.gust[1].x_mps");
        assert_eq!(k.parent_table(), "wind.gust");
        assert!(k.starts_with(&KeyPath::parse("wind.gust[1]").unwrap()));
        assert!(k.starts_with(&KeyPath::parse("wind.gust").unwrap()));
        assert!(!k.starts_with(&KeyPath::parse("wind.gust[0]").unwrap()));
        for bad in ["", "a..b", "a[x]", "a[1", "a b"] {
            assert!(KeyPath::parse(bad).is_err(), "{bad}");
        }
        assert_eq!(
            KeyPath::leading("failure[0].rotors must list").map(|k| k.to_string()),
            Some("failure[0].rotors".into())
        );
        assert_eq!(
            KeyPath::leading("controller.chadc: s^3 + ...").map(|k| k.to_string()),
            Some("controller.chadc".into())
        );
        assert_eq!(KeyPath::leading("nothing here"), None);
    }

    #[test]
    fn values_are_toml_or_else_strings() {
        assert_eq!(parse_value("40"), toml::Value::Integer(40));
        assert_eq!(parse_value("0.5"), toml::Value::Float(0.5));
        assert_eq!(parse_value("smc"), toml::Value::String("smc".into()));
        assert_eq!(parse_value("\"a b\""), toml::Value::String("a b".into()));
        assert!(parse_value("[1.0, 2.0]").is_array());
        let o = Override::parse_cli("controller.chadc.k_ps=40").unwrap();
        assert_eq!(o.key.to_string(), "controller.chadc.k_ps");
        assert!(Override::parse_cli("no-equals").is_err());
    }

    #[test]
    fn set_creates_tables_appends_one_element_and_refuses_gaps() {
        let mut t: toml::Table = toml::from_str("[[failure]]\nt_s = 1.0\n").unwrap();
        set(
            &mut t,
            &KeyPath::parse("failure[0].t_s").unwrap(),
            toml::Value::Float(2.0),
        )
        .unwrap();
        set(
            &mut t,
            &KeyPath::parse("failure[1].t_s").unwrap(),
            toml::Value::Float(3.0),
        )
        .unwrap();
        set(
            &mut t,
            &KeyPath::parse("controller.chadc.k_ps").unwrap(),
            toml::Value::Integer(4),
        )
        .unwrap();
        assert_eq!(
            get(&t, &KeyPath::parse("failure[1].t_s").unwrap()),
            Some(&toml::Value::Float(3.0))
        );
        assert_eq!(
            get(&t, &KeyPath::parse("controller.chadc.k_ps").unwrap()),
            Some(&toml::Value::Integer(4))
        );
        let e = set(
            &mut t,
            &KeyPath::parse("failure[5].t_s").unwrap(),
            toml::Value::Float(3.0),
        )
        .unwrap_err();
        assert!(e.contains("at most 2"), "{e}");
    }

    #[test]
    fn lines_of_keys_tables_and_array_elements() {
        let text = "[run]\nname = \"x\"\n\n[plant]\nmass_kg = -1.0\n\n[[failure]]\nt_s = 1.0\n\n[[failure]]\nt_s = 2.0\nrotors = [9]\n";
        let l = |k: &str| line_of(text, &KeyPath::parse(k).unwrap());
        assert_eq!(l("plant.mass_kg"), Some(5));
        assert_eq!(l("failure[1].rotors"), Some(12));
        assert_eq!(l("failure[0].t_s"), Some(8));
        // Not written: the nearest enclosing thing that is.
        assert_eq!(l("failure[1].effectiveness").map(|n| n >= 10), Some(true));
        assert_eq!(l("drag.enabled"), None);
    }
}
