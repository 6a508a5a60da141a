//! Sweet Home 3D's furniture catalogs as an asset library: the default catalog from the
//! `sweethome3d` jar's tree (as `robovln assets fetch` unpacks it) and each `.sh3f` plugin
//! catalog beside it (Debian's `sweethome3d-furniture`), read in place. Each entry has its
//! category, name, size and model; [`Catalog::model`] loads the model with its colours and
//! textures. Furniture models may be shared between training worlds and the example homes;
//! the homes' layouts are never read here.

use std::io::Read;
use std::path::{Path, PathBuf};

use super::fit::NO_ROTATION;
use super::furniture_model::FurnitureModel;
use super::properties;
use super::sh3d::model_rotation;
use crate::SimError;

/// The default catalog's properties, inside the jar's tree.
pub const DEFAULT_CATALOG: &str = "com/eteks/sweethome3d/io/DefaultFurnitureCatalog.properties";
/// The properties inside a `.sh3f` plugin catalog.
pub const PLUGIN_CATALOG: &str = "PluginFurnitureCatalog.properties";
/// The directory beside the jar's tree that holds the `.sh3f` files.
pub const PLUGINS_DIR: &str = "furniture";
/// The most entries a catalog source may have: more is refused at load time.
pub const MAX_ENTRIES: usize = 4096;
/// The largest file read out of a catalog [bytes]: a model, library or image.
pub const MAX_FILE_BYTES: u64 = 64 << 20;

/// Where a catalog's properties and models are.
#[derive(Debug, Clone, PartialEq)]
pub enum CatalogSource {
    /// A directory tree: the properties file at [`DEFAULT_CATALOG`], models by absolute path.
    Tree(PathBuf),
    /// A `.sh3f` zip.
    Plugin(PathBuf),
}

impl CatalogSource {
    /// The file errors name: the properties file of a tree, or the `.sh3f`.
    pub fn path(&self) -> PathBuf {
        match self {
            Self::Tree(root) => root.join(DEFAULT_CATALOG),
            Self::Plugin(file) => file.clone(),
        }
    }
}

/// One piece of furniture a catalog offers.
#[derive(Debug, Clone, PartialEq)]
pub struct CatalogEntry {
    /// Index into [`Catalog::sources`].
    pub source: usize,
    /// The `N` of its `key#N` properties.
    pub number: u32,
    /// Its `id#N`.
    pub id: String,
    /// Its display name.
    pub name: String,
    /// Its category, such as "Kitchen" or "Doors and windows".
    pub category: String,
    /// Width, depth and height [m].
    pub size: [f64; 3],
    /// Height it stands at above the floor [m].
    pub elevation: f64,
    /// Whether it is a door or window (cut into walls, not stood in rooms).
    pub door_or_window: bool,
    /// The model's path inside its source, without the leading `/`.
    pub model: String,
    /// The model's own rotation, row-major.
    pub rotation: [f64; 9],
}

/// Every entry of every catalog source found.
#[derive(Debug, Clone, Default)]
pub struct Catalog {
    /// The sources, the tree first, then the plugins by file name.
    pub sources: Vec<CatalogSource>,
    /// The entries, source by source in catalog order.
    pub entries: Vec<CatalogEntry>,
}

impl Catalog {
    /// Reads the default catalog under `root` (the jar's unpacked tree) and every `.sh3f` in
    /// `root/furniture`. Either may be absent; neither is an error, an empty catalog is.
    pub fn load(root: &Path) -> Result<Self, SimError> {
        let mut sources = Vec::new();
        if root.join(DEFAULT_CATALOG).is_file() {
            sources.push(CatalogSource::Tree(root.to_owned()));
        }
        let plugins = root.join(PLUGINS_DIR);
        if let Ok(dir) = std::fs::read_dir(&plugins) {
            let mut files: Vec<PathBuf> = dir
                .filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| {
                    p.extension()
                        .is_some_and(|x| x.eq_ignore_ascii_case("sh3f"))
                })
                .collect();
            files.sort();
            sources.extend(files.into_iter().map(CatalogSource::Plugin));
        }
        if sources.is_empty() {
            return Err(SimError::format(
                root,
                format!(
                    "no furniture catalog here: neither {DEFAULT_CATALOG} nor {PLUGINS_DIR}/*.sh3f (robovln assets fetch brings both)"
                ),
            ));
        }
        let mut entries = Vec::new();
        for (at, source) in sources.iter().enumerate() {
            let bytes = match source {
                CatalogSource::Tree(_) => read_file(&source.path())?,
                CatalogSource::Plugin(file) => read_zip_entry(file, PLUGIN_CATALOG)?,
            };
            entries.extend(parse_entries(&source.path(), at, &bytes)?);
        }
        Ok(Self { sources, entries })
    }

    /// Loads an entry's model with its colours and textures; an error names the source, the
    /// entry and the file inside it. A model of lines alone (a light's marker) loads with no
    /// triangles; one without vertices is refused.
    pub fn model(&self, entry: &CatalogEntry) -> Result<FurnitureModel, SimError> {
        let source = &self.sources[entry.source];
        let blame = |file: &str, message: String| {
            SimError::format(
                source.path(),
                format!(
                    "entry #{} {:?}: {file}: {message}",
                    entry.number, entry.name
                ),
            )
        };
        let loaded = match source {
            CatalogSource::Tree(root) => {
                let mut read = |p: &str| {
                    read_file(&root.join(p)).map_err(|e| match e {
                        SimError::Io { source, .. } => source.to_string(),
                        other => other.to_string(),
                    })
                };
                FurnitureModel::load(&entry.model, &mut read)
            }
            CatalogSource::Plugin(file) => {
                let opened =
                    std::fs::File::open(file).map_err(|e| SimError::io(file, "cannot read", e))?;
                let mut archive = zip::ZipArchive::new(opened)
                    .map_err(|e| SimError::format(file, format!("not a .sh3f zip: {e}")))?;
                let mut read = |p: &str| zip_entry(&mut archive, p);
                FurnitureModel::load(&entry.model, &mut read)
            }
        };
        let model = loaded.map_err(|e| blame(&e.file, e.message))?;
        // A light's marker has lines and no faces: a model with no surface, not a broken one.
        if model.obj.positions.is_empty() {
            return Err(blame(&entry.model, "the model has no vertices".into()));
        }
        Ok(model)
    }
}

