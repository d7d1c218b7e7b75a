//! Every invalid mission is rejected with a one-line error naming the key, its value and the
//! violated condition. Each case starts from the known-good paper config and changes one thing.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use rangedock::mission::{Mission, MissionError};

const PAPER_2D: &str = include_str!("../config/paper-2d.toml");
const PAPER_3D: &str = include_str!("../config/paper-3d.toml");

/// Replaces the line starting with `key =` (first match) by `key = value`.
fn with(text: &str, key: &str, value: &str) -> String {
    let prefix = format!("{key} =");
    let mut replaced = false;
    let lines: Vec<String> = text
        .lines()
        .map(|line| {
            if !replaced && line.trim_start().starts_with(&prefix) {
                replaced = true;
                format!("{key} = {value}")
            } else {
                line.to_owned()
            }
        })
        .collect();
    assert!(replaced, "fixture has no key {key}");
    lines.join("\n")
}

fn rejection(text: &str) -> String {
    match Mission::from_toml_str(text) {
        Ok(_) => panic!("mission was accepted"),
        Err(e) => {
            let message = e.to_string();
            assert!(!message.contains('\n'), "one line: {message}");
            message
        }
    }
}

fn assert_rejected(text: &str, expected_fragments: &[&str]) {
    let message = rejection(text);
    for fragment in expected_fragments {
        assert!(
            message.contains(fragment),
            "message {message:?} lacks {fragment:?}"
        );
    }
}

#[test]
fn paper_configs_are_accepted() {
    for text in [PAPER_2D, PAPER_3D] {
        let mission = Mission::from_toml_str(text).unwrap();
        assert!(mission.sim.is_some());
    }
}

#[test]
fn rejects_gamma_violating_condition_14() {
    // γ(TU)² = 400 · 0.075² = 2.25
    assert_rejected(
        &with(PAPER_2D, "gamma", "400.0"),
        &["gains.gamma = 400", "(14)", "γ(TU)² < 2"],
    );
}

#[test]
fn rejects_beta_not_above_c() {
    assert_rejected(
        &with(PAPER_2D, "beta", "0.5"),
        &["gains.beta = 0.5", "(15)", "C < β"],
    );
}

#[test]
fn rejects_beta_not_below_inverse_period() {
    assert_rejected(
        &with(PAPER_2D, "beta", "12.0"),
        &["gains.beta = 12", "(15)", "1/T"],
    );
}

#[test]
fn rejects_odd_excitation_period() {
    assert_rejected(
        &with(PAPER_2D, "period_steps", "35"),
        &["excitation.period_steps = 35", "even"],
    );
}

#[test]
fn rejects_excitation_period_below_four() {
    assert_rejected(
        &with(PAPER_2D, "period_steps", "2"),
        &["excitation.period_steps = 2", "≥ 4"],
    );
}

#[test]
fn rejects_three_d_excitation_period_that_cannot_span_space() {
    assert_rejected(
        &with(PAPER_3D, "period_steps", "4"),
        &["excitation.period_steps = 4", "≥ 6", "Assumption III.2"],
    );
}

#[test]
fn rejects_fewer_triggers_than_the_dimension() {
    assert_rejected(
        &with(PAPER_3D, "count", "2"),
        &["triggers.count = 2", "n̄ ≥ n = 3", "(12)"],
    );
}

#[test]
fn rejects_non_positive_speed_bound() {
    assert_rejected(
        &with(PAPER_2D, "max_speed_m_s", "0.0"),
        &["mission.max_speed_m_s = 0", "U"],
    );
}

#[test]
fn rejects_non_positive_period() {
    assert_rejected(
        &with(PAPER_2D, "period_s", "-0.1"),
        &["mission.period_s = -0.1", "T"],
    );
}

#[test]
fn rejects_offset_with_wrong_length() {
    assert_rejected(
        &with(PAPER_2D, "offset_m", "[1.0, 2.0, 3.0]"),
        &[
            "mission.offset_m = [1, 2, 3]",
            "3 components",
            "dimension is 2",
        ],
    );
}

