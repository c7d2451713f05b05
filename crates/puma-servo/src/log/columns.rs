//! The log's layout, derived once from a record's `Serialize` implementation: a flat list of
//! fields (scalars and fixed-size arrays of scalars). From it come the ROS 2 message definition
//! stored in every MCAP file as the schema (`ros2msg`, which Foxglove Studio decodes natively
//! with the CDR messages), the CSV header and rows, and the schema-driven CDR decoder the readers
//! use. Nothing here lists `TickRecord`'s fields by hand, so a field added to the struct reaches
//! every format.

use std::fmt;
use std::io::Write;

use serde::ser::{self, Serialize};

/// The type of one scalar.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `bool`.
    Bool,
    /// `i8`.
    I8,
    /// `i16`.
    I16,
    /// `i32`.
    I32,
    /// `i64`.
    I64,
    /// `u8`.
    U8,
    /// `u16`.
    U16,
    /// `u32`.
    U32,
    /// `u64`.
    U64,
    /// `f32`.
    F32,
    /// `f64`.
    F64,
    /// A string.
    Str,
}

impl Kind {
    /// The ROS 2 message type name.
    pub fn ros2_name(self) -> &'static str {
        match self {
            Kind::Bool => "bool",
            Kind::I8 => "int8",
            Kind::I16 => "int16",
            Kind::I32 => "int32",
            Kind::I64 => "int64",
            Kind::U8 => "uint8",
            Kind::U16 => "uint16",
            Kind::U32 => "uint32",
            Kind::U64 => "uint64",
            Kind::F32 => "float32",
            Kind::F64 => "float64",
            Kind::Str => "string",
        }
    }

    fn from_ros2_name(name: &str) -> Option<Kind> {
        [
            Kind::Bool,
            Kind::I8,
            Kind::I16,
            Kind::I32,
            Kind::I64,
            Kind::U8,
            Kind::U16,
            Kind::U32,
            Kind::U64,
            Kind::F32,
            Kind::F64,
            Kind::Str,
        ]
        .into_iter()
        .find(|k| k.ros2_name() == name)
    }

    /// Bytes of one value in CDR (strings: their length prefix).
    fn cdr_size(self) -> usize {
        match self {
            Kind::Bool | Kind::I8 | Kind::U8 => 1,
            Kind::I16 | Kind::U16 => 2,
            Kind::I32 | Kind::U32 | Kind::F32 | Kind::Str => 4,
            Kind::I64 | Kind::U64 | Kind::F64 => 8,
        }
    }
}

/// One field of the layout: a scalar (`len` `None`) or a fixed-size array.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// The field's name, as in the struct.
    pub name: String,
    /// Its scalar type.
    pub kind: Kind,
    /// Array length, `None` for a scalar.
    pub len: Option<usize>,
}

/// A record's layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    /// Fields in declaration order.
    pub fields: Vec<Field>,
}

/// What went wrong deriving, encoding or decoding a layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LayoutError(pub String);

impl fmt::Display for LayoutError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for LayoutError {}

impl ser::Error for LayoutError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        LayoutError(msg.to_string())
    }
}

/// One scalar value as the flattening serializer sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scalar<'a> {
    /// Any boolean.
    Bool(bool),
    /// Any signed integer.
    Int(i64),
    /// Any unsigned integer.
    UInt(u64),
    /// An `f32`.
    F32(f32),
    /// An `f64`.
    F64(f64),
    /// A string.
    Str(&'a str),
}

impl fmt::Display for Scalar<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Rust's shortest round-trip formatting: a float printed and parsed back is the same.
        match self {
            Scalar::Bool(v) => write!(f, "{v}"),
            Scalar::Int(v) => write!(f, "{v}"),
            Scalar::UInt(v) => write!(f, "{v}"),
            Scalar::F32(v) => write!(f, "{v}"),
            Scalar::F64(v) => write!(f, "{v}"),
            Scalar::Str(v) => write!(f, "{v}"),
        }
    }
}