/// The entries of one catalog's properties. An entry is refused, naming its key, when its
/// model is missing or its size is not a positive finite number.
fn parse_entries(file: &Path, source: usize, bytes: &[u8]) -> Result<Vec<CatalogEntry>, SimError> {
    let props = properties::parse(bytes);
    // Sweet Home 3D numbers an entry by its name; its id is optional.
    let numbers: std::collections::BTreeSet<u32> = props
        .keys()
        .filter_map(|k| k.strip_prefix("name#")?.parse().ok())
        .collect();
    if numbers.len() > MAX_ENTRIES {
        return Err(SimError::format(
            file,
            format!(
                "{} entries, over the {MAX_ENTRIES} a catalog may have",
                numbers.len()
            ),
        ));
    }
    let mut out = Vec::with_capacity(numbers.len());
    for n in numbers {
        let get = |key: &str| props.get(&format!("{key}#{n}")).map(String::as_str);
        let name = get("name").unwrap_or("").to_owned();
        let bad =
            |message: String| SimError::format(file, format!("entry #{n} {name:?}: {message}"));
        let model = get("model")
            .filter(|m| !m.trim().is_empty())
            .ok_or_else(|| bad(format!("no model#{n}: a catalog entry needs a mesh")))?;
        let centimetres = |key: &str, default: Option<f64>| -> Result<f64, SimError> {
            let value = match get(key) {
                Some(v) => v.trim().parse::<f64>().ok(),
                None => default,
            };
            value
                .filter(|v| v.is_finite() && *v >= 0.0 && *v < 1e5)
                .map(|v| v / 100.0)
                .ok_or_else(|| {
                    bad(format!(
                        "{key}#{n}={:?} is not a size in cm",
                        get(key).unwrap_or("")
                    ))
                })
        };
        let size = [
            centimetres("width", None)?,
            centimetres("depth", None)?,
            centimetres("height", None)?,
        ];
        if size.contains(&0.0) {
            return Err(bad(format!("a zero size {size:?} m")));
        }
        let rotation = match get("modelRotation") {
            Some(r) => model_rotation(r)
                .ok_or_else(|| bad(format!("modelRotation#{n}={r:?} is not 9 numbers")))?,
            None => NO_ROTATION,
        };
        out.push(CatalogEntry {
            source,
            number: n,
            id: get("id").unwrap_or("").to_owned(),
            category: get("category").unwrap_or("Miscellaneous").to_owned(),
            size,
            elevation: centimetres("elevation", Some(0.0))?,
            door_or_window: get("doorOrWindow") == Some("true"),
            model: model.trim().trim_start_matches('/').to_owned(),
            rotation,
            name,
        });
    }
    Ok(out)
}

/// A file, refused over [`MAX_FILE_BYTES`] before it is read.
pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, SimError> {
    super::files::read_capped(path, MAX_FILE_BYTES)
}

fn read_zip_entry(file: &Path, name: &str) -> Result<Vec<u8>, SimError> {
    let opened = std::fs::File::open(file).map_err(|e| SimError::io(file, "cannot read", e))?;
    let mut archive = zip::ZipArchive::new(opened)
        .map_err(|e| SimError::format(file, format!("not a .sh3f zip: {e}")))?;
    zip_entry(&mut archive, name).map_err(|e| SimError::format(file, format!("{name}: {e}")))
}

