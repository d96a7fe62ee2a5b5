//! A sweep's table: typed columns, rows of cells, and their CSV and Parquet forms.
//!
//! CSV cells print floats as the shortest text that reads back as the same bits, so a table
//! read back from CSV is the table that was written, bit for bit: resuming a sweep and merging
//! shards both go through it. Parquet is written with the `parquet` crate's column writer,
//! Snappy-compressed.

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use parquet::basic::{Compression, LogicalType, Repetition, Type as PhysicalType};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;
use serde::{Deserialize, Serialize};

use crate::report::recording::push_number;

/// A column's type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColType {
    Int,
    Float,
    Bool,
    Str,
}

/// A column: name, type, and whether a cell may be empty.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ColumnSpec {
    pub name: String,
    #[serde(rename = "type")]
    pub ty: ColType,
    pub nullable: bool,
}

impl ColumnSpec {
    pub fn new(name: &str, ty: ColType) -> Self {
        ColumnSpec {
            name: name.to_string(),
            ty,
            nullable: false,
        }
    }
}

/// One cell.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    Null,
    Int(i64),
    Float(f64),
    Bool(bool),
    Str(String),
}

impl Cell {
    /// The cell as a TOML value (for labels and group keys).
    pub fn text(&self) -> String {
        let mut s = String::new();
        match self {
            Cell::Null => {}
            Cell::Int(i) => s = i.to_string(),
            Cell::Float(x) => push_number(&mut s, *x),
            Cell::Bool(b) => s = b.to_string(),
            Cell::Str(t) => s = t.clone(),
        }
        s
    }

    /// A float or integer cell as `f64`.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Cell::Float(x) => Some(*x),
            Cell::Int(i) => Some(*i as f64),
            _ => None,
        }
    }

    /// The cell for a TOML value read from a scenario.
    pub fn of_toml(v: Option<&toml::Value>) -> Cell {
        match v {
            None => Cell::Null,
            Some(toml::Value::Integer(i)) => Cell::Int(*i),
            Some(toml::Value::Float(x)) => Cell::Float(*x),
            Some(toml::Value::Boolean(b)) => Cell::Bool(*b),
            Some(toml::Value::String(s)) => Cell::Str(s.clone()),
            Some(other) => Cell::Str(other.to_string()),
        }
    }

    fn ty(&self) -> Option<ColType> {
        match self {
            Cell::Null => None,
            Cell::Int(_) => Some(ColType::Int),
            Cell::Float(_) => Some(ColType::Float),
            Cell::Bool(_) => Some(ColType::Bool),
            Cell::Str(_) => Some(ColType::Str),
        }
    }
}

/// The column type a TOML value of a scenario field takes.
pub fn col_type_of(v: Option<&toml::Value>) -> ColType {
    match v {
        Some(toml::Value::Integer(_)) => ColType::Int,
        Some(toml::Value::Float(_)) => ColType::Float,
        Some(toml::Value::Boolean(_)) => ColType::Bool,
        _ => ColType::Str,
    }
}

/// A CSV cell: quoted when it holds a comma, a quote or a line break (or is an empty string,
/// which an empty, unquoted cell would read back as a missing value).
fn push_cell(line: &mut String, c: &Cell) {
    match c {
        Cell::Null => {}
        Cell::Str(s) => {
            if s.is_empty() || s.contains([',', '"', '\n', '\r']) {
                line.push('"');
                line.push_str(&s.replace('"', "\"\""));
                line.push('"');
            } else {
                line.push_str(s);
            }
        }
        Cell::Float(x) => push_number(line, *x),
        other => line.push_str(&other.text()),
    }
}

/// The CSV header line (no newline).
pub fn csv_header(cols: &[ColumnSpec]) -> String {
    let names: Vec<Cell> = cols.iter().map(|c| Cell::Str(c.name.clone())).collect();
    csv_line(&names)
}

/// A CSV row (no newline).
pub fn csv_line(row: &[Cell]) -> String {
    let mut line = String::new();
    for (i, c) in row.iter().enumerate() {
        if i > 0 {
            line.push(',');
        }
        push_cell(&mut line, c);
    }
    line
}

/// Split a CSV line into raw fields; `None` marks an unquoted empty field.
fn split_csv(line: &str) -> Result<Vec<Option<String>>, String> {
    let mut out = Vec::new();
    let mut chars = line.chars().peekable();
    loop {
        let mut field = String::new();
        let mut quoted = false;
        if chars.peek() == Some(&'"') {
            quoted = true;
            chars.next();
            loop {
                match chars.next() {
                    Some('"') if chars.peek() == Some(&'"') => {
                        chars.next();
                        field.push('"');
                    }
                    Some('"') => break,
                    Some(c) => field.push(c),
                    None => return Err("an unterminated quoted field".into()),
                }
            }
        }
        while let Some(&c) = chars.peek() {
            if c == ',' {
                break;
            }
            if quoted {
                return Err("text after a closing quote".into());
            }
            field.push(c);
            chars.next();
        }
        out.push(if field.is_empty() && !quoted {
            None
        } else {
            Some(field)
        });
        if chars.next().is_none() {
            return Ok(out);
        }
    }
}

