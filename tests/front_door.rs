//! The README is the front door, and it stays true by these checks.
//!
//! - `README.md` has at most 250 lines: the measurements live in `docs/`.
//! - Every relative link of `README.md`, `python/README.md` and
//!   `docs/*.md` resolves to a file of the repository, and every `#anchor`
//!   into a markdown file names one of its headings (GitHub's slugs).
//! - Every shell command in their ```` ```sh ````, ```` ```bash ````,
//!   ```` ```console ```` and ```` ```shell ```` blocks is checked by a rule
//!   ([`check_command`]): `cargo run -p pm-sim -- <args>` and
//!   `cargo run -p pm-daemon -- <args>` (or `pm-sim <args>`,
//!   `pm-daemon <args>`) run the binary with `<args> --help`, so that clap
//!   validates the subcommand, every flag and every value shown before it
//!   prints the help and exits 0; the others (`cargo test --test`, `cargo
//!   bench --bench`, `cargo run --example`, `bash <script>`, `python
//!   <file>`, `python -m pmech.<module>`, `pip install '.[extra]'`,
//!   `jupyter lab <path>`) must name targets, files, modules and extras that
//!   exist. A command with no rule fails the test, so a new kind of command
//!   needs a rule here. A command with a placeholder (`<file>`, `…`) is
//!   skipped and counted; the README may have none.
//!
//! Each checker is shown to fail on a deliberately wrong input.
//!
//! The binaries are the ones of this test's profile in this target
//! directory: `cargo test --workspace` has just built them for pm-sim's and
//! pm-daemon's own tests. When they are missing or older than a source file
//! of pm-core, pm-sim or pm-daemon (a lone `cargo test --test front_door`),
//! the test builds them first with `cargo build -p pm-sim -p pm-daemon
//! --bins`.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::SystemTime;

/// The README's hard limit.
const README_MAX_LINES: usize = 250;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn read(path: &Path) -> String {
    fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `docs/*.md`, sorted.
fn docs_pages() -> Vec<PathBuf> {
    let mut pages: Vec<PathBuf> = fs::read_dir(root().join("docs"))
        .expect("docs/")
        .map(|entry| entry.expect("docs/ entry").path())
        .filter(|path| path.extension().is_some_and(|ext| ext == "md"))
        .collect();
    pages.sort();
    pages
}

/// Every markdown file whose links are checked.
fn markdown_files() -> Vec<PathBuf> {
    let mut files = vec![root().join("README.md"), root().join("python/README.md")];
    files.extend(docs_pages());
    files
}

fn relative(path: &Path) -> String {
    path.strip_prefix(root())
        .unwrap_or(path)
        .display()
        .to_string()
}

// ---------------------------------------------------------------- markdown

/// A fenced code block: its info string (`sh`, `rust`, ...) and its lines.
struct Fence {
    info: String,
    lines: Vec<String>,
}

/// Splits markdown into the lines outside fenced code blocks (with their
/// line numbers, from 1) and the fenced blocks. Fences may be indented (a
/// block inside a list item) and use ``` or ~~~.
fn split_fences(text: &str) -> (Vec<(usize, &str)>, Vec<Fence>) {
    let mut prose = Vec::new();
    let mut fences = Vec::new();
    let mut open: Option<(String, Fence)> = None;
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        let marker: String = trimmed
            .chars()
            .take_while(|&c| c == '`' || c == '~')
            .collect();
        let is_fence = marker.len() >= 3 && marker.chars().all(|c| marker.starts_with(c));
        match &mut open {
            Some((opening, fence)) => {
                if is_fence
                    && marker.starts_with(opening.as_str())
                    && trimmed[marker.len()..].trim().is_empty()
                {
                    let (_, fence) = open.take().expect("open fence");
                    fences.push(fence);
                } else {
                    fence.lines.push(line.to_string());
                }
            }
            None if is_fence => {
                let info = trimmed[marker.len()..].trim();
                let info = info.split_whitespace().next().unwrap_or("").to_string();
                open = Some((
                    marker,
                    Fence {
                        info,
                        lines: Vec::new(),
                    },
                ));
            }
            None => prose.push((i + 1, line)),
        }
    }
    if let Some((_, fence)) = open {
        fences.push(fence);
    }
    (prose, fences)
}

