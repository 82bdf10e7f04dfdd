//! A request's input: a file to read, or what a caller already loaded from it.
//!
//! The CLI names files; the console holds the block map and the plan it loaded or was
//! handed, and passes them as they are, so a workflow neither reads them again nor checks
//! them twice. Either way the input keeps the file it stands for (reports and messages
//! name it), and a request serialises it as that path.

use crate::Result;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A file, or the object already loaded from it.
#[derive(Clone, Debug)]
pub enum Input<T> {
    File(PathBuf),
    Loaded { from: PathBuf, value: Arc<T> },
}

impl<T> Input<T> {
    /// `value`, loaded from `from` (or made and written there).
    pub fn loaded(from: impl Into<PathBuf>, value: T) -> Self {
        Input::Loaded {
            from: from.into(),
            value: Arc::new(value),
        }
    }

    /// The file the input stands for.
    pub fn path(&self) -> &Path {
        match self {
            Input::File(p) | Input::Loaded { from: p, .. } => p,
        }
    }

    /// The object: the one handed over, or `load` of the file.
    pub fn get(&self, load: impl FnOnce(&Path) -> Result<T>) -> Result<Arc<T>> {
        match self {
            Input::File(p) => Ok(Arc::new(load(p)?)),
            Input::Loaded { value, .. } => Ok(Arc::clone(value)),
        }
    }
}

impl Input<scenes::Block> {
    /// The block map (read and checked when it is a file).
    pub fn block(&self) -> Result<Arc<scenes::Block>> {
        self.get(crate::error::load_block)
    }
}

impl Input<planner::plan::Plan> {
    /// The plan (read when it is a file).
    pub fn plan(&self) -> Result<Arc<planner::plan::Plan>> {
        self.get(|p| Ok(planner::plan::Plan::load(p)?))
    }
}

impl<T> Default for Input<T> {
    fn default() -> Self {
        Input::File(PathBuf::new())
    }
}

impl<T> From<PathBuf> for Input<T> {
    fn from(p: PathBuf) -> Self {
        Input::File(p)
    }
}

impl<T> From<&Path> for Input<T> {
    fn from(p: &Path) -> Self {
        Input::File(p.to_path_buf())
    }
}

impl<T> From<&str> for Input<T> {
    fn from(p: &str) -> Self {
        Input::File(PathBuf::from(p))
    }
}

/// Two inputs are the same when they stand for the same file and hold the same object
/// (a loaded one is never the same as the bare file).
impl<T: PartialEq> PartialEq for Input<T> {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (Input::File(a), Input::File(b)) => a == b,
            (Input::Loaded { from: a, value: x }, Input::Loaded { from: b, value: y }) => {
                a == b && x == y
            }
            _ => false,
        }
    }
}

impl<T> Serialize for Input<T> {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        self.path().serialize(s)
    }
}

impl<'de, T> Deserialize<'de> for Input<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        Ok(Input::File(PathBuf::deserialize(d)?))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_loaded_input_is_not_read_again_and_serialises_as_its_file() {
        let missing = Path::new("/nonexistent/block.json");
        let file: Input<scenes::Block> = missing.into();
        assert!(file.block().is_err(), "a file input reads its file");
        let block = scenes::Block::empty(Vec::new());
        let loaded = Input::loaded(missing, block.clone());
        assert_eq!(
            *loaded.block().unwrap(),
            block,
            "a loaded input is handed over"
        );
        assert_eq!(
            serde_json::to_string(&loaded).unwrap(),
            "\"/nonexistent/block.json\""
        );
        let back: Input<scenes::Block> =
            serde_json::from_str("\"/nonexistent/block.json\"").unwrap();
        assert_eq!(back, file);
        assert_ne!(back, loaded);
    }
}
