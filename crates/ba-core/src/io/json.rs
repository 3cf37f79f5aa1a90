//! Typed access to `serde_json` values that remembers where it is, so every error names the JSON
//! path of the offending field (`frames[3].views[0].points[7]`) and says what was expected.
//!
//! A [`Node`] is a value plus its path. The path is a chain of borrowed segments that is only
//! rendered into a string when an error is built, so walking a large document allocates nothing.
//!
//! Conventions shared by every bacal reader:
//! - unknown fields are ignored;
//! - `null` counts as absent for optional fields;
//! - object order is kept (`serde_json` is built with `preserve_order`);
//! - a document's `"format"` must be `"<family>/<major>"` (optionally `"<family>/<major>.<minor>"`),
//!   and an unknown family or major version is rejected by [`check_format`].
//!
//! Writers use [`to_pretty_string`], which indents objects but keeps arrays of numbers on one
//! line, so `"points": [[0, 354.7, 107.13], ...]` stays readable.

use std::fmt::Write as _;
use std::path::Path;

use serde_json::{Map, Value};

use crate::{Error, Result};

/// One step of a JSON path.
#[derive(Clone, Copy, Debug)]
enum Segment<'v> {
    Root,
    Key(&'v str),
    Index(usize),
}

/// A JSON value together with the file it came from and its path inside the document.
#[derive(Clone, Copy, Debug)]
pub struct Node<'v, 'p> {
    value: &'v Value,
    file: &'v Path,
    parent: Option<&'p Node<'v, 'p>>,
    segment: Segment<'v>,
}

/// Short description of a JSON value's type, for "expected X, found Y" messages.
pub fn describe(value: &Value) -> String {
    match value {
        Value::Null => "null".to_owned(),
        Value::Bool(b) => format!("the boolean {b}"),
        Value::Number(n) => format!("the number {n}"),
        Value::String(s) => {
            let shown: String = s.chars().take(40).collect();
            let more = if s.chars().count() > 40 { "…" } else { "" };
            format!("the string \"{shown}{more}\"")
        }
        Value::Array(a) => format!("an array of {} element(s)", a.len()),
        Value::Object(_) => "an object".to_owned(),
    }
}

impl<'v> Node<'v, 'v> {
    /// The root of a document read from `file` (use `-` for standard input).
    pub fn root(value: &'v Value, file: &'v Path) -> Self {
        Node {
            value,
            file,
            parent: None,
            segment: Segment::Root,
        }
    }
}