/// The line with its inline code spans blanked out (a link in backticks is
/// not a link).
fn without_code_spans(line: &str) -> String {
    let chars: Vec<char> = line.chars().collect();
    let mut out = String::with_capacity(line.len());
    let mut i = 0;
    while i < chars.len() {
        if chars[i] != '`' {
            out.push(chars[i]);
            i += 1;
            continue;
        }
        let run = chars[i..].iter().take_while(|&&c| c == '`').count();
        // The closing run: exactly `run` backticks.
        let mut j = i + run;
        let mut close = None;
        while j < chars.len() {
            if chars[j] == '`' {
                let len = chars[j..].iter().take_while(|&&c| c == '`').count();
                if len == run {
                    close = Some(j);
                    break;
                }
                j += len;
            } else {
                j += 1;
            }
        }
        match close {
            Some(j) => {
                out.push(' ');
                i = j + run;
            }
            None => {
                // An unmatched run is literal text.
                out.extend(&chars[i..i + run]);
                i += run;
            }
        }
    }
    out
}

/// GitHub's anchor of a heading: the rendered text lower-cased, everything
/// but letters, marks, numbers, `_`, `-` and spaces dropped, spaces turned
/// into `-`.
fn slug(heading: &str) -> String {
    // Render what matters: a link `[text](url)` shows only its text.
    let mut rendered = String::new();
    let mut rest = heading;
    while let Some(start) = rest.find("](") {
        let close = rest[start..].find(')').map(|c| start + c);
        match close {
            Some(close) => {
                rendered.push_str(&rest[..start]);
                rest = &rest[close + 1..];
            }
            None => break,
        }
    }
    rendered.push_str(rest);
    rendered
        .to_lowercase()
        .chars()
        .filter(|&c| {
            c.is_alphanumeric()
                || c == '_'
                || c == '-'
                || c == ' '
                || ('\u{300}'..='\u{36f}').contains(&c)
        })
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The anchors of a markdown text's ATX headings, with GitHub's `-1`, `-2`
/// suffixes for repeated ones.
fn anchors(text: &str) -> BTreeSet<String> {
    let (prose, _) = split_fences(text);
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut out = BTreeSet::new();
    for (_, line) in prose {
        let trimmed = line.trim_start();
        let level = trimmed.chars().take_while(|&c| c == '#').count();
        if !(1..=6).contains(&level) || line.len() - trimmed.len() > 3 {
            continue;
        }
        let rest = &trimmed[level..];
        if !(rest.is_empty() || rest.starts_with(' ') || rest.starts_with('\t')) {
            continue;
        }
        let text = rest.trim().trim_end_matches('#').trim_end();
        let base = slug(text);
        let count = seen.entry(base.clone()).or_insert(0);
        out.insert(if *count == 0 {
            base
        } else {
            format!("{base}-{count}")
        });
        *count += 1;
    }
    out
}

/// Every link destination of a markdown text outside code: inline links and
/// images `[text](dest)`, and reference definitions `[label]: dest`; with
/// their line numbers.
fn links(text: &str) -> Vec<(usize, String)> {
    let (prose, _) = split_fences(text);
    let mut out = Vec::new();
    for (number, line) in prose {
        let line = without_code_spans(line);
        // Reference definition.
        let trimmed = line.trim_start();
        if trimmed.starts_with('[')
            && let Some(end) = trimmed.find("]:")
            && !trimmed[1..end].contains(']')
        {
            if let Some(dest) = trimmed[end + 2..].split_whitespace().next() {
                out.push((number, dest.trim_matches(['<', '>']).to_string()));
            }
            continue;
        }
        let mut rest = line.as_str();
        while let Some(start) = rest.find("](") {
            let after = &rest[start + 2..];
            // The destination runs to the matching `)` (balanced parentheses).
            let mut depth = 0usize;
            let mut end = after.len();
            for (k, c) in after.char_indices() {
                match c {
                    '(' => depth += 1,
                    ')' if depth == 0 => {
                        end = k;
                        break;
                    }
                    ')' => depth -= 1,
                    _ => {}
                }
            }
            let inside = after[..end].trim();
            // An optional title after the destination: `(dest "title")`.
            let dest = inside.split_whitespace().next().unwrap_or("");
            out.push((number, dest.trim_matches(['<', '>']).to_string()));
            rest = &after[end.min(after.len())..];
        }
    }
    out
}

/// The links of `text` (the contents of `file`) that do not resolve: a
/// missing file, or an anchor that is no heading of the markdown file it
/// points into. Web and mail links are not followed.
fn broken_links(file: &Path, text: &str) -> Vec<String> {
    let dir = file.parent().expect("a file has a directory");
    let mut broken = Vec::new();
    for (number, dest) in links(text) {
        let has_scheme = dest.split_once(':').is_some_and(|(scheme, _)| {
            !scheme.is_empty()
                && scheme
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "+.-".contains(c))
        });
        if has_scheme {
            continue;
        }
        let where_ = format!("{}:{number}: {dest}", relative(file));
        if dest.is_empty() {
            broken.push(format!("{where_} (empty link)"));
            continue;
        }
        let (path, anchor) = match dest.split_once('#') {
            Some((path, anchor)) => (path, Some(anchor)),
            None => (dest.as_str(), None),
        };
        let path = path.replace("%20", " ");
        let target = if path.is_empty() {
            file.to_path_buf()
        } else if let Some(from_root) = path.strip_prefix('/') {
            root().join(from_root)
        } else {
            dir.join(&path)
        };
        if !target.exists() {
            broken.push(format!("{where_} (no such file: {})", target.display()));
            continue;
        }
        if let Some(anchor) = anchor
            && target.extension().is_some_and(|ext| ext == "md")
        {
            let target_text = if target == file {
                text.to_string()
            } else {
                read(&target)
            };
            if !anchors(&target_text).contains(&anchor.to_lowercase()) {
                broken.push(format!(
                    "{where_} (no heading #{anchor} in {})",
                    relative(&target)
                ));
            }
        }
    }
    broken
}