#[test]
fn rejects_landmark_with_wrong_length() {
    assert_rejected(
        &with(PAPER_3D, "landmark_m", "[5.0, 5.0]"),
        &["sim.landmark_m", "2 components", "dimension is 3"],
    );
}

#[test]
fn rejects_start_and_initial_estimate_with_wrong_length() {
    assert_rejected(
        &with(PAPER_2D, "start_m", "[0.0]"),
        &["sim.start_m", "1 components"],
    );
    assert_rejected(
        &with(PAPER_2D, "initial_q_hat_m", "[0.0, 0.0, 0.0]"),
        &["estimator.initial_q_hat_m", "3 components"],
    );
}

#[test]
fn rejects_dimension_other_than_two_or_three() {
    assert_rejected(
        &with(PAPER_2D, "dimension", "4"),
        &["mission.dimension = 4", "2 or 3"],
    );
}

#[test]
fn rejects_rho0_that_is_not_a_unit_vector() {
    assert_rejected(
        &with(PAPER_2D, "rho0", "[2.0, 0.0]"),
        &["excitation.rho0 = [2, 0]", "‖ρ₀‖ = 1"],
    );
}

#[test]
fn rejects_b_coefficients_that_let_sigma_exceed_one() {
    let text = with(&with(PAPER_3D, "b1", "0.5"), "b2", "0.5");
    assert_rejected(&text, &["excitation.b1", "Assumption III.2"]);
}

#[test]
fn rejects_unknown_keys_naming_them() {
    let text = PAPER_2D.replace("c = 1.0 ", "c = 1.0\ngama = 3.0 ");
    assert_rejected(&text, &["unknown field `gama`", "gains"]);
    let text = format!("{PAPER_2D}\n[extra]\nx = 1\n");
    assert_rejected(&text, &["unknown field `extra`"]);
}

#[test]
fn rejects_unknown_enum_values() {
    assert_rejected(&with(PAPER_2D, "policy", "\"random\""), &["random"]);
    assert_rejected(&with(PAPER_2D, "kind", "\"magic\""), &["magic"]);
}

#[test]
fn rejects_negative_noise() {
    assert_rejected(
        &with(PAPER_2D, "range_noise_std_m", "-0.1"),
        &["sim.range_noise_std_m = -0.1", "≥ 0"],
    );
}

#[test]
fn missing_required_key_is_named() {
    let text: String = PAPER_2D
        .lines()
        .filter(|l| !l.starts_with("gamma"))
        .collect::<Vec<_>>()
        .join("\n");
    assert_rejected(&text, &["gamma"]);
}

#[test]
fn load_reports_a_missing_file() {
    let err = Mission::load(std::path::Path::new("/nonexistent/mission.toml")).unwrap_err();
    assert!(matches!(err, MissionError::Load { .. }));
    assert!(err.to_string().contains("/nonexistent/mission.toml"));
}

#[test]
fn every_shipped_config_is_valid() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
    let mut checked = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let text = std::fs::read_to_string(&path).unwrap();
            if rangedock::formation::mission::is_formation(&text) {
                rangedock::formation::mission::FormationMission::from_toml_str(&text)
                    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            } else {
                Mission::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            }
            checked += 1;
        }
    }
    assert!(checked >= 2);
}

const SITL_PX4: &str = include_str!("../config/sitl-px4.toml");

#[test]
fn service_choices_are_closed_sets_named_with_their_key() {
    assert_rejected(
        &with(SITL_PX4, "engage", "\"sometimes\""),
        &["service.engage", "\"sometimes\"", "\"pilot\", \"auto\""],
    );
    assert_rejected(
        &with(SITL_PX4, "on_abort", "\"explode\""),
        &["service.on_abort", "\"hold\", \"land\", \"rtl\""],
    );
    // A docked vehicle is where it was sent: returning to launch is not a docked action.
    assert_rejected(
        &with(SITL_PX4, "on_docked", "\"rtl\""),
        &["service.on_docked", "\"hold\" or \"land\""],
    );
    assert_rejected(
        &with(SITL_PX4, "protocol", "\"morse\""),
        &["uwb.protocol", "morse", "nlink"],
    );
    assert_rejected(
        &SITL_PX4.replace("[autopilot]\n", "[autopilot]\nsystem_id = 0\n"),
        &["autopilot.system_id", "1..=255"],
    );
    assert_rejected(
        &SITL_PX4.replacen("kind = \"auto\"", "kind = \"betaflight\"", 1),
        &["autopilot.kind", "\"px4\""],
    );
}