/// Receives a record's scalars in order.
trait Sink {
    fn scalar(
        &mut self,
        field: &'static str,
        index: Option<usize>,
        kind: Kind,
        value: Scalar<'_>,
    ) -> Result<(), LayoutError>;
}

impl Layout {
    /// The layout of `sample`'s type (a struct of scalars and fixed-size arrays of scalars).
    pub fn of<T: Serialize>(sample: &T) -> Result<Layout, LayoutError> {
        struct Collect(Vec<Field>);
        impl Sink for Collect {
            fn scalar(
                &mut self,
                field: &'static str,
                index: Option<usize>,
                kind: Kind,
                _: Scalar<'_>,
            ) -> Result<(), LayoutError> {
                match (index, self.0.last_mut()) {
                    (Some(i), Some(last)) if i > 0 && last.name == field => {
                        if last.kind != kind {
                            return Err(LayoutError(format!(
                                "field {field}: elements of different types"
                            )));
                        }
                        last.len = Some(i + 1);
                    }
                    _ => self.0.push(Field {
                        name: field.to_string(),
                        kind,
                        len: index.map(|i| i + 1),
                    }),
                }
                Ok(())
            }
        }
        let mut collect = Collect(Vec::new());
        sample.serialize(Flat {
            sink: &mut collect,
            at: At::Top,
        })?;
        Ok(Layout { fields: collect.0 })
    }

    /// The ROS 2 message definition (`ros2msg`), one `type[N] name` line per field.
    pub fn ros2msg(&self) -> String {
        let mut text = String::new();
        for f in &self.fields {
            let len = f.len.map(|n| format!("[{n}]")).unwrap_or_default();
            text.push_str(&format!("{}{len} {}\n", f.kind.ros2_name(), f.name));
        }
        text
    }

    /// Parses a definition written by [`Layout::ros2msg`] (comments and blank lines allowed).
    pub fn from_ros2msg(text: &str) -> Result<Layout, LayoutError> {
        let mut fields = Vec::new();
        for (n, raw) in text.lines().enumerate() {
            let line = raw.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let bad = |why: &str| LayoutError(format!("schema line {}: {why}: {raw:?}", n + 1));
            let mut parts = line.split_whitespace();
            let (ty, name) = match (parts.next(), parts.next(), parts.next()) {
                (Some(t), Some(n), None) => (t, n),
                _ => return Err(bad("expected `type name`")),
            };
            let (base, len) = match ty.split_once('[') {
                Some((base, rest)) => {
                    let n: usize = rest
                        .strip_suffix(']')
                        .and_then(|s| s.parse().ok())
                        .ok_or_else(|| bad("expected a fixed array length such as [6]"))?;
                    (base, Some(n))
                }
                None => (ty, None),
            };
            let kind = Kind::from_ros2_name(base).ok_or_else(|| bad("unknown type"))?;
            fields.push(Field {
                name: name.to_string(),
                kind,
                len,
            });
        }
        Ok(Layout { fields })
    }