// ---------------------------------------------------------------- commands

/// The shell commands of a markdown text's shell blocks: continuation
/// lines joined, `$ ` prompts and comments dropped, split at `&&`, `||`,
/// `;` and `|`; each as its words (quotes removed).
fn shell_commands(text: &str) -> Vec<Vec<String>> {
    let (_, fences) = split_fences(text);
    let mut out = Vec::new();
    for fence in fences {
        if !["sh", "bash", "console", "shell"].contains(&fence.info.as_str()) {
            continue;
        }
        let mut joined = String::new();
        let mut logical = Vec::new();
        for line in &fence.lines {
            let line = line.trim();
            let line = line.strip_prefix("$ ").unwrap_or(line);
            if let Some(head) = line.strip_suffix('\\') {
                joined.push_str(head);
                joined.push(' ');
            } else {
                joined.push_str(line);
                logical.push(core::mem::take(&mut joined));
            }
        }
        if !joined.is_empty() {
            logical.push(joined);
        }
        for line in logical {
            out.extend(split_words(&line).into_iter().filter(|c| !c.is_empty()));
        }
    }
    out
}

/// A small shell lexer: words with single and double quotes and backslash
/// escapes; an unquoted `#` at the start of a word begins a comment;
/// unquoted `&&`, `||`, `;` and `|` end a command.
fn split_words(line: &str) -> Vec<Vec<String>> {
    let mut commands = vec![Vec::new()];
    let mut word = String::new();
    let mut in_word = false;
    let mut chars = line.chars().peekable();
    let end_word = |word: &mut String, in_word: &mut bool, commands: &mut Vec<Vec<String>>| {
        if *in_word {
            commands
                .last_mut()
                .expect("a command")
                .push(core::mem::take(word));
            *in_word = false;
        }
    };
    while let Some(c) = chars.next() {
        match c {
            '\'' => {
                in_word = true;
                for q in chars.by_ref() {
                    if q == '\'' {
                        break;
                    }
                    word.push(q);
                }
            }
            '"' => {
                in_word = true;
                while let Some(q) = chars.next() {
                    match q {
                        '"' => break,
                        '\\' => word.extend(chars.next()),
                        _ => word.push(q),
                    }
                }
            }
            '\\' => {
                in_word = true;
                word.extend(chars.next());
            }
            '#' if !in_word => break,
            ' ' | '\t' => end_word(&mut word, &mut in_word, &mut commands),
            ';' | '|' | '&' => {
                end_word(&mut word, &mut in_word, &mut commands);
                if chars.peek() == Some(&c) {
                    chars.next();
                }
                commands.push(Vec::new());
            }
            _ => {
                in_word = true;
                word.push(c);
            }
        }
    }
    end_word(&mut word, &mut in_word, &mut commands);
    commands
}

