//! One TOML file for every command (`tandem --config FILE COMMAND`,
//! `TANDEM_CONFIG`).
//!
//! The file holds what the command line would: a table per command, named
//! as it is typed (`[orchestrator]`, `[gateway]`, `[trial.start]`), whose
//! keys are the long options (`listen = "0.0.0.0:50051"`, `lease-seconds =
//! 10`; `_` may stand for `-`), and, at the top, keys that every command
//! having such an option takes (`datastore = "postgres://…"`, `token =
//! "…"`). One file thus configures every service of a deployment.
//!
//! What wins: the command line, then the option's `TANDEM_…` variable, then
//! the file, then the default. The file goes in as the options it stands
//! for, so clap checks its values as it checks typed ones; a key that names
//! no option (or a table no command) fails at start, naming the key, and
//! `tandem config print` shows what a command would run with, and where
//! each value comes from, with secrets masked.

use std::collections::BTreeMap;
use std::ffi::{OsStr, OsString};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::parser::ValueSource;
use clap::{Arg, ArgMatches, Args, Command, Parser};
use toml::{Table, Value};

/// `--config FILE` of both binaries.
#[derive(Debug, Clone, Default, Args)]
pub struct ConfigArg {
    /// A TOML file of options, given before the command: a table per
    /// command (`[orchestrator]`, `[gateway]`, …) with the long options as
    /// keys, and keys at the top that every command with that option
    /// takes. The command line and the `TANDEM_…` variables win over it.
    // Not `global`: `tandem env sample --config` and `tandem job start
    // --config` keep their own (a grid's and a job's JSON).
    #[arg(long, env = "TANDEM_CONFIG", value_name = "FILE")]
    config: Option<PathBuf>,
}

impl ConfigArg {
    /// The file, if one is given.
    pub fn path(&self) -> Option<&Path> {
        self.config.as_deref()
    }
}

/// `tandem config …`.
#[derive(Debug, clap::Subcommand)]
pub enum ConfigCommand {
    /// Print the options each command would run with (TOML, with where
    /// each value comes from; secrets masked).
    Print {
        /// Commands as typed, with `.` between words (`orchestrator`,
        /// `trial.start`); by default every server.
        commands: Vec<String>,
    },
}

/// The server commands `tandem config print` shows by default.
const SERVERS: [&str; 6] = [
    "up",
    "orchestrator",
    "agent",
    "encoder",
    "gateway",
    "trainer",
];

/// Parses the process's arguments as `P`, with the values of `--config
/// FILE` (or `TANDEM_CONFIG`) for the options given neither on the command
/// line nor in the environment. A bad file exits with its error, as a bad
/// argument does.
pub fn parse<P: Parser>() -> P {
    let argv: Vec<OsString> = std::env::args_os().collect();
    match with_file(P::command(), argv) {
        Ok(argv) => P::parse_from(argv),
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::exit(2)
        }
    }
}

