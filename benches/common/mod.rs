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
