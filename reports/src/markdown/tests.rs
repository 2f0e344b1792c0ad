//! The report text on small hand-made metrics.

use super::*;

#[test]
fn numbers_cells_and_names_are_formatted_as_documented() {
    assert_eq!(num(15.34), "15.3");
    assert_eq!(num(15.35000001), "15.4");
    assert_eq!(num(-0.04), "0.0");
    assert_eq!(num(f64::NAN), "NaN");
    assert_eq!(
        cell(
            15.3,
            Some(Interval {
                lo: 14.06,
                hi: 16.44
            })
        ),
        "15.3 [14.1, 16.4]"
    );
    assert_eq!(cell(2.0, None), "2.0");
    assert_eq!(p_text(0.0004), "< 0.001");
    assert_eq!(p_text(0.0123), "0.012");
    assert_eq!(esc("a|b\nc"), "a\\|b c");
    assert_eq!(slug("Convo 43/B"), "convo-43-b");
    let v = serde_json::json!({"b": {"y": 2, "x": "s"}, "a": [1, 2], "long": [0, 1, 2, 3, 4, 5, 6, 7, 8]});
    assert_eq!(model_summary(&v), "a=[1,2], b.x=s, b.y=2, long=[9 values]");
}

#[test]
fn tables_pad_short_rows_with_dashes_and_align_numbers_right() {
    let mut t = Table::new(["m", "x", "y"]);
    t.push(vec!["a".into(), "1.0".into()]);
    let mut s = String::new();
    t.render(&mut s);
    assert_eq!(s, "| m | x | y |\n|---|---:|---:|\n| a | 1.0 | – |\n\n");
}