    /// Column names: a scalar's name, or an array's name with the element number from 1
    /// (`q1` ... `q6`).
    pub fn column_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        for f in &self.fields {
            match f.len {
                None => names.push(f.name.clone()),
                Some(n) => names.extend((1..=n).map(|i| format!("{}{i}", f.name))),
            }
        }
        names
    }

    /// Decodes one CDR message (4-byte encapsulation header, then the fields, aligned as
    /// CDR aligns them from the end of the header) into one cell per column.
    pub fn decode_cdr(&self, data: &[u8]) -> Result<Vec<Cell>, LayoutError> {
        let (header, body) = data.split_at_checked(4).ok_or_else(|| {
            LayoutError(format!("message of {} bytes: no CDR header", data.len()))
        })?;
        if header[..2] != [0, 1] {
            return Err(LayoutError(format!(
                "CDR encapsulation {:02x}{:02x}: only little-endian CDR (0001) is read",
                header[0], header[1]
            )));
        }
        let mut cells = Vec::new();
        let mut pos = 0usize;
        for f in &self.fields {
            for i in 0..f.len.unwrap_or(1) {
                let size = f.kind.cdr_size();
                pos = pos.div_ceil(size) * size;
                let short = || {
                    LayoutError(format!(
                        "message of {} bytes ends inside field {}{}",
                        data.len(),
                        f.name,
                        f.len.map(|_| format!("[{i}]")).unwrap_or_default()
                    ))
                };
                let bytes = body.get(pos..pos + size).ok_or_else(short)?;
                pos += size;
                let mut b8 = [0u8; 8];
                b8[..size].copy_from_slice(bytes);
                let raw = u64::from_le_bytes(b8);
                let cell = match f.kind {
                    Kind::Bool => Cell::Bool(raw != 0),
                    Kind::I8 => Cell::Int(raw as u8 as i8 as i64),
                    Kind::I16 => Cell::Int(raw as u16 as i16 as i64),
                    Kind::I32 => Cell::Int(raw as u32 as i32 as i64),
                    Kind::I64 => Cell::Int(raw as i64),
                    Kind::U8 | Kind::U16 | Kind::U32 | Kind::U64 => Cell::UInt(raw),
                    Kind::F32 => Cell::F32(f32::from_bits(raw as u32)),
                    Kind::F64 => Cell::F64(f64::from_bits(raw)),
                    Kind::Str => {
                        // Length includes the terminating NUL.
                        let n = raw as usize;
                        let text = body.get(pos..pos + n).ok_or_else(short)?;
                        pos += n;
                        let text = text.strip_suffix(&[0]).unwrap_or(text);
                        Cell::Str(
                            std::str::from_utf8(text)
                                .map_err(|_| {
                                    LayoutError(format!("field {}: not UTF-8 text", f.name))
                                })?
                                .to_string(),
                        )
                    }
                };
                cells.push(cell);
            }
        }
        Ok(cells)
    }
}

/// One decoded value.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    /// A boolean.
    Bool(bool),
    /// A signed integer.
    Int(i64),
    /// An unsigned integer.
    UInt(u64),
    /// An `f32`.
    F32(f32),
    /// An `f64`.
    F64(f64),
    /// A string.
    Str(String),
}

impl fmt::Display for Cell {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Cell::Bool(v) => Scalar::Bool(*v).fmt(f),
            Cell::Int(v) => Scalar::Int(*v).fmt(f),
            Cell::UInt(v) => Scalar::UInt(*v).fmt(f),
            Cell::F32(v) => Scalar::F32(*v).fmt(f),
            Cell::F64(v) => Scalar::F64(*v).fmt(f),
            Cell::Str(v) => Scalar::Str(v).fmt(f),
        }
    }
}

impl Cell {
    /// The value as an `f64` (integers converted; strings and booleans: `None`).
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Cell::Int(v) => Some(*v as f64),
            Cell::UInt(v) => Some(*v as f64),
            Cell::F32(v) => Some(*v as f64),
            Cell::F64(v) => Some(*v),
            Cell::Bool(_) | Cell::Str(_) => None,
        }
    }
}

/// Fields the MCAP keeps as `float64`; every other `f64` is stored as `float32`. Seven
/// significant digits are far finer than what the loop measures (3e-7 rad at 5 rad against the
/// encoders' 6e-5 rad; 1e-6 of a torque) and halve what the floats cost on disk; the arm time
/// needs all its digits (nanoseconds after hours).
pub const FULL_PRECISION: &[&str] = &["t_s"];

fn stored(field: &str, kind: Kind, narrow: bool) -> Kind {
    if narrow && kind == Kind::F64 && !FULL_PRECISION.contains(&field) {
        Kind::F32
    } else {
        kind
    }
}

impl Layout {
    /// The layout the MCAP stores for `sample`'s type: as [`Layout::of`], with the `f64`
    /// fields outside [`FULL_PRECISION`] as `f32`.
    pub fn stored<T: Serialize>(sample: &T) -> Result<Layout, LayoutError> {
        let mut layout = Layout::of(sample)?;
        for f in &mut layout.fields {
            f.kind = stored(&f.name, f.kind, true);
        }
        Ok(layout)
    }
}

