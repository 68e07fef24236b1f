//! Shared by the benches: the `launch-configs/infer-*.yaml` files, one per
//! model formulation.

use std::path::{Path, PathBuf};

/// `(name, path)` of every `launch-configs/infer-NAME.yaml`, sorted by name.
pub fn infer_configs(root: &Path) -> Vec<(String, PathBuf)> {
    let mut out: Vec<(String, PathBuf)> = std::fs::read_dir(root.join("launch-configs"))
        .expect("launch-configs")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter_map(|p| {
            let name = p.file_name()?.to_str()?;
            let model = name.strip_prefix("infer-")?.strip_suffix(".yaml")?;
            Some((model.to_string(), p.clone()))
        })
        .collect();
    out.sort();
    out
}

/// The reference exports' configs (`launch-configs/reference/NAME.yaml`),
/// as `reference/NAME`, when `E2E_STEER_REFERENCE_MODELS` names the folder
/// that holds the six files (`models/README.md`); none otherwise.
#[allow(dead_code)] // not every bench reads them
pub fn reference_configs(root: &Path) -> Vec<String> {
    if std::env::var_os("E2E_STEER_REFERENCE_MODELS").is_none() {
        return Vec::new();
    }
    let mut out: Vec<String> = std::fs::read_dir(root.join("launch-configs/reference"))
        .expect("launch-configs/reference")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter_map(|p| {
            let name = p.file_name()?.to_str()?.strip_suffix(".yaml")?;
            Some(format!("reference/{name}"))
        })
        .collect();
    out.sort();
    out
}

/// The parameters of a bench's model: `infer-NAME.yaml`, or for
/// `reference/NAME` that config with the model read from
/// `E2E_STEER_REFERENCE_MODELS` (if set).
#[allow(dead_code)]
pub fn model_params(root: &Path, name: &str) -> e2e_steer::config::Params {
    let file = match name.strip_prefix("reference/") {
        Some(_) => root.join(format!("launch-configs/{name}.yaml")),
        None => root.join(format!("launch-configs/infer-{name}.yaml")),
    };
    let mut params = e2e_steer::config::Params::from_file(&file).expect("params file");
    if let (Some(stem), Some(dir)) = (
        name.strip_prefix("reference/"),
        std::env::var_os("E2E_STEER_REFERENCE_MODELS"),
    ) {
        params.model.path = Path::new(&dir).join(format!("{stem}.onnx"));
    }
    params
}