/// `argv` with the config file's options inserted, each after the word of
/// the command it belongs to; `argv` itself where no file is given or the
/// arguments do not parse (clap then says why).
///
/// # Errors
/// A file that cannot be read, is not TOML, or has a key that names no
/// option.
pub fn with_file(root: Command, argv: Vec<OsString>) -> Result<Vec<OsString>> {
    let mut root = root;
    root.build();
    if !root.get_arguments().any(|a| a.get_id() == "config") {
        return Ok(argv);
    }
    let Ok(matches) = root.clone().ignore_errors(true).try_get_matches_from(&argv) else {
        return Ok(argv);
    };
    let Ok(Some(path)) = matches.try_get_one::<PathBuf>("config") else {
        return Ok(argv);
    };
    let file = ConfigFile::read(path, &root)?;

    // The commands typed, from the root down, each with its matches and
    // the index in argv after which its options go.
    let mut levels = vec![(root.clone(), matches.clone(), 1usize, Vec::<String>::new())];
    let mut at = 1;
    loop {
        let (command, matches, _, words) = levels.last().expect("the root");
        let Some((name, sub_matches)) = matches.subcommand() else {
            break;
        };
        let sub = command
            .find_subcommand(name)
            .expect("clap matched it")
            .clone();
        let found = argv[at..]
            .iter()
            .position(|a| a == OsStr::new(name))
            .map_or(argv.len(), |i| at + i);
        at = (found + 1).min(argv.len());
        let mut words = words.clone();
        words.push(name.to_owned());
        let sub_matches = sub_matches.clone();
        levels.push((sub, sub_matches, at, words));
    }

    // Each option the file sets, once: a command's own table wins over the
    // keys at the top, which go to the first command (from the root) that
    // has the option.
    let mut inserts: BTreeMap<usize, Vec<OsString>> = BTreeMap::new();
    let mut set = std::collections::HashSet::new();
    for (command, matches, at, words) in levels.iter().rev() {
        for (key, value) in file.section(words) {
            let arg = option(command, key).expect("checked when read");
            if set.insert(arg.get_id().clone()) && !given(matches, arg) {
                let key = dotted(words, key);
                inserts
                    .entry(*at)
                    .or_default()
                    .extend(tokens(arg, &key, value)?);
            }
        }
    }
    for (key, value) in file.top() {
        let Some((arg, matches, at)) = levels
            .iter()
            .find_map(|(c, m, at, _)| option(c, key).map(|a| (a, m, at)))
        else {
            continue;
        };
        if set.insert(arg.get_id().clone()) && !given(matches, arg) {
            inserts
                .entry(*at)
                .or_default()
                .extend(tokens(arg, key, value)?);
        }
    }
    let mut argv = argv;
    for (at, tokens) in inserts.into_iter().rev() {
        argv.splice(at..at, tokens);
    }
    Ok(argv)
}

/// Runs `tandem config print` for the binary whose command is `root`.
///
/// # Errors
/// A command that does not exist, or a bad config file.
pub fn run(root: Command, command: &ConfigCommand, config: Option<&Path>) -> Result<()> {
    let ConfigCommand::Print { commands } = command;
    let mut root = root;
    root.build();
    let file = config.map(|p| ConfigFile::read(p, &root)).transpose()?;
    let file = file.unwrap_or_default();
    let paths: Vec<Vec<String>> = if commands.is_empty() {
        SERVERS
            .iter()
            .filter(|s| root.find_subcommand(s).is_some())
            .map(|s| vec![(*s).to_owned()])
            .collect()
    } else {
        commands
            .iter()
            .map(|c| c.split('.').map(str::to_owned).collect())
            .collect()
    };
    let mut out = String::from("# Every command\n");
    print_options(&mut out, &root, &[], &file, &root);
    for path in paths {
        let mut command = &root;
        for word in &path {
            command = command
                .find_subcommand(word)
                .with_context(|| format!("no command `{}`", path.join(" ")))?;
        }
        out.push_str(&format!("\n[{}]\n", path.join(".")));
        print_options(&mut out, command, &path, &file, &root);
    }
    print!("{out}");
    Ok(())
}

/// A config file, read and checked against the commands.
#[derive(Debug, Default)]
struct ConfigFile {
    table: Table,
}

impl ConfigFile {
    /// Reads `path` and checks that every table names a command and every
    /// key an option.
    fn read(path: &Path, root: &Command) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the config file {}", path.display()))?;
        let table: Table = text
            .parse()
            .with_context(|| format!("config file {}", path.display()))?;
        check_table(root, &table, &[], root)
            .with_context(|| format!("config file {}", path.display()))?;
        Ok(Self { table })
    }

    /// The keys at the top that are options, not tables.
    fn top(&self) -> impl Iterator<Item = (&str, &Value)> {
        self.table
            .iter()
            .filter(|(_, v)| !v.is_table())
            .map(|(k, v)| (k.as_str(), v))
    }

    /// The options of the command `words` (the top's for none).
    fn section(&self, words: &[String]) -> impl Iterator<Item = (&str, &Value)> {
        let mut table = Some(&self.table);
        for word in words {
            table = table.and_then(|t| t.get(word)).and_then(Value::as_table);
        }
        let own = !words.is_empty();
        table
            .into_iter()
            .flatten()
            .filter(move |(_, v)| own && !v.is_table())
            .map(|(k, v)| (k.as_str(), v))
    }

    /// What the file says for `arg` of the command `words`: its own table,
    /// else the top.
    fn value(&self, words: &[String], arg: &Arg) -> Option<(&Value, String)> {
        let long = arg.get_long()?;
        let matches = |k: &str| normal(k) == long;
        if let Some((k, v)) = self.section(words).find(|(k, _)| matches(k)) {
            return Some((v, dotted(words, k)));
        }
        self.top()
            .find(|(k, _)| matches(k))
            .map(|(k, v)| (v, k.to_owned()))
    }
}