/// What checking one command came to.
#[derive(Debug, PartialEq)]
enum Outcome {
    /// A pm-sim or pm-daemon command line that clap accepted.
    Binary,
    /// Another command whose files, targets, modules or extras exist.
    Reference,
    /// A command with a placeholder (`<file>`, `…`): not checked.
    Placeholder,
}

/// The tally of a set of commands.
#[derive(Debug, Default)]
struct Tally {
    binary: usize,
    reference: usize,
    placeholders: Vec<String>,
    failures: Vec<String>,
}

fn check_markdown_commands(file: &str, text: &str) -> Tally {
    let mut tally = Tally::default();
    for words in shell_commands(text) {
        let shown = words.join(" ");
        match check_command(&words) {
            Ok(Outcome::Binary) => tally.binary += 1,
            Ok(Outcome::Reference) => tally.reference += 1,
            Ok(Outcome::Placeholder) => tally.placeholders.push(format!("{file}: {shown}")),
            Err(why) => tally.failures.push(format!("{file}: `{shown}`: {why}")),
        }
    }
    tally
}

/// Checks one command (its words) by the first rule that applies.
fn check_command(words: &[String]) -> Result<Outcome, String> {
    // Environment assignments in front (`RUNS=100000 bash ...`).
    let start = words
        .iter()
        .position(|w| {
            !w.split_once('=').is_some_and(|(name, _)| {
                !name.is_empty() && name.chars().all(|c| c == '_' || c.is_ascii_alphanumeric())
            })
        })
        .ok_or("no command")?;
    let words: Vec<&str> = words[start..].iter().map(String::as_str).collect();
    if words
        .iter()
        .any(|w| w.contains('<') || w.contains('>') || w.contains('…') || w.contains("..."))
    {
        return Ok(Outcome::Placeholder);
    }
    match words.as_slice() {
        ["cargo", sub, rest @ ..] => check_cargo(sub, rest),
        // Root's network setup for pm-ethercat (docs/ethercat.md): the
        // command run inside a namespace is checked, the rest is iproute2's.
        ["ip", "netns", "exec", _namespace, rest @ ..] => {
            check_command(&rest.iter().map(|w| (*w).to_owned()).collect::<Vec<_>>())
        }
        ["ip" | "sysctl", ..] => Ok(Outcome::Reference),
        [bin @ ("pm-sim" | "pm-daemon" | "pm-ethercat"), args @ ..] => {
            run_with_help(bin, args).map(|()| Outcome::Binary)
        }
        ["bash", script, ..] => exists(script).map(|()| Outcome::Reference),
        [python, rest @ ..] if python.ends_with("python") || python.ends_with("python3") => {
            check_python(rest)
        }
        ["pip", "install", specs @ ..] => check_pip(specs),
        ["jupyter", "lab", path] => exists(path).map(|()| Outcome::Reference),
        _ => Err("no rule checks this command (add one to tests/front_door.rs)".into()),
    }
}

