//! The family choice of `--model auto` (issue #11 item 4): which camera model family
//! (brown, kb4, double-sphere, eucm, rational) the calibration estimates, by held-out views.
//!
//! ```text
//! when: --model auto, and no camera of the observations names its model
//! per family F of FAMILIES: the start and the joint fit of F's full model (stages 1–4 of the
//!   pipeline, terms dropped while rank deficient), then its held-out views (super::held_out)
//!   a family whose start or fit fails, or that has no held-out score, is skipped with a note
//! per held-out view v: d_v = ln(e_v(brown)/n_v) − ln(e_v(F)/n_v)  (log ratio of the mean
//!                                                                  squared errors per point)
//! z(F) = mean(d) / (sd(d)/√N)                (paired over the N common views)
//! chosen: the family with the smallest held-out RMS among those with z(F) > Z_BETTER;
//!         brown when there is none (brown is the default: another family must predict the
//!         held-out views significantly better); without a brown score, the smallest RMS
//! then the whole calibration runs with `auto:F` (model selection of F's terms)
//! ```
//! One family for every camera. Fewer than `MIN_FRAMES` frames: no choice (brown). Cost: one start, one joint fit and `2 × FOLDS` fits per
//! family, before the calibration itself.

use super::data::CalibrationData;
use super::held_out::{HeldOut, MIN_FRAMES, held_out_views};
use super::model::{Family, ModelRequest};
use super::pipeline::{CalibrateOptions, Calibrated, LogLevel, full_model_fit};
use super::select::CandidateScore;
use crate::Result;

/// The families `--model auto` chooses from, brown (the default) first.
pub const FAMILIES: [&str; 5] = ["brown", "kb4", "double-sphere", "eucm", "rational"];

/// The paired z a family needs over brown to replace it.
pub const Z_BETTER: f64 = 2.0;

/// Whether `--model auto` chooses the family here: plain `auto`, no camera names a model, and
/// enough frames for held-out views ([`MIN_FRAMES`]; else brown, as without the choice).
pub fn chooses_family(data: &CalibrationData, options: &CalibrateOptions) -> bool {
    options.model == ModelRequest::Auto(None)
        && data.cameras.iter().all(|c| c.model.is_none())
        && data.frames.len() >= MIN_FRAMES
}

/// One family's full-model fit and held-out score.
struct Tried {
    family: Family,
    held_out: Option<HeldOut>,
    parameters: usize,
    vtv: f64,
    note: Option<String>,
    /// Why its start or fit failed.
    error: Option<crate::Error>,
}

/// `z` of the paired log ratio of the mean squared errors per point, `a` over `b`, over their
/// common held-out views (positive: `b` predicts better). The log ratio weighs every view
/// alike (a difference would let a few far-off edge views decide).
pub fn paired_z(a: &HeldOut, b: &HeldOut) -> Option<f64> {
    let mut d = Vec::new();
    for &(f, v, e, n) in &a.views {
        if let Some(&(_, _, e2, n2)) = b.views.iter().find(|x| x.0 == f && x.1 == v) {
            let msq = |e: f64, n: usize| (e / n as f64).max(f64::MIN_POSITIVE);
            d.push(msq(e, n).ln() - msq(e2, n2).ln());
        }
    }
    if d.len() < 2 {
        return None;
    }
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    if var > 0.0 {
        Some(mean / (var / n).sqrt())
    } else if mean > 0.0 {
        Some(f64::INFINITY)
    } else {
        Some(0.0)
    }
}

/// `Some(why)` when the fitted `rational` setups are the brown model (the rank fallback held
/// every term beyond k3): its score would be brown's.
fn same_as_brown(setups: &[super::fit::CameraSetup]) -> Option<String> {
    let beyond = ["k4", "k5", "k6"];
    let reduced = setups.iter().all(|s| {
        s.family.name() == "rational"
            && (0..s.family.num_distortion())
                .all(|k| !beyond.contains(&s.family.distortion_name(k)) || !s.spec.is_free(k))
    });
    reduced.then(|| {
        "k4, k5, k6 are not determined by these views (held at 0): the model is \
         brown's"
            .to_string()
    })
}

/// Fits every family of [`FAMILIES`] (see the module doc).
fn try_families(data: &CalibrationData, options: &CalibrateOptions) -> Vec<Tried> {
    let mut tried = Vec::new();
    for name in FAMILIES {
        let Ok(family) = Family::from_name(name) else {
            continue;
        };
        let family_options = CalibrateOptions {
            model: ModelRequest::Auto(Some(family)),
            ..options.clone()
        };
        let mut quiet = |_: LogLevel, _: &str| {};
        let outcome = full_model_fit(data.clone(), &family_options, &mut quiet).and_then(|f| {
            if let Some(same) = same_as_brown(&f.setups) {
                return Ok((0, f64::NAN, Err(same)));
            }
            let h = held_out_views(
                &f.data,
                &f.setups,
                &f.layout,
                &f.state,
                options.loss,
                &f.sopt,
            )?;
            Ok((f.fit.report.parameters, 2.0 * f.fit.report.final_cost, h))
        });
        tried.push(match outcome {
            Ok((parameters, vtv, Ok(h))) => Tried {
                family,
                held_out: Some(h),
                parameters,
                vtv,
                note: None,
                error: None,
            },
            Ok((parameters, vtv, Err(reason))) => Tried {
                family,
                held_out: None,
                parameters,
                vtv,
                note: Some(format!("no held-out score: {reason}")),
                error: None,
            },
            Err(e) => Tried {
                family,
                held_out: None,
                parameters: 0,
                vtv: f64::NAN,
                note: Some(format!("skipped: {e}")),
                error: Some(e),
            },
        });
    }
    tried
}

