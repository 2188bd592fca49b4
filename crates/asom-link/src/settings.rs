//! `--settings FILE`: every command's flags from a TOML file, one key per long flag.

/// Expands `--settings FILE` into the flags the file sets, in its place.
///
/// The file is TOML with one key per long flag, without the dashes: `model = "m.asom"`,
/// `predict-every = 5`, `listen = ["tcp/127.0.0.1:7447"]` (repeated), `trace-activity = true`
/// (a switch; `false` leaves it off). Flags written after `--settings` override the file
/// (the commands accept a flag twice and keep the last).
pub fn expand_settings(args: Vec<std::ffi::OsString>) -> Result<Vec<std::ffi::OsString>, SettingsError> {
    let mut out = Vec::with_capacity(args.len());
    let mut iter = args.into_iter();
    while let Some(arg) = iter.next() {
        let path = if arg == "--settings" {
            Some(iter.next().ok_or(SettingsError::MissingPath)?)
        } else {
            arg.to_str().and_then(|a| a.strip_prefix("--settings=")).map(Into::into)
        };
        match path {
            Some(path) => out.extend(settings_flags(std::path::Path::new(&path))?),
            None => out.push(arg),
        }
    }
    Ok(out)
}

#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    #[error("--settings needs a file")]
    MissingPath,
    #[error("settings file {path}: {reason}")]
    File { path: String, reason: String },
}

fn settings_flags(path: &std::path::Path) -> Result<Vec<std::ffi::OsString>, SettingsError> {
    let fail = |reason: String| SettingsError::File { path: path.display().to_string(), reason };
    let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| fail(e.to_string()))?;
    let mut flags = Vec::new();
    for (key, value) in table {
        if key.is_empty() || !key.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-') || key == "settings" {
            return Err(fail(format!("key {key:?} is not a flag name (lowercase, digits, '-')")));
        }
        let flag = format!("--{key}");
        let scalar = |v: &toml::Value| -> Result<String, SettingsError> {
            match v {
                toml::Value::String(s) => Ok(s.clone()),
                toml::Value::Integer(i) => Ok(i.to_string()),
                toml::Value::Float(f) => Ok(f.to_string()),
                other => Err(fail(format!("{key}: {} is not a flag value", other.type_str()))),
            }
        };
        match &value {
            toml::Value::Boolean(true) => flags.push(flag.into()),
            toml::Value::Boolean(false) => {}
            toml::Value::Array(items) => {
                for item in items {
                    flags.push(flag.clone().into());
                    flags.push(scalar(item)?.into());
                }
            }
            v => {
                flags.push(flag.into());
                flags.push(scalar(v)?.into());
            }
        }
    }
    Ok(flags)
}


#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_files_become_flags_in_place() {
        let dir = std::env::temp_dir().join(format!("asom-settings-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("r.toml");
        std::fs::write(&file, "model = \"m.asom\"\npredict-every = 5\nidle-timeout = 1.5\nlisten = [\"tcp/127.0.0.1:1\", \"tcp/127.0.0.1:2\"]\ntrace-activity = true\nzenoh-frames = false\n").unwrap();
        let args: Vec<std::ffi::OsString> = ["asom", "recognizer", "--settings", file.to_str().unwrap(), "--predict-every", "2"].iter().map(Into::into).collect();
        let got: Vec<String> = expand_settings(args).unwrap().into_iter().map(|a| a.into_string().unwrap()).collect();
        // In the file's order, where `--settings` stood; later flags override.
        let want = [
            "asom", "recognizer", "--model", "m.asom", "--predict-every", "5", "--idle-timeout", "1.5", "--listen", "tcp/127.0.0.1:1", "--listen",
            "tcp/127.0.0.1:2", "--trace-activity", "--predict-every", "2",
        ];
        assert_eq!(got, want);
        for (text, expected) in [("[asom]\nx = 1\n", "not a flag value"), ("Model = 1\n", "not a flag name"), ("model = \n", "settings file")] {
            std::fs::write(&file, text).unwrap();
            let err = expand_settings(vec!["a".into(), "--settings".into(), file.clone().into()]).unwrap_err().to_string();
            assert!(err.contains(expected) && err.contains("r.toml"), "{text} -> {err}");
        }
        assert!(expand_settings(vec!["a".into(), "--settings".into()]).is_err());
    }
}
