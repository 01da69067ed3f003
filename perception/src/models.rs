//! Where the model files are and what to say when one is missing.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The command that prepares every model.
pub const SETUP_COMMAND: &str = "./scripts/setup-models.sh";

/// A model that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file is not there.
    #[error("model file {} is missing; run {SETUP_COMMAND}", .0.display())]
    Missing(PathBuf),
    /// The file is there but unusable.
    #[error("model file {} is unusable ({reason}); delete it and run {SETUP_COMMAND}", .path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// The runtime failed while running a model.
    #[error("running {model} failed: {reason}")]
    Run {
        /// Which model.
        model: String,
        /// What went wrong.
        reason: String,
    },
}

/// The models folder: `MARS_MODELS_DIR`, else `models` in the working directory.
pub fn models_dir() -> PathBuf {
    std::env::var_os("MARS_MODELS_DIR")
        .filter(|v| !v.is_empty())
        .map_or_else(|| PathBuf::from("models"), PathBuf::from)
}

/// A file `./scripts/setup-models.sh` prepares in the models folder, with
/// the SHA-256 it checks (the script and this table must agree: a test
/// reads the script).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModelFile {
    /// Path inside the models folder.
    pub path: &'static str,
    /// Lower-case hex SHA-256 of the file.
    pub sha256: &'static str,
    /// What it is, in words.
    pub what: &'static str,
    /// Only needed when the fall detector is configured (`--fall-detector`).
    pub fall_detector: bool,
}

/// Every file perception loads, the optional fall detector last.
pub const MODEL_FILES: &[ModelFile] = &[
    ModelFile {
        path: "onnxruntime/libonnxruntime.so",
        sha256: "6c1585d1bbf45b0712ea4a21b705c5fcb4ba04ff2e30f1fbf81a49faf658638f",
        what: "ONNX Runtime",
        fall_detector: false,
    },
    ModelFile {
        path: "yolov3-tiny.onnx",
        sha256: "f9a45bb5c43b58e5d860a2de8c3242fba4353f464a0f9df501d277d58615c50e",
        what: "object detector (YOLOv3-tiny)",
        fall_detector: false,
    },
    ModelFile {
        path: "coco.names",
        sha256: "33c77761e124cc74911346865e3bc1219b87c2db7d0f106e3376bf5ef3785933",
        what: "object detector's classes",
        fall_detector: false,
    },
    ModelFile {
        path: "classifier/efficientnet_lite3.onnx",
        sha256: "5fdaffe5f582a4f90c1868db5c4a269bf7a1f53ab7b98b07e1ae918c4f64205a",
        what: "household-hazard classifier (EfficientNet-Lite3)",
        fall_detector: false,
    },
    ModelFile {
        path: "classifier/imagenet_labels.txt",
        sha256: "a40d9be82eb4738becd1dd69991b89f87f309975e860a6f3f45395d8c06a7e0d",
        what: "classifier's classes",
        fall_detector: false,
    },
    ModelFile {
        path: "pose/pose_landmark_full.onnx",
        sha256: "20f281bc66479de38e2588fd86cd2ca28d4c9d83730183b1cc2ff4f4136f6f73",
        what: "pose model (BlazePose full)",
        fall_detector: false,
    },
    ModelFile {
        path: "pose/pose_detection.onnx",
        sha256: "9a03f91a27340cd4f35531d5f445e8b1a08645c3b586e74a646c14e5d8058bca",
        what: "person detector (BlazePose)",
        fall_detector: false,
    },
    ModelFile {
        path: "open-images/ssd_mobilenet_v2_oidv4.onnx",
        sha256: "5ebba3a9fcf838469cb2c65e00e3e9517d038db35d7b60b923c6c39db404194f",
        what: "Open Images detector",
        fall_detector: false,
    },
    ModelFile {
        path: "open-images/labels.txt",
        sha256: "c148336a65f673013609a923fdcbdeec0f49df935045029c3746a3828a0e80e0",
        what: "Open Images detector's classes",
        fall_detector: false,
    },
    ModelFile {
        path: "face/faceres.onnx",
        sha256: "519eb59898f5dddee063e2557af63a1b7de5e22ed68426d83546883266027707",
        what: "face age model (HSE FaceRes)",
        fall_detector: false,
    },
    ModelFile {
        path: "fall/best_fp16.onnx",
        sha256: "eee43d6844141b8f3b9cea25dbb4faa9f6bfde117d49329a3be43cbfd42c2ac7",
        what: "fall detector (YOLOv8, AGPL-3.0)",
        fall_detector: true,
    },
];

/// A file in the models folder that must exist.
pub fn require(dir: &Path, name: &str) -> Result<PathBuf, ModelError> {
    let p = dir.join(name);
    if p.is_file() {
        Ok(p)
    } else {
        Err(ModelError::Missing(p))
    }
}

/// The ONNX Runtime library: `ORT_DYLIB_PATH`, else `onnxruntime/libonnxruntime.so` in the models folder.
pub fn onnxruntime_library(dir: &Path) -> Result<PathBuf, ModelError> {
    match std::env::var_os("ORT_DYLIB_PATH").filter(|v| !v.is_empty()) {
        Some(p) => {
            let p = PathBuf::from(p);
            if p.is_file() {
                Ok(p)
            } else {
                Err(ModelError::Missing(p))
            }
        }
        None => require(dir, "onnxruntime/libonnxruntime.so"),
    }
}

/// The ONNX Runtime loaded once per process (or why it could not be).
static ENVIRONMENT: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();

