//! Joint layouts named the way users name them: a built-in layout's name (`kinect-v2`) or the
//! path of a layout file (TOML, see `asom_model::layout`), wherever a layout is asked for.

use std::path::Path;

use asom_model::layout::builtin_layouts;
use asom_model::JointLayout;

use crate::LoadError;

/// The built-in layouts' names, for messages.
pub fn builtin_names() -> String {
    builtin_layouts().iter().map(|l| l.name.clone()).collect::<Vec<_>>().join(", ")
}

/// The layout `spec` names: a built-in name, else a layout file's path (relative paths from
/// `relative_to` when given, e.g. the recording file's folder).
pub fn resolve(spec: &str, relative_to: Option<&Path>) -> Result<JointLayout, LoadError> {
    if let Some(layout) = JointLayout::builtin(spec) {
        return Ok(layout);
    }
    let path = match relative_to {
        Some(dir) if Path::new(spec).is_relative() => dir.join(spec),
        _ => Path::new(spec).to_path_buf(),
    };
    if !spec.ends_with(".toml") && !path.is_file() {
        return Err(LoadError::Missing(format!(
            "unknown layout {spec:?}: not a built-in one ({}) nor a layout file (name a .toml file; `asom layouts` lists the built-in ones)",
            builtin_names()
        )));
    }
    let text = std::fs::read_to_string(&path).map_err(|e| LoadError::io(&path, e))?;
    JointLayout::from_toml(&text, &path.display().to_string())
        .map_err(|e| LoadError::Malformed { location: path.display().to_string(), reason: layout_reason(e) })
}

/// The reason alone: the model error repeats the file name the caller already gives.
fn layout_reason(e: asom_model::ModelError) -> String {
    match e {
        asom_model::ModelError::InvalidLayout { reason, .. } => reason,
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_files_resolve_and_bad_ones_say_why() {
        assert_eq!(resolve("kinect-v2", None).unwrap().joint_count(), 25);
        let dir = std::env::temp_dir().join(format!("asom-layouts-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let text = asom_model::layout::builtin_files().find(|(f, _)| *f == "florence.toml").unwrap().1;
        std::fs::write(dir.join("mine.toml"), text.replace("id = 5\n", "").replace("name = \"florence\"", "name = \"mine\"")).unwrap();
        assert_eq!(resolve("mine.toml", Some(&dir)).unwrap().name, "mine");
        std::fs::write(dir.join("bad.toml"), text.replace("id = 5\n", "").replace("name = \"florence\"", "name = \"bad\"").replace("centre = \"spine\"", "centre = \"torso\"")).unwrap();
        let err = resolve("bad.toml", Some(&dir)).unwrap_err().to_string();
        assert!(err.contains("bad.toml") && err.contains("centre names \"torso\"") && err.matches("bad.toml").count() == 1, "{err}");
        let err = resolve("kinect-v9", None).unwrap_err().to_string();
        assert!(err.contains("unknown layout \"kinect-v9\"") && err.contains("kinect-v1-sdk"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
