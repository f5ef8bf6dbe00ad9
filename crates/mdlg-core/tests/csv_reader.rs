//! The trajectory CSV reader: every malformed input gets its own typed error.

use mdlg_core::{read_csv, write_csv, CsvError};
use proptest::prelude::*;

fn read(s: &str) -> Result<mdlg_core::Trajectory, CsvError> {
    read_csv(s.as_bytes())
}

#[test]
fn reads_a_well_formed_file() {
    let tr = read("t,q1,q2\n0,0.1,0.2\n0.001, 0.11 ,0.21\n\n# comment\n0.002,0.12,0.22\n").unwrap();
    assert_eq!(tr.joints(), 2);
    assert_eq!(tr.len(), 3);
    assert_eq!(tr.joint(1)[1], 0.21);
    // Whitespace around header names and fields, tabs and CRLF line ends.
    let tr = read(" t ,\tQ1\r\n0,\t1.5 \r\n0.5, 2\r\n1 ,3\r\n").unwrap();
    assert_eq!(tr.times(), &[0.0, 0.5, 1.0]);
    assert_eq!(tr.joint(0), &[1.5, 2.0, 3.0]);
}

#[test]
fn each_malformation_has_its_error() {
    assert!(matches!(read(""), Err(CsvError::MissingHeader)));
    assert!(matches!(
        read("time,q1\n"),
        Err(CsvError::BadHeader { column: 1, .. })
    ));
    assert!(matches!(
        read("t,q1,q3\n"),
        Err(CsvError::BadHeader { column: 3, .. })
    ));
    assert!(matches!(read("t\n0\n1\n2\n"), Err(CsvError::NoJoints)));
    assert!(matches!(
        read("t,q1\n0,1\n1,2,3\n"),
        Err(CsvError::ColumnCount {
            line: 3,
            expected: 2,
            found: 3
        })
    ));
    assert!(matches!(
        read("t,q1,q2\n0,1\n"),
        Err(CsvError::ColumnCount {
            line: 2,
            expected: 3,
            found: 2
        })
    ));
    assert!(matches!(
        read("t,q1\n0,1\n1,abc\n"),
        Err(CsvError::NotANumber {
            line: 3,
            column: 2,
            ..
        })
    ));
    assert!(matches!(
        read("t,q1\n0,NaN\n"),
        Err(CsvError::NonFinite { line: 2, column: 2 })
    ));
    assert!(matches!(
        read("t,q1\ninf,0\n"),
        Err(CsvError::NonFinite { line: 2, column: 1 })
    ));
    assert!(matches!(
        read("t,q1\n0,0\n1,0\n1,0\n"),
        Err(CsvError::TimeNotIncreasing { line: 4, .. })
    ));
    assert!(matches!(
        read("t,q1\n0,0\n1,0\n"),
        Err(CsvError::TooFewSamples { found: 2 })
    ));
    assert!(read("t,q1\n0,0\n\u{0}\u{ff}").is_err());
    // Bytes that are not UTF-8 in a field: a malformed line, named.
    let bytes: &[u8] = b"t,q1\n0,0\n1,\xff\xfe\n2,0\n";
    assert!(matches!(
        read_csv(bytes),
        Err(CsvError::Malformed { line: 3, .. })
    ));
}

#[test]
fn the_paper_data_reads() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/paper/PVT5.csv");
    let tr = mdlg_core::read_csv_file(path).unwrap();
    assert_eq!((tr.joints(), tr.len()), (6, 519));
    assert!((tr.duration() - 12.95).abs() < 1e-3);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]
    /// Arbitrary bytes never panic the reader.
    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        let _ = read_csv(&bytes[..]);
    }

    /// A valid file with one byte replaced reads or fails with an error, never a panic.
    #[test]
    fn mutated_files_never_panic(pos in 0usize..60, byte in any::<u8>()) {
        let mut s = b"t,q1,q2\n0,0.1,0.2\n0.001,0.11,0.21\n0.002,0.12,0.22\n".to_vec();
        let i = pos % s.len();
        s[i] = byte;
        let _ = read_csv(&s[..]);
    }

    /// Writing and reading back gives the same values, bit for bit.
    #[test]
    fn write_then_read_round_trips(q in prop::collection::vec(-10.0f64..10.0, 3..40)) {
        let t: Vec<f64> = (0..q.len()).map(|k| k as f64 * 0.001).collect();
        let tr = mdlg_core::Trajectory::new(t, vec![q.clone(), q]).unwrap();
        let mut buf = Vec::new();
        write_csv(&tr, &mut buf).unwrap();
        prop_assert_eq!(read_csv(&buf[..]).unwrap(), tr);
    }
}
