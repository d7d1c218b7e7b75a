//! `rangedock init` writes a mission that `rangedock check` (the real loader) accepts, for
//! every autopilot and tag protocol, and never overwrites a file unless told to.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::PathBuf;
use std::process::{Command, Output};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rangedock-init-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn rangedock(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rangedock"))
        .args(args)
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn every_autopilot_and_protocol_gives_a_commented_mission_that_checks() {
    let dir = temp_dir("all");
    for autopilot in ["px4", "ardupilot"] {
        for uwb in ["nlink", "dwm1001-shell", "dwm1001-tlv", "text"] {
            let path = dir.join(format!("{autopilot}-{uwb}.toml"));
            let out = rangedock(&[
                "init".as_ref(),
                "--autopilot".as_ref(),
                autopilot.as_ref(),
                "--uwb".as_ref(),
                uwb.as_ref(),
                path.as_os_str(),
            ]);
            assert!(
                out.status.success(),
                "{autopilot} {uwb}: {}",
                text(&out.stderr)
            );
            let check = rangedock(&["check".as_ref(), "--config".as_ref(), path.as_os_str()]);
            let mission = std::fs::read_to_string(&path).unwrap();
            assert!(
                check.status.success(),
                "{autopilot} {uwb}: {}\n{mission}",
                text(&check.stderr)
            );
            assert!(
                text(&check.stdout).contains("mission OK"),
                "{}",
                text(&check.stdout)
            );
            assert!(
                mission.contains(&format!("kind = \"{autopilot}\"")),
                "{mission}"
            );
            assert!(
                mission.contains(&format!("protocol = \"{uwb}\"")),
                "{mission}"
            );
            // The vehicle rangedock flies is named: only its heartbeats are obeyed.
            assert!(
                mission
                    .lines()
                    .any(|l| l.trim_start().starts_with("system_id = 1 ")),
                "{mission}"
            );
            // Every key is explained on its line.
            for line in mission.lines() {
                let line = line.trim();
                if line.is_empty() || line.starts_with('#') || line.starts_with('[') {
                    continue;
                }
                assert!(
                    line.contains(" # "),
                    "{autopilot} {uwb}: no comment on {line:?}"
                );
            }
        }
    }
}

#[test]
fn an_existing_file_is_kept_unless_forced() {
    let dir = temp_dir("force");
    let path = dir.join("mission.toml");
    std::fs::write(&path, "# my mission\n").unwrap();
    let args = |force: bool| {
        let mut a: Vec<&std::ffi::OsStr> = vec![
            "init".as_ref(),
            "--autopilot".as_ref(),
            "px4".as_ref(),
            "--uwb".as_ref(),
            "nlink".as_ref(),
            path.as_os_str(),
        ];
        if force {
            a.push("--force".as_ref());
        }
        rangedock(&a)
    };
    let out = args(false);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stdout));
    assert!(
        text(&out.stderr).contains("--force"),
        "{}",
        text(&out.stderr)
    );
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "# my mission\n");

    let out = args(true);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        std::fs::read_to_string(&path)
            .unwrap()
            .contains("[autopilot]")
    );
}

#[test]
fn unknown_autopilots_and_protocols_are_refused() {
    let dir = temp_dir("unknown");
    let path = dir.join("m.toml");
    for (autopilot, uwb, bad) in [("inav", "nlink", "inav"), ("px4", "morse", "morse")] {
        let out = rangedock(&[
            "init".as_ref(),
            "--autopilot".as_ref(),
            autopilot.as_ref(),
            "--uwb".as_ref(),
            uwb.as_ref(),
            path.as_os_str(),
        ]);
        assert_eq!(out.status.code(), Some(2));
        assert!(text(&out.stderr).contains(bad), "{}", text(&out.stderr));
        assert!(!path.exists());
    }
}
