//! Launch files that build on others: `include = ["base.toml"]` merges other launch files in
//! first, and `[args]` declares arguments with defaults that `${name}` uses in strings, as ros2
//! launch files do. The result is one plain table, validated like any launch file.
//!
//! * Included files come first, in order (their own includes before them); this file's keys
//!   override theirs: `[run]` and `[args]` key by key, a `[[process]]` with the name of an
//!   included one key by key, other processes are appended.
//! * `--set args.NAME=VALUE` overrides a default.
//! * A string that is exactly `"${name}"` becomes the argument's value with its type
//!   (`trials = "${trials}"` is an integer); in a longer string, or inside an array, the value's
//!   text is spliced in (`args = ["--modules", "${modules}"]`).
//! * Built in: `${launch_dir}` is the launch file's directory (files next to it, whatever the
//!   working directory), and `${run_dir}` is left for the launcher, which writes the run's
//!   directory into a process's `args` and `env` when it starts it (per-run paths: a device
//!   link, a log).

use std::path::{Path, PathBuf};

use toml::{Table, Value};

use crate::launch_file::LaunchError;

fn error(file: &Path, text: Option<&str>, span: Option<std::ops::Range<usize>>, message: impl Into<String>) -> LaunchError {
    let location = text.zip(span).map(|(t, s)| {
        let before = &t[..s.start.min(t.len())];
        (before.matches('\n').count() + 1, before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1)
    });
    LaunchError { file: file.to_path_buf(), location, message: message.into() }
}

/// True if the table uses includes or arguments.
pub(crate) fn needed(table: &Table) -> bool {
    table.contains_key("include") || table.contains_key("args")
}

/// Merges the includes of `file` (parsed as `table`) and returns the one table, with `[args]`
/// still in it (not substituted yet).
pub(crate) fn merge_includes(file: &Path, mut table: Table, stack: &mut Vec<PathBuf>) -> Result<Table, LaunchError> {
    let me = std::fs::canonicalize(file).unwrap_or_else(|_| file.to_path_buf());
    if stack.contains(&me) {
        let chain: Vec<String> = stack.iter().chain([&me]).map(|p| p.display().to_string()).collect();
        return Err(error(file, None, None, format!("include cycle: {}", chain.join(" -> "))));
    }
    // `${launch_dir}` is the directory of the file it is written in, also in included files.
    let dir = me.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
    fill_launch_dir(&mut table, &dir.display().to_string());
    stack.push(me.clone());
    let includes = match table.remove("include") {
        None => Vec::new(),
        Some(Value::Array(items)) => items
            .into_iter()
            .map(|v| match v {
                Value::String(s) => Ok(s),
                other => Err(error(file, None, None, format!("include: {other} is not a file name"))),
            })
            .collect::<Result<Vec<_>, _>>()?,
        Some(other) => return Err(error(file, None, None, format!("include = {other}: expected a list of files"))),
    };
    let base_dir = file.parent().unwrap_or(Path::new("."));
    let mut merged = Table::new();
    for inc in includes {
        let path = base_dir.join(&inc);
        let text = std::fs::read_to_string(&path).map_err(|e| error(file, None, None, format!("include {inc:?}: cannot read {}: {e}", path.display())))?;
        let parsed: Table = toml::from_str(&text).map_err(|e| error(&path, Some(&text), e.span(), e.message().to_string()))?;
        let expanded = merge_includes(&path, parsed, stack)?;
        merge(&mut merged, expanded).map_err(|m| error(&path, None, None, m))?;
    }
    merge(&mut merged, table).map_err(|m| error(file, None, None, m))?;
    stack.pop();
    Ok(merged)
}

/// Replaces `${launch_dir}` in every string of `table` with `dir`.
fn fill_launch_dir(table: &mut Table, dir: &str) {
    fn fill(v: &mut Value, dir: &str) {
        match v {
            Value::String(s) if s.contains(LAUNCH_DIR_REF) => *s = s.replace(LAUNCH_DIR_REF, dir),
            Value::Array(items) => items.iter_mut().for_each(|v| fill(v, dir)),
            Value::Table(t) => t.iter_mut().for_each(|(_, v)| fill(v, dir)),
            _ => {}
        }
    }
    table.iter_mut().for_each(|(_, v)| fill(v, dir));
}