/// Checks the table of `command` (`words` from the root): tables are its
/// subcommands, other keys its options (or, at the top, some command's).
fn check_table(command: &Command, table: &Table, words: &[String], root: &Command) -> Result<()> {
    for (key, value) in table {
        let path = dotted(words, key);
        if let Some(sub) = value.as_table() {
            let Some(subcommand) = command.find_subcommand(key) else {
                bail!(
                    "[{path}] names no command (there are {})",
                    names(command.get_subcommands().map(|c| c.get_name().to_owned()))
                );
            };
            let mut deeper = words.to_vec();
            deeper.push(key.clone());
            check_table(subcommand, sub, &deeper, root)?;
            continue;
        }
        let arg = if words.is_empty() {
            anywhere(root, key)
        } else {
            option(command, key)
        };
        let Some(arg) = arg else {
            let known = names(
                command
                    .get_arguments()
                    .filter_map(|a| settable(a).then(|| a.get_long()).flatten())
                    .map(str::to_owned),
            );
            if words.is_empty() {
                bail!("unknown key `{path}`: no command has --{}", normal(key));
            }
            bail!("unknown key `{path}`: `{}` takes {known}", words.join(" "));
        };
        tokens(arg, &path, value)?;
    }
    Ok(())
}

/// The option `--key` of `command` that a file may set.
fn option<'c>(command: &'c Command, key: &str) -> Option<&'c Arg> {
    let long = normal(key);
    command
        .get_arguments()
        .find(|a| settable(a) && a.get_long() == Some(long.as_str()))
}

/// The option `--key` of any command below `command` (or itself).
fn anywhere<'c>(command: &'c Command, key: &str) -> Option<&'c Arg> {
    option(command, key).or_else(|| command.get_subcommands().find_map(|sub| anywhere(sub, key)))
}

/// Whether a file may set `arg`: a named option, not help, version or the
/// config file itself.
fn settable(arg: &Arg) -> bool {
    !arg.is_positional()
        && !matches!(arg.get_id().as_str(), "help" | "version" | "config")
        && arg.get_long().is_some()
}

/// Whether the command line or the environment gave `arg` already.
fn given(matches: &ArgMatches, arg: &Arg) -> bool {
    matches!(
        matches.value_source(arg.get_id().as_str()),
        Some(ValueSource::CommandLine | ValueSource::EnvVariable)
    )
}

/// The arguments that stand for `value` of `arg` (`key` names it in
/// errors): `--long=value`, repeated for an array; a flag's `true` is
/// `--long`, its `false` nothing.
fn tokens(arg: &Arg, key: &str, value: &Value) -> Result<Vec<OsString>> {
    let long = arg.get_long().expect("settable options are named");
    if !arg.get_action().takes_values() {
        return match value {
            Value::Boolean(true) => Ok(vec![format!("--{long}").into()]),
            Value::Boolean(false) => Ok(Vec::new()),
            _ => bail!("`{key}` is a switch: true or false"),
        };
    }
    let scalar = |v: &Value| -> Result<OsString> {
        Ok(format!("--{long}={}", text(v).with_context(|| format!("`{key}`"))?).into())
    };
    match value {
        Value::Array(items) => items.iter().map(scalar).collect(),
        v => Ok(vec![scalar(v)?]),
    }
}

/// A scalar as the command line would have it.
fn text(value: &Value) -> Result<String> {
    Ok(match value {
        Value::String(s) => s.clone(),
        Value::Integer(i) => i.to_string(),
        Value::Float(f) => f.to_string(),
        Value::Boolean(b) => b.to_string(),
        Value::Datetime(d) => d.to_string(),
        Value::Array(_) | Value::Table(_) => bail!("a string, number or boolean"),
    })
}

