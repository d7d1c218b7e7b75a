//! Where each simulated vehicle's MAVLink lives: its stack (a mixed fleet names some vehicles
//! another), its onboard link on that stack's SITL transport, and PX4's ground-station links.

use std::net::SocketAddr;

use super::{Cli, Endpoint, SettingsError, SitlFile, TransportKind};
use crate::autopilot::AutopilotKind;

/// Each vehicle's stack: `default`, except where `--vehicle-autopilot N=KIND` names another.
pub(super) fn vehicle_autopilots(
    cli: &Cli,
    default: AutopilotKind,
    vehicles: usize,
) -> Result<Vec<AutopilotKind>, SettingsError> {
    let mut kinds = vec![default; vehicles];
    for item in &cli.vehicle_autopilot {
        let invalid = |reason| SettingsError::Invalid {
            key: "vehicle_autopilot",
            value: item.clone(),
            reason,
        };
        let (n, kind) = item
            .split_once('=')
            .ok_or(invalid("expected N=px4 or N=ardupilot"))?;
        let n: usize = n
            .trim()
            .parse()
            .map_err(|_| invalid("N must be a vehicle number"))?;
        let slot = n
            .checked_sub(1)
            .and_then(|i| kinds.get_mut(i))
            .ok_or(invalid("no such vehicle"))?;
        *slot = match kind.trim() {
            "px4" => AutopilotKind::Px4,
            "ardupilot" => AutopilotKind::Ardupilot,
            _ => return Err(invalid("KIND must be px4 or ardupilot")),
        };
    }
    Ok(kinds)
}

/// One MAVLink endpoint per vehicle, on the transport its stack's SITL uses by default (PX4:
/// UDP, ArduPilot: TCP) unless one is forced for all.
pub(super) fn endpoints(
    cli: &mut Cli,
    file: &SitlFile,
    autopilots: &[AutopilotKind],
) -> Vec<Endpoint> {
    let forced = cli.transport.or(file.transport);
    let transport_of = |kind: AutopilotKind| {
        forced.unwrap_or(match kind {
            AutopilotKind::Px4 => TransportKind::Udp,
            AutopilotKind::Ardupilot => TransportKind::Tcp,
        })
    };
    let local = |port: u16| SocketAddr::from(([127, 0, 0, 1], port));
    let udp_remotes = if cli.udp_remote.is_empty() {
        vec![file.udp_remote.unwrap_or(local(14540))]
    } else {
        std::mem::take(&mut cli.udp_remote)
    };
    let udp_bind = cli.udp_bind.or(file.udp_bind).unwrap_or(local(14580));
    let tcp_listen = cli.tcp_listen.or(file.tcp_listen).unwrap_or(local(5760));
    (0..autopilots.len())
        .map(|i| match transport_of(autopilots[i]) {
            TransportKind::Udp => Endpoint::Udp {
                bind: offset_port(udp_bind, i),
                remote: udp_remotes
                    .get(i)
                    .copied()
                    .unwrap_or_else(|| offset_port(udp_remotes[0], i)),
            },
            TransportKind::Tcp => Endpoint::Tcp {
                listen: offset_port(tcp_listen, 10 * i),
            },
        })
        .collect()
}

/// PX4 SITL's ground-station links (`px4-rc.mavlink`: `mavlink start -u 18570+i … -f`), one
/// per vehicle, all sending to the one ground station; only beside UDP onboard links (an
/// ArduPilot TCP port already serves a ground station and a companion at once).
pub(super) fn gcs_endpoints(
    cli: &Cli,
    onboard: &[Endpoint],
) -> Result<Vec<Endpoint>, SettingsError> {
    let Some(remote) = cli.gcs_udp_remote else {
        return Ok(Vec::new());
    };
    if onboard.iter().any(|e| matches!(e, Endpoint::Tcp { .. })) {
        return Err(SettingsError::Invalid {
            key: "gcs_udp_remote",
            value: remote.to_string(),
            reason: "needs the UDP transport: a TCP port serves the ground station already",
        });
    }
    let bind = cli
        .gcs_udp_bind
        .unwrap_or(SocketAddr::from(([127, 0, 0, 1], 18570)));
    Ok((0..onboard.len())
        .map(|i| Endpoint::Udp {
            bind: offset_port(bind, i),
            remote,
        })
        .collect())
}

fn offset_port(addr: SocketAddr, by: usize) -> SocketAddr {
    let mut a = addr;
    if a.port() != 0 {
        a.set_port(a.port().saturating_add(by as u16));
    }
    a
}