#[test]
fn service_choices_parse_to_their_variants() {
    use rangedock::mission::{AutopilotChoice, EndAction, Engage};
    let m = Mission::from_toml_str(&with(
        &with(SITL_PX4, "on_abort", "\"rtl\""),
        "engage",
        "\"pilot\"",
    ))
    .unwrap();
    assert_eq!(m.service.on_abort, EndAction::ReturnToLaunch);
    assert_eq!(m.service.on_docked, EndAction::Land);
    assert_eq!(m.service.engage, Engage::Pilot);
    assert_eq!(m.service.autopilot, AutopilotChoice::Detect);
    assert_eq!(m.service.system_id.get(), 1);
}

/// Both stacks' vehicles default to system 1 (PX4 `MAV_SYS_ID`, ArduPilot `SYSID_THISMAV`):
/// left out, only system 1 is flown; "the first autopilot heard" must be asked for by name.
#[test]
fn system_id_defaults_to_1_and_first_heard_is_explicit() {
    let m = Mission::from_toml_str(SITL_PX4).unwrap();
    assert_eq!(m.service.vehicle_system_id.map(|id| id.get()), Some(1));
    let m =
        Mission::from_toml_str(&SITL_PX4.replace("[autopilot]\n", "[autopilot]\nsystem_id = 7\n"))
            .unwrap();
    assert_eq!(m.service.vehicle_system_id.map(|id| id.get()), Some(7));
    assert_eq!(m.service.system_id.get(), 7);
    let m = Mission::from_toml_str(&SITL_PX4.replace(
        "[autopilot]\n",
        "[autopilot]\nsystem_id = \"first-heard\"\n",
    ))
    .unwrap();
    assert_eq!(m.service.vehicle_system_id, None);
    assert_eq!(m.service.system_id.get(), 1);
    assert_rejected(
        &SITL_PX4.replace("[autopilot]\n", "[autopilot]\nsystem_id = \"any\"\n"),
        &["autopilot.system_id", "\"first-heard\""],
    );
}

#[test]
fn range_biases_are_bounded_and_named() {
    let sim = format!("{PAPER_2D}\nrange_bias_m = 1.5\n");
    let message = rejection(&sim);
    assert!(message.contains("sim.range_bias_m"), "{message}");
    let known = format!("{PAPER_2D}\n[uwb]\nrange_bias_m = nan\n");
    let message = rejection(&known);
    assert!(message.contains("uwb.range_bias_m"), "{message}");
    let known = format!("{PAPER_2D}\n[uwb]\nport = \"/dev/ttyUSB0\"\nrange_bias_m = -1.2\n");
    let message = rejection(&known);
    assert!(message.contains("uwb.range_bias_m"), "{message}");
}

#[test]
fn a_known_bias_needs_no_tag_port_and_reaches_the_tag_settings() {
    let m = Mission::from_toml_str(&format!("{PAPER_2D}\n[uwb]\nrange_bias_m = 0.08\n")).unwrap();
    assert_eq!(m.range_bias_m, 0.08);
    assert!(m.service.uwb.is_none());
    let m = Mission::from_toml_str(&format!(
        "{PAPER_2D}\n[uwb]\nport = \"/dev/ttyUSB0\"\nrange_bias_m = -0.03\n"
    ))
    .unwrap();
    assert_eq!(m.service.uwb.unwrap().range_bias_m, -0.03);
}