impl<'v, 'p> Node<'v, 'p> {
    /// The underlying value.
    pub fn value(&self) -> &'v Value {
        self.value
    }

    /// The file the document came from.
    pub fn file(&self) -> &'v Path {
        self.file
    }

    /// The JSON path of this node, e.g. `frames[3].views[0]`; the root is `(document)`.
    pub fn path(&self) -> String {
        let mut segments = Vec::new();
        let mut node = Some(self);
        while let Some(n) = node {
            segments.push(n.segment);
            node = n.parent;
        }
        render_path(segments.iter().rev().copied())
    }

    /// The path of a (possibly absent) child `key` of this node.
    pub fn child_path(&self, key: &str) -> String {
        let own = self.path();
        if self.parent.is_none() {
            key.to_owned()
        } else {
            format!("{own}.{key}")
        }
    }

    /// An [`Error::Field`] about this node.
    pub fn error(&self, msg: impl Into<String>) -> Error {
        Error::Field {
            path: self.file.to_path_buf(),
            field: self.path(),
            msg: msg.into(),
        }
    }

    /// An [`Error::Field`] about the child `key` of this node (present or not).
    pub fn child_error(&self, key: &str, msg: impl Into<String>) -> Error {
        Error::Field {
            path: self.file.to_path_buf(),
            field: self.child_path(key),
            msg: msg.into(),
        }
    }

    /// "expected {what}, found {actual}".
    pub fn expected(&self, what: &str) -> Error {
        self.error(format!("expected {what}, found {}", describe(self.value)))
    }

    fn child<'q>(&'q self, value: &'v Value, segment: Segment<'v>) -> Node<'v, 'q> {
        Node {
            value,
            file: self.file,
            parent: Some(self),
            segment,
        }
    }

    /// This node as an object, or an error naming the path.
    pub fn object(&self) -> Result<&'v Map<String, Value>> {
        self.value
            .as_object()
            .ok_or_else(|| self.expected("an object"))
    }

    /// The field `key` of this object if present and not `null`.
    pub fn get<'q>(&'q self, key: &str) -> Result<Option<Node<'v, 'q>>> {
        let object = self.object()?;
        Ok(match object.get_key_value(key) {
            Some((_, Value::Null)) | None => None,
            Some((k, v)) => Some(self.child(v, Segment::Key(k.as_str()))),
        })
    }

    /// The required field `key` of this object; `what` describes the expected value.
    pub fn req<'q>(&'q self, key: &str, what: &str) -> Result<Node<'v, 'q>> {
        self.get(key)?.ok_or_else(|| {
            self.child_error(key, format!("missing required field; expected {what}"))
        })
    }

    /// The entries of this object, in file order.
    pub fn entries<'q>(&'q self) -> Result<impl Iterator<Item = (&'v str, Node<'v, 'q>)> + 'q> {
        let object = self.object()?;
        Ok(object
            .iter()
            .map(move |(k, v)| (k.as_str(), self.child(v, Segment::Key(k.as_str())))))
    }

    /// The elements of this array, with their indices.
    pub fn items<'q>(&'q self) -> Result<impl ExactSizeIterator<Item = Node<'v, 'q>> + 'q> {
        let array = self
            .value
            .as_array()
            .ok_or_else(|| self.expected("an array"))?;
        Ok(array
            .iter()
            .enumerate()
            .map(move |(i, v)| self.child(v, Segment::Index(i))))
    }

    /// The length of this array.
    pub fn len(&self) -> Result<usize> {
        Ok(self
            .value
            .as_array()
            .ok_or_else(|| self.expected("an array"))?
            .len())
    }

    /// Whether this array is empty.
    pub fn is_empty(&self) -> Result<bool> {
        Ok(self.len()? == 0)
    }

    /// This node as a string.
    pub fn str(&self) -> Result<&'v str> {
        self.value.as_str().ok_or_else(|| self.expected("a string"))
    }

    /// This node as a boolean.
    pub fn bool(&self) -> Result<bool> {
        self.value
            .as_bool()
            .ok_or_else(|| self.expected("true or false"))
    }

    /// This node as a finite number.
    pub fn f64(&self) -> Result<f64> {
        let x = self
            .value
            .as_f64()
            .ok_or_else(|| self.expected("a number"))?;
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.error(format!("expected a finite number, found {x}")))
        }
    }

    /// This node as a finite number greater than zero.
    pub fn positive_f64(&self) -> Result<f64> {
        let x = self.f64()?;
        if x > 0.0 {
            Ok(x)
        } else {
            Err(self.error(format!(
                "expected a positive number, found {}",
                crate::error::show_number(x)
            )))
        }
    }

    /// This node as a non-negative integer (a number with no fractional part; `3.0` is
    /// accepted).
    pub fn u64(&self) -> Result<u64> {
        let what = "a non-negative integer";
        if let Some(n) = self.value.as_u64() {
            return Ok(n);
        }
        match self.value.as_f64() {
            // 2^53: beyond it not every integer is representable, so the value is suspect.
            Some(x) if x >= 0.0 && x.fract() == 0.0 && x <= 9_007_199_254_740_992.0 => Ok(x as u64),
            _ => Err(self.expected(what)),
        }
    }

    /// This node as a non-negative integer that fits in `u32`.
    pub fn u32(&self) -> Result<u32> {
        let n = self.u64()?;
        u32::try_from(n).map_err(|_| {
            self.error(format!(
                "expected an integer at most {}, found {n}",
                u32::MAX
            ))
        })
    }

    /// This node as an array of exactly `N` finite numbers.
    pub fn f64_array<const N: usize>(&self) -> Result<[f64; N]> {
        let what = format!("an array of {N} numbers");
        let array = self.value.as_array().ok_or_else(|| self.expected(&what))?;
        if array.len() != N {
            return Err(self.error(format!(
                "expected {what}, found an array of {} element(s)",
                array.len()
            )));
        }
        let mut out = [0.0; N];
        for (slot, item) in out.iter_mut().zip(self.items()?) {
            *slot = item.f64()?;
        }
        Ok(out)
    }

    /// This node as an array of finite numbers of any length.
    pub fn f64_vec(&self) -> Result<Vec<f64>> {
        self.items()?.map(|item| item.f64()).collect()
    }

    /// The required string field `key`.
    pub fn req_str(&self, key: &str) -> Result<&'v str> {
        self.req(key, "a string")?.str()
    }

    /// The optional string field `key`.
    pub fn opt_str(&self, key: &str) -> Result<Option<&'v str>> {
        self.get(key)?.map(|n| n.str()).transpose()
    }

    /// The required finite number `key`.
    pub fn req_f64(&self, key: &str) -> Result<f64> {
        self.req(key, "a number")?.f64()
    }

    /// The optional finite number `key`.
    pub fn opt_f64(&self, key: &str) -> Result<Option<f64>> {
        self.get(key)?.map(|n| n.f64()).transpose()
    }

    /// The required non-negative integer `key`.
    pub fn req_u64(&self, key: &str) -> Result<u64> {
        self.req(key, "a non-negative integer")?.u64()
    }

    /// The optional non-negative integer `key`.
    pub fn opt_u64(&self, key: &str) -> Result<Option<u64>> {
        self.get(key)?.map(|n| n.u64()).transpose()
    }

    /// The required `u32` field `key`.
    pub fn req_u32(&self, key: &str) -> Result<u32> {
        self.req(key, "a non-negative integer")?.u32()
    }
}

