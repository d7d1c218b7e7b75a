//! The settings: defaults, command line over config file, validation.

use super::*;

fn settings(args: &[&str]) -> Result<Settings, SettingsError> {
    let mut argv = vec!["rangedock-sitl"];
    argv.extend_from_slice(args);
    Settings::from_cli(Cli::try_parse_from(argv).unwrap())
}

#[test]
fn a_swarm_gets_one_remote_per_vehicle_and_blocked_uwb_pairs() {
    let s = settings(&[
        "--vehicles",
        "3",
        "--udp-bind",
        "127.0.0.1:14580",
        "--udp-remote",
        "127.0.0.1:7001",
        "--udp-remote",
        "127.0.0.1:7002",
        "--uwb-blocked",
        "3-0",
        "--uwb-blocked",
        "1-2",
    ])
    .unwrap();
    let remotes: Vec<String> = s
        .endpoints
        .iter()
        .map(|e| match e {
            Endpoint::Udp { remote, .. } => remote.to_string(),
            Endpoint::Tcp { .. } => String::new(),
        })
        .collect();
    // The third vehicle has no remote of its own: the first one's port + 2.
    assert_eq!(
        remotes,
        ["127.0.0.1:7001", "127.0.0.1:7002", "127.0.0.1:7003"]
    );
    let uwb = s.uwb.unwrap();
    use crate::world::Node;
    assert_eq!(uwb.hidden_peers(2), vec![Node::Anchor]);
    assert_eq!(uwb.hidden_peers(0), vec![Node::Tag(1)]);
    assert_eq!(uwb.hidden_peers(1), vec![Node::Tag(0)]);
    assert!(Cli::try_parse_from(["rangedock-sitl", "--uwb-blocked", "2-2"]).is_err());
}

#[test]
fn defaults_match_px4_sitl() {
    let s = settings(&[]).unwrap();
    assert_eq!(s.autopilot, AutopilotKind::Px4);
    assert_eq!(
        s.endpoints,
        vec![Endpoint::Udp {
            bind: "127.0.0.1:14580".parse().unwrap(),
            remote: "127.0.0.1:14540".parse().unwrap(),
        }]
    );
    assert_eq!(s.landmark_m, Ned::new(5.0, 5.0, 0.0));
}

#[test]
fn ardupilot_defaults_to_a_tcp_server_per_vehicle_like_sitl_instances() {
    let s = settings(&["--autopilot", "ardupilot", "--vehicles", "2"]).unwrap();
    assert_eq!(
        s.endpoints,
        vec![
            Endpoint::Tcp {
                listen: "127.0.0.1:5760".parse().unwrap()
            },
            Endpoint::Tcp {
                listen: "127.0.0.1:5770".parse().unwrap()
            },
        ]
    );
    assert_eq!(s.starts_m[1], Ned::new(0.0, 2.0, 0.0));
}

#[test]
fn negative_coordinates_and_windows_parse() {
    let s = settings(&[
        "--start-m",
        "-1,2,-0.5",
        "--uwb-dropout",
        "2:3.5",
        "--uwb-dropout",
        "10:",
    ])
    .unwrap();
    assert_eq!(s.starts_m[0], Ned::new(-1.0, 2.0, -0.5));
    assert_eq!(
        s.faults.uwb_dropouts[0],
        Window {
            start_s: 2.0,
            end_s: 3.5
        }
    );
    assert!(s.faults.uwb_dropouts[1].contains(1e9));
}

#[test]
fn out_of_range_values_are_rejected_with_their_key() {
    let e = settings(&["--mavlink-loss-pct", "120"]).unwrap_err();
    assert!(e.to_string().starts_with("mavlink_loss_pct"), "{e}");
    let e = settings(&["--uwb-outlier-min-m", "3", "--uwb-outlier-max-m", "2"]).unwrap_err();
    assert!(e.to_string().starts_with("uwb_outlier_max_m"), "{e}");
}