fn exists(path: &str) -> Result<(), String> {
    if root().join(path).exists() {
        Ok(())
    } else {
        Err(format!("{path} does not exist"))
    }
}

/// The directory of a workspace package.
fn package_dir(package: &str) -> Result<PathBuf, String> {
    match package {
        "pm-stack" => Ok(root().to_path_buf()),
        "pm-core" | "pm-sim" | "pm-daemon" | "pm-py" | "pm-ethercat" => {
            Ok(root().join("crates").join(package))
        }
        _ => Err(format!("{package} is not a package of the workspace")),
    }
}

/// The value of an option (`-p X`, `--package X`, `--package=X`) and the
/// words that are neither it nor its value.
fn take_option<'a>(words: &[&'a str], names: &[&str]) -> (Vec<&'a str>, Vec<&'a str>) {
    let mut values = Vec::new();
    let mut rest = Vec::new();
    let mut iter = words.iter();
    while let Some(&w) = iter.next() {
        if names.contains(&w) {
            if let Some(&v) = iter.next() {
                values.push(v);
            }
        } else if let Some(v) = names
            .iter()
            .find_map(|n| w.strip_prefix(n).and_then(|r| r.strip_prefix('=')))
        {
            values.push(v);
        } else {
            rest.push(w);
        }
    }
    (values, rest)
}

fn check_cargo(sub: &str, rest: &[&str]) -> Result<Outcome, String> {
    // Cargo's own words before `--`; the program's after it.
    let (cargo_words, program) = match rest.iter().position(|&w| w == "--") {
        Some(i) => (&rest[..i], Some(&rest[i + 1..])),
        None => (rest, None),
    };
    let (packages, cargo_words) = take_option(cargo_words, &["-p", "--package"]);
    let (examples, cargo_words) = take_option(&cargo_words, &["--example"]);
    let (tests, cargo_words) = take_option(&cargo_words, &["--test"]);
    let (benches, cargo_words) = take_option(&cargo_words, &["--bench"]);
    const FLAGS: [&str; 5] = ["--release", "--locked", "--bins", "--workspace", "-q"];
    if let Some(unknown) = cargo_words.iter().find(|w| !FLAGS.contains(w)) {
        return Err(format!("no rule for the cargo option {unknown}"));
    }
    for package in &packages {
        package_dir(package)?;
    }
    let package = match packages.as_slice() {
        [] => "pm-stack",
        [one] => one,
        _ if sub == "build" => return Ok(Outcome::Reference),
        _ => return Err("more than one package".into()),
    };
    let dir = package_dir(package)?;
    let file_in = |folder: &str, name: &str| {
        let file = dir.join(folder).join(format!("{name}.rs"));
        if file.exists() {
            Ok(Outcome::Reference)
        } else {
            Err(format!("{} does not exist", relative(&file)))
        }
    };
    match (
        sub,
        examples.as_slice(),
        tests.as_slice(),
        benches.as_slice(),
    ) {
        ("run", [example], [], []) => file_in("examples", example),
        ("run", [], [], []) => match package {
            "pm-sim" | "pm-daemon" | "pm-ethercat" => {
                run_with_help(package, program.unwrap_or(&[])).map(|()| Outcome::Binary)
            }
            _ => Err(format!("{package} has no binary this test knows")),
        },
        ("test", [], [test], []) => file_in("tests", test),
        ("bench", [], [], []) if package == "pm-stack" => Ok(Outcome::Reference),
        ("bench", [], [], [bench]) => {
            let manifest = read(&dir.join("Cargo.toml"));
            let declared = manifest.split("[[bench]]").skip(1).any(|section| {
                section
                    .lines()
                    .any(|l| l.trim() == format!("name = \"{bench}\""))
            });
            if declared {
                file_in("benches", bench)
            } else {
                Err(format!(
                    "no [[bench]] named {bench} in {package}'s Cargo.toml"
                ))
            }
        }
        ("build", [], [], []) => Ok(Outcome::Reference),
        _ => Err(format!("no rule for `cargo {sub}` with these options")),
    }
}

