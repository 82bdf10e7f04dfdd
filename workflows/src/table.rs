//! Tables written as CSV through the `csv` crate (a field that needs quoting is quoted),
//! one header and a row of already formatted fields per record.

use crate::{Error, Result};

/// The CSV text of `header` and `rows`.
pub(crate) fn csv_text(
    header: &[&str],
    rows: impl IntoIterator<Item = Vec<String>>,
) -> Result<String> {
    let bad = |e: csv::Error| Error::Request(format!("cannot write the table as CSV: {e}"));
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header).map_err(bad)?;
    for row in rows {
        w.write_record(&row).map_err(bad)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| Error::Request(format!("cannot write the table as CSV: {e}")))?;
    String::from_utf8(bytes).map_err(|e| Error::Request(format!("the CSV is not text: {e}")))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_field_with_a_comma_is_quoted_and_numbers_are_as_formatted() {
        let t = csv_text(
            &["setting", "x"],
            [vec!["a,b".to_string(), format!("{:.2}", 1.0)]],
        )
        .unwrap();
        assert_eq!(t, "setting,x\n\"a,b\",1.00\n");
    }
}
