//! [`Table`] ↔ Parquet (ZSTD), with the table's metadata in both the Parquet footer and the Arrow
//! schema (pyarrow's `read_schema(p).metadata` shows the latter, `read_metadata(p).metadata` the
//! former).
//!
//! Types: `F64` ↔ Float64, `I64` ↔ Int64, `Str` ↔ Utf8 (pandas: float64, int64, str). Readers
//! validate everything and return errors; a panic inside the parquet crate on a malformed file is
//! caught and turned into an error too, so a corrupt file can never abort a study.
use crate::table::{Column, Table};
use arrow_array::{Array, ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::arrow_writer::ArrowWriterOptions;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::Arc;

/// Storage errors, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not a valid granstudy Parquet table: {msg}")]
    Invalid { path: String, msg: String },
}

fn invalid(path: &Path, msg: impl std::fmt::Display) -> StoreError {
    StoreError::Invalid {
        path: path.display().to_string(),
        msg: msg.to_string(),
    }
}

/// Write `table` to `path` (overwrites).
pub fn write_table(table: &Table, path: &Path) -> Result<(), StoreError> {
    let mut fields = Vec::new();
    let mut arrays: Vec<ArrayRef> = Vec::new();
    for (name, col) in table.columns() {
        let (dt, arr): (DataType, ArrayRef) = match col {
            Column::F64(v) => (DataType::Float64, Arc::new(Float64Array::from(v.clone()))),
            Column::I64(v) => (DataType::Int64, Arc::new(Int64Array::from(v.clone()))),
            Column::Str(v) => (DataType::Utf8, Arc::new(StringArray::from(v.clone()))),
        };
        fields.push(Field::new(name, dt, false));
        arrays.push(arr);
    }
    let meta: HashMap<String, String> = table.metadata.clone().into_iter().collect();
    let schema = Arc::new(Schema::new(fields).with_metadata(meta));
    let batch = if arrays.is_empty() {
        RecordBatch::new_empty(schema.clone())
    } else {
        RecordBatch::try_new(schema.clone(), arrays).map_err(|e| invalid(path, e))?
    };
    let kv: Vec<KeyValue> = table
        .metadata
        .iter()
        .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
        .collect();
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(
            ZstdLevel::try_new(3).map_err(|e| invalid(path, e))?,
        ))
        .set_key_value_metadata(Some(kv))
        .build();
    let file = std::fs::File::create(path).map_err(|source| StoreError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let mut w = ArrowWriter::try_new_with_options(
        file,
        schema,
        ArrowWriterOptions::new().with_properties(props),
    )
    .map_err(|e| invalid(path, e))?;
    w.write(&batch).map_err(|e| invalid(path, e))?;
    let f = w.into_inner().map_err(|e| invalid(path, e))?;
    f.sync_all().map_err(|source| StoreError::Io {
        path: path.display().to_string(),
        source,
    })?;
    Ok(())
}

/// Read a table written by [`write_table`] (or any Parquet file with Float64/Int64/Utf8 columns).
pub fn read_table(path: &Path) -> Result<Table, StoreError> {
    let p = path.to_path_buf();
    match std::panic::catch_unwind(move || read_inner(&p)) {
        Ok(r) => r,
        Err(_) => Err(invalid(
            path,
            "the Parquet reader failed on this file (corrupt?)",
        )),
    }
}

fn read_inner(path: &Path) -> Result<Table, StoreError> {
    let file = std::fs::File::open(path).map_err(|source| StoreError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| invalid(path, e))?;
    let mut metadata = BTreeMap::new();
    if let Some(kv) = builder.metadata().file_metadata().key_value_metadata() {
        for e in kv {
            if e.key == "ARROW:schema" {
                continue;
            }
            metadata.insert(e.key.clone(), e.value.clone().unwrap_or_default());
        }
    }
    let schema = builder.schema().clone();
    let n_rows = builder.metadata().file_metadata().num_rows();
    if n_rows < 0 {
        return Err(invalid(path, "negative row count"));
    }
    let reader = builder.build().map_err(|e| invalid(path, e))?;
    let mut cols: Vec<Column> = schema
        .fields()
        .iter()
        .map(|f| match f.data_type() {
            DataType::Float64 => Ok(Column::F64(Vec::new())),
            DataType::Int64 => Ok(Column::I64(Vec::new())),
            DataType::Utf8 => Ok(Column::Str(Vec::new())),
            other => Err(invalid(
                path,
                format!("column `{}` has unsupported type {other}", f.name()),
            )),
        })
        .collect::<Result<_, _>>()?;
    for batch in reader {
        let batch = batch.map_err(|e| invalid(path, e))?;
        for (i, col) in cols.iter_mut().enumerate() {
            let a = batch.column(i);
            if a.null_count() > 0 {
                return Err(invalid(
                    path,
                    format!("column `{}` has nulls", schema.field(i).name()),
                ));
            }
            let bad = || {
                invalid(
                    path,
                    format!("column `{}` changed type", schema.field(i).name()),
                )
            };
            match col {
                Column::F64(v) => v.extend_from_slice(
                    a.as_any()
                        .downcast_ref::<Float64Array>()
                        .ok_or_else(bad)?
                        .values(),
                ),
                Column::I64(v) => v.extend_from_slice(
                    a.as_any()
                        .downcast_ref::<Int64Array>()
                        .ok_or_else(bad)?
                        .values(),
                ),
                Column::Str(v) => {
                    let s = a.as_any().downcast_ref::<StringArray>().ok_or_else(bad)?;
                    v.extend(s.iter().map(|x| x.unwrap_or_default().to_string()));
                }
            }
        }
    }
    let mut t = Table::new();
    for (f, c) in schema.fields().iter().zip(cols) {
        if c.len() as i64 != n_rows {
            return Err(invalid(
                path,
                format!(
                    "column `{}` has {} rows, the footer says {n_rows}",
                    f.name(),
                    c.len()
                ),
            ));
        }
        t.push(f.name().clone(), c).map_err(|e| invalid(path, e))?;
    }
    t.metadata = metadata;
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Table {
        let mut t = Table::new();
        t.push_f64("y", vec![0.5, 1.5, 2.5]).unwrap();
        t.push_i64("block", vec![0, 1, 2]).unwrap();
        t.push_str("bc", vec!["BC1".into(), "BC2".into(), "BC1".into()])
            .unwrap();
        t.metadata.insert("key".into(), "abc".into());
        t
    }

    #[test]
    fn round_trip_keeps_columns_types_metadata() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("t.parquet");
        let t = sample();
        write_table(&t, &p).unwrap();
        let r = read_table(&p).unwrap();
        assert_eq!(r, t);
    }

    #[test]
    fn truncated_and_flipped_files_are_errors() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("t.parquet");
        write_table(&sample(), &p).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        for cut in [0, 4, bytes.len() / 2, bytes.len() - 1] {
            std::fs::write(&p, &bytes[..cut]).unwrap();
            assert!(read_table(&p).is_err(), "truncated at {cut} must fail");
        }
        // Flipping bits may or may not give a readable file; it must never panic out.
        for i in (0..bytes.len()).step_by(7) {
            let mut b = bytes.clone();
            b[i] ^= 0x5a;
            std::fs::write(&p, &b).unwrap();
            let _ = read_table(&p);
        }
    }
}