/// Appends `record` to `out` in little-endian CDR (no encapsulation header; alignment counted
/// from where the record starts), narrowing floats as [`Layout::stored`] says when `narrow`.
pub fn encode_cdr<T: Serialize>(
    record: &T,
    narrow: bool,
    out: &mut Vec<u8>,
) -> Result<(), LayoutError> {
    struct Cdr<'o> {
        out: &'o mut Vec<u8>,
        start: usize,
        narrow: bool,
    }
    impl Cdr<'_> {
        fn align(&mut self, size: usize) {
            while !(self.out.len() - self.start).is_multiple_of(size) {
                self.out.push(0);
            }
        }
    }
    impl Sink for Cdr<'_> {
        fn scalar(
            &mut self,
            field: &'static str,
            _: Option<usize>,
            kind: Kind,
            value: Scalar<'_>,
        ) -> Result<(), LayoutError> {
            let kind = stored(field, kind, self.narrow);
            self.align(kind.cdr_size());
            match (kind, value) {
                (Kind::Bool, Scalar::Bool(v)) => self.out.push(v as u8),
                (Kind::I8, Scalar::Int(v)) => self.out.push(v as i8 as u8),
                (Kind::I16, Scalar::Int(v)) => self.out.extend((v as i16).to_le_bytes()),
                (Kind::I32, Scalar::Int(v)) => self.out.extend((v as i32).to_le_bytes()),
                (Kind::I64, Scalar::Int(v)) => self.out.extend(v.to_le_bytes()),
                (Kind::U8, Scalar::UInt(v)) => self.out.push(v as u8),
                (Kind::U16, Scalar::UInt(v)) => self.out.extend((v as u16).to_le_bytes()),
                (Kind::U32, Scalar::UInt(v)) => self.out.extend((v as u32).to_le_bytes()),
                (Kind::U64, Scalar::UInt(v)) => self.out.extend(v.to_le_bytes()),
                (Kind::F32, Scalar::F32(v)) => self.out.extend(v.to_le_bytes()),
                (Kind::F32, Scalar::F64(v)) => self.out.extend((v as f32).to_le_bytes()),
                (Kind::F64, Scalar::F64(v)) => self.out.extend(v.to_le_bytes()),
                (Kind::Str, Scalar::Str(v)) => {
                    // Length with the terminating NUL, then the bytes and the NUL.
                    let n = u32::try_from(v.len() + 1).map_err(|_| {
                        LayoutError(format!("field {field}: string too long for CDR"))
                    })?;
                    self.out.extend(n.to_le_bytes());
                    self.out.extend(v.as_bytes());
                    self.out.push(0);
                }
                (k, v) => {
                    return Err(LayoutError(format!(
                        "field {field}: value {v:?} does not match its type {k:?}"
                    )))
                }
            }
            Ok(())
        }
    }
    let start = out.len();
    record.serialize(Flat {
        sink: &mut Cdr { out, start, narrow },
        at: At::Top,
    })
}

/// Writes one CSV row of `record` (values in column order, comma-separated, newline-ended).
/// Strings are written as they are: the loop's names hold no commas or newlines.
pub fn write_csv_row<T: Serialize>(w: &mut impl Write, record: &T) -> std::io::Result<()> {
    struct Row<'w, W: Write> {
        w: &'w mut W,
        first: bool,
        error: Option<std::io::Error>,
    }
    impl<W: Write> Sink for Row<'_, W> {
        fn scalar(
            &mut self,
            _: &'static str,
            _: Option<usize>,
            _: Kind,
            value: Scalar<'_>,
        ) -> Result<(), LayoutError> {
            let sep = if self.first { "" } else { "," };
            self.first = false;
            write!(self.w, "{sep}{value}").map_err(|e| {
                let message = e.to_string();
                self.error = Some(e);
                LayoutError(message)
            })
        }
    }
    let mut row = Row {
        w,
        first: true,
        error: None,
    };
    if let Err(e) = record.serialize(Flat {
        sink: &mut row,
        at: At::Top,
    }) {
        return Err(row.error.take().unwrap_or_else(|| std::io::Error::other(e)));
    }
    writeln!(row.w)
}

