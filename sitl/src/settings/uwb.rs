//! The simulated UWB tag's settings: protocol, rate, links, blocked pairs, and its range model.

use super::*;

/// The UWB tag emulator; `None` with `no_uwb`.
pub(super) fn uwb(
    cli: &mut Cli,
    file: &mut SitlFile,
) -> Result<Option<UwbSettings>, SettingsError> {
    if cli.no_uwb || file.no_uwb {
        return Ok(None);
    }
    let outlier_min_m = check(
        "uwb_outlier_min_m",
        cli.uwb_outlier_min_m
            .or(file.uwb_outlier_min_m)
            .unwrap_or(1.0),
        non_negative,
        "must be >= 0",
    )?;
    let outlier_max_m = check(
        "uwb_outlier_max_m",
        cli.uwb_outlier_max_m
            .or(file.uwb_outlier_max_m)
            .unwrap_or(5.0),
        |v| v >= outlier_min_m,
        "must be >= uwb_outlier_min_m",
    )?;
    Ok(Some(UwbSettings {
        protocol: cli
            .uwb_protocol
            .or(file.uwb_protocol)
            .unwrap_or(UwbProtocol::Nodeframe2),
        rate_hz: check(
            "uwb_rate_hz",
            cli.uwb_rate_hz.or(file.uwb_rate_hz).unwrap_or(25.0),
            |v| v > 0.0 && v <= 1000.0,
            "must be in (0, 1000]",
        )?,
        range: range_model(cli, file, outlier_min_m, outlier_max_m)?,
        links: list(&mut cli.uwb_link, &mut file.uwb_link),
        blocked: list(&mut cli.uwb_blocked, &mut file.uwb_blocked),
    }))
}

/// The UWB range model: bias, noise, outliers (their bounds already checked) and dropouts.
fn range_model(
    cli: &Cli,
    file: &SitlFile,
    outlier_min_m: f64,
    outlier_max_m: f64,
) -> Result<RangeModelParams, SettingsError> {
    Ok(RangeModelParams {
        bias_m: check(
            "uwb_range_bias_m",
            cli.uwb_range_bias_m
                .or(file.uwb_range_bias_m)
                .unwrap_or(0.0),
            |v| v.abs() <= rangedock::mission::MAX_RANGE_BIAS_M,
            "must be within [-1, 1]",
        )?,
        noise_std_m: check(
            "uwb_noise_std_m",
            cli.uwb_noise_std_m.or(file.uwb_noise_std_m).unwrap_or(0.05),
            non_negative,
            "must be >= 0",
        )?,
        outlier_probability: check(
            "uwb_outlier_prob",
            cli.uwb_outlier_prob
                .or(file.uwb_outlier_prob)
                .unwrap_or(0.0),
            probability,
            "must be in [0, 1]",
        )?,
        outlier_min_m,
        outlier_max_m,
        dropout_probability: check(
            "uwb_dropout_prob",
            cli.uwb_dropout_prob
                .or(file.uwb_dropout_prob)
                .unwrap_or(0.0),
            probability,
            "must be in [0, 1]",
        )?,
        rate_hz: None,
        fitted: None,
    })
}