fn render_path<'v>(segments: impl Iterator<Item = Segment<'v>>) -> String {
    let mut out = String::new();
    for segment in segments {
        match segment {
            Segment::Root => {}
            Segment::Key(k) => {
                let plain = !k.is_empty()
                    && k.chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
                if plain {
                    if !out.is_empty() {
                        out.push('.');
                    }
                    out.push_str(k);
                } else {
                    // Keys with dots, spaces or quotes are written as ["key"].
                    let _ = write!(out, "[{}]", Value::String(k.to_owned()));
                }
            }
            Segment::Index(i) => {
                let _ = write!(out, "[{i}]");
            }
        }
    }
    if out.is_empty() {
        "(document)".to_owned()
    } else {
        out
    }
}

/// Parses JSON text, reporting a syntax error by line number. A key that appears twice in one
/// object is an error naming the key and its line (JSON leaves duplicates undefined; silently
/// keeping one of them would hide a mistake).
pub fn parse(text: &str, file: &Path) -> Result<Value> {
    serde_json::from_str::<Unique>(text)
        .map(|u| u.0)
        .map_err(|e| Error::Parse {
            path: file.to_path_buf(),
            line: e.line(),
            msg: format!("invalid JSON: {e}"),
        })
}

/// A JSON value whose objects have no duplicate keys.
struct Unique(Value);

impl<'de> serde::Deserialize<'de> for Unique {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        d.deserialize_any(UniqueVisitor).map(Unique)
    }
}

struct UniqueVisitor;

impl<'de> serde::de::Visitor<'de> for UniqueVisitor {
    type Value = Value;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> std::result::Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> std::result::Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_u64<E>(self, v: u64) -> std::result::Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_f64<E>(self, v: f64) -> std::result::Result<Value, E> {
        Ok(serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number))
    }
    fn visit_str<E>(self, v: &str) -> std::result::Result<Value, E> {
        Ok(Value::String(v.to_owned()))
    }
    fn visit_string<E>(self, v: String) -> std::result::Result<Value, E> {
        Ok(Value::String(v))
    }
    fn visit_unit<E>(self) -> std::result::Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E>(self) -> std::result::Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(
        self,
        mut seq: A,
    ) -> std::result::Result<Value, A::Error> {
        let mut items = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(4096));
        while let Some(Unique(v)) = seq.next_element()? {
            items.push(v);
        }
        Ok(Value::Array(items))
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(
        self,
        mut map: A,
    ) -> std::result::Result<Value, A::Error> {
        let mut object = serde_json::Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if object.contains_key(&key) {
                return Err(serde::de::Error::custom(format!(
                    "the key {} appears twice in one object",
                    Value::String(key)
                )));
            }
            let Unique(value) = map.next_value()?;
            object.insert(key, value);
        }
        Ok(Value::Object(object))
    }
}

/// Reads a whole file as UTF-8 text.
pub fn read_text(file: &Path) -> Result<String> {
    std::fs::read_to_string(file).map_err(|e| Error::io(file, e))
}

