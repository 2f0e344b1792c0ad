//! Small numeric helpers: deterministic text formatting of floats and smooth ramps.

/// Format like C/MATLAB `%.{sig}g`: `sig` significant digits, trailing zeros removed, exponent
/// notation (`1.2e-05`, `1e+05`) when the decimal exponent is < -4 or >= `sig`.
///
/// The release's text files were written by MATLAB `dlmwrite`/`num2str` (5 significant
/// digits), so readers must cope with exactly this shape; Rust's `{}` would never produce it.
pub fn fmt_g(v: f64, sig: usize) -> String {
    if v.is_nan() {
        return "NaN".to_string();
    }
    if v.is_infinite() {
        return if v > 0.0 {
            "Inf".to_string()
        } else {
            "-Inf".to_string()
        };
    }
    if v == 0.0 {
        // also maps -0.0 to "0": a signed zero carries no information here
        return "0".to_string();
    }
    let p = sig.max(1);
    // Rust's `{:e}` rounds exactly (like glibc printf), so the exponent after rounding is the
    // one `%g` uses to choose its style.
    let sci = format!("{:.*e}", p - 1, v);
    let (mant, exp) = match sci.split_once('e') {
        Some((m, e)) => (m.to_string(), e.parse::<i32>().unwrap_or(0)),
        None => (sci.clone(), 0),
    };
    if exp < -4 || exp >= p as i32 {
        let m = strip_zeros(&mant);
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{m}e{sign}{:02}", exp.abs())
    } else {
        let decimals = (p as i32 - 1 - exp).max(0) as usize;
        strip_zeros(&format!("{:.*}", decimals, v))
    }
}

fn strip_zeros(s: &str) -> String {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s.to_string()
    }
}

/// Join values formatted with [`fmt_g`] by single spaces.
pub fn join_g(values: impl IntoIterator<Item = f64>, sig: usize) -> String {
    let mut out = String::new();
    for (i, v) in values.into_iter().enumerate() {
        if i > 0 {
            out.push(' ');
        }
        out.push_str(&fmt_g(v, sig));
    }
    out
}

/// Join values formatted with [`fmt_g`] by commas (JSON arrays).
pub fn join_g_comma(values: impl IntoIterator<Item = f64>, sig: usize) -> String {
    let mut out = String::new();
    for (i, v) in values.into_iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        out.push_str(&fmt_g(v, sig));
    }
    out
}

pub fn clamp01(x: f64) -> f64 {
    x.clamp(0.0, 1.0)
}

/// C1 ramp from 0 (x <= 0) to 1 (x >= 1).
pub fn smoothstep(x: f64) -> f64 {
    let x = clamp01(x);
    x * x * (3.0 - 2.0 * x)
}

pub fn lerp(a: f64, b: f64, s: f64) -> f64 {
    a + (b - a) * s
}

pub fn lerp3(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    [
        lerp(a[0], b[0], s),
        lerp(a[1], b[1], s),
        lerp(a[2], b[2], s),
    ]
}

/// Smooth envelope: 0 before `t0 - rise`, ramps to 1 at `t0`, holds until `t0 + hold`, falls
/// to 0 at `t0 + hold + fall`.
pub fn bump(t: f64, t0: f64, rise: f64, hold: f64, fall: f64) -> f64 {
    if t < t0 {
        smoothstep((t - (t0 - rise)) / rise.max(1e-9))
    } else if t <= t0 + hold {
        1.0
    } else {
        1.0 - smoothstep((t - t0 - hold) / fall.max(1e-9))
    }
}

/// SplitMix64 finaliser: derives independent seeds from structured keys.
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn g_format_matches_c() {
        let cases = [
            (0.49377, "0.49377"),
            (0.5, "0.5"),
            (0.1, "0.1"),
            (1.2e-5, "1.2e-05"),
            (-3.25e-7, "-3.25e-07"),
            (100000.0, "1e+05"),
            (12345.6, "12346"),
            (99999.5, "1e+05"),
            (0.000123456, "0.00012346"),
            (1.0, "1"),
            (-0.0, "0"),
            (0.0, "0"),
            (-1.5, "-1.5"),
            (0.099999999, "0.1"),
            (123.456, "123.46"),
        ];
        for (v, s) in cases {
            assert_eq!(fmt_g(v, 5), s, "{v}");
        }
        assert_eq!(fmt_g(-134.8531, 6), "-134.853");
        assert_eq!(fmt_g(53541.5423, 6), "53541.5");
    }

    #[test]
    fn bump_is_an_envelope() {
        assert_eq!(bump(-10.0, 0.0, 1.0, 1.0, 1.0), 0.0);
        assert_eq!(bump(0.5, 0.0, 1.0, 1.0, 1.0), 1.0);
        assert_eq!(bump(3.0, 0.0, 1.0, 1.0, 1.0), 0.0);
        assert!((bump(-0.5, 0.0, 1.0, 1.0, 1.0) - 0.5).abs() < 1e-12);
    }
}
