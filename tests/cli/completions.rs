//! `crowdspec completions SHELL`: scripts generated from the parser's own definitions, checked
//! the way a shell uses them.

use std::process::Command;

fn completions(shell: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_crowdspec"))
        .args(["completions", shell])
        .output()
        .expect("run crowdspec")
}

/// Every shell's script names every subcommand and a nested option.
#[test]
fn each_shell_gets_a_script_naming_every_subcommand() {
    for shell in ["bash", "zsh", "fish"] {
        let out = completions(shell);
        assert!(out.status.success(), "{shell}: {:?}", out.status);
        let text = String::from_utf8(out.stdout).expect("utf-8");
        for word in [
            "check",
            "golden",
            "replay",
            "explain",
            "lsp",
            "completions",
            "shard",
        ] {
            assert!(text.contains(word), "{shell}: no `{word}`");
        }
    }
}

/// Bash, as a user's shell runs it: the script is sourced and its completion function asked
/// for `crowdspec ch<TAB>` and `crowdspec check --sh<TAB>`.
#[cfg(unix)]
#[test]
fn bash_completes_a_subcommand_and_an_option() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("crowdspec.bash");
    std::fs::write(&script, completions("bash").stdout).unwrap();
    let ask = |words: &str, cword: usize| {
        let program = format!(
            "source '{}'; COMP_WORDS=({words}); COMP_CWORD={cword}; COMP_LINE='{words}'; \
             COMP_POINT=${{#COMP_LINE}}; _crowdspec crowdspec; echo \"${{COMPREPLY[@]}}\"",
            script.display()
        );
        let out = Command::new("bash")
            .args(["--norc", "-c", &program])
            .output()
            .expect("run bash");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let sub = ask("crowdspec ch", 1);
    assert!(sub.split_whitespace().any(|w| w == "check"), "{sub}");
    let opt = ask("crowdspec check --sh", 2);
    assert!(opt.split_whitespace().any(|w| w == "--shard"), "{opt}");
}

#[test]
fn an_unknown_shell_is_bad_input() {
    let out = completions("tcsh");
    assert_eq!(out.status.code(), Some(crowdspec::cli::EXIT_BAD_INPUT));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("tcsh"), "{err}");
}
