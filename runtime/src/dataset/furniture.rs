//! The furniture library procedural houses are drawn with, as `scene.furniture_models` asks:
//! none (parts) or Sweet Home 3D's catalogs fetched under `run.assets_dir`.

use robovln_config::{Config, FurnitureModels};
use robovln_sim::scene::catalog::Catalog;
use robovln_sim::scene::procedural::FurnitureLibrary;

use super::DatasetError;

/// The directory `robovln assets fetch` unpacks Sweet Home 3D into, under an assets directory.
pub const SWEETHOME3D: &str = "sweethome3d";

/// Loads the catalog models procedural furniture is drawn as, or `None` for parts. A catalog
/// that is not fetched exits 2 saying how to fetch it.
pub fn library(cfg: &Config) -> Result<Option<FurnitureLibrary>, DatasetError> {
    if cfg.scene.furniture_models == FurnitureModels::Parts {
        return Ok(None);
    }
    let root = cfg.run.assets_dir.join(SWEETHOME3D);
    let catalog = Catalog::load(&root).map_err(|e| {
        DatasetError::BadInput(format!(
            "{e}; scene.furniture_models = \"catalog\" needs `robovln assets fetch`"
        ))
    })?;
    let library = FurnitureLibrary::from_catalog(&catalog)?;
    let counts = library.counts();
    let models: usize = counts.iter().map(|c| c.1).sum();
    tracing::info!(
        models,
        categories = counts.len(),
        "procedural furniture drawn from the catalogs under {}",
        root.display()
    );
    Ok(Some(library))
}
