//! The bad-input catalogue: every command fed broken files, out-of-range flags, sizes beyond
//! the memory budget and jobs that cannot succeed. Each case asserts the exit code (2 bad
//! input, 1 the job failed), a fragment of the message, that nothing panicked, and that no file
//! in the case's folder changed: the folder holds the inputs and an older output at every
//! output path the case names (`out.json`, `out.png`, …), and is compared byte for byte before
//! and after the run, so a replaced output, a new file or a left-over temporary all fail.
//! Every message is also checked for the message defects of issue #15: an OS error printed
//! twice, a temporary file named instead of the destination, an internal name
//! (`Gauge::FreeDamped`), a number printed with hundreds of digits.
//!
//! Table-driven and cheap (every case fails before any long work); the cases run on a few
//! threads. `BACAL_CATALOGUE_PRINT=1` prints every case's code and message.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use super::util::bacal;

/// Where an input file of a case comes from.
#[derive(Clone, Copy)]
enum Src {
    /// A file of the repository (path relative to its root).
    Repo(&'static str),
    /// A generated file (see [`generated`]).
    Gen(&'static str),
    /// Literal text.
    Text(&'static str),
    /// A repository file with the first occurrence of `from` replaced by `to`.
    Edit(&'static str, &'static str, &'static str),
    /// A generated file with the first occurrence of `from` replaced by `to`.
    GenEdit(&'static str, &'static str, &'static str),
}

struct Case {
    name: &'static str,
    files: &'static [(&'static str, Src)],
    /// Arguments; `{d}/` is the case's folder.
    args: &'static [&'static str],
    code: i32,
    msg: &'static str,
}

/// An older output at every output path a case may name: it must survive every failure.
const OLD_OUTPUTS: [&str; 6] = [
    "out.json", "out.png", "out.tum", "out.ply", "out.txt", "out.yaml",
];

const CHESS: &str = "fixtures/calibration/chessboard/observations.json";
const STEREO: &str = "fixtures/calibration/stereo/observations.json";
const CV_OBS: &str = "fixtures/opencv-stereo/observations.json";
const CV_CAL: &str = "fixtures/reconstruct/opencv-stereo-calibration.json";
const BAL: &str = "fixtures/bal/sfm-small.bal";

const OBS: (&str, Src) = ("obs.json", Src::Repo(CHESS));
const CAL: (&str, Src) = ("cal.json", Src::Repo(CV_CAL));
const CVO: (&str, Src) = ("obs.json", Src::Repo(CV_OBS));
const BALF: (&str, Src) = ("p.bal", Src::Repo(BAL));
const VEH: (&str, Src) = ("veh.json", Src::Gen("vehicle/observations.json"));
const VINIT: (&str, Src) = ("init.json", Src::Gen("vehicle/initial.json"));
const IMG: (&str, Src) = ("left.png", Src::Gen("grey640x480.png"));

#[rustfmt::skip]
const CASES: &[Case] = &[
    // ---- adjust: BAL problems ----
    Case { name: "bal missing file", files: &[], args: &["adjust", "{d}/none.bal"], code: 2, msg: "none.bal: No such file" },
    Case { name: "bal header not a number", files: &[("p.bal", Src::Text("x 1 1\n"))], args: &["adjust", "{d}/p.bal"], code: 2, msg: "p.bal:1: expected the header's num_cameras" },
    Case { name: "bal truncated", files: &[("p.bal", Src::Text("1 1 1\n0 0 1.0\n"))], args: &["adjust", "{d}/p.bal"], code: 2, msg: "p.bal:2: file ends before observation 0 of 1 (y)" },
    Case { name: "bal camera index out of range", files: &[("p.bal", Src::Text("1 1 1\n3 0 1 2\n"))], args: &["adjust", "{d}/p.bal"], code: 2, msg: "camera index 3 is out of range" },
    Case { name: "bal NaN value", files: &[("p.bal", Src::Text("1 1 1\n0 0 nan 2\n"))], args: &["adjust", "{d}/p.bal"], code: 2, msg: "is NaN; expected a finite number" },
    Case { name: "bal trailing content", files: &[("p.bal", Src::Text("1 1 1\n0 0 1 2\n0\n0\n0\n0\n0\n0\n1\n0\n0\n0\n0\n1\nextra\n"))], args: &["adjust", "{d}/p.bal"], code: 2, msg: "unexpected `extra` after the last point" },
    Case { name: "bal negative count", files: &[("p.bal", Src::Text("-1 1 1\n"))], args: &["adjust", "{d}/p.bal"], code: 2, msg: "found `-1`" },
    Case { name: "bal header beyond the memory budget", files: &[("p.bal", Src::Text("4000000000 4000000000 4000000000000\n"))], args: &["adjust", "{d}/p.bal"], code: 2, msg: "(4000000000 cameras, 4000000000 points, 4000000000000 observations) need about 87.7 TiB" },
    Case { name: "bal observations beyond the memory budget", files: &[("p.bal", Src::Text("10 10 4000000000000\n"))], args: &["adjust", "{d}/p.bal"], code: 2, msg: "more than the memory budget of 4 GiB" },
    Case { name: "bal within a lowered budget", files: &[BALF], args: &["adjust", "{d}/p.bal", "--max-memory", "1K", "--output", "{d}/out.txt"], code: 2, msg: "more than the memory budget of 1 KiB" },
    Case { name: "bal .bz2 without magic", files: &[("p.bal.bz2", Src::Text("1 1 1\n"))], args: &["adjust", "{d}/p.bal.bz2"], code: 2, msg: "does not start with the bzip2 magic" },
    Case { name: "bal corrupt bzip2", files: &[("p.bal", Src::Text("BZh91AY&SYgarbage-garbage-garbage"))], args: &["adjust", "{d}/p.bal"], code: 2, msg: "corrupt bzip2 data" },
    Case { name: "bal bzip2 bomb of zeros", files: &[("p.bal.bz2", Src::Repo("fixtures/bad/zeros-256M.bal.bz2"))], args: &["adjust", "{d}/p.bal.bz2"], code: 2, msg: "expected the header's num_cameras" },
    Case { name: "bal bzip2 bomb of spaces", files: &[("p.bal.bz2", Src::Repo("fixtures/bad/spaces-16M.bal.bz2"))], args: &["adjust", "{d}/p.bal.bz2"], code: 2, msg: "file ends before observation 0 of 1" },
    Case { name: "bal point seen once (rank)", files: &[("p.bal", Src::Text("1 1 1\n0 0 1 2\n0\n0\n0\n0\n0\n0\n1\n0\n0\n0\n0\n1\n"))], args: &["adjust", "{d}/p.bal", "--output", "{d}/out.txt"], code: 1, msg: "rank-deficient problem: 1 point(s) seen by fewer than 2 cameras" },
    Case { name: "adjust bad loss", files: &[BALF], args: &["adjust", "{d}/p.bal", "--loss", "bogus"], code: 2, msg: "--loss" },
    Case { name: "adjust negative loss scale", files: &[BALF], args: &["adjust", "{d}/p.bal", "--loss", "huber:-1"], code: 2, msg: "--loss" },
    Case { name: "adjust negative iterations", files: &[BALF], args: &["adjust", "{d}/p.bal", "--max-iterations", "-1"], code: 2, msg: "invalid value '-1' for '--max-iterations" },
    Case { name: "adjust threads not a number", files: &[BALF], args: &["adjust", "{d}/p.bal", "--threads", "many"], code: 2, msg: "invalid value 'many' for '--threads" },
    Case { name: "adjust output folder missing", files: &[BALF], args: &["adjust", "{d}/p.bal", "--output", "{d}/nope/out.txt"], code: 2, msg: "does not exist" },
    Case { name: "adjust output is the input", files: &[BALF], args: &["adjust", "{d}/p.bal", "--output", "{d}/p.bal"], code: 2, msg: "--output" },
    Case { name: "adjust output is a device", files: &[BALF], args: &["adjust", "{d}/p.bal", "--output", "/dev/full"], code: 2, msg: "not a regular file" },
    Case { name: "max-memory not a size", files: &[BALF], args: &["adjust", "{d}/p.bal", "--max-memory", "lots"], code: 2, msg: "is not a size" },
    // ---- adjust: moving cameras ----
    Case { name: "trajectory rate beyond the budget", files: &[VEH, VINIT], args: &["adjust", "{d}/veh.json", "--initial", "{d}/init.json", "--rate", "1e9", "--tum", "{d}/out.tum"], code: 2, msg: "--rate: " },
    Case { name: "trajectory rate negative", files: &[VEH, VINIT], args: &["adjust", "{d}/veh.json", "--initial", "{d}/init.json", "--rate", "-5"], code: 2, msg: "is not a rate in Hz > 0" },
    Case { name: "trajectory rate zero", files: &[VEH, VINIT], args: &["adjust", "{d}/veh.json", "--initial", "{d}/init.json", "--rate", "0"], code: 2, msg: "is not a rate in Hz > 0" },
    Case { name: "trajectory negative fx in initial", files: &[VEH, ("init.json", Src::GenEdit("vehicle/initial.json", "\"fx\": 900.0", "\"fx\": -900.0"))], args: &["adjust", "{d}/veh.json", "--initial", "{d}/init.json", "--output", "{d}/out.json"], code: 2, msg: "intrinsic `fx` = -900 is invalid" },
    Case { name: "trajectory rank deficiency names blocks", files: &[("veh.json", Src::Gen("sparse-holdout.json")), ("init.json", Src::Gen("sparse/initial.json"))], args: &["adjust", "{d}/veh.json", "--initial", "{d}/init.json", "--knot-spacing", "0.15", "--output", "{d}/out.json", "--tum", "{d}/out.tum", "-q"], code: 1, msg: "rank-deficient problem: `control rotation " },
    Case { name: "trajectory missing initial", files: &[VEH], args: &["adjust", "{d}/veh.json", "--initial", "{d}/none.json"], code: 2, msg: "none.json: No such file" },
    Case { name: "trajectory duplicate key", files: &[("veh.json", Src::GenEdit("vehicle/observations.json", "\"format\": \"bacal.observations/1\",", "\"format\": \"bacal.observations/1\", \"format\": \"x\","))], args: &["adjust", "{d}/veh.json"], code: 2, msg: "the key \"format\" appears twice" },
    Case { name: "trajectory negative knot spacing", files: &[VEH, VINIT], args: &["adjust", "{d}/veh.json", "--initial", "{d}/init.json", "--knot-spacing", "-1"], code: 2, msg: "--knot-spacing" },
    Case { name: "trajectory motion prior not a number", files: &[VEH, VINIT], args: &["adjust", "{d}/veh.json", "--initial", "{d}/init.json", "--motion-prior", "abc"], code: 2, msg: "--motion-prior" },
    Case { name: "trajectory fix without refine", files: &[VEH, VINIT], args: &["adjust", "{d}/veh.json", "--initial", "{d}/init.json", "--fix-intrinsics", "k1"], code: 2, msg: "--fix-intrinsics needs --refine-intrinsics" },
    Case { name: "trajectory tum folder missing", files: &[VEH, VINIT], args: &["adjust", "{d}/veh.json", "--initial", "{d}/init.json", "--tum", "{d}/nope/out.tum", "--output", "{d}/out.json"], code: 2, msg: "does not exist" },
    Case { name: "libmv garbage", files: &[("p.libmv", Src::Text("not a libmv file"))], args: &["adjust", "{d}/p.libmv"], code: 2, msg: "p.libmv" },
    // ---- calibrate ----
    Case { name: "calibrate missing file", files: &[], args: &["calibrate", "{d}/none.json", "-o", "{d}/out.json"], code: 2, msg: "none.json: No such file" },
    Case { name: "calibrate not JSON", files: &[("obs.json", Src::Text("{ \"format\": "))], args: &["calibrate", "{d}/obs.json", "-o", "{d}/out.json"], code: 2, msg: "invalid JSON" },
    Case { name: "calibrate wrong format", files: &[("obs.json", Src::Edit(CHESS, "bacal.observations/1", "bacal.points/1"))], args: &["calibrate", "{d}/obs.json", "-o", "{d}/out.json"], code: 2, msg: "format" },
    Case { name: "calibrate duplicate key", files: &[("obs.json", Src::Edit(CHESS, "\"rows\": 6,", "\"rows\": 6, \"rows\": 7,"))], args: &["calibrate", "{d}/obs.json", "-o", "{d}/out.json"], code: 2, msg: "the key \"rows\" appears twice" },
    Case { name: "calibrate bad model", files: &[OBS], args: &["calibrate", "{d}/obs.json", "--model", "fisheye9000", "-o", "{d}/out.json"], code: 2, msg: "fisheye9000" },
    Case { name: "calibrate bad loss", files: &[OBS], args: &["calibrate", "{d}/obs.json", "--loss", "huber:-1", "-o", "{d}/out.json"], code: 2, msg: "--loss" },
    Case { name: "calibrate fix negative focal", files: &[OBS], args: &["calibrate", "{d}/obs.json", "--fix", "fx=-500", "-o", "{d}/out.json"], code: 2, msg: "the fixed values: intrinsic `fx`" },
    Case { name: "calibrate fix unknown parameter", files: &[OBS], args: &["calibrate", "{d}/obs.json", "--fix", "k9", "-o", "{d}/out.json"], code: 2, msg: "k9" },
    Case { name: "calibrate single view mono", files: &[("obs.json", Src::Gen("one-frame-mono.json"))], args: &["calibrate", "{d}/obs.json", "-o", "{d}/out.json", "-q"], code: 1, msg: "rank-deficient problem" },
    Case { name: "calibrate single view stereo", files: &[("obs.json", Src::Gen("one-frame-stereo.json"))], args: &["calibrate", "{d}/obs.json", "-o", "{d}/out.json", "-q"], code: 1, msg: "no view determines its intrinsics" },
    Case { name: "calibrate yaml folder missing", files: &[OBS], args: &["calibrate", "{d}/obs.json", "-o", "{d}/out.json", "--opencv-yaml", "{d}/nope/out.yaml"], code: 2, msg: "does not exist" },
    Case { name: "calibrate significance out of range", files: &[OBS], args: &["calibrate", "{d}/obs.json", "--significance", "2", "-o", "{d}/out.json"], code: 2, msg: "the significance level must lie in (0, 1), got 2" },
    Case { name: "calibrate negative warning level", files: &[OBS], args: &["calibrate", "{d}/obs.json", "--correlation-warning", "-1", "-o", "{d}/out.json"], code: 2, msg: "the correlation warning threshold must lie in (0, 1], got -1" },
    Case { name: "calibrate significance names the flag", files: &[OBS], args: &["calibrate", "{d}/obs.json", "--significance", "2", "-o", "{d}/out.json"], code: 2, msg: "--significance: the significance level" },
    Case { name: "calibrate correlation warning names the flag", files: &[OBS], args: &["calibrate", "{d}/obs.json", "--correlation-warning", "1.5", "-o", "{d}/out.json"], code: 2, msg: "--correlation-warning: the correlation warning threshold must lie in (0, 1], got 1.5" },
    Case { name: "calibrate huge significance in scientific notation", files: &[OBS], args: &["calibrate", "{d}/obs.json", "--significance", "1e300", "-o", "{d}/out.json"], code: 2, msg: "--significance: the significance level must lie in (0, 1), got 1e300" },
    Case { name: "calibrate collinear views (degenerate)", files: &[("obs.json", Src::Gen("collinear.json"))], args: &["calibrate", "{d}/obs.json", "-o", "{d}/out.json"], code: 2, msg: "degenerate configuration: the target points are collinear" },
    Case { name: "calibrate no frames", files: &[("obs.json", Src::Gen("no-frames.json"))], args: &["calibrate", "{d}/obs.json", "-o", "{d}/out.json"], code: 2, msg: "has no views of a target" },
    Case { name: "calibrate point id beyond the board", files: &[("obs.json", Src::Edit(CHESS, "[0, 727.6308337083278", "[999, 727.6308337083278"))], args: &["calibrate", "{d}/obs.json", "-o", "{d}/out.json"], code: 2, msg: "999" },
    Case { name: "calibrate pixel not a number", files: &[("obs.json", Src::Edit(CHESS, "[0, 727.6308337083278", "[0, \"x\""))], args: &["calibrate", "{d}/obs.json", "-o", "{d}/out.json"], code: 2, msg: "frames[0].views[0].points[0]" },
    Case { name: "calibrate control file missing", files: &[], args: &["calibrate", "--control", "{d}/none.txt", "--image-points", "{d}/none2.txt", "--width", "100", "--height", "100", "-o", "{d}/out.json"], code: 2, msg: "none" },
    Case { name: "calibrate control text malformed", files: &[("grid.txt", Src::Text("1 2 x 4\n")), ("p1.txt", Src::Text("1 2 3\n"))], args: &["calibrate", "--control", "{d}/grid.txt", "--image-points", "{d}/p1.txt", "--width", "100", "--height", "100", "-o", "{d}/out.json"], code: 2, msg: "grid.txt:1" },
    Case { name: "calibrate output is the input", files: &[OBS], args: &["calibrate", "{d}/obs.json", "-o", "{d}/obs.json"], code: 2, msg: "-o" },
    // ---- reconstruct ----
    Case { name: "reconstruct zero baseline", files: &[CVO, ("cal.json", Src::Edit(CV_CAL, "\"translation\": [3.3380106404621723, -0.025778597542551303, 0.010958840907243323]", "\"translation\": [0, 0, 0]"))], args: &["reconstruct", "--calibration", "{d}/cal.json", "{d}/obs.json", "--output", "{d}/out.json"], code: 1, msg: "zero baseline" },
    Case { name: "reconstruct missing intrinsic", files: &[CVO, ("cal.json", Src::Edit(CV_CAL, "\"fx\": 535.7466467357034,", ""))], args: &["reconstruct", "--calibration", "{d}/cal.json", "{d}/obs.json", "--output", "{d}/out.json"], code: 2, msg: "cameras.left.intrinsics.fx: missing required field" },
    Case { name: "reconstruct huge negative fx", files: &[CVO, ("cal.json", Src::Edit(CV_CAL, "\"fx\": 535.7466467357034,", "\"fx\": -1e300,"))], args: &["reconstruct", "--calibration", "{d}/cal.json", "{d}/obs.json", "--output", "{d}/out.json"], code: 2, msg: "intrinsic `fx` = -1e300 is invalid" },
    Case { name: "reconstruct negative flag value", files: &[CVO, CAL], args: &["reconstruct", "--calibration", "{d}/cal.json", "{d}/obs.json", "--near-parallel-deg", "-1", "--output", "{d}/out.json"], code: 2, msg: "invalid value '-1' for '--near-parallel-deg" },
    Case { name: "reconstruct camera not calibrated", files: &[OBS, CAL], args: &["reconstruct", "--calibration", "{d}/cal.json", "{d}/obs.json", "--output", "{d}/out.json"], code: 2, msg: "left" },
    Case { name: "reconstruct ply folder missing", files: &[CVO, CAL], args: &["reconstruct", "--calibration", "{d}/cal.json", "{d}/obs.json", "--output", "{d}/out.json", "--ply", "{d}/nope/out.ply"], code: 2, msg: "does not exist" },
    Case { name: "reconstruct bad sigma", files: &[CVO, CAL], args: &["reconstruct", "--calibration", "{d}/cal.json", "{d}/obs.json", "--sigma-px", "loud", "--output", "{d}/out.json"], code: 2, msg: "--sigma-px" },
    Case { name: "reconstruct duplicate key", files: &[CVO, ("cal.json", Src::Edit(CV_CAL, "\"rms_px\": 0.4446811387011834,", "\"rms_px\": 0.4446811387011834, \"rms_px\": 1,"))], args: &["reconstruct", "--calibration", "{d}/cal.json", "{d}/obs.json", "--output", "{d}/out.json"], code: 2, msg: "the key \"rms_px\" appears twice" },
    Case { name: "reconstruct calibration not JSON", files: &[CVO, ("cal.json", Src::Text("[1, 2"))], args: &["reconstruct", "--calibration", "{d}/cal.json", "{d}/obs.json", "--output", "{d}/out.json"], code: 2, msg: "invalid JSON" },
    // ---- undistort ----
    Case { name: "undistort size overflowing", files: &[CAL, IMG], args: &["undistort", "--calibration", "{d}/cal.json", "--camera", "left", "--image", "{d}/left.png", "--output", "{d}/out.png", "--size", "4294967295x4294967295"], code: 2, msg: "--size: 18446744065119617025 pixels" },
    Case { name: "undistort size beyond the budget", files: &[CAL, IMG], args: &["undistort", "--calibration", "{d}/cal.json", "--camera", "left", "--image", "{d}/left.png", "--output", "{d}/out.png", "--size", "60000x60000"], code: 2, msg: "more than the memory budget" },
    Case { name: "undistort size too small", files: &[CAL, IMG], args: &["undistort", "--calibration", "{d}/cal.json", "--camera", "left", "--image", "{d}/left.png", "--output", "{d}/out.png", "--size", "1x1"], code: 2, msg: "is not WIDTHxHEIGHT" },
    Case { name: "undistort alpha out of range", files: &[CAL, IMG], args: &["undistort", "--calibration", "{d}/cal.json", "--camera", "left", "--image", "{d}/left.png", "--output", "{d}/out.png", "--alpha", "2"], code: 2, msg: "must be a number in [0, 1]" },
    Case { name: "undistort image not an image", files: &[CAL, ("left.png", Src::Text("hello"))], args: &["undistort", "--calibration", "{d}/cal.json", "--camera", "left", "--image", "{d}/left.png", "--output", "{d}/out.png"], code: 2, msg: "not a PNG or JPEG image" },
    Case { name: "undistort truncated JPEG", files: &[CAL, ("left.jpg", Src::Gen("truncated.jpg"))], args: &["undistort", "--calibration", "{d}/cal.json", "--camera", "left", "--image", "{d}/left.jpg", "--output", "{d}/out.png"], code: 2, msg: "left.jpg" },
    Case { name: "undistort unknown camera", files: &[CAL, IMG], args: &["undistort", "--calibration", "{d}/cal.json", "--camera", "middle", "--image", "{d}/left.png", "--output", "{d}/out.png"], code: 2, msg: "middle" },
    Case { name: "undistort image of another size", files: &[CAL, ("left.png", Src::Gen("grey320x240.png"))], args: &["undistort", "--calibration", "{d}/cal.json", "--camera", "left", "--image", "{d}/left.png", "--output", "{d}/out.png"], code: 2, msg: "320" },
    Case { name: "undistort every point fails", files: &[CAL, ("obs.json", Src::Gen("points-far-out.json"))], args: &["undistort", "--calibration", "{d}/cal.json", "--points", "{d}/obs.json", "--camera", "right", "--output", "{d}/out.json"], code: 1, msg: "failed to undistort" },
    Case { name: "undistort output folder missing", files: &[CAL, CVO], args: &["undistort", "--calibration", "{d}/cal.json", "--points", "{d}/obs.json", "--output", "{d}/nope/out.json"], code: 2, msg: "does not exist" },
    // ---- simulate ----
    Case { name: "simulate cameras beyond the budget", files: &[], args: &["simulate", "--preset", "sfm", "--cameras", "4000000000", "--points", "4000000000", "--out", "{d}/sim"], code: 2, msg: "--cameras: 4000000000 cameras need" },
    Case { name: "simulate points beyond the budget", files: &[], args: &["simulate", "--preset", "sfm", "--points", "4000000000", "--out", "{d}/sim"], code: 2, msg: "--points: 28000000000 simulated observations" },
    Case { name: "simulate vehicle frames beyond the budget", files: &[], args: &["simulate", "--preset", "vehicle", "--frames", "4000000000", "--out", "{d}/sim"], code: 2, msg: "--frames" },
    Case { name: "simulate views beyond the budget", files: &[], args: &["simulate", "--preset", "chessboard", "--views", "4000000000", "--out", "{d}/sim"], code: 2, msg: "--views" },
    Case { name: "simulate count in scientific notation", files: &[], args: &["simulate", "--preset", "sfm", "--cameras", "4e9", "--out", "{d}/sim"], code: 2, msg: "invalid value '4e9' for '--cameras" },
    Case { name: "simulate negative noise", files: &[], args: &["simulate", "--preset", "chessboard", "--noise-px", "-1", "--out", "{d}/sim"], code: 2, msg: "invalid value '-1' for '--noise-px" },
    Case { name: "simulate unknown preset", files: &[], args: &["simulate", "--preset", "moon", "--out", "{d}/sim"], code: 2, msg: "moon" },
    Case { name: "simulate out is a file", files: &[("sim", Src::Text("a file"))], args: &["simulate", "--preset", "chessboard", "--views", "3", "--out", "{d}/sim"], code: 2, msg: "sim" },
    Case { name: "simulate field of view the model cannot image", files: &[], args: &["simulate", "--preset", "chessboard", "--model", "brown", "--fov", "190", "--out", "{d}/sim"], code: 2, msg: "--fov: the `brown` model cannot image a ray 95° off the axis" },
    Case { name: "simulate added distortion on a brown camera", files: &[], args: &["simulate", "--preset", "chessboard", "--distortion", "added", "--out", "{d}/sim"], code: 2, msg: "--distortion: the correction can be added at the ideal point only for photogrammetric" },
    Case { name: "simulate jitter out of range", files: &[], args: &["simulate", "--preset", "vehicle", "--time-jitter", "0.7", "--out", "{d}/sim"], code: 2, msg: "jitter" },
    // ---- detect ----
    Case { name: "detect no images", files: &[], args: &["detect", "--board", "chessboard:9x6:25mm", "--output", "{d}/out.json", "{d}/none/*.png"], code: 2, msg: "none" },
    Case { name: "detect image not an image", files: &[("a.png", Src::Text("hello"))], args: &["detect", "--board", "chessboard:9x6:25mm", "--output", "{d}/out.json", "{d}/a.png"], code: 2, msg: "not a PNG or JPEG image" },
    Case { name: "detect bad board", files: &[IMG], args: &["detect", "--board", "chessboard:9x:25mm", "--output", "{d}/out.json", "{d}/left.png"], code: 2, msg: "--board" },
    Case { name: "detect output folder missing", files: &[IMG], args: &["detect", "--board", "chessboard:9x6:25mm", "--output", "{d}/nope/out.json", "{d}/left.png"], code: 2, msg: "does not exist" },
    Case { name: "detect truncated JPEG", files: &[("a.jpg", Src::Gen("truncated.jpg"))], args: &["detect", "--board", "chessboard:9x6:25mm", "--output", "{d}/out.json", "{d}/a.jpg"], code: 2, msg: "a.jpg" },
    Case { name: "detect no board anywhere", files: &[IMG], args: &["detect", "--board", "chessboard:9x6:25mm", "--output", "{d}/out.json", "{d}/left.png"], code: 1, msg: "" },
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The generated inputs, made once into a folder that lives for the whole test binary.
fn generated() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("bacal-catalogue-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = bacal()
            .args([
                "simulate", "--preset", "vehicle", "--frames", "8", "--points", "60",
            ])
            .arg("--out")
            .arg(dir.join("vehicle"))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let grey = |w: u32, h: u32| {
            image::GrayImage::from_fn(w, h, |u, v| image::Luma([((u ^ v) & 0xff) as u8]))
        };
        // The sparse vehicle without the frames the knot-spacing search holds out first
        // (every 5th observed frame from the 3rd, never the first or last): a fit at 0.15 s
        // is rank deficient along many controls, where the rank check's solve overflowed and
        // named no block before.
        let out = bacal()
            .args([
                "simulate", "--preset", "vehicle", "--sparse", "--frames", "20", "--seed", "1",
            ])
            .arg("--out")
            .arg(dir.join("sparse"))
            .output()
            .unwrap();
        assert!(out.status.success());
        let mut sparse: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("sparse/observations.json")).unwrap(),
        )
        .unwrap();
        let frames = sparse["frames"].as_array().unwrap().clone();
        let seen = |f: &serde_json::Value| {
            f["views"]
                .as_array()
                .unwrap()
                .iter()
                .any(|v| !v["points"].as_array().unwrap().is_empty())
        };
        let observed: Vec<usize> = (0..frames.len()).filter(|&i| seen(&frames[i])).collect();
        let held: Vec<usize> = (1..observed.len().saturating_sub(1))
            .filter(|p| p % 5 == 2)
            .map(|p| observed[p])
            .collect();
        assert!(!held.is_empty());
        sparse["frames"] = serde_json::Value::Array(
            (0..frames.len())
                .filter(|i| !held.contains(i))
                .map(|i| frames[i].clone())
                .collect(),
        );
        std::fs::write(
            dir.join("sparse-holdout.json"),
            serde_json::to_string(&sparse).unwrap(),
        )
        .unwrap();
        grey(640, 480).save(dir.join("grey640x480.png")).unwrap();
        grey(320, 240).save(dir.join("grey320x240.png")).unwrap();
        let mut jpeg = Vec::new();
        image::DynamicImage::ImageLuma8(grey(640, 480))
            .write_to(
                &mut std::io::Cursor::new(&mut jpeg),
                image::ImageFormat::Jpeg,
            )
            .unwrap();
        std::fs::write(dir.join("truncated.jpg"), &jpeg[..jpeg.len() / 2]).unwrap();
        let frames = |path: &str, keep: usize| {
            let mut v: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(root().join(path)).unwrap()).unwrap();
            v["frames"].as_array_mut().unwrap().truncate(keep);
            v
        };
        let write = |name: &str, v: &serde_json::Value| {
            std::fs::write(dir.join(name), serde_json::to_string(v).unwrap()).unwrap()
        };
        write("one-frame-mono.json", &frames(CHESS, 1));
        write("one-frame-stereo.json", &frames(STEREO, 1));
        write("no-frames.json", &frames(CHESS, 0));
        // Every view's points on one line (row 0 of the 9 × 6 board): degenerate views.
        let mut collinear = frames(CHESS, usize::MAX);
        for frame in collinear["frames"].as_array_mut().unwrap() {
            for view in frame["views"].as_array_mut().unwrap() {
                view["points"]
                    .as_array_mut()
                    .unwrap()
                    .retain(|p| p[0].as_u64().unwrap() < 9);
            }
        }
        write("collinear.json", &collinear);
        let mut far = frames(CV_OBS, 1);
        for view in far["frames"][0]["views"].as_array_mut().unwrap() {
            for p in view["points"].as_array_mut().unwrap() {
                p[1] = serde_json::json!(-1.0e6);
                p[2] = serde_json::json!(1.0e6);
            }
        }
        write("points-far-out.json", &far);
        dir
    })
}

