//! The value parsers of `bacal simulate`'s flags (clap `value_parser`s).

pub(super) fn field_of_view(s: &str) -> Result<f64, String> {
    let x: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if x.is_finite() && x > 0.0 && x < 360.0 {
        Ok(x)
    } else {
        Err(format!("`{s}` must be a number of degrees in (0, 360)"))
    }
}

pub(super) fn non_negative(s: &str) -> Result<f64, String> {
    let x: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if x.is_finite() && x >= 0.0 {
        Ok(x)
    } else {
        Err(format!("`{s}` must be a finite number ≥ 0"))
    }
}

pub(super) fn positive(s: &str) -> Result<f64, String> {
    let x: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(format!("`{s}` must be a finite number > 0"))
    }
}

pub(super) fn tilt(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x > 0.0 && x <= 80.0 => Ok(x),
        _ => Err(format!("`{s}` must be a number of degrees in (0, 80]")),
    }
}
