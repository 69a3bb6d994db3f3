//! `--fabric` values: `truth` or `name=value,…` over a base fabric.

use std::path::Path;

use anyhow::{bail, Context, Result};
use clothfit_cloth::io::read_truth_fabric;
use clothfit_cloth::model::{Fabric, FabricParam};

/// The fabric `spec` describes for the scene in `scene_dir`, starting from `base`.
pub fn resolve(spec: Option<&str>, base: &Fabric, scene_dir: &Path) -> Result<Fabric> {
    match spec {
        None => Ok(*base),
        Some("truth") => Ok(read_truth_fabric(&scene_dir.join("truth/fabric.toml"))?),
        Some(pairs) => apply_pairs(pairs, base),
    }
}

/// Applies `name=value` pairs separated by commas to `base`, checking the result.
pub fn apply_pairs(pairs: &str, base: &Fabric) -> Result<Fabric> {
    let mut fabric = *base;
    for pair in pairs.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (name, value) = pair
            .split_once('=')
            .with_context(|| format!("--fabric: `{pair}` is not NAME=VALUE"))?;
        let Some(param) = FabricParam::from_name(name.trim()) else {
            let known: Vec<&str> = FabricParam::ALL.iter().map(|p| p.name()).collect();
            bail!(
                "--fabric: unknown parameter `{}` (known: {})",
                name.trim(),
                known.join(", ")
            );
        };
        let value: f64 = value.trim().parse().with_context(|| {
            format!(
                "--fabric: {}: `{}` is not a number",
                param.name(),
                value.trim()
            )
        })?;
        fabric.set(param, value);
    }
    if let Err((param, reason)) = fabric.validate() {
        bail!(
            "--fabric: {} {reason} (got {})",
            param.name(),
            fabric.get(param)
        );
    }
    Ok(fabric)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_override_the_base() {
        let f = apply_pairs("stretch=800, bend=0.02", &Fabric::default()).unwrap();
        assert_eq!(
            (f.stretch, f.bend, f.shear),
            (800.0, 0.02, Fabric::default().shear)
        );
    }

    #[test]
    fn bad_pairs_name_the_problem() {
        let err = |s: &str| apply_pairs(s, &Fabric::default()).unwrap_err().to_string();
        assert!(err("strech=1").contains("unknown parameter `strech`"));
        assert!(err("bend").contains("not NAME=VALUE"));
        assert!(err("bend=soft").contains("bend: `soft` is not a number"));
        assert!(err("stretch=-5").contains("stretch must be > 0"));
        assert!(err("damping=NaN").contains("damping must be finite"));
    }
}