#[test]
fn range_bias_reaches_the_tag_model_and_is_bounded() {
    let uwb = |args: &[&str]| settings(args).unwrap().uwb.unwrap().range.bias_m;
    assert_eq!(uwb(&[]), 0.0);
    assert_eq!(uwb(&["--uwb-range-bias-m", "0.12"]), 0.12);
    assert_eq!(uwb(&["--uwb-range-bias-m", "-0.05"]), -0.05);
    let e = settings(&["--uwb-range-bias-m", "1.5"]).unwrap_err();
    assert!(e.to_string().starts_with("uwb_range_bias_m"), "{e}");
}

#[test]
fn config_file_values_apply_under_the_command_line() {
    let file = toml_from_str(
        "autopilot = \"ardupilot\"\nseed = 7\nlandmark_m = [1.0, 2.0, 3.0]\nuwb_dropout = [\"1:2\"]\n",
    )
    .unwrap();
    let cli = Cli::try_parse_from(["rangedock-sitl", "--seed", "9"]).unwrap();
    let s = Settings::merge(cli, file).unwrap();
    assert_eq!(s.autopilot, AutopilotKind::Ardupilot);
    assert_eq!(s.seed, 9);
    assert_eq!(s.landmark_m, Ned::new(1.0, 2.0, 3.0));
    assert_eq!(s.faults.uwb_dropouts.len(), 1);
}

#[test]
fn unknown_config_keys_are_rejected() {
    assert!(toml_from_str("autopliot = \"px4\"\n").is_err());
}

#[test]
fn param_presets_are_name_value_pairs() {
    let s = settings(&["--param", "PLND_ENABLED=1", "--param", "PLND_TYPE = 1"]).unwrap();
    assert_eq!(
        s.param_presets,
        vec![
            ("PLND_ENABLED".to_owned(), 1.0),
            ("PLND_TYPE".to_owned(), 1.0)
        ]
    );
    for bad in [
        "PLND_ENABLED",
        "=1",
        "PLND_ENABLED=x",
        "A_NAME_LONGER_THAN_16=1",
        "X=nan",
    ] {
        let err = settings(&["--param", bad]).unwrap_err().to_string();
        assert!(err.starts_with(&format!("param = {bad}")), "{bad}: {err}");
    }
}

#[test]
fn the_px4_vertical_loop_and_the_height_error_are_opt_in_and_checked() {
    let plain = settings(&[]).unwrap();
    assert!(matches!(plain.plant, PlantParams::Multicopter { .. }));
    assert!(!plain.height_error.is_active());
    let px4 = settings(&[
        "--plant",
        "px4-multicopter",
        "--height-markov-std-m",
        "0.5",
        "--velocity-lag-s",
        "0.4",
    ])
    .unwrap();
    match px4.plant {
        PlantParams::Px4Multicopter {
            velocity_lag_s,
            vertical,
            ..
        } => {
            assert_eq!(velocity_lag_s, 0.4);
            assert_eq!(vertical, VerticalParams::PX4_DEFAULT);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(px4.height_error.markov_std_m, 0.5);
    assert_eq!(px4.height_error.markov_tau_s, 5.0);
    assert_eq!(px4.height_error.filter_rad_s, 0.0);
    let followed = settings(&["--height-filter-rad-s", "0.67"]).unwrap();
    assert_eq!(followed.height_error.filter_rad_s, 0.67);
    let e = settings(&["--height-filter-rad-s=-1"]).unwrap_err();
    assert!(e.to_string().starts_with("height_filter_rad_s"), "{e}");
    let e = settings(&["--height-markov-tau-s", "0"]).unwrap_err();
    assert!(e.to_string().starts_with("height_markov_tau_s"), "{e}");
    let file = toml_from_str("plant = \"px4-multicopter\"\nheight_white_std_m = 0.1\n").unwrap();
    let s = Settings::merge(Cli::try_parse_from(["rangedock-sitl"]).unwrap(), file).unwrap();
    assert!(matches!(s.plant, PlantParams::Px4Multicopter { .. }));
    assert_eq!(s.height_error.white_std_m, 0.1);
}