/// Where the flattening serializer is in the record.
#[derive(Clone, Copy)]
enum At {
    Top,
    Field(&'static str),
    Element(&'static str, usize),
}

struct Flat<'s, S: Sink> {
    sink: &'s mut S,
    at: At,
}

impl<S: Sink> Flat<'_, S> {
    fn put(self, kind: Kind, value: Scalar<'_>) -> Result<(), LayoutError> {
        match self.at {
            At::Top => Err(LayoutError(
                "a log record must be a struct, not a scalar".into(),
            )),
            At::Field(name) => self.sink.scalar(name, None, kind, value),
            At::Element(name, i) => self.sink.scalar(name, Some(i), kind, value),
        }
    }

    fn unsupported(&self, what: &str) -> LayoutError {
        let place = match self.at {
            At::Top => "the record".to_string(),
            At::Field(n) => format!("field {n}"),
            At::Element(n, i) => format!("field {n}[{i}]"),
        };
        LayoutError(format!(
            "{place}: {what} cannot be logged (scalars and fixed-size arrays only)"
        ))
    }
}

/// Serializes a struct's fields or an array's elements through `Flat`.
struct Compound<'s, S: Sink> {
    sink: &'s mut S,
    array_of: Option<&'static str>,
    next: usize,
}

impl<S: Sink> ser::SerializeStruct for Compound<'_, S> {
    type Ok = ();
    type Error = LayoutError;
    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<(), LayoutError> {
        value.serialize(Flat {
            sink: &mut *self.sink,
            at: At::Field(key),
        })
    }
    fn end(self) -> Result<(), LayoutError> {
        Ok(())
    }
}

impl<S: Sink> ser::SerializeTuple for Compound<'_, S> {
    type Ok = ();
    type Error = LayoutError;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), LayoutError> {
        let name = self.array_of.unwrap_or("");
        let at = At::Element(name, self.next);
        self.next += 1;
        value.serialize(Flat {
            sink: &mut *self.sink,
            at,
        })
    }
    fn end(self) -> Result<(), LayoutError> {
        Ok(())
    }
}

macro_rules! refuse {
    ($($name:ident($($arg:ty),*) -> $ret:ty, $what:expr;)*) => {
        $(fn $name(self, $(_: $arg),*) -> Result<$ret, LayoutError> {
            Err(self.unsupported($what))
        })*
    };
}

impl<'s, S: Sink> ser::Serializer for Flat<'s, S> {
    type Ok = ();
    type Error = LayoutError;
    type SerializeSeq = ser::Impossible<(), LayoutError>;
    type SerializeTuple = Compound<'s, S>;
    type SerializeTupleStruct = ser::Impossible<(), LayoutError>;
    type SerializeTupleVariant = ser::Impossible<(), LayoutError>;
    type SerializeMap = ser::Impossible<(), LayoutError>;
    type SerializeStruct = Compound<'s, S>;
    type SerializeStructVariant = ser::Impossible<(), LayoutError>;

