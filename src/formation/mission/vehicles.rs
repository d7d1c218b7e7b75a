//! Each agent's vehicle: its own `[autopilot]`, `[uwb]` and `[service]` tables merged over the
//! shared ones, its MAVLink system id and tag id, each checked to be its own.

use super::{AgentSection, AgentVehicle, FormationFile, invalid, label, load_error};
use crate::mission::{
    AutopilotSection, MissionError, ServiceSection, SystemId, UwbSection, VehicleSystem,
    service_settings_from,
};

/// The shared table with the agent's own keys over it.
fn merged(shared: Option<&toml::Table>, own: Option<&toml::Table>) -> Option<toml::Table> {
    match (shared, own) {
        (None, None) => None,
        _ => {
            let mut t = shared.cloned().unwrap_or_default();
            for (k, v) in own.into_iter().flatten() {
                t.insert(k.clone(), v.clone());
            }
            Some(t)
        }
    }
}

fn section<T: serde::de::DeserializeOwned>(
    table: Option<toml::Table>,
    key: &str,
) -> Result<Option<T>, MissionError> {
    table
        .map(|t| {
            toml::Value::Table(t)
                .try_into()
                .map_err(|e: toml::de::Error| load_error(format!("[{key}]: {e}")))
        })
        .transpose()
}

/// Every agent's vehicle settings: tag ids unique and not the anchor's, system ids unique.
pub(super) fn vehicles(file: &FormationFile) -> Result<Vec<AgentVehicle>, MissionError> {
    if file
        .autopilot
        .as_ref()
        .is_some_and(|a| a.contains_key("system_id"))
    {
        return Err(invalid(
            "autopilot.system_id",
            "…",
            "every vehicle has its own: set it per agent (agents.autopilot.system_id; default the agent id)",
        ));
    }
    let mut out: Vec<AgentVehicle> = Vec::with_capacity(file.agents.len());
    for a in &file.agents {
        let vehicle = agent_vehicle(file, a)?;
        check_unique(file, &out, a, &vehicle)?;
        out.push(vehicle);
    }
    Ok(out)
}

/// One agent's `[autopilot]`, `[uwb]` and `[service]`, its own tables merged over the shared
/// ones, with every key in an error named under the agent's label.
fn agent_vehicle(file: &FormationFile, a: &AgentSection) -> Result<AgentVehicle, MissionError> {
    let key = |k: &str| format!("{}.{k}", label(a.id));
    let rename = |e: MissionError| match e {
        MissionError::Invalid {
            key: k,
            value,
            reason,
        } => MissionError::Invalid {
            key: key(&k),
            value,
            reason,
        },
        other => other,
    };
    let autopilot_table = merged(file.autopilot.as_ref(), a.autopilot.as_ref());
    let mut autopilot: AutopilotSection = section(autopilot_table, "autopilot")
        .map_err(rename)?
        .unwrap_or_default();
    autopilot.system_id = Some(agent_system(a, autopilot.system_id, &key)?);
    // A vehicle whose tag port is not in the file gets it from `--set uwb.port=…` on its
    // own companion; `rangedock run --agent` refuses to start without one.
    let uwb_table = merged(file.uwb.as_ref(), a.uwb.as_ref());
    let anchor_id = uwb_table
        .as_ref()
        .and_then(|t| t.get("anchor_id"))
        .and_then(toml::Value::as_integer)
        .unwrap_or(0);
    let uwb: Option<UwbSection> =
        section(uwb_table.filter(|t| t.contains_key("port")), "uwb").map_err(rename)?;
    let service: ServiceSection =
        section(merged(file.service.as_ref(), a.service.as_ref()), "service")
            .map_err(rename)?
            .unwrap_or_default();
    let service = service_settings_from(&autopilot, uwb.as_ref(), &service).map_err(rename)?;
    let tag_id = a.tag_id.unwrap_or(a.id);
    if i64::from(tag_id) == anchor_id {
        return Err(invalid(
            key("tag_id"),
            tag_id,
            "is the landmark's uwb.anchor_id",
        ));
    }
    Ok(AgentVehicle { tag_id, service })
}

/// The agent's own MAVLink system id: the one it names, or its agent id; never "first-heard".
fn agent_system(
    a: &AgentSection,
    named: Option<VehicleSystem>,
    key: &impl Fn(&str) -> String,
) -> Result<VehicleSystem, MissionError> {
    match named {
        None => {
            let id = SystemId::try_from(i64::from(a.id)).map_err(|reason| {
                invalid(
                    key("autopilot.system_id"),
                    a.id,
                    format!("{reason}: the default is the agent id; set one"),
                )
            })?;
            Ok(VehicleSystem::Id(id))
        }
        Some(VehicleSystem::FirstHeard) => Err(invalid(
            key("autopilot.system_id"),
            "\"first-heard\"",
            "every vehicle of a formation hears the others' autopilots: name its own id",
        )),
        Some(named @ VehicleSystem::Id(_)) => Ok(named),
    }
}

/// No two vehicles share a tag id or a MAVLink system id (`earlier` are the agents before `a`).
fn check_unique(
    file: &FormationFile,
    earlier: &[AgentVehicle],
    a: &AgentSection,
    vehicle: &AgentVehicle,
) -> Result<(), MissionError> {
    let key = |k: &str| format!("{}.{k}", label(a.id));
    if let Some((other, _)) = file
        .agents
        .iter()
        .zip(earlier)
        .find(|(_, v)| v.tag_id == vehicle.tag_id)
    {
        return Err(invalid(
            key("tag_id"),
            vehicle.tag_id,
            format!("agent {} has this tag id too", other.id),
        ));
    }
    if let Some((other, _)) = file
        .agents
        .iter()
        .zip(earlier)
        .find(|(_, v)| v.service.system_id == vehicle.service.system_id)
    {
        return Err(invalid(
            key("autopilot.system_id"),
            vehicle.service.system_id.get(),
            format!("agent {} has this system id too", other.id),
        ));
    }
    Ok(())
}