/// The one ONNX Runtime environment of the process, loaded from `lib` by
/// the first model's session; every later session shares it.
fn environment(lib: &Path) -> Result<&'static ort::environment::Environment, ModelError> {
    ENVIRONMENT
        .get_or_init(|| {
            ort::init_from(lib)
                .map_err(|e| e.to_string())?
                .with_name("mars")
                .build()
                .map_err(|e| e.to_string())
        })
        .as_ref()
        .map_err(|reason| ModelError::Corrupt {
            path: lib.to_path_buf(),
            reason: reason.clone(),
        })
}

/// An ONNX Runtime session for `model` (two intra-op threads), loading the runtime from `dir` once.
pub fn session(dir: &Path, model: &Path) -> Result<ort::session::Session, ModelError> {
    let lib = onnxruntime_library(dir)?;
    let env = environment(&lib)?;
    let corrupt = |e: ort::Error| ModelError::Corrupt {
        path: model.to_path_buf(),
        reason: e.to_string(),
    };
    ort::session::Session::builder(env)
        .map_err(corrupt)?
        .with_intra_threads(2)
        .map_err(|e| corrupt(e.into()))?
        // A photo runs through several models in turn; threads that spin
        // after their model's run would take the cores from the next one.
        .with_intra_op_spinning(false)
        .map_err(|e| corrupt(e.into()))?
        .commit_from_file(model)
        .map_err(corrupt)
}

/// An RGB image as a 1x3xHxW tensor: each channel in [0, 1], then `(v - mean) / std`.
pub fn nchw(image: &image::RgbImage, mean: [f32; 3], std: [f32; 3]) -> ndarray::Array4<f32> {
    let (w, h) = image.dimensions();
    let mut input = ndarray::Array4::<f32>::zeros((1, 3, h as usize, w as usize));
    for (x, y, p) in image.enumerate_pixels() {
        for c in 0..3 {
            input[[0, c, y as usize, x as usize]] = (f32::from(p.0[c]) / 255.0 - mean[c]) / std[c];
        }
    }
    input
}

/// Checks a model's label file (one class a line, in output order): `count`
/// lines, and each `(index, name)` the first name of its line. A file that
/// does not fit the model is corrupt, with the line that differs.
pub fn check_labels<'a>(
    dir: &Path,
    labels: &str,
    count: usize,
    expected: impl IntoIterator<Item = (usize, &'a str)>,
) -> Result<(), ModelError> {
    let path = require(dir, labels)?;
    let corrupt = |reason: String| ModelError::Corrupt {
        path: path.clone(),
        reason,
    };
    let text = std::fs::read_to_string(&path).map_err(|e| corrupt(e.to_string()))?;
    let lines: Vec<&str> = text.lines().collect();
    if lines.len() != count {
        return Err(corrupt(format!(
            "{} class names, expected {count}",
            lines.len()
        )));
    }
    for (i, name) in expected {
        let first = lines
            .get(i)
            .and_then(|l| l.split(',').next())
            .map(str::trim);
        if first != Some(name) {
            return Err(corrupt(format!(
                "class {i} is \"{}\", expected \"{name}\"",
                lines.get(i).unwrap_or(&"")
            )));
        }
    }
    Ok(())
}

/// Runs a model converted from TFLite by the setup (its one input a
/// 1 x side x side x 3 RGB image, each byte `v` fed as `v * scale + offset`)
/// and copies out the `N` outputs named (`Identity`, `Identity_1`, ...).
pub fn run_nhwc<const N: usize>(
    session: &mut ort::session::Session,
    image: &image::RgbImage,
    scale: f32,
    offset: f32,
    model: &str,
    names: [&str; N],
) -> Result<[Vec<f32>; N], ModelError> {
    let err = |reason: String| ModelError::Run {
        model: model.into(),
        reason,
    };
    let (w, h) = image.dimensions();
    let data: Vec<f32> = image
        .as_raw()
        .iter()
        .map(|&v| f32::from(v) * scale + offset)
        .collect();
    let input = ndarray::Array4::from_shape_vec((1, h as usize, w as usize, 3), data)
        .map_err(|e| err(e.to_string()))?;
    let tensor =
        ort::value::TensorRef::from_array_view(input.view()).map_err(|e| err(e.to_string()))?;
    let outputs = session
        .run(ort::inputs![tensor])
        .map_err(|e| err(e.to_string()))?;
    let get = |name: &str| -> Result<Vec<f32>, ModelError> {
        let (_, v) = outputs[name]
            .try_extract_tensor::<f32>()
            .map_err(|e| err(e.to_string()))?;
        Ok(v.to_vec())
    };
    let mut out = [(); N].map(|()| Vec::new());
    for (o, name) in out.iter_mut().zip(names) {
        *o = get(name)?;
    }
    Ok(out)
}

/// Mean and standard deviation that leave [0, 1] as it is.
pub const UNIT: ([f32; 3], [f32; 3]) = ([0.0; 3], [1.0; 3]);

#[cfg(test)]
mod tests {
    use super::MODEL_FILES;

    /// The table and the setup script name the same files with the same
    /// checksums, so `mars doctor` checks what the setup makes.
    #[test]
    fn every_model_file_is_prepared_by_the_setup_with_the_same_checksum() {
        let script = std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/setup-models.sh"),
        )
        .expect("scripts/setup-models.sh");
        for f in MODEL_FILES {
            assert_eq!(f.sha256.len(), 64, "{}", f.path);
            assert!(
                script.contains(&format!("=\"{}\"", f.sha256))
                    || script.contains(&format!("={}\n", f.sha256)),
                "{}: checksum {} is not the setup's",
                f.path,
                f.sha256
            );
            assert!(
                script.contains(&format!("$MODELS/{}\"", f.path)),
                "{}: the setup does not make it",
                f.path
            );
        }
    }
}
