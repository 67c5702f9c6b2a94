//! Columnar tables and their Parquet encoding.
//!
//! Stages hand the engine plain [`Table`]s; only this module knows about
//! Arrow and Parquet. Files are written deterministically (fixed writer
//! properties, no timestamps), so the same table and metadata give the same
//! bytes, and every file carries its provenance as key-value metadata.

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow_array::{
    Array, ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt32Array,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

/// One column of a table.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    F64(Vec<f64>),
    I64(Vec<i64>),
    U32(Vec<u32>),
    Bool(Vec<bool>),
    Str(Vec<String>),
}

impl Column {
    pub fn len(&self) -> usize {
        match self {
            Column::F64(v) => v.len(),
            Column::I64(v) => v.len(),
            Column::U32(v) => v.len(),
            Column::Bool(v) => v.len(),
            Column::Str(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn type_name(&self) -> &'static str {
        match self {
            Column::F64(_) => "f64",
            Column::I64(_) => "i64",
            Column::U32(_) => "u32",
            Column::Bool(_) => "bool",
            Column::Str(_) => "string",
        }
    }
}

/// A named set of equal-length columns.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Table {
    pub columns: Vec<(String, Column)>,
}

#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: parquet: {source}")]
    Parquet {
        path: String,
        source: parquet::errors::ParquetError,
    },
    #[error("{path}: arrow: {source}")]
    Arrow {
        path: String,
        source: arrow_schema::ArrowError,
    },
    #[error("{path}: column `{column}` is missing (columns present: {present})")]
    MissingColumn {
        path: String,
        column: String,
        present: String,
    },
    #[error("{path}: column `{column}` has type {found}, expected {expected}")]
    ColumnType {
        path: String,
        column: String,
        found: String,
        expected: &'static str,
    },
    #[error("table columns have different lengths (`{column}` has {len}, expected {expected})")]
    Ragged {
        column: String,
        len: usize,
        expected: usize,
    },
}