/// The index in `tried` of the chosen family, and why.
fn choose(tried: &[Tried]) -> Option<(usize, String)> {
    let scored: Vec<usize> = (0..tried.len())
        .filter(|&i| tried[i].held_out.is_some())
        .collect();
    let rms = |i: usize| {
        tried[i]
            .held_out
            .as_ref()
            .map_or(f64::INFINITY, |h| h.rms_px)
    };
    let smallest = |list: &[usize]| {
        list.iter()
            .copied()
            .min_by(|&a, &b| rms(a).total_cmp(&rms(b)))
    };
    let brown = scored
        .iter()
        .copied()
        .find(|&i| tried[i].family == Family::BROWN);
    let Some(b) = brown else {
        let i = smallest(&scored)?;
        return Some((
            i,
            "brown has no held-out score; the smallest held-out RMS".into(),
        ));
    };
    let hb = tried[b].held_out.as_ref()?;
    let better: Vec<usize> = scored
        .iter()
        .copied()
        .filter(|&i| {
            i != b
                && tried[i]
                    .held_out
                    .as_ref()
                    .and_then(|h| paired_z(hb, h))
                    .is_some_and(|z| z > Z_BETTER)
        })
        .collect();
    match smallest(&better) {
        Some(i) => {
            let z = tried[i]
                .held_out
                .as_ref()
                .and_then(|h| paired_z(hb, h))
                .unwrap_or(f64::NAN);
            Some((
                i,
                format!(
                    "it predicts the held-out views better than brown (paired z = {z:.1} > \
                     {Z_BETTER}) with the smallest held-out RMS of those that do"
                ),
            ))
        }
        None => Some((
            b,
            format!(
                "no family predicts the held-out views significantly better (paired z > {Z_BETTER})"
            ),
        )),
    }
}

/// `--model auto` with the family choice: every family's full model is fitted and scored on
/// held-out views, then the calibration runs with `auto:F` for the chosen family `F`.
pub fn calibrate_choosing_family(
    data: CalibrationData,
    options: &CalibrateOptions,
    log: &mut dyn FnMut(LogLevel, &str),
) -> Result<Calibrated> {
    let mut tried = try_families(&data, options);
    // Every family failed (bad input such as an unknown `--fix` name, too few views): brown's
    // error, as without the family choice.
    if tried.iter().all(|t| t.error.is_some()) {
        let brown = tried.iter_mut().find(|t| t.family == Family::BROWN);
        if let Some(e) = brown.and_then(|t| t.error.take()) {
            return Err(e);
        }
    }
    let mut notes = Vec::new();
    for t in &tried {
        notes.push(match (&t.held_out, &t.note) {
            (Some(h), _) => format!(
                "family choice: {} (full model) held-out RMS {:.4} px ({} views in {} folds)",
                t.family.name(),
                h.rms_px,
                h.num_views(),
                h.folds
            ),
            (None, Some(n)) => format!("family choice: {} {n}", t.family.name()),
            (None, None) => format!("family choice: {} not scored", t.family.name()),
        });
    }
    let chosen = choose(&tried);
    let family = match &chosen {
        Some((i, why)) => {
            notes.push(format!(
                "family choice: {} chosen: {why}",
                tried[*i].family.name()
            ));
            tried[*i].family
        }
        None => {
            notes.push("family choice: no family has a held-out score; brown (the default)".into());
            Family::BROWN
        }
    };
    for n in &notes {
        log(LogLevel::Info, n);
    }
    let family_options = CalibrateOptions {
        model: ModelRequest::Auto(Some(family)),
        ..options.clone()
    };
    let mut cal = super::pipeline::calibrate_with_log(data, &family_options, log)?;
    cal.options = options.clone();
    notes.append(&mut cal.notes);
    cal.notes = notes;
    let camera = cal.data.reference;
    let mut scores: Vec<CandidateScore> = tried
        .iter()
        .map(|t| CandidateScore {
            camera,
            model: format!("{} (family, every camera)", t.family.name()),
            parameters: t.parameters,
            vtv: t.vtv,
            aic: f64::NAN,
            bic: f64::NAN,
            held_out_rms_px: t.held_out.as_ref().map(|h| h.rms_px),
            chosen: t.family == family,
            note: t.note.clone(),
        })
        .collect();
    scores.append(&mut cal.candidates);
    cal.candidates = scores;
    Ok(cal)
}