/// Split a CSV header into its column names.
pub fn parse_header(line: &str) -> Result<Vec<String>, String> {
    Ok(split_csv(line)?
        .into_iter()
        .map(Option::unwrap_or_default)
        .collect())
}

/// Read a CSV row of `cols`.
pub fn parse_csv_line(line: &str, cols: &[ColumnSpec]) -> Result<Vec<Cell>, String> {
    let fields = split_csv(line)?;
    if fields.len() != cols.len() {
        return Err(format!(
            "{} fields where the header has {}",
            fields.len(),
            cols.len()
        ));
    }
    fields
        .into_iter()
        .zip(cols)
        .map(|(f, c)| {
            let Some(f) = f else {
                return if c.nullable || c.ty == ColType::Str {
                    Ok(if c.ty == ColType::Str && !c.nullable {
                        Cell::Str(String::new())
                    } else {
                        Cell::Null
                    })
                } else {
                    Err(format!("column {} is empty", c.name))
                };
            };
            let bad = |_| format!("column {}: '{f}' is not a {:?}", c.name, c.ty);
            Ok(match c.ty {
                ColType::Int => Cell::Int(
                    f.parse()
                        .map_err(|e: std::num::ParseIntError| bad(e.to_string()))?,
                ),
                ColType::Float => Cell::Float(
                    f.parse()
                        .map_err(|e: std::num::ParseFloatError| bad(e.to_string()))?,
                ),
                ColType::Bool => Cell::Bool(
                    f.parse()
                        .map_err(|e: std::str::ParseBoolError| bad(e.to_string()))?,
                ),
                ColType::Str => Cell::Str(f),
            })
        })
        .collect()
}

/// Write `rows` of `cols` as one Snappy-compressed Parquet file (one row group).
pub fn write_parquet(path: &Path, cols: &[ColumnSpec], rows: &[Vec<Cell>]) -> Result<(), String> {
    let e = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let schema = parquet_schema(cols).map_err(|x| e(&x))?;
    let file = File::create(path).map_err(|x| e(&x))?;
    let mut w = SerializedFileWriter::new(file, schema, writer_properties()).map_err(|x| e(&x))?;
    write_row_group(&mut w, cols, rows).map_err(|x| e(&x))?;
    w.close().map_err(|x| e(&x))?;
    Ok(())
}

/// Writer properties of every Parquet file written here: Snappy, and our name as the writer.
pub fn writer_properties() -> Arc<WriterProperties> {
    Arc::new(
        WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .set_created_by(format!("chadc-sitl {}", env!("CARGO_PKG_VERSION")))
            .build(),
    )
}

/// The Parquet schema of `cols` (a flat message named `runs`).
pub fn parquet_schema(cols: &[ColumnSpec]) -> parquet::errors::Result<Arc<Type>> {
    let fields = cols
        .iter()
        .map(|c| {
            let (phys, logical) = match c.ty {
                ColType::Int => (PhysicalType::INT64, None),
                ColType::Float => (PhysicalType::DOUBLE, None),
                ColType::Bool => (PhysicalType::BOOLEAN, None),
                ColType::Str => (PhysicalType::BYTE_ARRAY, Some(LogicalType::String)),
            };
            let rep = if c.nullable {
                Repetition::OPTIONAL
            } else {
                Repetition::REQUIRED
            };
            Type::primitive_type_builder(&c.name, phys)
                .with_repetition(rep)
                .with_logical_type(logical)
                .build()
                .map(Arc::new)
        })
        .collect::<parquet::errors::Result<Vec<_>>>()?;
    Ok(Arc::new(
        Type::group_type_builder("runs")
            .with_fields(fields)
            .build()?,
    ))
}