fn check_python(words: &[&str]) -> Result<Outcome, String> {
    match words {
        ["-m", "pytest", args @ ..] => {
            for path in args.iter().filter(|a| !a.starts_with('-')) {
                exists(path)?;
            }
            Ok(Outcome::Reference)
        }
        ["-m", module, ..] => {
            let Some(name) = module.strip_prefix("pmech.") else {
                return Err(format!("no rule for python -m {module}"));
            };
            let package = root().join("python/pmech");
            if package.join(format!("{name}.py")).exists()
                || package.join(name).join("__main__.py").exists()
            {
                Ok(Outcome::Reference)
            } else {
                Err(format!("pmech has no module {name}"))
            }
        }
        [script, ..] if script.ends_with(".py") => exists(script).map(|()| Outcome::Reference),
        _ => Err("no rule for this python command".into()),
    }
}

/// `pip install .` and `.[extra,...]` name the project and its extras;
/// other words are packages from the index, not checked.
fn check_pip(specs: &[&str]) -> Result<Outcome, String> {
    let pyproject = read(&root().join("pyproject.toml"));
    let extras: BTreeSet<&str> = pyproject
        .split("[project.optional-dependencies]")
        .nth(1)
        .unwrap_or("")
        .lines()
        .take_while(|l| !l.trim_start().starts_with('['))
        .filter_map(|l| l.split_once('=').map(|(name, _)| name.trim()))
        .filter(|name| !name.starts_with('#'))
        .collect();
    for spec in specs.iter().filter(|s| s.starts_with('.')) {
        let wanted = match spec.strip_prefix(".[").and_then(|s| s.strip_suffix(']')) {
            Some(list) => list.split(',').map(str::trim).collect(),
            None if *spec == "." => Vec::new(),
            None => return Err(format!("no rule for pip install {spec}")),
        };
        for extra in wanted {
            if !extras.contains(extra) {
                return Err(format!(
                    "pyproject.toml has no extra {extra:?} ({extras:?})"
                ));
            }
        }
    }
    Ok(Outcome::Reference)
}

// ---------------------------------------------------------------- binaries

/// Runs `bin args --help` and requires exit status 0: clap rejects an
/// unknown subcommand, flag or value before it reaches `--help`.
fn run_with_help(bin: &str, args: &[&str]) -> Result<(), String> {
    let path = binary_dir()?.join(format!("{bin}{}", std::env::consts::EXE_SUFFIX));
    let output = Command::new(&path)
        .args(args)
        .arg("--help")
        .current_dir(root())
        .output()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    if output.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{bin} {} --help: {}: {}",
            args.join(" "),
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        ))
    }
}

