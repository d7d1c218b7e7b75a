//! Formation mission files: parsing, per-agent settings and the errors that name the agent.

use super::*;

const BASE: &str = r#"
[mission]
mode = "formation"
dimension = 2
period_s = 0.1
max_speed_m_s = 0.75
[gains]
gamma = 10.0
beta = 2.0
c = 1.0
[[agents]]
id = 1
offset_m = [0.0, 10.0]
excitation_period_steps = 24
neighbors = [{ id = 0, weight = 0.25 }]
uwb = { port = "/dev/ttyTAG1" }
[[agents]]
id = 2
tag_id = 12
offset_m = [-10.0, 0.0]
excitation_period_steps = 36
neighbors = [{ id = 1, weight = 0.25 }]
autopilot = { url = "udpout:127.0.0.1:14581", system_id = 42 }
[autopilot]
url = "udpin:0.0.0.0:14540"
[uwb]
protocol = "nlink"
[service]
engage = "auto"
"#;

#[test]
fn agent_tables_override_the_shared_sections_and_ids_default_to_the_agent_id() {
    let m = FormationMission::from_toml_str(BASE).unwrap();
    let (one, two) = (&m.vehicles[0], &m.vehicles[1]);
    assert_eq!(one.tag_id, 1);
    assert_eq!(one.service.system_id.get(), 1);
    assert_eq!(one.service.url, "udpin:0.0.0.0:14540");
    assert_eq!(one.service.uwb.as_ref().unwrap().port, "/dev/ttyTAG1");
    assert_eq!(two.tag_id, 12);
    assert_eq!(two.service.system_id.get(), 42);
    assert_eq!(two.service.url, "udpout:127.0.0.1:14581");
    // No port for agent 2 in the file: its companion passes one with --set.
    assert!(two.service.uwb.is_none());
    assert_eq!(two.service.engage, crate::mission::Engage::Auto);
}

#[test]
fn set_overrides_change_the_agent_being_run_only() {
    let (m, index) = FormationMission::from_toml_for_agent(
        BASE,
        2,
        &[
            "uwb.port=/dev/ttyTAG2".to_owned(),
            "autopilot.url=udpout:127.0.0.1:9999".to_owned(),
            "service.takeoff_alt_m=4".to_owned(),
        ],
    )
    .unwrap();
    assert_eq!(index, 1);
    let two = &m.vehicles[1].service;
    assert_eq!(two.uwb.as_ref().unwrap().port, "/dev/ttyTAG2");
    assert_eq!(two.url, "udpout:127.0.0.1:9999");
    assert_eq!(two.takeoff_alt_m, 4.0);
    assert_eq!(m.vehicles[0].service.takeoff_alt_m, 2.5);
    let e =
        FormationMission::from_toml_for_agent(BASE, 2, &["gains.gamma=1".to_owned()]).unwrap_err();
    assert!(e.to_string().contains("--set"), "{e}");
    let e = FormationMission::from_toml_for_agent(BASE, 5, &[]).unwrap_err();
    assert!(e.to_string().contains("--agent = 5"), "{e}");
}

#[test]
fn shared_system_ids_duplicate_tags_and_bad_urls_are_refused_naming_the_agent() {
    let shared = BASE.replace(
        "[autopilot]\nurl = \"udpin:0.0.0.0:14540\"",
        "[autopilot]\nurl = \"udpin:0.0.0.0:14540\"\nsystem_id = 1",
    );
    let e = FormationMission::from_toml_str(&shared).unwrap_err();
    assert!(e.to_string().starts_with("autopilot.system_id"), "{e}");
    let duplicate = BASE.replace("tag_id = 12", "tag_id = 1");
    let e = FormationMission::from_toml_str(&duplicate).unwrap_err();
    assert!(e.to_string().starts_with("agents[id=2].tag_id = 1"), "{e}");
    let anchor = BASE.replace("tag_id = 12", "tag_id = 0");
    let e = FormationMission::from_toml_str(&anchor).unwrap_err();
    assert!(e.to_string().contains("anchor_id"), "{e}");
    let same_system = BASE.replace("system_id = 42", "system_id = 1");
    let e = FormationMission::from_toml_str(&same_system).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("agents[id=2].autopilot.system_id = 1"),
        "{e}"
    );
    let url = BASE.replace("udpout:127.0.0.1:14581", "udpout:nowhere");
    let e = FormationMission::from_toml_str(&url).unwrap_err();
    assert!(
        e.to_string().starts_with("agents[id=2].autopilot.url"),
        "{e}"
    );
}
