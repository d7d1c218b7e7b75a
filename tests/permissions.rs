//! File permissions as `rangedock check` and `rangedock run` see them: a mission file that group
//! or others may write is refused; a signing key file that group or others may read or write,
//! or that is not 32 raw bytes / 64 hex digits, is refused. Each refusal exits 2 (like every
//! config error) with one line naming the file, its mode and the fix. The shipped missions
//! (installed 0644) load.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn rangedock(args: &[&str], config: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rangedock"))
        .args(args)
        .arg("--config")
        .arg(config)
        .output()
        .unwrap()
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rangedock-perm-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn chmod(path: &Path, mode: u32) {
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(name)
}

/// A copy of the shipped PX4 SITL mission (it has `[autopilot]` and `[uwb]`), with `extra`
/// lines appended to its `[autopilot]` section.
fn mission_with(dir: &Path, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(shipped("sitl-px4.toml")).unwrap();
    assert!(
        text.contains("[autopilot]"),
        "sitl-px4.toml has no [autopilot]"
    );
    let text = text.replacen("[autopilot]", &format!("[autopilot]\n{extra}"), 1);
    let path = dir.join("mission.toml");
    std::fs::write(&path, text).unwrap();
    chmod(&path, 0o644);
    path
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn assert_refused(out: &Output, needles: &[&str]) {
    let text = stderr(out);
    assert_eq!(out.status.code(), Some(2), "{text}");
    assert_eq!(text.trim_end().lines().count(), 1, "one line: {text}");
    for needle in needles {
        assert!(text.contains(needle), "no `{needle}` in: {text}");
    }
}

#[test]
fn every_shipped_mission_loads_at_mode_0644_and_0600() {
    let dir = temp_dir("shipped");
    for entry in std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("config")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let copy = dir.join(path.file_name().unwrap());
        std::fs::copy(&path, &copy).unwrap();
        for mode in [0o644, 0o600, 0o444] {
            chmod(&copy, mode);
            let out = rangedock(&["check"], &copy);
            assert!(
                out.status.success(),
                "{} at {mode:o}: {}",
                path.display(),
                stderr(&out)
            );
        }
    }
}

#[test]
fn a_mission_file_writable_by_group_or_others_is_refused() {
    let dir = temp_dir("mission");
    let path = dir.join("mission.toml");
    std::fs::copy(shipped("paper-2d.toml"), &path).unwrap();
    let shown = path.display().to_string();
    for mode in [0o664, 0o646, 0o666, 0o620] {
        chmod(&path, mode);
        for command in ["check", "run"] {
            let out = rangedock(&[command], &path);
            assert_refused(
                &out,
                &[
                    &shown,
                    &format!("mode {mode:04o}"),
                    "chmod go-w",
                    "writable",
                ],
            );
        }
    }
    // A formation mission is held to the same rule, by `check` and by `run --agent`.
    let formation = dir.join("formation.toml");
    std::fs::copy(shipped("paper-formation-2d.toml"), &formation).unwrap();
    chmod(&formation, 0o664);
    assert_refused(
        &rangedock(&["check"], &formation),
        &["mode 0664", "chmod go-w"],
    );
    assert_refused(
        &rangedock(&["run", "--agent", "1"], &formation),
        &["mode 0664", "chmod go-w"],
    );
    chmod(&formation, 0o644);
    assert!(rangedock(&["check"], &formation).status.success());
}

#[test]
fn a_key_file_readable_or_writable_by_group_or_others_is_refused() {
    let dir = temp_dir("key-mode");
    let key = dir.join("signing.key");
    std::fs::write(&key, [0x5Au8; 32]).unwrap();
    let config = mission_with(&dir, &format!("signing_key_file = \"{}\"", key.display()));
    let shown = key.display().to_string();
    for mode in [0o640, 0o604, 0o644, 0o660, 0o602] {
        chmod(&key, mode);
        for command in ["check", "run"] {
            let out = rangedock(&[command], &config);
            assert_refused(
                &out,
                &[
                    "autopilot.signing_key_file",
                    &shown,
                    &format!("mode {mode:04o}"),
                    &format!("chmod 600 {shown}"),
                ],
            );
        }
    }
    for mode in [0o600, 0o400] {
        chmod(&key, mode);
        let out = rangedock(&["check"], &config);
        assert!(out.status.success(), "{mode:o}: {}", stderr(&out));
    }
}

#[test]
fn a_key_file_of_the_wrong_size_or_format_is_refused_without_echoing_it() {
    let dir = temp_dir("key-format");
    let key = dir.join("signing.key");
    let config = mission_with(&dir, &format!("signing_key_file = \"{}\"", key.display()));
    let hex = "c0ffee".repeat(10) + "c0ff"; // 64 hex digits
    for (content, needle) in [
        (vec![1u8; 31], "holds 31 bytes"),
        (vec![1u8; 33], "holds 33 bytes"),
        (Vec::new(), "holds 0 bytes"),
        (format!("{hex}\n\n").into_bytes(), "holds 66 bytes"),
        (format!("{}zz", &hex[..62]).into_bytes(), "not a hex digit"),
        (hex.as_bytes()[..63].to_vec(), "holds 63 bytes"),
    ] {
        std::fs::write(&key, &content).unwrap();
        chmod(&key, 0o600);
        let out = rangedock(&["check"], &config);
        assert_refused(&out, &["autopilot.signing_key_file", needle]);
        assert!(
            !stderr(&out).contains("c0ffee"),
            "the key is echoed: {}",
            stderr(&out)
        );
    }
    for good in [
        hex.clone().into_bytes(),
        format!("{hex}\n").into_bytes(),
        vec![7u8; 32],
    ] {
        std::fs::write(&key, &good).unwrap();
        chmod(&key, 0o600);
        let out = rangedock(&["check"], &config);
        assert!(out.status.success(), "{}", stderr(&out));
        assert!(!String::from_utf8_lossy(&out.stdout).contains("c0ffee"));
    }
    // A missing key file is a config error too.
    std::fs::remove_file(&key).unwrap();
    assert_refused(
        &rangedock(&["check"], &config),
        &["autopilot.signing_key_file", "cannot read"],
    );
    // A timestamp file without a key is refused.
    let orphan = mission_with(&dir, "signing_timestamp_file = \"/tmp/x\"");
    assert_refused(
        &rangedock(&["check"], &orphan),
        &[
            "autopilot.signing_timestamp_file",
            "needs autopilot.signing_key_file",
        ],
    );
}