/// Append one row group of `rows` to `w`.
pub fn write_row_group<W: std::io::Write + Send>(
    w: &mut SerializedFileWriter<W>,
    cols: &[ColumnSpec],
    rows: &[Vec<Cell>],
) -> Result<(), String> {
    let mut rg = w.next_row_group().map_err(|e| e.to_string())?;
    let mut i = 0;
    while let Some(mut col) = rg.next_column().map_err(|e| e.to_string())? {
        let spec = cols.get(i).ok_or("more Parquet columns than specs")?;
        let cells = rows.iter().map(|r| &r[i]);
        for c in cells.clone() {
            if c.ty().is_some_and(|t| t != spec.ty) || (!spec.nullable && *c == Cell::Null) {
                return Err(format!("column {}: a {c:?} cell", spec.name));
            }
        }
        let defs: Vec<i16> = cells.clone().map(|c| i16::from(*c != Cell::Null)).collect();
        let defs = spec.nullable.then_some(defs.as_slice());
        let r = match spec.ty {
            ColType::Int => {
                let v: Vec<i64> = cells
                    .filter_map(|c| match c {
                        Cell::Int(x) => Some(*x),
                        _ => None,
                    })
                    .collect();
                col.typed::<Int64Type>().write_batch(&v, defs, None)
            }
            ColType::Float => {
                let v: Vec<f64> = cells.filter_map(Cell::as_f64).collect();
                col.typed::<DoubleType>().write_batch(&v, defs, None)
            }
            ColType::Bool => {
                let v: Vec<bool> = cells
                    .filter_map(|c| match c {
                        Cell::Bool(b) => Some(*b),
                        _ => None,
                    })
                    .collect();
                col.typed::<BoolType>().write_batch(&v, defs, None)
            }
            ColType::Str => {
                let v: Vec<ByteArray> = cells
                    .filter_map(|c| match c {
                        Cell::Str(s) => Some(ByteArray::from(s.as_str())),
                        _ => None,
                    })
                    .collect();
                col.typed::<ByteArrayType>().write_batch(&v, defs, None)
            }
        };
        r.map_err(|e| format!("column {}: {e}", spec.name))?;
        col.close().map_err(|e| e.to_string())?;
        i += 1;
    }
    rg.close().map_err(|e| e.to_string())?;
    Ok(())
}

/// Read a flat Parquet file back: its column names and rows (for tests and checks).
pub fn read_parquet(path: &Path) -> Result<(Vec<String>, Vec<Vec<Cell>>), String> {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::Field;
    let e = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let file = File::open(path).map_err(|x| e(&x))?;
    let reader = SerializedFileReader::new(file).map_err(|x| e(&x))?;
    let names: Vec<String> = reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.name().to_string())
        .collect();
    let mut rows = Vec::new();
    for row in reader.get_row_iter(None).map_err(|x| e(&x))? {
        let row = row.map_err(|x| e(&x))?;
        rows.push(
            row.get_column_iter()
                .map(|(_, f)| match f {
                    Field::Null => Cell::Null,
                    Field::Bool(b) => Cell::Bool(*b),
                    Field::Long(i) => Cell::Int(*i),
                    Field::Double(x) => Cell::Float(*x),
                    Field::Str(s) => Cell::Str(s.clone()),
                    other => Cell::Str(other.to_string()),
                })
                .collect(),
        );
    }
    Ok((names, rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cols() -> Vec<ColumnSpec> {
        vec![
            ColumnSpec::new("run", ColType::Int),
            ColumnSpec::new("case", ColType::Str),
            ColumnSpec {
                nullable: true,
                ..ColumnSpec::new("controller.chadc.k_ps", ColType::Float)
            },
            ColumnSpec::new("ok", ColType::Bool),
            ColumnSpec::new("max_pos_error_norm_m", ColType::Float),
        ]
    }

    fn rows() -> Vec<Vec<Cell>> {
        vec![
            vec![
                Cell::Int(0),
                Cell::Str("chadc-sat, \"k_ps\" halved".into()),
                Cell::Float(40.0),
                Cell::Bool(true),
                Cell::Float(0.1 + 0.2),
            ],
            vec![
                Cell::Int(1),
                Cell::Str(String::new()),
                Cell::Null,
                Cell::Bool(false),
                Cell::Float(f64::INFINITY),
            ],
        ]
    }

    #[test]
    fn csv_rows_read_back_bit_for_bit() {
        let cols = cols();
        for row in rows() {
            let line = csv_line(&row);
            assert_eq!(parse_csv_line(&line, &cols).unwrap(), row, "{line}");
        }
        assert_eq!(
            parse_header(&csv_header(&cols)).unwrap(),
            cols.iter().map(|c| c.name.clone()).collect::<Vec<_>>()
        );
        assert!(parse_csv_line("1,x", &cols).is_err());
        assert!(parse_csv_line("x,a,1,true,1", &cols).is_err());
        assert!(parse_csv_line("1,\"a,1,true,1", &cols).is_err());
    }

    #[test]
    fn parquet_holds_the_same_typed_rows() {
        let dir = std::env::temp_dir().join(format!("chadc-table-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.parquet");
        write_parquet(&path, &cols(), &rows()).unwrap();
        let (names, back) = read_parquet(&path).unwrap();
        assert_eq!(names[2], "controller.chadc.k_ps");
        assert_eq!(back, rows());
        let bad = vec![vec![
            Cell::Str("x".into()),
            Cell::Str("a".into()),
            Cell::Null,
            Cell::Bool(true),
            Cell::Float(1.0),
        ]];
        assert!(write_parquet(&path, &cols(), &bad).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