/// Checks the document's `"format"` against `family/major` (e.g. `bacal.observations`, 1).
///
/// Accepts `family/major` and `family/major.minor`; a newer minor version is accepted because
/// minor versions only add fields, which readers ignore.
pub fn check_format(root: &Node<'_, '_>, family: &str, major: u32) -> Result<()> {
    let expected = format!("{family}/{major}");
    let node = root.req("format", &format!("the string \"{expected}\""))?;
    let format = node.str()?;
    let Some((got_family, version)) = format.rsplit_once('/') else {
        return Err(node.error(format!(
            "\"{format}\" is not a bacal format string; expected \"{expected}\""
        )));
    };
    if got_family != family {
        return Err(node.error(format!(
            "this is a {format} document, but a {expected} document was expected"
        )));
    }
    let got_major = version.split('.').next().unwrap_or(version);
    let parsed: Option<u32> = got_major.parse().ok();
    let minor_ok = version
        .split_once('.')
        .is_none_or(|(_, minor)| !minor.is_empty() && minor.bytes().all(|b| b.is_ascii_digit()));
    match parsed {
        Some(m) if m == major && minor_ok => Ok(()),
        Some(_) if minor_ok => Err(node.error(format!(
            "{format} is not supported; this bacal reads {expected}"
        ))),
        _ => Err(node.error(format!(
            "\"{format}\" has no valid version number; expected \"{expected}\""
        ))),
    }
}

/// A finite `f64` as a JSON number; non-finite values are an [`Error::Invalid`] naming `what`.
pub fn number(x: f64, what: &dyn Fn() -> String) -> Result<Value> {
    serde_json::Number::from_f64(x)
        .map(Value::Number)
        .filter(|_| x.is_finite())
        .ok_or_else(|| Error::Invalid(format!("cannot write {}: value {x} is not finite", what())))
}

/// An array of finite numbers as JSON.
pub fn numbers(xs: &[f64], what: &dyn Fn() -> String) -> Result<Value> {
    xs.iter()
        .map(|&x| number(x, what))
        .collect::<Result<Vec<_>>>()
        .map(Value::Array)
}

/// Pretty-prints JSON with two-space indentation, keeping arrays whose elements are all scalars
/// (numbers, strings, booleans, null) on one line. Ends with a newline.
pub fn to_pretty_string(value: &Value) -> String {
    let mut out = String::new();
    write_value(&mut out, value, 0);
    out.push('\n');
    out
}

fn is_scalar(v: &Value) -> bool {
    !matches!(v, Value::Array(_) | Value::Object(_))
}

fn write_scalar(out: &mut String, v: &Value) {
    // serde_json's Display of a scalar is its compact JSON text (numbers round-trip exactly).
    let _ = write!(out, "{v}");
}

fn indent(out: &mut String, level: usize) {
    for _ in 0..level {
        out.push_str("  ");
    }
}

