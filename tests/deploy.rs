//! Every command line in the deployment files (Docker Compose, Kubernetes, Slurm) and
//! every example configuration is accepted by the binary's own argument parser.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `brewster --check ARGS`: the options the command line comes to (stdout), or why it
/// is refused (stderr).
fn checked(args: &[String]) -> Result<String, String> {
    let o = Command::new(env!("CARGO_BIN_EXE_brewster"))
        .arg("--check")
        .args(args)
        .current_dir(root())
        .output()
        .expect("run brewster");
    if o.status.success() {
        Ok(String::from_utf8_lossy(&o.stdout).into_owned())
    } else {
        Err(String::from_utf8_lossy(&o.stderr).into_owned())
    }
}

fn parses(args: &[String]) -> Result<(), String> {
    checked(args).map(|_| ())
}

/// The JSON-style lists after `key:` in a YAML file (`command: [...]`, `args: [...]`).
fn yaml_lists(file: &str, key: &str) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(root().join(file)).unwrap();
    text.lines()
        .filter_map(|l| l.trim().strip_prefix(&format!("{key}:")))
        .map(|rest| {
            serde_json::from_str::<Vec<String>>(rest.trim())
                .unwrap_or_else(|e| panic!("{file}: {rest}: {e}"))
        })
        .collect()
}

/// Split a shell line into words (double quotes, `$VAR` and `${VAR}` substituted).
fn shell_words(line: &str, vars: &[(&str, &str)]) -> Vec<String> {
    let mut s = line.to_owned();
    for (k, v) in vars {
        s = s
            .replace(&format!("${{{k}}}"), v)
            .replace(&format!("${k}"), v);
    }
    let mut words = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    for c in s.chars() {
        match c {
            '"' => quoted = !quoted,
            ' ' if !quoted => {
                if !cur.is_empty() {
                    words.push(std::mem::take(&mut cur));
                }
            }
            c => cur.push(c),
        }
    }
    if !cur.is_empty() {
        words.push(cur);
    }
    words
}

#[test]
fn compose_kubernetes_and_slurm_command_lines_parse() {
    let mut lines: Vec<(String, Vec<String>)> = Vec::new();
    for l in yaml_lists("docker-compose.yml", "command") {
        lines.push(("docker-compose.yml".into(), l));
    }
    for f in ["deploy/k8s/master.yaml", "deploy/k8s/slave.yaml"] {
        let found = yaml_lists(f, "args");
        assert!(!found.is_empty(), "{f}: no args");
        lines.extend(found.into_iter().map(|l| (f.to_owned(), l)));
    }
    let vars = [
        ("BREWSTER", "brewster"),
        ("PORT", "7878"),
        ("MASTER", "node001"),
        ("SLAVES", "4"),
        ("SECRETS", "/tmp/secrets"),
        ("SCENE", "scenes/orbit.rhai"),
        ("OUT", "out/job"),
    ];
    let sbatch = std::fs::read_to_string(root().join("deploy/slurm/farm.sbatch")).unwrap();
    let mut n = 0;
    for l in sbatch.lines().filter(|l| l.contains("\"$BREWSTER\" ")) {
        let words = shell_words(l.trim_end_matches('&').trim(), &vars);
        let at = words
            .iter()
            .position(|w| w == "brewster")
            .expect("brewster word");
        lines.push(("deploy/slurm/farm.sbatch".into(), words[at + 1..].to_vec()));
        n += 1;
    }
    assert_eq!(
        n, 3,
        "tls-cert, master and slave lines in the sbatch script"
    );
    let subs: Vec<&str> = lines.iter().map(|(_, l)| l[0].as_str()).collect();
    for s in ["master", "slave", "tls-cert"] {
        assert!(
            subs.contains(&s),
            "no {s} command line in the deployment files"
        );
    }
    for (file, args) in &lines {
        if let Err(e) = parses(args) {
            panic!("{file}: brewster {} is refused:\n{e}", args.join(" "));
        }
    }
    // The check can fail: a misspelt flag is refused.
    assert!(parses(&["slave".into(), "--conect".into(), "x:1".into()]).is_err());
}

#[test]
fn example_configurations_parse_and_flags_override_them() {
    for (sub, file) in [
        ("master", "config/master.toml"),
        ("slave", "config/slave.toml"),
    ] {
        let args = vec![sub.to_owned(), "--config".into(), file.into()];
        let from_file = checked(&args).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(
            from_file.contains("\"/etc/brewster/token\""),
            "{file}: the file's token_file is not in force:\n{from_file}"
        );
        // A flag on the command line wins over the file's value.
        let mut over = args.clone();
        over.extend(["--token-file".into(), "/elsewhere".into()]);
        let flagged = checked(&over).unwrap_or_else(|e| panic!("{file} + flag: {e}"));
        assert!(
            flagged.contains("\"/elsewhere\"") && !flagged.contains("/etc/brewster/token"),
            "{file}: the flag did not win over the file:\n{flagged}"
        );
    }
    // A bad file names itself and the line.
    let t = tempfile::tempdir().unwrap();
    let bad = t.path().join("bad.toml");
    std::fs::write(&bad, "connect = \"a:1\"\nthreads = = 2\n").unwrap();
    let e = parses(&[
        "slave".into(),
        "--config".into(),
        bad.to_string_lossy().into_owned(),
    ])
    .unwrap_err();
    assert!(e.contains("bad.toml:2"), "{e}");
    let unknown = t.path().join("unknown.toml");
    std::fs::write(&unknown, "connect = \"a:1\"\ncolour = \"red\"\n").unwrap();
    assert!(parses(&[
        "slave".into(),
        "--config".into(),
        unknown.to_string_lossy().into_owned()
    ])
    .is_err());
}