fn content(src: Src) -> Vec<u8> {
    match src {
        Src::Repo(p) => std::fs::read(root().join(p)).unwrap(),
        Src::Gen(p) => std::fs::read(generated().join(p)).unwrap(),
        Src::Text(t) => t.as_bytes().to_vec(),
        Src::Edit(p, from, to) => edit(
            std::fs::read_to_string(root().join(p)).unwrap(),
            p,
            from,
            to,
        ),
        Src::GenEdit(p, from, to) => edit(
            std::fs::read_to_string(generated().join(p)).unwrap(),
            p,
            from,
            to,
        ),
    }
}

fn edit(text: String, name: &str, from: &str, to: &str) -> Vec<u8> {
    assert!(text.contains(from), "{name}: no `{from}` to edit");
    text.replacen(from, to, 1).into_bytes()
}

/// Every file below `dir` with its bytes (folders as empty entries).
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Option<Vec<u8>>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(dir).unwrap().to_path_buf();
            if p.is_dir() {
                out.insert(rel, None);
                stack.push(p);
            } else {
                out.insert(rel, Some(std::fs::read(&p).unwrap()));
            }
        }
    }
    out
}

/// Runs one case; returns what was wrong, if anything.
fn run_case(case: &Case) -> Option<String> {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for name in OLD_OUTPUTS {
        std::fs::write(d.join(name), format!("an older {name}\n")).unwrap();
    }
    for &(name, src) in case.files {
        std::fs::write(d.join(name), content(src)).unwrap();
    }
    let before = snapshot(d);
    let dir_text = d.display().to_string();
    let args: Vec<String> = case
        .args
        .iter()
        .map(|a| a.replace("{d}", &dir_text))
        .collect();
    let out = bacal()
        .args(&args)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    let code = out.status.code();
    let stderr = String::from_utf8_lossy(&out.stderr).replace(&dir_text, "{d}");
    if std::env::var_os("BACAL_CATALOGUE_PRINT").is_some() {
        eprintln!("[{}] exit {code:?}: {}", case.name, stderr.trim_end());
    }
    let mut wrong = Vec::new();
    if stderr.contains("panicked") || code.is_none() {
        wrong.push(format!("panicked or was killed (exit {code:?})"));
    }
    // Defects every message must be free of: an OS error printed twice, a temporary file
    // named instead of the destination, an internal name, a number with hundreds of digits.
    if stderr.matches("(os error").count() > 1 {
        wrong.push("an OS error printed twice".into());
    }
    if stderr.contains(".tmp") {
        wrong.push("a temporary file named".into());
    }
    if stderr.contains("Gauge::") || stderr.contains("Error::") {
        wrong.push("an internal name shown".into());
    }
    let longest_digits = stderr
        .split(|c: char| !c.is_ascii_digit())
        .map(str::len)
        .max()
        .unwrap_or(0);
    if longest_digits > 24 {
        wrong.push(format!("a number of {longest_digits} digits"));
    }
    if code != Some(case.code) {
        wrong.push(format!("exit {code:?}, expected {}", case.code));
    }
    if !stderr.contains(case.msg) {
        wrong.push(format!("the message lacks `{}`", case.msg));
    }
    let after = snapshot(d);
    if after != before {
        let changed: Vec<String> = before
            .keys()
            .chain(after.keys())
            .filter(|k| before.get(*k) != after.get(*k))
            .map(|k| k.display().to_string())
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        wrong.push(format!("files changed: {}", changed.join(", ")));
    }
    (!wrong.is_empty()).then(|| {
        format!(
            "{}: {}\n    stderr: {}",
            case.name,
            wrong.join("; "),
            stderr.trim_end()
        )
    })
}

#[test]
fn every_bad_input_is_refused_by_name_and_changes_nothing() {
    assert!(CASES.len() >= 60, "{} cases", CASES.len());
    let commands: std::collections::BTreeSet<&str> = CASES.iter().map(|c| c.args[0]).collect();
    assert_eq!(commands.len(), 6, "every command has cases: {commands:?}");
    generated();
    let threads = 3;
    let failures: Vec<String> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                s.spawn(move || {
                    CASES
                        .iter()
                        .skip(t)
                        .step_by(threads)
                        .filter_map(run_case)
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    let _ = std::fs::remove_dir_all(generated());
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        CASES.len(),
        failures.join("\n")
    );
}