impl Table {
    pub fn new() -> Self {
        Self::default()
    }
    /// Builder-style column append.
    pub fn with(mut self, name: &str, column: Column) -> Self {
        self.columns.push((name.to_string(), column));
        self
    }
    pub fn push(&mut self, name: &str, column: Column) {
        self.columns.push((name.to_string(), column));
    }
    /// blake3 of the table's data alone (column names, types and values,
    /// bit-exact), independent of the provenance metadata: the content hash
    /// that downstream keys use, so a rerun whose data comes back identical
    /// stops the cascade (early cutoff).
    pub fn content_hash(&self) -> String {
        let mut h = blake3::Hasher::new();
        h.update(b"bpmcal-table/1\n");
        for (name, c) in &self.columns {
            h.update(&(name.len() as u64).to_le_bytes());
            h.update(name.as_bytes());
            h.update(c.type_name().as_bytes());
            h.update(&(c.len() as u64).to_le_bytes());
            match c {
                Column::F64(v) => v.iter().for_each(|x| {
                    h.update(&x.to_bits().to_le_bytes());
                }),
                Column::I64(v) => v.iter().for_each(|x| {
                    h.update(&x.to_le_bytes());
                }),
                Column::U32(v) => v.iter().for_each(|x| {
                    h.update(&x.to_le_bytes());
                }),
                Column::Bool(v) => v.iter().for_each(|&x| {
                    h.update(&[x as u8]);
                }),
                Column::Str(v) => v.iter().for_each(|x| {
                    h.update(&(x.len() as u64).to_le_bytes());
                    h.update(x.as_bytes());
                }),
            }
        }
        h.finalize().to_hex().to_string()
    }

    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |(_, c)| c.len())
    }
    pub fn column(&self, name: &str) -> Option<&Column> {
        self.columns.iter().find(|(n, _)| n == name).map(|(_, c)| c)
    }
    fn missing(&self, path: &str, name: &str) -> TableError {
        TableError::MissingColumn {
            path: path.to_string(),
            column: name.to_string(),
            present: self
                .columns
                .iter()
                .map(|(n, _)| n.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        }
    }
    /// Column as f64 (integer columns are converted).
    pub fn f64s(&self, path: &str, name: &str) -> Result<Vec<f64>, TableError> {
        match self.column(name) {
            Some(Column::F64(v)) => Ok(v.clone()),
            Some(Column::I64(v)) => Ok(v.iter().map(|&x| x as f64).collect()),
            Some(Column::U32(v)) => Ok(v.iter().map(|&x| x as f64).collect()),
            Some(c) => Err(TableError::ColumnType {
                path: path.into(),
                column: name.into(),
                found: c.type_name().into(),
                expected: "f64",
            }),
            None => Err(self.missing(path, name)),
        }
    }
    pub fn u32s(&self, path: &str, name: &str) -> Result<Vec<u32>, TableError> {
        match self.column(name) {
            Some(Column::U32(v)) => Ok(v.clone()),
            Some(Column::I64(v)) => Ok(v.iter().map(|&x| x as u32).collect()),
            Some(c) => Err(TableError::ColumnType {
                path: path.into(),
                column: name.into(),
                found: c.type_name().into(),
                expected: "u32",
            }),
            None => Err(self.missing(path, name)),
        }
    }
    pub fn bools(&self, path: &str, name: &str) -> Result<Vec<bool>, TableError> {
        match self.column(name) {
            Some(Column::Bool(v)) => Ok(v.clone()),
            Some(c) => Err(TableError::ColumnType {
                path: path.into(),
                column: name.into(),
                found: c.type_name().into(),
                expected: "bool",
            }),
            None => Err(self.missing(path, name)),
        }
    }
    pub fn strs(&self, path: &str, name: &str) -> Result<Vec<String>, TableError> {
        match self.column(name) {
            Some(Column::Str(v)) => Ok(v.clone()),
            Some(c) => Err(TableError::ColumnType {
                path: path.into(),
                column: name.into(),
                found: c.type_name().into(),
                expected: "string",
            }),
            None => Err(self.missing(path, name)),
        }
    }

    fn check(&self) -> Result<(), TableError> {
        let n = self.rows();
        for (name, c) in &self.columns {
            if c.len() != n {
                return Err(TableError::Ragged {
                    column: name.clone(),
                    len: c.len(),
                    expected: n,
                });
            }
        }
        Ok(())
    }

    fn to_batch(
        &self,
        path: &str,
        metadata: &[(String, String)],
    ) -> Result<RecordBatch, TableError> {
        self.check()?;
        let mut fields = Vec::with_capacity(self.columns.len());
        let mut arrays: Vec<ArrayRef> = Vec::with_capacity(self.columns.len());
        for (name, c) in &self.columns {
            let (dt, arr): (DataType, ArrayRef) = match c {
                Column::F64(v) => (DataType::Float64, Arc::new(Float64Array::from(v.clone()))),
                Column::I64(v) => (DataType::Int64, Arc::new(Int64Array::from(v.clone()))),
                Column::U32(v) => (DataType::UInt32, Arc::new(UInt32Array::from(v.clone()))),
                Column::Bool(v) => (DataType::Boolean, Arc::new(BooleanArray::from(v.clone()))),
                Column::Str(v) => (DataType::Utf8, Arc::new(StringArray::from(v.clone()))),
            };
            fields.push(Field::new(name, dt, false));
            arrays.push(arr);
        }
        let schema = Arc::new(
            Schema::new(fields).with_metadata(
                metadata
                    .iter()
                    .cloned()
                    .collect::<std::collections::HashMap<String, String>>(),
            ),
        );
        RecordBatch::try_new(schema, arrays).map_err(|source| TableError::Arrow {
            path: path.into(),
            source,
        })
    }
}

/// Write `table` to `path` as Parquet with the given key-value metadata
/// (written in the order given). Deterministic: same input, same bytes.
pub fn write_parquet(
    path: &Path,
    table: &Table,
    metadata: &[(String, String)],
) -> Result<(), TableError> {
    let p = path.display().to_string();
    let batch = table.to_batch(&p, metadata)?;
    let kv: Vec<KeyValue> = metadata
        .iter()
        .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
        .collect();
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_key_value_metadata(Some(kv))
        .build();
    let file = File::create(path).map_err(|source| TableError::Io {
        path: p.clone(),
        source,
    })?;
    let mut w = ArrowWriter::try_new(file, batch.schema(), Some(props)).map_err(|source| {
        TableError::Parquet {
            path: p.clone(),
            source,
        }
    })?;
    w.write(&batch).map_err(|source| TableError::Parquet {
        path: p.clone(),
        source,
    })?;
    let file = w.into_inner().map_err(|source| TableError::Parquet {
        path: p.clone(),
        source,
    })?;
    file.sync_all()
        .map_err(|source| TableError::Io { path: p, source })?;
    Ok(())
}

/// Key-value metadata of a Parquet file.
pub fn read_parquet_metadata(path: &Path) -> Result<Vec<(String, String)>, TableError> {
    let p = path.display().to_string();
    let file = File::open(path).map_err(|source| TableError::Io {
        path: p.clone(),
        source,
    })?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|source| TableError::Parquet { path: p, source })?;
    Ok(kv_of(&builder))
}