/// The newest modification time of the files under `path`.
fn newest(path: &Path) -> SystemTime {
    let meta = fs::metadata(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    if !meta.is_dir() {
        return meta.modified().expect("mtime");
    }
    fs::read_dir(path)
        .expect("read_dir")
        .map(|entry| newest(&entry.expect("entry").path()))
        .max()
        .unwrap_or(SystemTime::UNIX_EPOCH)
}

/// The directory of this profile's pm-sim and pm-daemon, built first if
/// they are missing or older than their sources.
fn binary_dir() -> Result<PathBuf, String> {
    static DIR: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    DIR.get_or_init(|| {
        // <target>/<profile>/deps/front_door-<hash>
        let exe = std::env::current_exe().map_err(|e| e.to_string())?;
        let profile_dir = exe
            .parent()
            .and_then(Path::parent)
            .ok_or("no profile directory")?
            .to_path_buf();
        let target_dir = profile_dir.parent().ok_or("no target directory")?;
        let sources = ["Cargo.toml", "Cargo.lock"]
            .iter()
            .map(|f| root().join(f))
            .chain(
                ["pm-core", "pm-sim", "pm-daemon", "pm-ethercat"]
                    .iter()
                    .flat_map(|c| {
                        let dir = root().join("crates").join(c);
                        [dir.join("src"), dir.join("Cargo.toml")]
                    }),
            )
            .map(|p| newest(&p))
            .max()
            .expect("sources");
        let fresh = ["pm-sim", "pm-daemon", "pm-ethercat"].iter().all(|bin| {
            let path = profile_dir.join(format!("{bin}{}", std::env::consts::EXE_SUFFIX));
            fs::metadata(path)
                .and_then(|m| m.modified())
                .is_ok_and(|built| built >= sources)
        });
        if !fresh {
            let profile = match profile_dir.file_name().and_then(|n| n.to_str()) {
                Some("debug") => "dev".to_string(),
                Some(name) => name.to_string(),
                None => return Err("no profile name".into()),
            };
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let output = Command::new(cargo)
                .args([
                    "build",
                    "-p",
                    "pm-sim",
                    "-p",
                    "pm-daemon",
                    "-p",
                    "pm-ethercat",
                    "--bins",
                ])
                .args(["--profile", &profile])
                .arg("--target-dir")
                .arg(target_dir)
                .current_dir(root())
                .output()
                .map_err(|e| format!("cargo build: {e}"))?;
            if !output.status.success() {
                return Err(format!(
                    "cargo build -p pm-sim -p pm-daemon --bins: {}",
                    String::from_utf8_lossy(&output.stderr)
                ));
            }
        }
        Ok(profile_dir)
    })
    .clone()
}

// ---------------------------------------------------------------- tests

#[test]
fn the_readme_is_at_most_250_lines() {
    let lines = read(&root().join("README.md")).lines().count();
    assert!(
        lines <= README_MAX_LINES,
        "README.md has {lines} lines (at most {README_MAX_LINES}): move the measurements to docs/"
    );
}

#[test]
fn every_relative_link_resolves() {
    let mut broken = Vec::new();
    let mut count = 0;
    for file in markdown_files() {
        let text = read(&file);
        count += links(&text).len();
        broken.extend(broken_links(&file, &text));
    }
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
    // The README alone links every docs page.
    assert!(
        count >= 40,
        "only {count} links found: is the parser blind?"
    );
    let readme = read(&root().join("README.md"));
    for page in docs_pages() {
        let name = format!("docs/{}", page.file_name().expect("name").to_string_lossy());
        assert!(
            readme.contains(&format!("]({name}")),
            "README.md does not link {name}"
        );
    }
}

#[test]
fn a_broken_link_or_anchor_is_reported() {
    let file = root().join("README.md");
    let text = "\
# A page

[fine](docs/accuracy.md) and [its heading](docs/accuracy.md#the-bars), \
![a figure](docs/sweep_map.png), [here](#a-page), [web](https://example.invalid/x.md),
[missing](docs/no-such-page.md) and [a wrong anchor](docs/accuracy.md#no-such-heading),
`[in code](not-a-link.md)` and [a wrong local anchor](#no-such-section)

```sh
[in a fence](not-a-link-either.md)
```

[reference]: docs/missing-too.md
";
    let broken = broken_links(&file, text);
    let named: Vec<&str> = broken
        .iter()
        .map(|b| {
            b.split(": ")
                .nth(1)
                .expect("dest")
                .split(' ')
                .next()
                .expect("dest")
        })
        .collect();
    assert_eq!(
        named,
        [
            "docs/no-such-page.md",
            "docs/accuracy.md#no-such-heading",
            "#no-such-section",
            "docs/missing-too.md"
        ],
        "{broken:#?}"
    );
}

#[test]
fn anchors_are_githubs_slugs() {
    assert_eq!(
        slug("Live notebook (`pmech.live`)"),
        "live-notebook-pmechlive"
    );
    assert_eq!(
        slug("Machine-tool accuracy: friction, drive lag, delay (issue 19)"),
        "machine-tool-accuracy-friction-drive-lag-delay-issue-19"
    );
    assert_eq!(
        slug("The program (`pm_sim::identification::consistent`)"),
        "the-program-pm_simidentificationconsistent"
    );
    assert_eq!(slug("A [link](x.md) in it"), "a-link-in-it");
    let repeated = anchors("# Measured\n\n## Measured\n\n```sh\n# not a heading\n```\n");
    assert_eq!(
        repeated,
        BTreeSet::from(["measured".to_string(), "measured-1".to_string()])
    );
}

#[test]
fn the_readmes_commands_are_valid() {
    let tally = check_markdown_commands("README.md", &read(&root().join("README.md")));
    assert!(
        tally.failures.is_empty(),
        "README.md commands that fail:\n{}",
        tally.failures.join("\n")
    );
    assert!(
        tally.placeholders.is_empty(),
        "the README's commands must run as shown: {:?}",
        tally.placeholders
    );
    eprintln!(
        "README.md: {} pm-sim / pm-daemon command lines validated by clap, {} other commands' references checked",
        tally.binary, tally.reference
    );
    // Not vacuous: the Quick start's daemon and the capabilities' commands.
    assert!(
        tally.binary >= 10,
        "only {} binary commands checked",
        tally.binary
    );
    assert!(
        tally.reference >= 5,
        "only {} other commands checked",
        tally.reference
    );
}

#[test]
fn the_docs_commands_are_valid() {
    let mut total = Tally::default();
    for page in docs_pages() {
        let tally = check_markdown_commands(&relative(&page), &read(&page));
        total.binary += tally.binary;
        total.reference += tally.reference;
        total.placeholders.extend(tally.placeholders);
        total.failures.extend(tally.failures);
    }
    assert!(
        total.failures.is_empty(),
        "docs/ commands that fail:\n{}",
        total.failures.join("\n")
    );
    eprintln!(
        "docs/: {} pm-sim / pm-daemon command lines validated by clap, {} other commands' \
         references checked, {} skipped for a placeholder: {:?}",
        total.binary,
        total.reference,
        total.placeholders.len(),
        total.placeholders
    );
    assert!(
        total.binary >= 30,
        "only {} binary commands checked",
        total.binary
    );
    assert!(
        total.reference >= 20,
        "only {} other commands checked",
        total.reference
    );
}

#[test]
fn a_wrong_command_is_reported() {
    let text = "\
```sh
cargo run --release -p pm-sim -- paper --no-such-flag 1    # a made-up flag
cargo run --release -p pm-sim -- no-such-subcommand
cargo run --release -p pm-sim -- paper --controller no-such-controller
cargo run --release -p pm-daemon -- --no-such-flag
pm-daemon emulator --preset no-such-preset
cargo run --release -p pm-daemon --example no_such_example
cargo test --test no_such_test
cargo bench --bench no_such_bench
bash scripts/no-such-script.sh
python -m pmech.no_such_module
pip install '.[no-such-extra]'
jupyter lab python/examples/no-such.ipynb
make everything
```

```console
$ cargo run -p pm-sim -- table && pm-sim paper --gains paper
```
";
    let tally = check_markdown_commands("test", text);
    assert_eq!(tally.failures.len(), 13, "{:#?}", tally.failures);
    assert!(
        tally.failures[0].contains("--no-such-flag"),
        "{}",
        tally.failures[0]
    );
    // The same pipeline accepts the right ones: `&&` splits, `$ ` is a prompt.
    assert_eq!(tally.binary, 2, "{tally:?}");
    assert!(tally.placeholders.is_empty());
    assert_eq!(
        check_command(&["pm-sim".into(), "calibrate".into(), "<file>".into()]),
        Ok(Outcome::Placeholder)
    );
}