/// How a launch file names its own directory.
const LAUNCH_DIR_REF: &str = "${launch_dir}";

/// Merges `top` over `base`.
fn merge(base: &mut Table, top: Table) -> Result<(), String> {
    for (key, value) in top {
        match (key.as_str(), base.get_mut(&key), value) {
            ("process", Some(Value::Array(procs)), Value::Array(new)) => {
                for p in new {
                    let Value::Table(p) = p else { return Err("[[process]] entries must be tables".into()) };
                    let name = p.get("name").and_then(Value::as_str).map(str::to_string);
                    match procs.iter_mut().filter_map(Value::as_table_mut).find(|q| name.is_some() && q.get("name").and_then(Value::as_str) == name.as_deref()) {
                        Some(existing) => existing.extend(p),
                        None => procs.push(Value::Table(p)),
                    }
                }
            }
            (_, Some(Value::Table(old)), Value::Table(new)) => old.extend(new),
            (_, _, value) => {
                base.insert(key, value);
            }
        }
    }
    Ok(())
}

/// The built-in argument the launcher fills in when it starts a process.
pub const RUN_DIR: &str = "run_dir";
/// How `${run_dir}` stays in a process's arguments until then.
pub const RUN_DIR_PLACEHOLDER: &str = "${run_dir}";

/// Replaces every `${name}` in `table` (but in `[args]` itself) with the argument's value.
pub(crate) fn substitute(file: &Path, table: &mut Table) -> Result<(), LaunchError> {
    let mut args = match table.get("args") {
        None => Table::new(),
        Some(Value::Table(t)) => t.clone(),
        Some(other) => return Err(error(file, None, None, format!("args = {other}: expected a table of NAME = default"))),
    };
    args.entry(RUN_DIR).or_insert_with(|| Value::String(RUN_DIR_PLACEHOLDER.to_string()));
    for (key, value) in table.iter_mut().filter(|(k, _)| k.as_str() != "args") {
        substitute_value(value, &args, false, key).map_err(|m| error(file, None, None, m))?;
    }
    Ok(())
}

fn substitute_value(value: &mut Value, args: &Table, in_array: bool, at: &str) -> Result<(), String> {
    match value {
        Value::String(s) => {
            if let Some(name) = s.strip_prefix("${").and_then(|r| r.strip_suffix('}')).filter(|n| !n.contains('}') && !in_array) {
                *value = lookup(args, name, at)?.clone();
            } else if s.contains("${") {
                *s = splice(s, args, at)?;
            }
        }
        Value::Array(items) => {
            for (i, v) in items.iter_mut().enumerate() {
                substitute_value(v, args, true, &format!("{at}[{i}]"))?;
            }
        }
        Value::Table(t) => {
            for (k, v) in t.iter_mut() {
                substitute_value(v, args, in_array, &format!("{at}.{k}"))?;
            }
        }
        _ => {}
    }
    Ok(())
}

fn lookup<'a>(args: &'a Table, name: &str, at: &str) -> Result<&'a Value, String> {
    args.get(name).ok_or_else(|| {
        let known: Vec<&str> = args.keys().map(String::as_str).collect();
        format!("{at}: unknown argument ${{{name}}} (declared in [args]: {})", if known.is_empty() { "none".to_string() } else { known.join(", ") })
    })
}

/// `text` with every `${name}` replaced by the text of the argument's value.
fn splice(text: &str, args: &Table, at: &str) -> Result<String, String> {
    let mut out = String::new();
    let mut rest = text;
    while let Some(start) = rest.find("${") {
        out.push_str(&rest[..start]);
        let end = rest[start..].find('}').ok_or_else(|| format!("{at}: unclosed ${{ in {text:?}"))? + start;
        let v = lookup(args, &rest[start + 2..end], at)?;
        match v {
            Value::String(s) => out.push_str(s),
            Value::Integer(_) | Value::Float(_) | Value::Boolean(_) => out.push_str(&v.to_string()),
            other => return Err(format!("{at}: argument {} = {other} cannot be spliced into a string", &rest[start + 2..end])),
        }
        rest = &rest[end + 1..];
    }
    out.push_str(rest);
    Ok(out)
}