fn write_value(out: &mut String, value: &Value, level: usize) {
    match value {
        Value::Array(items) if items.is_empty() => out.push_str("[]"),
        Value::Array(items) if items.iter().all(is_scalar) => {
            out.push('[');
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    out.push_str(", ");
                }
                write_scalar(out, item);
            }
            out.push(']');
        }
        Value::Array(items) => {
            out.push_str("[\n");
            for (i, item) in items.iter().enumerate() {
                indent(out, level + 1);
                write_value(out, item, level + 1);
                out.push_str(if i + 1 < items.len() { ",\n" } else { "\n" });
            }
            indent(out, level);
            out.push(']');
        }
        Value::Object(map) if map.is_empty() => out.push_str("{}"),
        Value::Object(map) => {
            out.push_str("{\n");
            for (i, (key, item)) in map.iter().enumerate() {
                indent(out, level + 1);
                write_scalar(out, &Value::String(key.clone()));
                out.push_str(": ");
                write_value(out, item, level + 1);
                out.push_str(if i + 1 < map.len() { ",\n" } else { "\n" });
            }
            indent(out, level);
            out.push('}');
        }
        scalar => write_scalar(out, scalar),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn field_of(e: Error) -> (String, String) {
        match e {
            Error::Field { field, msg, .. } => (field, msg),
            other => panic!("expected a Field error, got {other:?}"),
        }
    }

    #[test]
    fn paths_name_nested_fields() {
        let doc = json!({"frames": [{"views": [{}, {"points": [[0, 1, "x"]]}]}]});
        let file = Path::new("obs.json");
        let root = Node::root(&doc, file);
        let frames = root.req("frames", "frames").unwrap();
        let frame = frames.items().unwrap().next().unwrap();
        let views = frame.req("views", "views").unwrap();
        let view = views.items().unwrap().nth(1).unwrap();
        let points = view.req("points", "points").unwrap();
        let point = points.items().unwrap().next().unwrap();
        let (field, msg) = field_of(point.f64_array::<3>().unwrap_err());
        assert_eq!(field, "frames[0].views[1].points[0][2]");
        assert!(msg.contains("expected a number"), "{msg}");
        assert!(msg.contains("\"x\""), "{msg}");
        let view0 = views.items().unwrap().next().unwrap();
        let (field, msg) = field_of(view0.req("camera", "a camera name").unwrap_err());
        assert_eq!(field, "frames[0].views[0].camera");
        assert!(
            msg.contains("missing") && msg.contains("a camera name"),
            "{msg}"
        );
    }

    #[test]
    fn odd_keys_are_quoted_in_paths() {
        let doc = json!({"cameras": {"left cam.1": {"width": "w"}}});
        let root = Node::root(&doc, Path::new("-"));
        let cams = root.req("cameras", "").unwrap();
        let (name, cam) = cams.entries().unwrap().next().unwrap();
        assert_eq!(name, "left cam.1");
        let (field, _) = field_of(cam.req_u32("width").unwrap_err());
        assert_eq!(field, "cameras[\"left cam.1\"].width");
    }

    #[test]
    fn integers_and_numbers_are_checked() {
        let doc = json!({"a": 3.0, "b": 3.5, "c": -1, "d": 5_000_000_000u64, "e": null});
        let root = Node::root(&doc, Path::new("f"));
        assert_eq!(root.req_u64("a").unwrap(), 3);
        assert!(
            field_of(root.req_u64("b").unwrap_err())
                .1
                .contains("non-negative integer")
        );
        assert!(root.req_u64("c").is_err());
        assert!(
            field_of(root.req_u32("d").unwrap_err())
                .1
                .contains("at most")
        );
        assert_eq!(root.opt_f64("e").unwrap(), None);
        assert_eq!(root.opt_f64("zzz").unwrap(), None);
        assert!(root.req_f64("e").is_err());
    }

    #[test]
    fn format_versions_are_checked() {
        let file = Path::new("x.json");
        let check = |f: Value| {
            let doc = json!({ "format": f });
            check_format(&Node::root(&doc, file), "bacal.observations", 1)
        };
        assert!(check(json!("bacal.observations/1")).is_ok());
        assert!(check(json!("bacal.observations/1.3")).is_ok());
        let (field, msg) = field_of(check(json!("bacal.observations/2")).unwrap_err());
        assert_eq!(field, "format");
        assert_eq!(
            msg,
            "bacal.observations/2 is not supported; this bacal reads bacal.observations/1"
        );
        let (_, msg) = field_of(check(json!("bacal.calibration/1")).unwrap_err());
        assert!(msg.contains("bacal.calibration/1 document"), "{msg}");
        assert!(check(json!("bacal.observations/x")).is_err());
        assert!(check(json!("bacal.observations/1.")).is_err());
        assert!(check(json!("observations")).is_err());
        assert!(check(json!(1)).is_err());
        let doc = json!({});
        let (field, _) =
            field_of(check_format(&Node::root(&doc, file), "bacal.points", 1).unwrap_err());
        assert_eq!(field, "format");
    }

    #[test]
    fn syntax_errors_give_the_line() {
        match parse("{\n\"a\": 1,\n\"b\": }\n", Path::new("bad.json")) {
            Err(Error::Parse { line, .. }) => assert_eq!(line, 3),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn pretty_printer_round_trips_and_keeps_rows_inline() {
        let doc = json!({"b": [[0, 1.5, 2.25], [1, -3.0e-9, 4e20]], "a": {"x": [], "y": {}},
                         "s": "q\"uote", "n": null, "t": true});
        let text = to_pretty_string(&doc);
        assert!(text.contains("[0, 1.5, 2.25]"), "{text}");
        let back: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(back, doc);
        // Object order is kept: "b" was inserted first.
        assert!(text.find("\"b\"").unwrap() < text.find("\"a\"").unwrap());
    }

    #[test]
    fn non_finite_numbers_are_refused_on_write() {
        assert!(number(f64::NAN, &|| "x".into()).is_err());
        assert!(number(f64::INFINITY, &|| "x".into()).is_err());
        assert_eq!(number(0.5, &|| "x".into()).unwrap(), json!(0.5));
    }
}
