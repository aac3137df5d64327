//! What a new user meets first: `--version` names the commit, every main command's
//! `--help` shows examples that the command line accepts, and shell completions.

use super::common_ogr::ogr;

/// The command lines of a help text's `Examples:` block, as arguments after `ogr`
/// (environment assignments, pipes, redirections and the descriptions beside them
/// left out).
fn examples(help: &str) -> Vec<Vec<String>> {
    let Some((_, block)) = help.split_once("Examples:") else {
        return Vec::new();
    };
    block
        .lines()
        .skip(1)
        .map(str::trim)
        .take_while(|l| !l.is_empty())
        .filter_map(|l| {
            let command = l.split("  ").next()?;
            let command = command.split(['|', '>']).next()?;
            let words: Vec<String> = words(command)
                .into_iter()
                .skip_while(|w| w.contains('='))
                .collect();
            (words.first().map(String::as_str) == Some("ogr")).then(|| words[1..].to_vec())
        })
        .collect()
}

/// `line` split into words as a shell splits them (double quotes group).
fn words(line: &str) -> Vec<String> {
    let (mut out, mut word, mut quoted) = (Vec::new(), String::new(), false);
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            c if c.is_whitespace() && !quoted => {
                if !word.is_empty() {
                    out.push(std::mem::take(&mut word));
                }
            }
            c => word.push(c),
        }
    }
    if !word.is_empty() {
        out.push(word);
    }
    out
}

#[test]
fn every_main_command_shows_examples_the_command_line_accepts() {
    let tmp = tempfile::tempdir().unwrap();
    let mut checked = 0;
    for command in [
        &["train"][..],
        &["eval"],
        &["inspect"],
        &["experiment"],
        &["registry"],
        &["reward"],
        &["review"],
        &["sim", "render"],
        &["vlm"],
        &["completions"],
        &[],
    ] {
        let args: Vec<&str> = command.iter().copied().chain(["--help"]).collect();
        let (code, out, err) = ogr(&args, tmp.path());
        assert_eq!(code, 0, "{args:?}: {err}");
        let found = examples(&out);
        assert!(
            !found.is_empty() || command.is_empty(),
            "{args:?} shows no examples:\n{out}"
        );
        // Each example parses: clap reads every argument before it honours --help, so
        // an option the command lacks would be refused here.
        for example in found {
            let mut with_help: Vec<&str> = example.iter().map(String::as_str).collect();
            with_help.push("--help");
            let (code, _, err) = ogr(&with_help, tmp.path());
            assert_eq!(
                code,
                0,
                "the example `ogr {}` is refused: {err}",
                example.join(" ")
            );
            checked += 1;
        }
    }
    assert!(checked >= 20, "{checked} examples");
}

#[test]
fn version_names_the_commit_and_completions_cover_the_commands() {
    let tmp = tempfile::tempdir().unwrap();
    let (code, out, _) = ogr(&["--version"], tmp.path());
    assert_eq!(code, 0);
    let commit = out
        .trim()
        .strip_prefix("ogr 0.1.0 (commit ")
        .and_then(|r| r.strip_suffix(')'))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        commit == "unknown"
            || (commit.len() == 12 && commit.chars().all(|c| c.is_ascii_hexdigit())),
        "{out}"
    );
    for (shell, mark) in [
        ("bash", "_ogr()"),
        ("zsh", "#compdef ogr"),
        ("fish", "complete -c ogr"),
    ] {
        let (code, out, err) = ogr(&["completions", shell], tmp.path());
        assert_eq!(code, 0, "{shell}: {err}");
        assert!(out.contains(mark), "{shell}: {out:.200}");
        for word in ["train", "eval", "render", "pause-for-review", "resume"] {
            assert!(out.contains(word), "{shell} completions lack {word}");
        }
    }
    let (code, _, err) = ogr(&["completions", "tcsh"], tmp.path());
    assert_eq!(code, 2);
    assert!(
        err.contains("bash") && err.contains("zsh") && err.contains("fish"),
        "{err}"
    );
}
