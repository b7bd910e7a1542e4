//! `--config FILE`: a TOML file of the same options as the flags, read into the same
//! structs by the same parser. Each `key = value` becomes `--key value` (underscores as
//! hyphens; `true` a bare flag, `false` nothing, an array the flag repeated), inserted
//! right after the subcommand, so flags on the command line override the file.

use anyhow::{bail, Context, Result};
use std::ffi::OsString;
use std::path::Path;

/// Replace `--config FILE` (or `--config=FILE`) in `args` by the file's options.
pub(crate) fn expand(mut args: Vec<OsString>) -> Result<Vec<OsString>> {
    let Some(at) = args
        .iter()
        .position(|a| a == "--config" || a.to_string_lossy().starts_with("--config="))
    else {
        return Ok(args);
    };
    let flag = args.remove(at).to_string_lossy().into_owned();
    let file = match flag.strip_prefix("--config=") {
        Some(f) => f.to_owned(),
        None => {
            if at >= args.len() {
                bail!("--config needs a file");
            }
            args.remove(at).to_string_lossy().into_owned()
        }
    };
    let opts = options(Path::new(&file))?;
    // After the subcommand (the first argument that is not a flag).
    let sub = args
        .iter()
        .skip(1)
        .position(|a| !a.to_string_lossy().starts_with('-'))
        .map_or(args.len(), |p| p + 2);
    let tail = args.split_off(sub.min(args.len()));
    args.extend(opts.into_iter().map(OsString::from));
    args.extend(tail);
    Ok(args)
}

/// The flags a config file stands for.
fn options(path: &Path) -> Result<Vec<String>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].lines().count().max(1))
            .unwrap_or(0);
        anyhow::anyhow!("{}:{line}: {}", path.display(), e.message())
    })?;
    let mut out = Vec::new();
    for (key, value) in table {
        out.extend(flags(&key, &value, &path.display())?);
    }
    Ok(out)
}

/// The flags one option stands for: `--key value` (underscores as hyphens), `true` a
/// bare flag, `false` nothing, an array the flag repeated, `input`/`scene` the positional
/// argument. `place` names where the option came from in errors.
pub(crate) fn flags(
    key: &str,
    value: &toml::Value,
    place: &dyn std::fmt::Display,
) -> Result<Vec<String>> {
    let flag = format!("--{}", key.replace('_', "-"));
    let scalar = |v: &toml::Value| -> Result<String> {
        Ok(match v {
            toml::Value::String(s) => s.clone(),
            toml::Value::Integer(i) => i.to_string(),
            toml::Value::Float(f) => f.to_string(),
            other => bail!("{place}: {key} = {other}: expected a string, number, boolean or array"),
        })
    };
    let mut out = Vec::new();
    match value {
        toml::Value::Boolean(true) => out.push(flag),
        toml::Value::Boolean(false) => {}
        toml::Value::Array(items) => {
            for v in items {
                out.push(flag.clone());
                out.push(scalar(v)?);
            }
        }
        // The scene (or volume) is the one positional argument.
        v if key == "input" || key == "scene" => out.push(scalar(v)?),
        v => {
            out.push(flag);
            out.push(scalar(v)?);
        }
    }
    Ok(out)
}