fn kv_of<T>(
    builder: &parquet::arrow::arrow_reader::ArrowReaderBuilder<T>,
) -> Vec<(String, String)> {
    let mut kv: Vec<(String, String)> = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .map(|kv| {
            kv.iter()
                .filter(|e| e.key != "ARROW:schema")
                .map(|e| (e.key.clone(), e.value.clone().unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default();
    kv.sort();
    kv.dedup();
    kv
}

/// Read a Parquet file into a [`Table`] plus its key-value metadata.
pub fn read_parquet(path: &Path) -> Result<(Table, Vec<(String, String)>), TableError> {
    let p = path.display().to_string();
    let file = File::open(path).map_err(|source| TableError::Io {
        path: p.clone(),
        source,
    })?;
    let builder =
        ParquetRecordBatchReaderBuilder::try_new(file).map_err(|source| TableError::Parquet {
            path: p.clone(),
            source,
        })?;
    let kv = kv_of(&builder);
    let schema = builder.schema().clone();
    let reader = builder.build().map_err(|source| TableError::Parquet {
        path: p.clone(),
        source,
    })?;
    let mut cols: Vec<(String, Column)> = schema
        .fields()
        .iter()
        .map(|f| {
            let c = match f.data_type() {
                DataType::Float64 | DataType::Float32 => Column::F64(vec![]),
                DataType::Int64 | DataType::Int32 | DataType::UInt64 => Column::I64(vec![]),
                DataType::UInt32 => Column::U32(vec![]),
                DataType::Boolean => Column::Bool(vec![]),
                _ => Column::Str(vec![]),
            };
            (f.name().clone(), c)
        })
        .collect();
    for batch in reader {
        let batch = batch.map_err(|source| TableError::Arrow {
            path: p.clone(),
            source,
        })?;
        for (k, (name, col)) in cols.iter_mut().enumerate() {
            let a = batch.column(k);
            append(col, a.as_ref()).map_err(|found| TableError::ColumnType {
                path: p.clone(),
                column: name.clone(),
                found,
                expected: "f64, i64, u32, bool or utf8",
            })?;
        }
    }
    Ok((Table { columns: cols }, kv))
}

fn append(col: &mut Column, a: &dyn Array) -> Result<(), String> {
    use arrow_array::cast::AsArray;
    use arrow_array::types::{
        Float32Type, Float64Type, Int32Type, Int64Type, UInt32Type, UInt64Type,
    };
    let null = |i: usize| a.is_null(i);
    match (col, a.data_type()) {
        (Column::F64(v), DataType::Float64) => {
            let x = a.as_primitive::<Float64Type>();
            v.extend((0..x.len()).map(|i| if null(i) { f64::NAN } else { x.value(i) }))
        }
        (Column::F64(v), DataType::Float32) => {
            let x = a.as_primitive::<Float32Type>();
            v.extend((0..x.len()).map(|i| if null(i) { f64::NAN } else { x.value(i) as f64 }))
        }
        (Column::I64(v), DataType::Int64) => {
            v.extend(a.as_primitive::<Int64Type>().values().iter().copied())
        }
        (Column::I64(v), DataType::Int32) => v.extend(
            a.as_primitive::<Int32Type>()
                .values()
                .iter()
                .map(|&x| x as i64),
        ),
        (Column::I64(v), DataType::UInt64) => v.extend(
            a.as_primitive::<UInt64Type>()
                .values()
                .iter()
                .map(|&x| x as i64),
        ),
        (Column::U32(v), DataType::UInt32) => {
            v.extend(a.as_primitive::<UInt32Type>().values().iter().copied())
        }
        (Column::Bool(v), DataType::Boolean) => {
            let x = a.as_boolean();
            v.extend((0..x.len()).map(|i| x.value(i)))
        }
        (Column::Str(v), DataType::Utf8) => {
            let x = a.as_string::<i32>();
            v.extend((0..x.len()).map(|i| x.value(i).to_string()))
        }
        (_, dt) => return Err(format!("{dt}")),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roundtrip_and_deterministic_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let t = Table::new()
            .with("x", Column::F64(vec![1.0, 2.5]))
            .with("id", Column::U32(vec![0, 1]))
            .with("b", Column::Bool(vec![true, false]))
            .with("s", Column::Str(vec!["a".into(), "b".into()]));
        let md = vec![("bpmcal.stage".to_string(), "packing".to_string())];
        let p1 = dir.path().join("a.parquet");
        let p2 = dir.path().join("b.parquet");
        write_parquet(&p1, &t, &md).unwrap();
        write_parquet(&p2, &t, &md).unwrap();
        assert_eq!(std::fs::read(&p1).unwrap(), std::fs::read(&p2).unwrap());
        let (back, kv) = read_parquet(&p1).unwrap();
        assert_eq!(back, t);
        assert_eq!(kv, md);
    }
}