/// One entry of an open zip, refused over [`MAX_FILE_BYTES`] (as its header says, and as
/// read) before it is read.
fn zip_entry(archive: &mut zip::ZipArchive<std::fs::File>, name: &str) -> Result<Vec<u8>, String> {
    let entry = archive.by_name(name).map_err(|e| e.to_string())?;
    if entry.size() > MAX_FILE_BYTES {
        return Err(format!(
            "{} bytes, over the {MAX_FILE_BYTES} a catalog file may have",
            entry.size()
        ));
    }
    let mut bytes = Vec::with_capacity(entry.size() as usize);
    entry
        .take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(format!(
            "over the {MAX_FILE_BYTES} bytes a catalog file may have"
        ));
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::texture::solid_png;

    const PROPS: &[u8] = b"id=Test\nid#1=t#chair\nname#1=Chair\ncategory#1=Kitchen\nmodel#1=/models/chair.obj\nwidth#1=45\ndepth#1=50\nheight#1=90\nelevation#1=2\n\nid#2=t#door\nname#2=Door\ncategory#2=Doors and windows\nmodel#2=/models/door.obj\nwidth#2=90\ndepth#2=10\nheight#2=210\ndoorOrWindow#2=true\nmodelRotation#2=1 0 0 0 0 1 0 -1 0\n";

    #[test]
    fn entries_have_category_name_size_and_model() {
        let e = parse_entries(Path::new("c.properties"), 0, PROPS).unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(
            (e[0].name.as_str(), e[0].category.as_str()),
            ("Chair", "Kitchen")
        );
        assert_eq!(e[0].size, [0.45, 0.5, 0.9]);
        assert_eq!(e[0].elevation, 0.02);
        assert_eq!(e[0].model, "models/chair.obj");
        assert!(!e[0].door_or_window && e[1].door_or_window);
        assert_eq!(
            e[1].rotation,
            [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0]
        );
    }

    #[test]
    fn an_entry_without_a_mesh_is_refused_by_number_and_name() {
        let text = String::from_utf8_lossy(PROPS).replace("model#1=/models/chair.obj\n", "");
        let err = parse_entries(Path::new("c.properties"), 0, text.as_bytes()).unwrap_err();
        let message = err.to_string();
        assert!(
            message.starts_with("c.properties: entry #1 \"Chair\": no model#1"),
            "{message}"
        );
    }

    #[test]
    fn a_bad_size_names_its_key() {
        let text = String::from_utf8_lossy(PROPS).replace("depth#1=50", "depth#1=NaN");
        let err = parse_entries(Path::new("c.properties"), 0, text.as_bytes()).unwrap_err();
        assert!(err.to_string().contains("depth#1=\"NaN\""), "{err}");
    }

    #[test]
    fn a_tree_catalog_loads_its_models() {
        let root = std::env::temp_dir().join(format!("robovln-catalog-{}", std::process::id()));
        let props = root.join(DEFAULT_CATALOG);
        std::fs::create_dir_all(props.parent().unwrap()).unwrap();
        std::fs::create_dir_all(root.join("models")).unwrap();
        std::fs::write(&props, PROPS).unwrap();
        std::fs::write(
            root.join("models/chair.obj"),
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        )
        .unwrap();
        let catalog = Catalog::load(&root).unwrap();
        assert_eq!(catalog.sources, vec![CatalogSource::Tree(root.clone())]);
        assert_eq!(
            catalog
                .model(&catalog.entries[0])
                .unwrap()
                .obj
                .triangles
                .len(),
            1
        );
        let err = catalog.model(&catalog.entries[1]).unwrap_err().to_string();
        assert!(err.contains("entry #2 \"Door\": models/door.obj"), "{err}");
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_plugin_catalog_is_read_inside_its_zip_with_textures() {
        use std::io::Write as _;
        let root = std::env::temp_dir().join(format!("robovln-plugin-{}", std::process::id()));
        std::fs::create_dir_all(root.join(PLUGINS_DIR)).unwrap();
        let sh3f = root.join(PLUGINS_DIR).join("test.sh3f");
        let mut zip = zip::ZipWriter::new(std::fs::File::create(&sh3f).unwrap());
        let files: [(&str, Vec<u8>); 4] = [
            (PLUGIN_CATALOG, b"id#1=p#stool\nname#1=Stool\ncategory#1=Kitchen\nmodel#1=/stool/stool.obj\nwidth#1=40\ndepth#1=40\nheight#1=60\n".to_vec()),
            ("stool/stool.obj", b"mtllib stool.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl wood\nf 1/1 2/2 3/3\n".to_vec()),
            ("stool/stool.mtl", b"newmtl wood\nmap_Kd wood.png\n".to_vec()),
            ("stool/wood.png", solid_png([120, 80, 40])),
        ];
        for (name, bytes) in files {
            zip.start_file(name, zip::write::SimpleFileOptions::default())
                .unwrap();
            zip.write_all(&bytes).unwrap();
        }
        zip.finish().unwrap();
        let catalog = Catalog::load(&root).unwrap();
        assert_eq!(catalog.sources, vec![CatalogSource::Plugin(sh3f.clone())]);
        assert_eq!(catalog.entries[0].size, [0.4, 0.4, 0.6]);
        let model = catalog.model(&catalog.entries[0]).unwrap();
        assert_eq!(model.textures.len(), 1);
        assert_eq!(&model.textures[0].rgba[..3], &[120, 80, 40]);
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn an_empty_directory_is_not_a_catalog() {
        let err = Catalog::load(Path::new("/nonexistent/robovln")).unwrap_err();
        assert!(
            err.to_string().contains("no furniture catalog here"),
            "{err}"
        );
    }
}