/// Prints `command`'s own options (`words` names it) as TOML lines, each
/// with its value's source.
fn print_options(
    out: &mut String,
    command: &Command,
    words: &[String],
    file: &ConfigFile,
    root: &Command,
) {
    for arg in command.get_arguments().filter(|a| settable(a)) {
        let every = root.get_arguments().any(|a| a.get_id() == arg.get_id());
        if !words.is_empty() && every {
            continue; // under "Every command"
        }
        let long = arg.get_long().expect("settable options are named");
        let env = arg
            .get_env()
            .and_then(|name| std::env::var(name).ok().map(|v| (name, v)))
            .filter(|(_, v)| !v.is_empty());
        let (value, source) = if let Some((name, v)) = env {
            let values = match arg.get_value_delimiter() {
                Some(d) => v.split(d).map(str::to_owned).collect(),
                None => vec![v],
            };
            (Some(values), format!("env {}", name.to_string_lossy()))
        } else if let Some((v, key)) = file.value(words, arg) {
            let values = match v {
                Value::Array(items) => items.iter().filter_map(|i| text(i).ok()).collect(),
                v => text(v).ok().into_iter().collect(),
            };
            (Some(values), format!("file: {key}"))
        } else if !arg.get_default_values().is_empty() {
            let values = arg
                .get_default_values()
                .iter()
                .map(|v| v.to_string_lossy().into_owned())
                .collect();
            (Some(values), "default".to_owned())
        } else {
            (None, String::new())
        };
        let Some(mut values) = value else {
            out.push_str(&format!("# {long} = (unset)\n"));
            continue;
        };
        if arg.is_hide_env_values_set() {
            values = values.iter().map(|v| mask(v)).collect();
        }
        let shown = if !arg.get_action().takes_values() {
            let on = values
                .first()
                .is_some_and(|v| matches!(v.as_str(), "true" | "1" | "yes" | "on"));
            Value::Boolean(on).to_string()
        } else if arg.get_num_args().is_some_and(|n| n.max_values() > 1)
            || arg.get_value_delimiter().is_some()
        {
            Value::Array(values.iter().map(|v| typed(v)).collect()).to_string()
        } else {
            typed(&values.join(",")).to_string()
        };
        out.push_str(&format!("{long} = {shown}  # {source}\n"));
    }
}

/// A value as TOML: a number where it reads back as the same text (so the
/// file it makes gives the same arguments), else a string.
fn typed(value: &str) -> Value {
    if let Ok(i) = value.parse::<i64>()
        && i.to_string() == value
    {
        return Value::Integer(i);
    }
    if let Ok(f) = value.parse::<f64>()
        && f.is_finite()
        && f.to_string() == value
    {
        return Value::Float(f);
    }
    Value::String(value.to_owned())
}

/// A secret's value as `config print` shows it: a URL with its password
/// (and any `password=` parameter) replaced by `****`, anything else
/// wholly.
fn mask(value: &str) -> String {
    let url = value.contains("://").then(|| url::Url::parse(value).ok());
    let Some(Some(mut url)) = url else {
        return "****".to_owned();
    };
    if url.password().is_some() {
        let _ = url.set_password(Some("****"));
    }
    let pairs: Vec<(String, String)> = url
        .query_pairs()
        .map(|(k, v)| {
            let secret = k.contains("password") || k.contains("token") || k == "sslkey";
            (
                k.into_owned(),
                if secret {
                    "****".into()
                } else {
                    v.into_owned()
                },
            )
        })
        .collect();
    if !pairs.is_empty() {
        url.query_pairs_mut().clear().extend_pairs(pairs);
    }
    url.to_string()
}

/// `key` with `_` for `-`, as the long options are spelled.
fn normal(key: &str) -> String {
    key.replace('_', "-")
}

/// `words.key`.
fn dotted(words: &[String], key: &str) -> String {
    let mut all = words.to_vec();
    all.push(key.to_owned());
    all.join(".")
}

/// A list for a message: `a, b and c`.
fn names(items: impl Iterator<Item = String>) -> String {
    let mut items: Vec<String> = items.map(|i| format!("`{i}`")).collect();
    items.sort();
    match items.split_last() {
        None => "nothing".to_owned(),
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} and {last}", rest.join(", ")),
    }
}

#[cfg(test)]
mod tests;
