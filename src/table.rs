//! A small column-oriented table: the one data shape that flows from measurement to storage to the
//! report. Columns are named, typed and of equal length; Parquet files map one-to-one onto it.
use std::collections::BTreeMap;

/// One typed column.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    F64(Vec<f64>),
    I64(Vec<i64>),
    Str(Vec<String>),
}

impl Column {
    pub fn len(&self) -> usize {
        match self {
            Column::F64(v) => v.len(),
            Column::I64(v) => v.len(),
            Column::Str(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn empty_like(&self) -> Column {
        match self {
            Column::F64(_) => Column::F64(Vec::new()),
            Column::I64(_) => Column::I64(Vec::new()),
            Column::Str(_) => Column::Str(Vec::new()),
        }
    }
}

/// Errors from building or combining tables.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TableError {
    #[error("column `{name}` has {got} rows, the table has {want}")]
    Length {
        name: String,
        got: usize,
        want: usize,
    },
    #[error("column `{0}` appears twice")]
    Duplicate(String),
    #[error("tables to concatenate differ: {0}")]
    Mismatch(String),
}

/// Named columns of equal length, in insertion order, plus string metadata (units, spec, key…).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Table {
    names: Vec<String>,
    columns: Vec<Column>,
    /// Free-form key/value metadata, written to the Parquet footer and Arrow schema.
    pub metadata: BTreeMap<String, String>,
}

impl Table {
    pub fn new() -> Self {
        Self::default()
    }
    /// Number of rows (0 for a table without columns).
    pub fn n_rows(&self) -> usize {
        self.columns.first().map_or(0, Column::len)
    }
    pub fn n_cols(&self) -> usize {
        self.columns.len()
    }
    pub fn names(&self) -> &[String] {
        &self.names
    }
    pub fn columns(&self) -> impl Iterator<Item = (&str, &Column)> {
        self.names
            .iter()
            .map(String::as_str)
            .zip(self.columns.iter())
    }
    /// Append a column; its length must match the table's (any length for the first column).
    pub fn push(&mut self, name: impl Into<String>, col: Column) -> Result<(), TableError> {
        let name = name.into();
        if self.names.contains(&name) {
            return Err(TableError::Duplicate(name));
        }
        if !self.columns.is_empty() && col.len() != self.n_rows() {
            return Err(TableError::Length {
                name,
                got: col.len(),
                want: self.n_rows(),
            });
        }
        self.names.push(name);
        self.columns.push(col);
        Ok(())
    }
    pub fn push_f64(&mut self, name: impl Into<String>, v: Vec<f64>) -> Result<(), TableError> {
        self.push(name, Column::F64(v))
    }
    pub fn push_i64(&mut self, name: impl Into<String>, v: Vec<i64>) -> Result<(), TableError> {
        self.push(name, Column::I64(v))
    }
    pub fn push_str(&mut self, name: impl Into<String>, v: Vec<String>) -> Result<(), TableError> {
        self.push(name, Column::Str(v))
    }
    pub fn get(&self, name: &str) -> Option<&Column> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| &self.columns[i])
    }
    pub fn f64(&self, name: &str) -> Option<&[f64]> {
        match self.get(name)? {
            Column::F64(v) => Some(v),
            _ => None,
        }
    }
    pub fn i64(&self, name: &str) -> Option<&[i64]> {
        match self.get(name)? {
            Column::I64(v) => Some(v),
            _ => None,
        }
    }
    pub fn str(&self, name: &str) -> Option<&[String]> {
        match self.get(name)? {
            Column::Str(v) => Some(v),
            _ => None,
        }
    }
    /// Prepend constant columns (e.g. the grid coordinates of a run) to every row.
    pub fn with_constant_columns(&self, consts: &[(&str, Column)]) -> Result<Table, TableError> {
        let n = self.n_rows();
        let mut out = Table {
            metadata: self.metadata.clone(),
            ..Table::default()
        };
        for (name, c) in consts {
            let col = match c {
                Column::F64(v) => Column::F64(vec![v[0]; n]),
                Column::I64(v) => Column::I64(vec![v[0]; n]),
                Column::Str(v) => Column::Str(vec![v[0].clone(); n]),
            };
            out.push(*name, col)?;
        }
        for (name, c) in self.columns() {
            out.push(name, c.clone())?;
        }
        Ok(out)
    }
    /// Row-wise concatenation of tables with the same column names and types, in order.
    /// Metadata of the first table is kept.
    pub fn concat(tables: &[Table]) -> Result<Table, TableError> {
        let Some(first) = tables.first() else {
            return Ok(Table::new());
        };
        let mut out = Table {
            metadata: first.metadata.clone(),
            ..Table::default()
        };
        for (name, c) in first.columns() {
            out.names.push(name.to_string());
            out.columns.push(c.empty_like());
        }
        for t in tables {
            if t.names != first.names {
                return Err(TableError::Mismatch(format!(
                    "columns {:?} against {:?}",
                    t.names, first.names
                )));
            }
            for (dst, src) in out.columns.iter_mut().zip(&t.columns) {
                match (dst, src) {
                    (Column::F64(d), Column::F64(s)) => d.extend_from_slice(s),
                    (Column::I64(d), Column::I64(s)) => d.extend_from_slice(s),
                    (Column::Str(d), Column::Str(s)) => d.extend(s.iter().cloned()),
                    _ => return Err(TableError::Mismatch("column types differ".into())),
                }
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn push_checks_length_and_duplicates() {
        let mut t = Table::new();
        t.push_f64("y", vec![0.5, 1.5]).unwrap();
        assert!(matches!(
            t.push_f64("nu", vec![0.1]),
            Err(TableError::Length { .. })
        ));
        assert!(matches!(
            t.push_f64("y", vec![0.1, 0.2]),
            Err(TableError::Duplicate(_))
        ));
        assert_eq!(t.n_rows(), 2);
    }

    #[test]
    fn concat_and_constants() {
        let mut a = Table::new();
        a.push_f64("y", vec![0.5, 1.5]).unwrap();
        let a = a
            .with_constant_columns(&[("bc", Column::Str(vec!["BC1".into()]))])
            .unwrap();
        let b = a.clone();
        let c = Table::concat(&[a, b]).unwrap();
        assert_eq!(c.n_rows(), 4);
        assert_eq!(c.str("bc").unwrap()[3], "BC1");
        assert_eq!(c.names(), &["bc".to_string(), "y".to_string()]);
    }
}
