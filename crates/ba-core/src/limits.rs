//! The memory budget: every size read from an input or a flag that drives an allocation (an
//! image size, a simulated scene's counts, a sampling rate, a BAL or libmv header's counts, a
//! JSON file's length) is checked against it *before* allocating, so that bad input is an error
//! naming the number instead of an abort, a capacity-overflow panic or an exhausted machine.
//!
//! - The budget is one number of bytes for the memory that one such size may claim; the
//!   default is [`DEFAULT_BUDGET_BYTES`] (4 GiB). The CLI raises or lowers it with the global
//!   flag `--max-memory SIZE` (e.g. `--max-memory 16G`); a program using the crate calls
//!   [`set_budget`].
//! - A check estimates the bytes of the allocation a size leads to (`count × bytes_each`,
//!   computed without overflow) and fails with [`Exceeded`], which names the quantity, the
//!   number, the estimate and the budget; callers turn it into the error of the place where the
//!   number came from (a flag's [`Error::InvalidArgument`](crate::Error::InvalidArgument), a
//!   file's [`Error::Parse`](crate::Error::Parse)), which is bad input (exit code 2).
//! - Compressed input (`.bal.bz2`) is streamed: the decompressed text is never held in memory,
//!   so a small file that inflates to gigabytes costs time, not memory; what it declares is
//!   checked here like any other count.
//! - The image readers of [`crate::detect::load`] have their own fixed ceiling
//!   ([`crate::detect::load::MAX_PIXELS`]).

use std::sync::atomic::{AtomicU64, Ordering};

/// The default budget: 4 GiB.
pub const DEFAULT_BUDGET_BYTES: u64 = 4 << 30;

static BUDGET: AtomicU64 = AtomicU64::new(DEFAULT_BUDGET_BYTES);

/// The current budget in bytes.
pub fn budget() -> u64 {
    BUDGET.load(Ordering::Relaxed)
}

/// Sets the budget (bytes) for the whole process; `0` restores the default.
pub fn set_budget(bytes: u64) {
    let bytes = if bytes == 0 {
        DEFAULT_BUDGET_BYTES
    } else {
        bytes
    };
    BUDGET.store(bytes, Ordering::Relaxed);
}

/// A size that would claim more memory than the budget.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Exceeded {
    /// What was counted, e.g. "pixels of a 60000×60000 image" or "observations".
    pub what: String,
    /// The number.
    pub count: u64,
    /// The estimated bytes (`None`: more than `u64` holds).
    pub bytes: Option<u64>,
    /// The budget at the time of the check.
    pub budget: u64,
}

impl std::fmt::Display for Exceeded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let need = match self.bytes {
            Some(b) => format!("about {}", human_bytes(b)),
            None => "more than 16 EiB".to_owned(),
        };
        write!(
            f,
            "{} {} need {need}, more than the memory budget of {} (raise it with --max-memory)",
            self.count,
            self.what,
            human_bytes(self.budget)
        )
    }
}

impl std::error::Error for Exceeded {}

/// Checks that `count` items of `bytes_each` bytes fit the budget.
pub fn check(what: impl Into<String>, count: u64, bytes_each: u64) -> Result<(), Exceeded> {
    let budget = budget();
    let bytes = count.checked_mul(bytes_each);
    match bytes {
        Some(b) if b <= budget => Ok(()),
        _ => Err(Exceeded {
            what: what.into(),
            count,
            bytes,
            budget,
        }),
    }
}

/// Checks a `width × height` image of `bytes_per_pixel` bytes a pixel; names it
/// `what` (e.g. "the undistorted image").
pub fn check_image(
    what: &str,
    width: u32,
    height: u32,
    bytes_per_pixel: u64,
) -> Result<(), Exceeded> {
    check(
        format!("pixels of {what} ({width}×{height})"),
        u64::from(width) * u64::from(height),
        bytes_per_pixel,
    )
}

/// `bytes` in the largest binary unit that keeps it ≥ 1, e.g. `4 GiB`, `1.5 MiB`, `512 B`.
pub fn human_bytes(bytes: u64) -> String {
    const UNITS: [&str; 6] = ["KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    if bytes < 1024 {
        return format!("{bytes} B");
    }
    let mut value = bytes as f64 / 1024.0;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    let text = format!("{value:.1}");
    let text = text.strip_suffix(".0").unwrap_or(&text);
    format!("{text} {}", UNITS[unit])
}

/// Parses a size such as `4096`, `512M`, `16G`, `1.5GiB`, `2T` (binary units; a `B` or `iB`
/// suffix is optional) into bytes.
pub fn parse_bytes(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let digits_end = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(digits_end);
    let shift = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 0,
        "k" | "kb" | "kib" => 10,
        "m" | "mb" | "mib" => 20,
        "g" | "gb" | "gib" => 30,
        "t" | "tb" | "tib" => 40,
        _ => {
            return Err(format!(
                "`{text}` is not a size (a number of bytes with an optional unit K, M, G or T)"
            ));
        }
    };
    let value: f64 = number
        .parse()
        .map_err(|_| format!("`{text}` is not a size (e.g. 4096, 512M, 16G)"))?;
    let bytes = value * (1u64 << shift) as f64;
    if !(1.0..1.8e19).contains(&bytes) {
        return Err(format!("`{text}` is not a size between 1 byte and 16 EiB"));
    }
    Ok(bytes as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_in_binary_units() {
        assert_eq!(parse_bytes("4096"), Ok(4096));
        assert_eq!(parse_bytes("16G"), Ok(16 << 30));
        assert_eq!(parse_bytes("1.5GiB"), Ok(3 << 29));
        assert_eq!(parse_bytes("512m"), Ok(512 << 20));
        assert!(parse_bytes("-1G").is_err());
        assert!(parse_bytes("0").is_err());
        assert!(parse_bytes("12 parsecs").is_err());
        assert!(parse_bytes("").is_err());
    }

    #[test]
    fn bytes_print_in_the_largest_unit() {
        assert_eq!(human_bytes(512), "512 B");
        assert_eq!(human_bytes(4 << 30), "4 GiB");
        assert_eq!(human_bytes(3 << 29), "1.5 GiB");
    }

    #[test]
    fn a_check_names_the_number_and_never_overflows() {
        assert!(check("observations", 1000, 24).is_ok());
        let e = check_image("the undistorted image", u32::MAX, u32::MAX, 24).unwrap_err();
        assert_eq!(e.bytes, None);
        let text = e.to_string();
        assert!(text.contains("18446744065119617025 pixels"), "{text}");
        assert!(text.contains("more than the memory budget of"), "{text}");
        let e = check("observations", 1 << 40, 24).unwrap_err();
        assert!(e.to_string().contains("about 24 TiB"), "{e}");
    }
}