#[test]
fn keys_that_only_apply_with_another_setting_are_refused_without_it() {
    let initial = with(PAPER_2D, "policy", "\"initial\"");
    assert_rejected(
        &with(&initial, "spacing_steps", "5"),
        &[
            "triggers.spacing_steps = 5",
            "only applies with triggers.policy = \"spaced\"",
        ],
    );
    assert_rejected(
        &with(
            PAPER_2D,
            "on_rank_failure",
            "\"report\"\nmax_retriggers = 3",
        ),
        &[
            "triggers.max_retriggers = 3",
            "only applies with triggers.on_rank_failure = \"retrigger\"",
        ],
    );
    assert_rejected(
        &with(PAPER_2D, "shaping", "\"identity\"\ntanh_scale_m = 2"),
        &[
            "gains.tanh_scale_m = 2",
            "only applies with gains.shaping = \"tanh\"",
        ],
    );
}

const REALISTIC_3D_PX4: &str = include_str!("../config/realistic-3d-px4.toml");

#[test]
fn px4_plant_keys_are_checked_and_named() {
    let px4 = |key: &str, value: &str| format!("{REALISTIC_3D_PX4}\n{key} = {value}\n");
    for key in [
        "vertical_velocity_p_per_s",
        "max_climb_m_s",
        "max_sink_m_s",
        "max_accel_up_m_s2",
        "max_accel_down_m_s2",
        "height_markov_tau_s",
    ] {
        assert_rejected(&px4(key, "0.0"), &[&format!("sim.{key} = 0"), "> 0"]);
    }
    for key in [
        "vertical_velocity_i_per_s2",
        "height_white_std_m",
        "height_markov_std_m",
    ] {
        assert_rejected(&px4(key, "-0.5"), &[&format!("sim.{key} = -0.5"), "≥ 0"]);
    }
}

#[test]
fn height_std_and_the_acquisition_pattern_of_the_robust_estimator_are_checked() {
    let text = with(REALISTIC_3D_PX4, "height_std_m", "-0.2");
    assert_rejected(&text, &["estimator.height_std_m = -0.2", "≥ 0"]);
    let text = with(REALISTIC_3D_PX4, "acquisition_weave", "\"sometimes\"");
    assert_rejected(&text, &["sometimes"]);
    for advance in ["-0.1", "0.95"] {
        let text = with(REALISTIC_3D_PX4, "acquisition_advance", advance);
        assert_rejected(
            &text,
            &[
                &format!("estimator.acquisition_advance = {advance}"),
                "[0, 0.9]",
            ],
        );
    }
}

#[test]
fn the_online_bias_slope_prior_is_checked() {
    let slope = |v: &str| {
        with(
            REALISTIC_3D_PX4,
            "kind",
            &format!("\"robust\"\nrange_bias_slope_std = {v}"),
        )
    };
    assert_rejected(
        &slope("-0.01"),
        &["estimator.range_bias_slope_std = -0.01", "≥ 0"],
    );
    assert_rejected(
        &slope("0.2"),
        &["estimator.range_bias_slope_std = 0.2", "≤ 0.05"],
    );
    let m = Mission::from_toml_str(&slope("0.01")).unwrap();
    let rangedock::docking::EstimatorParams::Robust(p) = m.estimator else {
        panic!("not robust");
    };
    assert_eq!(p.range_bias_slope_std, 0.01);
}

#[test]
fn the_2d_altitude_above_the_landmark_is_checked_and_only_for_2d() {
    const REALISTIC_2D_PX4: &str = include_str!("../config/realistic-2d-px4.toml");
    let text = with(REALISTIC_2D_PX4, "altitude_m", "-1.0");
    assert_rejected(&text, &["sim.altitude_m = -1", "≥ 0"]);
    let text = format!("{REALISTIC_3D_PX4}\naltitude_m = 2.5\n");
    assert_rejected(&text, &["sim.altitude_m = 2.5", "2-D", "start_m"]);
    let text = with(REALISTIC_2D_PX4, "altitude_m", "0.0");
    assert!(rangedock::mission::Mission::from_toml_str(&text).is_ok());
}
