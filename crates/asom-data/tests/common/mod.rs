//! Shared by the real-data tests: where the data is, or a skip when it is not.

use std::path::PathBuf;

/// The data folder from `ASOM_DATA_DIR`, relative paths taken from the workspace root. A set
/// variable that names no dataset folder is a broken CI, not a skip: it panics.
pub fn data() -> Option<PathBuf> {
    let set = asom_data::data_dir(None)?;
    let found = asom_data::data_dir_from_env(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.."));
    Some(found.unwrap_or_else(|| panic!("ASOM_DATA_DIR={} holds no msr-action3d folder", set.display())))
}

/// The data folder, or return from the test after saying it was skipped.
#[macro_export]
macro_rules! require_data {
    () => {
        match common::data() {
            Some(d) => d,
            None => {
                eprintln!("skipped: ASOM_DATA_DIR is not set");
                return;
            }
        }
    };
}