    fn serialize_bool(self, v: bool) -> Result<(), LayoutError> {
        self.put(Kind::Bool, Scalar::Bool(v))
    }
    fn serialize_i8(self, v: i8) -> Result<(), LayoutError> {
        self.put(Kind::I8, Scalar::Int(v.into()))
    }
    fn serialize_i16(self, v: i16) -> Result<(), LayoutError> {
        self.put(Kind::I16, Scalar::Int(v.into()))
    }
    fn serialize_i32(self, v: i32) -> Result<(), LayoutError> {
        self.put(Kind::I32, Scalar::Int(v.into()))
    }
    fn serialize_i64(self, v: i64) -> Result<(), LayoutError> {
        self.put(Kind::I64, Scalar::Int(v))
    }
    fn serialize_u8(self, v: u8) -> Result<(), LayoutError> {
        self.put(Kind::U8, Scalar::UInt(v.into()))
    }
    fn serialize_u16(self, v: u16) -> Result<(), LayoutError> {
        self.put(Kind::U16, Scalar::UInt(v.into()))
    }
    fn serialize_u32(self, v: u32) -> Result<(), LayoutError> {
        self.put(Kind::U32, Scalar::UInt(v.into()))
    }
    fn serialize_u64(self, v: u64) -> Result<(), LayoutError> {
        self.put(Kind::U64, Scalar::UInt(v))
    }
    fn serialize_f32(self, v: f32) -> Result<(), LayoutError> {
        self.put(Kind::F32, Scalar::F32(v))
    }
    fn serialize_f64(self, v: f64) -> Result<(), LayoutError> {
        self.put(Kind::F64, Scalar::F64(v))
    }
    fn serialize_str(self, v: &str) -> Result<(), LayoutError> {
        self.put(Kind::Str, Scalar::Str(v))
    }
    fn serialize_tuple(self, _len: usize) -> Result<Compound<'s, S>, LayoutError> {
        match self.at {
            At::Field(name) => Ok(Compound {
                sink: self.sink,
                array_of: Some(name),
                next: 0,
            }),
            _ => Err(self.unsupported("a nested array")),
        }
    }
    fn serialize_struct(
        self,
        _name: &'static str,
        _len: usize,
    ) -> Result<Compound<'s, S>, LayoutError> {
        match self.at {
            At::Top => Ok(Compound {
                sink: self.sink,
                array_of: None,
                next: 0,
            }),
            _ => Err(self.unsupported("a nested struct")),
        }
    }
    fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<(), LayoutError> {
        Err(self.unsupported("an Option"))
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        value: &T,
    ) -> Result<(), LayoutError> {
        value.serialize(self)
    }
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<(), LayoutError> {
        Err(self.unsupported("an enum with data"))
    }
    refuse! {
        serialize_char(char) -> (), "a char";
        serialize_bytes(&[u8]) -> (), "a byte string";
        serialize_none() -> (), "an Option";
        serialize_unit() -> (), "a unit";
        serialize_unit_struct(&'static str) -> (), "a unit struct";
        serialize_unit_variant(&'static str, u32, &'static str) -> (), "an enum";
        serialize_seq(Option<usize>) -> Self::SerializeSeq, "a variable-length sequence";
        serialize_tuple_struct(&'static str, usize) -> Self::SerializeTupleStruct, "a tuple struct";
        serialize_tuple_variant(&'static str, u32, &'static str, usize) -> Self::SerializeTupleVariant, "an enum";
        serialize_map(Option<usize>) -> Self::SerializeMap, "a map";
        serialize_struct_variant(&'static str, u32, &'static str, usize) -> Self::SerializeStructVariant, "an enum";
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::TickRecord;

    #[test]
    fn the_tick_layout_is_the_struct_in_order() {
        let layout = Layout::of(&TickRecord::default()).unwrap();
        let text = layout.ros2msg();
        assert!(text.starts_with("uint64 tick\nfloat64 t_s\nstring state\nstring controller\n"));
        assert!(text.contains("float64[6] q_des\n"));
        assert!(text.contains("int16[6] dac\n"));
        assert!(text.ends_with(
            "float64 compute_us\nstring fault\nuint32 violations\n\
             float64[6] wrench_reading\nfloat64[6] wrench_applied\n\
             bool force_controlled\nbool in_contact\n"
        ));
        assert_eq!(Layout::from_ros2msg(&text).unwrap(), layout);
        let names = layout.column_names();
        assert_eq!(names.len(), 4 + 10 * 6 + 4 + 2 * 6 + 2);
        assert_eq!(names[4], "q_des1");
        assert_eq!(names[63], "external_nm6");
        assert_eq!(names[68], "wrench_reading1");
        assert_eq!(names[79], "wrench_applied6");
    }

    #[test]
    fn cdr_from_the_crate_decodes_field_by_field() {
        let mut r = TickRecord {
            tick: 12345678901,
            t_s: 1.25e3,
            state: "tracking",
            controller: "ct-full",
            fault: "",
            lateness_us: -3.5,
            ..TickRecord::default()
        };
        r.q[2] = -0.123456789;
        r.dac[5] = -2047;
        r.external_nm[0] = f64::MIN_POSITIVE;
        let mut data = vec![0, 1, 0, 0];
        data.extend(cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&r).unwrap());
        let layout = Layout::of(&r).unwrap();
        let cells = layout.decode_cdr(&data).unwrap();
        let names = layout.column_names();
        let get = |n: &str| &cells[names.iter().position(|c| c == n).unwrap()];
        assert_eq!(get("tick"), &Cell::UInt(12345678901));
        assert_eq!(get("t_s"), &Cell::F64(1.25e3));
        assert_eq!(get("state"), &Cell::Str("tracking".into()));
        assert_eq!(get("controller"), &Cell::Str("ct-full".into()));
        assert_eq!(get("q3"), &Cell::F64(-0.123456789));
        assert_eq!(get("dac6"), &Cell::Int(-2047));
        assert_eq!(get("external_nm1"), &Cell::F64(f64::MIN_POSITIVE));
        assert_eq!(get("lateness_us"), &Cell::F64(-3.5));
        assert_eq!(get("fault"), &Cell::Str(String::new()));
        // A truncated message is an error naming the field.
        let err = layout.decode_cdr(&data[..100]).unwrap_err();
        assert!(err.0.contains("ends inside field"), "{err}");
    }

    #[test]
    fn the_cdr_encoder_matches_the_cdr_encoding_crate_byte_for_byte() {
        let mut r = TickRecord {
            tick: 77,
            t_s: 3.000001,
            state: "stopping",
            controller: "pd",
            fault: "following-error",
            ..TickRecord::default()
        };
        r.qd[4] = 1.0 / 3.0;
        r.dac[0] = 5;
        let mut ours = Vec::new();
        encode_cdr(&r, false, &mut ours).unwrap();
        let theirs = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&r).unwrap();
        assert_eq!(ours, theirs);
        // Narrowed: the stored layout decodes it, floats at f32 precision, t_s exact.
        let mut data = vec![0, 1, 0, 0];
        encode_cdr(&r, true, &mut data).unwrap();
        let layout = Layout::stored(&r).unwrap();
        let cells = layout.decode_cdr(&data).unwrap();
        let names = layout.column_names();
        let get = |n: &str| &cells[names.iter().position(|c| c == n).unwrap()];
        assert_eq!(get("t_s"), &Cell::F64(3.000001));
        assert_eq!(get("qd5"), &Cell::F32(1.0 / 3.0));
        assert_eq!(get("fault"), &Cell::Str("following-error".into()));
        assert!(data.len() < theirs.len() * 2 / 3, "{} bytes", data.len());
    }

    #[test]
    fn unsupported_shapes_are_refused_by_name() {
        #[derive(serde::Serialize)]
        struct Bad {
            ok: f64,
            list: Vec<f64>,
        }
        let err = Layout::of(&Bad {
            ok: 1.0,
            list: vec![],
        })
        .unwrap_err();
        assert!(err.0.contains("field list"), "{err}");
        assert!(Layout::from_ros2msg("float64 a\nfloat128 b\n")
            .unwrap_err()
            .0
            .contains("line 2"));
    }

    #[test]
    fn csv_rows_match_the_columns() {
        let mut r = TickRecord {
            state: "holding",
            ..TickRecord::default()
        };
        r.tau[1] = 0.1 + 0.2;
        let mut out = Vec::new();
        write_csv_row(&mut out, &r).unwrap();
        let line = String::from_utf8(out).unwrap();
        let values: Vec<&str> = line.trim_end().split(',').collect();
        let names = Layout::of(&r).unwrap().column_names();
        assert_eq!(values.len(), names.len());
        let tau2 = names.iter().position(|c| c == "tau2").unwrap();
        assert_eq!(values[tau2].parse::<f64>().unwrap(), 0.1 + 0.2);
        assert_eq!(values[2], "holding");
    }
}
